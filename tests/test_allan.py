"""Allan-variance characterisation: recovery of the noise terms from simulated static records at
the datasheet levels of the thesis' sensors, the noise configuration, the plot, the limits of
short records, and the real rest periods of the CPET, Husky, KITTI and comma2k19 data.

Simulated levels (SEED-SPEC section 10; assumed where the spec gives none):
* L3G4200D: 0.03 dps/sqrt(Hz) = 1.8 deg/sqrt(h); bias instability 30 deg/h (assumed).
  LSM303DLM: 220 ug/sqrt(Hz), bias instability 0.2 mg (assumed).
* IMU440CA: ARW 4.5 deg/sqrt(h), bias stability 10 deg/h; VRW 1 m/s/sqrt(h) (assumed) and
  bias instability 1 mg (the spec's "accel bias < 1 mg").
Bias instability is simulated as flicker noise with two-sided PSD B^2/(2 pi f) (IEEE 952),
whose theoretical ADEV plateau is 0.664 B; the white noise gives N / sqrt(tau).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from terranav.estimation import allan as A
from terranav.cli.calibrate import allan_command
from terranav.core.exceptions import InputError
from terranav.core.types import ImuData

DEG = math.pi / 180.0
ARW = DEG / 60.0            # 1 deg/sqrt(h) in rad/s/sqrt(Hz)
DPH = DEG / 3600.0          # 1 deg/h in rad/s
MG = 9.80665e-3
VRW = 1.0 / 60.0            # 1 m/s/sqrt(h) in m/s^2/sqrt(Hz)


def _sim(rng, n, fs, N, B, K=0.0):
    x = N * math.sqrt(fs) * rng.normal(size=n) + A.simulate_flicker(n, fs, B, rng)
    if K:
        x = x + np.cumsum(K * rng.normal(size=n) / math.sqrt(fs))
    return x


def _check(res, key, N, B, tolN=0.10, tolB=0.30):
    a = res.axes[key]
    assert a.status["N"] in ("resolved", "extrapolated")
    assert a.status["B"] == "resolved", (key, a.status, a.tau_min, res.tau_max_usable)
    eN = a.value["N"] / N - 1
    eB = a.value["B"] / B - 1
    assert abs(eN) < tolN, (key, eN)
    assert abs(eB) < tolB, (key, eB)
    return eN, eB


def test_allan_l3g4200d_lsm303dlm():
    rng = np.random.default_rng(7)
    fs, T = 100.0, 3600.0
    n = int(fs * T)
    Ng, Bg = 0.03 * DEG, 30 * DPH
    Na, Ba = 220e-6 * 9.80665, 0.2 * MG
    data = {f"g{c}": _sim(rng, n, fs, Ng, Bg) for c in "xyz"}
    data.update({f"a{c}": _sim(rng, n, fs, Na, Ba) for c in "xyz"})
    res = A.analyze(data, fs, source="sim-l3g")
    for c in "xyz":
        _check(res, f"g{c}", Ng, Bg)
        _check(res, f"a{c}", Na, Ba)
        assert res.axes[f"g{c}"].status["N"] == "resolved"
        # slope-line readings agree with the fit
        assert abs(res.axes[f"g{c}"].line["N"] / Ng - 1) < 0.10
        assert abs(res.axes[f"g{c}"].line["B"] / Bg - 1) < 0.30
    assert res.tau_max_usable == pytest.approx(T / 9)


def test_allan_imu440ca():
    """30 h at 10 Hz (noise densities do not depend on the output rate): the gyro plateau lies
    beyond tau = 1700 s, so a day-long record is needed."""
    rng = np.random.default_rng(8)
    fs, T = 10.0, 30 * 3600.0
    n = int(fs * T)
    data = {"gz": _sim(rng, n, fs, 4.5 * ARW, 10 * DPH), "ax": _sim(rng, n, fs, 1.0 * VRW, 1.0 * MG)}
    res = A.analyze(data, fs)
    eN, eB = _check(res, "gz", 4.5 * ARW, 10 * DPH)
    _check(res, "ax", 1.0 * VRW, 1.0 * MG)
    s = res.summary()
    assert s["gyro_arw"][0] / ARW == pytest.approx(4.5, rel=0.1)
    assert s["gyro_bias_instability"][0] / DPH == pytest.approx(10.0, rel=0.3)


def test_allan_rate_random_walk_and_correlation_time():
    rng = np.random.default_rng(9)
    fs, T = 20.0, 6 * 3600.0
    n = int(fs * T)
    # low white noise so that the flat part (0.8..120 s) and the +1/2 rise (120..2400 s) both show
    N, B, K = 0.3 * ARW, 30 * DPH, 1.5e-5          # K in rad/s/sqrt(s) (186 deg/h/sqrt(h))
    res = A.analyze({"gx": _sim(rng, n, fs, N, B, K)}, fs)
    a = res.axes["gx"]
    _check(res, "gx", N, B)
    assert a.status["K"] == "resolved"
    assert abs(a.value["K"] / K - 1) < 0.30
    # the minimum lies on the flat part, between the white/flicker crossover (N / 0.664 B)^2 and
    # the flicker/rate-random-walk crossover 3 (0.664 B / K)^2
    lo, hi = (N / (A.BI_FACTOR * B)) ** 2, 3.0 * (A.BI_FACTOR * B / K) ** 2
    assert 0.5 * lo < a.tau_min < 2 * hi
    assert a.corr_time == pytest.approx(a.tau_min / 1.89) and a.corr_time_status == "resolved"


def test_gauss_markov_simulation_matches_theory():
    rng = np.random.default_rng(10)
    sig, tc, fs = 1e-3, 20.0, 10.0
    x = np.mean([A.simulate_gauss_markov(200_000, fs, sig, tc, rng) for _ in range(1)], axis=0)
    taus, ad, _, _ = A.allan_deviation(x, fs, tau_max=200.0)
    th = A.gauss_markov_adev(taus, sig, tc)
    sel = (taus > 1.0) & (taus < 200.0)
    assert np.all(np.abs(ad[sel] / th[sel] - 1) < 0.15)
    tt = np.logspace(-1, 3, 4000)
    g = A.gauss_markov_adev(tt, sig, tc)
    assert tt[np.argmax(g)] / tc == pytest.approx(A.GM_PEAK_TAU, rel=0.02)
    assert g.max() / sig == pytest.approx(0.618, abs=0.005)


def test_short_record_reports_limits():
    rng = np.random.default_rng(11)
    fs = 200.0
    x = {f"g{c}": _sim(rng, 400, fs, 0.03 * DEG, 30 * DPH) for c in "xyz"}
    res = A.analyze(x, fs)
    a = res.axes["gx"]
    assert res.tau_max_usable == pytest.approx(2.0 / 9)
    assert a.status["N"] == "extrapolated" and a.status["B"] == "upper bound" and a.status["K"] == "upper bound"
    assert abs(a.value["N"] / (0.03 * DEG) - 1) < 0.25          # 2 s still gives the white level
    assert a.value["B"] > 30 * DPH                                # a bound, not an estimate
    assert any("extrapolation" in n for n in res.notes) and any("upper bounds" in n for n in res.notes)


def test_noise_config_roundtrip_and_plot(tmp_path):
    rng = np.random.default_rng(12)
    fs, n = 100.0, 100_000
    data = {f"g{c}": _sim(rng, n, fs, 0.03 * DEG, 30 * DPH) for c in "xyz"}
    data.update({f"a{c}": _sim(rng, n, fs, 220e-6 * 9.80665, 0.2 * MG) for c in "xyz"})
    res = A.analyze(data, fs, source="sim")
    p = A.write_noise_config(res, tmp_path / "noise.toml")
    cfg = A.load_noise_config(p)
    for key in ("gyro_arw", "accel_vrw", "gyro_bias_instability", "accel_bias_instability", "gyro_rrw",
                "accel_rrw", "gyro_bias_corr_time", "accel_bias_corr_time"):
        assert cfg[key].shape == (3,)
    np.testing.assert_allclose(cfg["gyro_arw"], [res.axes[f"g{c}"].value["N"] for c in "xyz"], rtol=1e-15)
    import tomllib

    doc = tomllib.loads(p.read_text())
    np.testing.assert_allclose(doc["datasheet"]["gyro_arw_deg_per_sqrt_h"], cfg["gyro_arw"] / ARW, rtol=1e-12)
    np.testing.assert_allclose(doc["datasheet"]["accel_bias_instability_mg"], cfg["accel_bias_instability"] / MG,
                               rtol=1e-12)
    assert np.all(np.abs(np.array(doc["datasheet"]["gyro_arw_deg_per_sqrt_h"]) / 1.8 - 1) < 0.1)
    assert cfg["status"]["gyro_arw"] == ["resolved"] * 3
    png = A.plot_allan(res, tmp_path / "a.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
    bad = tmp_path / "bad.toml"
    bad.write_text("[meta]\nformat='terranav-imu-noise'\n[noise]\ngyro_arw=[1,2]\n")
    with pytest.raises(InputError, match="gyro_arw"):
        A.load_noise_config(bad)


def test_allan_input_errors():
    with pytest.raises(InputError, match="at least 8"):
        A.allan_deviation(np.zeros(5), 100.0)
    with pytest.raises(InputError, match="non-finite"):
        A.allan_deviation(np.r_[np.zeros(20), np.nan], 100.0)
    t = np.r_[np.arange(100), np.arange(200, 300)] * 0.01
    imu = ImuData(t, np.zeros((200, 3)), np.tile([0, 0, -9.8], (200, 1)), "rate", "gappy")
    with pytest.raises(InputError, match="uniform"):
        A.analyze(imu)


# ----------------------------------------------------------------------------------------
# real data
# ----------------------------------------------------------------------------------------
def _imu(t, g, a, src):
    t = np.asarray(t, dtype=float)
    ok = t > np.r_[-np.inf, np.maximum.accumulate(t)[:-1]]     # drop the non-monotonic KITTI stamps
    return ImuData(t[ok] - t[0], np.asarray(g)[ok], np.asarray(a)[ok], "rate", src)


def _print(name, res):
    print(f"\n{name}: segment {res.segment_s[0]:.2f}-{res.segment_s[1]:.2f} s, {res.duration_s:.2f} s at "
          f"{res.rate_hz:.0f} Hz, tau_max usable {res.tau_max_usable:.3g} s")
    for k, a in res.axes.items():
        fN = 1 / ARW if k[0] == "g" else 60.0
        fB = 1 / DPH if k[0] == "g" else 1 / MG
        print(f"  {k}: N = {a.value['N'] * fN:.3g} ({a.status['N']}), B <= {a.value['B'] * fB:.3g} "
              f"({a.status['B']}), K ({a.status['K']})")


def test_real_cpet_rest_at_start(shared_data, tmp_path):
    d = pd.read_csv(shared_data("cpet_planetary_rover_run3") / "imu.csv")
    imu = _imu(d.t_rel_s, d[["w_x_radps", "w_y_radps", "w_z_radps"]], d[["f_x_mps2", "f_y_mps2", "f_z_mps2"]], "cpet")
    res = A.analyze_static_segment(imu, segment="first", min_duration_s=1.0)
    _print("CPET", res)
    assert res.segment_s[0] == 0.0 and 1.0 < res.duration_s < 1.4      # the rover starts moving at ~1.3 s
    assert res.tau_max_usable < 0.2
    for k, a in res.axes.items():
        assert a.status["N"] == "extrapolated" and a.status["B"] == "upper bound" and a.status["K"] == "upper bound"
    gN = np.array([res.axes[f"g{c}"].value["N"] for c in "xyz"]) / ARW
    aN = np.array([res.axes[f"a{c}"].value["N"] for c in "xyz"]) * 60.0
    assert np.all((gN > 0.5) & (gN < 5.0))       # a MEMS gyro, about 2 deg/sqrt(h)
    assert np.all((aN > 0.01) & (aN < 0.5))      # m/s/sqrt(h)
    # end to end through the CLI command on the CSV format of the tools
    csv = tmp_path / "cpet.csv"
    pd.DataFrame({"time_s": imu.t, "ax": imu.accel[:, 0], "ay": imu.accel[:, 1], "az": imu.accel[:, 2],
                  "gx": imu.gyro[:, 0], "gy": imu.gyro[:, 1], "gz": imu.gyro[:, 2]}).iloc[:4000].to_csv(csv, index=False)
    import typer

    app = typer.Typer()
    app.command("allan")(allan_command)
    app.command("noop")(lambda: None)
    r = CliRunner().invoke(app, ["allan", str(csv), "--out", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    cfg = A.load_noise_config(tmp_path / "out" / "imu_noise.toml")
    np.testing.assert_allclose(cfg["gyro_arw"], gN * ARW, rtol=1e-9)
    html = (tmp_path / "out" / "allan.html").read_text()
    assert "data:image/png;base64," in html and "upper bound" in html


def test_real_husky_rest(shared_data):
    d = pd.read_csv(shared_data("robot_localization_husky_test1") / "imu.csv")
    imu = _imu(d.t_header_s, d[["w_x_radps", "w_y_radps", "w_z_radps"]], d[["a_x_mps2", "a_y_mps2", "a_z_mps2"]],
               "husky")
    # the only standstill (wheel odometry |vx| < 0.02 m/s) is at 236.4-247.0 s, not at the start
    res = A.analyze_static_segment(imu, segment="longest", min_duration_s=5.0)
    _print("Husky", res)
    assert 236.0 < res.segment_s[0] and res.segment_s[1] < 247.5 and res.duration_s > 7.0
    assert 0.5 < res.tau_max_usable < 1.3
    for a in res.axes.values():
        assert a.status["B"] == "upper bound"
        assert np.isfinite(a.value["N"]) and a.value["N"] > 0
    # the first 30 s are not at rest: the first static interval is the standstill itself
    first = A.analyze_static_segment(imu, segment="first", min_duration_s=5.0)
    assert first.segment_s == res.segment_s


@pytest.mark.parametrize("name", ["kitti_raw_2011_10_03_drive_0042_extract", "comma2k19_example_segment"])
def test_real_no_rest_period(shared_data, name):
    """KITTI 0042 starts at 9.8 m/s and the comma2k19 segment is on a highway: no rest at all,
    and the tool says so instead of calling engine/road vibration sensor noise."""
    base = shared_data(name)
    if name.startswith("kitti"):
        d = pd.read_csv(base / "oxts.csv")
        imu = _imu(d.t_s, d[["wx_radps", "wy_radps", "wz_radps"]], d[["ax_mps2", "ay_mps2", "az_mps2"]], name)
        speed = np.hypot(d.vn_mps, d.ve_mps)
    else:
        d = pd.read_csv(base / "imu.csv")
        imu = _imu(d.t_boot_s, d[["gyro_uncal_f_radps", "gyro_uncal_r_radps", "gyro_uncal_d_radps"]],
                   d[["acc_f_mps2", "acc_r_mps2", "acc_d_mps2"]], name)
        speed = pd.read_csv(base / "can_speed.csv").speed_mps
    assert speed.min() > 5.0                       # independent evidence: never below 5 m/s
    with pytest.raises(InputError, match="no static interval"):
        A.analyze_static_segment(imu, min_duration_s=1.0)
