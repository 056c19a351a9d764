"""Maximum-likelihood tuning (terranav.estimation.tuning) recovers the parameters of simulated IMU
errors that follow the filter's model exactly, flags what the data cannot identify, and
rejects bad requests."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _sim_drives import tuning_drives

from terranav.estimation import tuning
from terranav.core.exceptions import InputError

D2R = np.pi / 180.0


@pytest.fixture(scope="module")
def drives():
    """Eight 3-minute drives (turns, speed changes) with MEMS-like Gauss-Markov biases of a
    60 s correlation time and no other IMU error: the filter's model holds exactly."""
    return tuning_drives()


@pytest.mark.slow
def test_bias_instabilities_and_correlation_time_are_recovered(drives):
    data, true = drives
    # start from a badly tuned filter: biases 3x / 0.4x off, correlation time 4x too long
    start = replace(true, noise=replace(true.noise, accel_bias_sigma=3.0 * true.noise.accel_bias_sigma,
                                        gyro_bias_sigma=0.4 * true.noise.gyro_bias_sigma,
                                        accel_bias_tau=4.0 * true.noise.accel_bias_tau))
    params = ["noise.accel_bias_sigma", "noise.gyro_bias_sigma", "noise.accel_bias_tau"]
    res = tuning.fit_noise(data, start, params, score="all")
    assert res.neg2ll < res.neg2ll_start - 100.0, res.summary()
    for p, want in (("noise.accel_bias_sigma", true.noise.accel_bias_sigma),
                    ("noise.gyro_bias_sigma", true.noise.gyro_bias_sigma),
                    ("noise.accel_bias_tau", true.noise.accel_bias_tau)):
        got = res.value[p]
        assert res.identified[p], res.summary()
        # within 3 of the stated sigmas of ln(factor), and within 35 % (measured: accelerometer
        # sigma -8 %, gyro sigma +12 %, correlation time -22 %, 0.8 of its marginal sigma; the sigma and the
        # correlation time trade against each other through the driving PSD 2 sigma^2 / tau)
        err = abs(np.log(got / want))
        assert err < 3.0 * res.factor_std[p] + 0.05 and err < np.log(1.35), (p, got, want, res.summary())
    # the tuned filter is no worse by the likelihood than the truth's own settings
    assert res.neg2ll <= tuning.neg2ll(true, data, "all")[0] + 1.0


@pytest.mark.slow
def test_white_noise_densities_are_flagged_unidentified(drives):
    """1 Hz fixes cannot resolve the ARW and VRW of a MEMS IMU (their effect over a second is
    far below the fixes' noise): the fit must say so instead of claiming a value."""
    data, true = drives
    res = tuning.fit_noise(data[:4], true, ["noise.gyro_arw", "noise.accel_vrw"], max_evaluations=60, score="all")
    assert not res.identified["noise.gyro_arw"] or not res.identified["noise.accel_vrw"], res.summary()
    assert "NOT identified" in res.summary()
    # and what is not identified is kept at its starting value
    for p in res.info["kept_at_start"]:
        assert res.factor[p] == 1.0 and res.value[p] == pytest.approx(float(getattr(true.noise, p[6:])))
    assert res.info["kept_at_start"]


def test_bad_requests_are_refused(drives):
    data, true = drives
    with pytest.raises(InputError, match="cannot tune"):
        tuning.fit_noise(data[:1], true, ["noise.gyro_bias_sigmaa"])
    with pytest.raises(InputError, match="at least one"):
        tuning.fit_noise(data[:1], true, [])
    with pytest.raises(InputError, match="positive"):
        tuning.fit_noise(data[:1], replace(true, nhc_sigma_lateral=0.0), ["nhc_sigma_lateral"])
    with pytest.raises(InputError, match="twice"):
        tuning.fit_noise(data[:1], true, ["init_vel_std", "init_vel_std"])


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured 2026-12-21 after the u-blox Gauss-Markov error state entered "
                   "examples/comma2k19_highway.toml (forward 0.747 -> 0.675 m): tuning these five keys on the GNSS "
                   "innovations now gives forward 0.687 m against the example's 0.675 m; tune does not yet know "
                   "the [gnss] bias_sigma/bias_corr_time keys")
def test_tuning_a_real_log_without_its_reference_improves_it(shared_data, tmp_path):
    """comma2k19 (real phone IMU, u-blox, CAN speed; 30 s outage): `terranav tune` on the
    GNSS innovations, then both configurations scored against the reference the tuning never
    saw. Measured on the example as it ships now (GNSS latency state, 10 Hz CAN blocks):
    -2 log L 773.3 -> 755.2, forward 0.747 -> 0.716 m, worst outage error 1.230 -> 0.939 m,
    smoothed 0.665 -> 0.521 m (gyro bias x0.42, NHC lateral x0.079, odometer x2.26; the
    accelerometer bias and correlation time were not identified and kept). The tuned filter
    is less consistent (attitude NEES 4.3 -> 9.3), so the example keeps its datasheet values."""
    import json
    from pathlib import Path

    from typer.testing import CliRunner

    from terranav.cli import app

    shared_data("comma2k19_example_segment")
    cfg = Path(__file__).resolve().parents[1] / "examples" / "comma2k19_highway.toml"
    runner = CliRunner()
    keys = ["imu.gyro_bias_dph", "imu.accel_bias_mg", "imu.corr_time_s", "odometer.nhc_sigma_lateral_mps",
            "odometer.sigma_mps"]
    res = runner.invoke(app, ["tune", str(cfg), "--out", str(tmp_path / "tune"), "--json"]
                        + [a for k in keys for a in ("-p", k)])
    assert res.exit_code == 0, res.output
    fit = json.loads(res.output)
    assert fit["score"] == "gnss" and fit["neg2ll"] < fit["neg2ll_start"] - 10.0
    # what the data cannot identify is not changed
    for k in fit["kept_at_start"]:
        assert fit["factor"][k] == 1.0 and not fit["identified"][k]
    assert all(fit["identified"][k] for k in keys if k not in fit["kept_at_start"])
    out = {}
    for name, c in (("base", cfg), ("tuned", tmp_path / "tune" / "tuned_config.toml")):
        r = runner.invoke(app, ["run", str(c), "--out", str(tmp_path / name), "--json", "-q"])
        assert r.exit_code == 0, r.output
        out[name] = json.loads(r.output)
    b, t = out["base"], out["tuned"]
    assert t["horizontal_rmse_m"] < b["horizontal_rmse_m"], (b, t)
    assert t["outage_horizontal_error_max_rms_m"] < b["outage_horizontal_error_max_rms_m"], (b, t)


def test_tuned_configuration_reproduces_the_tuned_filter(tmp_path):
    """`terranav tune` on a simulated drive whose [imu] is a preset: the preset is expanded
    into datasheet values, and the written configuration gives exactly the tuned filter."""
    import json

    from typer.testing import CliRunner

    from terranav.cli import app
    from terranav.config import load_config

    runner = CliRunner()
    r = runner.invoke(app, ["simulate", "--out", str(tmp_path / "sim"), "--duration", "120", "--imu", "mems", "-q"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["tune", str(tmp_path / "sim" / "config.toml"), "-p", "imu.accel_bias_mg", "-p",
                            "imu.corr_time_h", "--out", str(tmp_path / "t"), "--json", "--max-evaluations", "30"])
    assert r.exit_code == 0, r.output
    fit = json.loads(r.output)
    base = load_config(tmp_path / "sim" / "config.toml")
    tuned = load_config(tmp_path / "t" / "tuned_config.toml")
    assert base.imu.preset == "mems" and tuned.imu.preset is None
    n0, n1 = base.imu_noise(), tuned.imu_noise()
    assert n1.accel_bias_sigma == pytest.approx(n0.accel_bias_sigma * fit["factor"]["imu.accel_bias_mg"], rel=1e-12)
    assert n1.gyro_bias_tau == pytest.approx(n0.gyro_bias_tau * fit["factor"]["imu.corr_time_h"], rel=1e-12)
    assert n1.accel_bias_tau == pytest.approx(n1.gyro_bias_tau, rel=1e-12)
    for name in ("gyro_arw", "accel_vrw", "gyro_bias_sigma"):
        assert getattr(n1, name) == pytest.approx(getattr(n0, name), rel=1e-12), name
    assert fit["neg2ll"] <= fit["neg2ll_start"]
    # its -2 log L is the fit's, recomputed by a plain run of the written configuration
    r = runner.invoke(app, ["run", str(tmp_path / "t" / "tuned_config.toml"), "--out", str(tmp_path / "run"),
                            "--json", "-q"])
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    gn = m["innovations"]["by_type"]
    assert gn["gnss_pos"]["neg2ll"] + gn.get("gnss_vel", {}).get("neg2ll", 0.0) == pytest.approx(fit["neg2ll"],
                                                                                             rel=1e-9, abs=1e-6)
    assert m["innovations"]["neg2ll_gnss"] == pytest.approx(fit["neg2ll"], rel=1e-9, abs=1e-6)


def test_tuned_correlation_time_keeps_the_accelerometer_override(tmp_path):
    """A file with [imu] accel_corr_time_s (the accelerometer bias's own correlation time,
    as the KITTI examples have): tuning imu.corr_time_s scales every bias correlation time,
    so the written file scales accel_corr_time_s too, and its run reproduces the fit."""
    import json

    from typer.testing import CliRunner

    from terranav.cli import app
    from terranav.config import load_config

    runner = CliRunner()
    r = runner.invoke(app, ["simulate", "--out", str(tmp_path / "sim"), "--duration", "120", "--imu", "mems", "-q"])
    assert r.exit_code == 0, r.output
    cfg = tmp_path / "sim" / "config.toml"
    text = cfg.read_text()
    assert "\n[imu]\n" in text
    cfg.write_text(text.replace("\n[imu]\n", "\n[imu]\naccel_corr_time_s = 60.0\n", 1))
    r = runner.invoke(app, ["tune", str(cfg), "-p", "imu.corr_time_s", "--keep-unidentified", "--out",
                            str(tmp_path / "t"), "--json", "--max-evaluations", "20"])
    assert r.exit_code == 0, r.output
    fit = json.loads(r.output)
    f = fit["factor"]["imu.corr_time_s"]
    assert abs(f - 1.0) > 1e-3, fit                      # the fit moved it: the test can tell
    n0, n1 = load_config(cfg).imu_noise(), load_config(tmp_path / "t" / "tuned_config.toml").imu_noise()
    assert n0.accel_bias_tau == pytest.approx(60.0) and n0.gyro_bias_tau != pytest.approx(60.0)
    assert n1.gyro_bias_tau == pytest.approx(n0.gyro_bias_tau * f, rel=1e-12)
    assert n1.accel_bias_tau == pytest.approx(60.0 * f, rel=1e-12)
    r = runner.invoke(app, ["run", str(tmp_path / "t" / "tuned_config.toml"), "--out", str(tmp_path / "run"),
                            "--json", "-q"])
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["innovations"]["neg2ll_gnss"] == pytest.approx(fit["neg2ll"], rel=1e-9, abs=1e-6)


def test_several_configurations_are_tuned_jointly(tmp_path):
    """Two drives tuned together: one factor per key, one tuned file per drive, and the
    joint -2 log L is the sum of the two written configurations' own."""
    import json

    from typer.testing import CliRunner

    from terranav.cli import app

    runner = CliRunner()
    cfgs = []
    for seed in (1, 2):
        d = tmp_path / f"sim{seed}"
        r = runner.invoke(app, ["simulate", "--out", str(d), "--duration", "90", "--imu", "mems", "--seed",
                                str(seed), "-q"])
        assert r.exit_code == 0, r.output
        text = (d / "config.toml").read_text()
        name = next(ln for ln in text.splitlines() if ln.startswith("name = "))
        (d / "config.toml").write_text(text.replace(name, f'name = "drive{seed}"', 1))
        cfgs.append(d / "config.toml")
    same = runner.invoke(app, ["tune", str(cfgs[0]), str(cfgs[0]), "-p", "imu.accel_bias_mg", "--out",
                               str(tmp_path / "x")])
    assert same.exit_code == 2 and "run.name" in same.output
    r = runner.invoke(app, ["tune", *map(str, cfgs), "-p", "imu.accel_bias_mg", "--out", str(tmp_path / "t"),
                            "--json", "--max-evaluations", "25"])
    assert r.exit_code == 0, r.output
    fit = json.loads(r.output)
    assert fit["logs"] == 2 and len(fit["config"]) == 2
    total = 0.0
    for seed in (1, 2):
        p = tmp_path / "t" / f"tuned_drive{seed}.toml"
        assert p.is_file()
        r = runner.invoke(app, ["run", str(p), "--out", str(tmp_path / f"run{seed}"), "-q"])
        assert r.exit_code == 0, r.output
        m = json.loads((tmp_path / f"run{seed}" / "metrics.json").read_text())["innovations"]["by_type"]
        total += m["gnss_pos"]["neg2ll"] + m.get("gnss_vel", {}).get("neg2ll", 0.0)
    assert total == pytest.approx(fit["neg2ll"], rel=1e-9, abs=1e-6)


def test_a_gain_chance_would_give_does_not_change_the_configuration():
    """The likelihood-ratio safeguard: a fit whose -2 log L gain is below the chi-square
    95 % point for the number of values it changed returns the starting configuration
    (factors 1, the starting -2 log L) and says why; a larger gain is kept."""
    from scipy.stats import chi2

    from terranav.core.filter_config import FilterConfig
    from terranav.estimation.tuning import TuningResult, _significant

    base = FilterConfig()
    params = ["noise.accel_bias_sigma", "nhc_sigma_lateral"]

    def result(gain):
        return TuningResult(FilterConfig(nhc_sigma_lateral=2.0 * base.nhc_sigma_lateral), params,
                            {params[0]: 3.0, params[1]: 2.0}, {params[0]: 0.1, params[1]: 0.2},
                            {p: 0.1 for p in params}, {p: True for p in params}, {p: False for p in params},
                            100.0 - gain, 100.0, 500, 40, info={"kept_at_start": []})

    thr = chi2.ppf(0.95, 2)
    weak = _significant(result(0.9 * thr), base)
    assert weak.factor == {params[0]: 1.0, params[1]: 1.0} and weak.config is base
    assert weak.neg2ll == weak.neg2ll_start == 100.0 and weak.info["not_significant"] == params
    assert weak.info["significance"]["threshold"] == pytest.approx(thr) and not weak.info["significance"]["significant"]
    assert weak.value[params[1]] == pytest.approx(base.nhc_sigma_lateral)
    assert "not significant" in weak.summary()
    strong = _significant(result(1.1 * thr), base)
    assert strong.factor == {params[0]: 3.0, params[1]: 2.0} and strong.neg2ll == pytest.approx(100.0 - 1.1 * thr)
    assert strong.info["significance"]["significant"] and "not_significant" not in strong.info
