"""`terranav allan` -> imu_noise.toml -> `[imu] noise_file` -> the run's filter (issue #17):
a simulated static IMU with known white noise N, bias instability B (flicker, IEEE 952) and
rate random walk K on all six axes. The filter's white-noise densities are N, its in-run
Gauss-Markov bias has sigma = 0.664 B / 0.6174 and the resolved correlation time, within the
Allan estimator's tolerance (10 % for N, 30 % for B, tests/test_allan.py); the initial bias
uncertainty stays [imu]'s; the filter's process noise is 2 sigma^2 / tau from those values.
"""

from __future__ import annotations

import math

import numpy as np
from typer.testing import CliRunner

from terranav.cli.main import app
from terranav.config import load_config
from terranav.core.imu import filter_noise, get_preset
from terranav.engine.navigator import _initial_covariance
from terranav.estimation import allan as A

runner = CliRunner()
DEG = math.pi / 180.0
FS, T = 10.0, 6 * 3600.0
# white / flicker / +1/2 crossovers at ~0.8 s and ~120 s: the flat part and the rise are both seen
NG, BG, KG = 0.3 * DEG / 60.0, 30 * DEG / 3600.0, 1.5e-5          # rad/s/sqrt(Hz), rad/s, rad/s/sqrt(s)
BA = 0.1 * 9.80665e-3                                               # 0.1 mg
NA, KA = BA * NG / BG, BA * KG / BG                                 # the gyro's shape, in m/s^2


def _axis(rng, n, N, B, K):
    return (N * math.sqrt(FS) * rng.normal(size=n) + A.simulate_flicker(n, FS, B, rng)
            + np.cumsum(K * rng.normal(size=n) / math.sqrt(FS)))


def test_allan_noise_file_sets_the_filter_s_white_noise_and_gauss_markov_bias(tmp_path):
    rng = np.random.default_rng(1717)
    n = int(FS * T)
    t = np.arange(n) / FS
    acc = np.column_stack([_axis(rng, n, NA, BA, KA) for _ in range(3)]) + [0.0, 0.0, -9.80665]
    gyr = np.column_stack([_axis(rng, n, NG, BG, KG) for _ in range(3)])
    csv = tmp_path / "static.csv"
    np.savetxt(csv, np.column_stack([t, acc, gyr]), delimiter=",", header="time_s,ax,ay,az,gx,gy,gz", comments="",
               fmt="%.12g")
    res = runner.invoke(app, ["allan", str(csv), "--out", str(tmp_path / "allan"), "--segment", "whole", "-q"])
    assert res.exit_code == 0, res.output
    nf = A.load_noise_config(tmp_path / "allan" / "imu_noise.toml")
    for key in ("gyro_bias_instability", "accel_bias_instability", "gyro_bias_corr_time", "accel_bias_corr_time"):
        assert nf["status"][key] == ["resolved"] * 3, (key, nf["status"][key])

    base = tmp_path / "run.toml"
    body = ('[run]\nmode = "ins"\ninit = "given"\ninit_lat_deg = 49.0\ninit_lon_deg = 8.4\n'
            '[inputs.imu]\nformat = "table"\npath = "static.csv"\n[inputs.imu.table]\n'
            'columns = { t = "time_s", accel_x = "ax", accel_y = "ay", accel_z = "az", gyro_x = "gx", gyro_y = "gy", '
            'gyro_z = "gz" }\n[imu]\npreset = "mems"\n')
    base.write_text(body)
    (tmp_path / "with_noise.toml").write_text(body + 'noise_file = "allan/imu_noise.toml"\n')
    fc0 = load_config(base).filter_config()
    fc = load_config(tmp_path / "with_noise.toml").filter_config()
    nz = fc.noise

    # white noise: N within 10 %
    assert np.all(np.abs(np.asarray(nz.gyro_arw) / NG - 1) < 0.10), nz.gyro_arw / NG
    assert np.all(np.abs(np.asarray(nz.accel_vrw) / NA - 1) < 0.10), nz.accel_vrw / NA
    # in-run Gauss-Markov bias: the equivalent of B within 30 %
    for got, B in ((nz.gyro_bias_sigma, BG), (nz.accel_bias_sigma, BA)):
        ratio = np.asarray(got) / (A.BI_FACTOR * B / A.GM_PEAK_ADEV)
        assert got.shape == (3,) and np.all(np.abs(ratio - 1) < 0.30), ratio
    # correlation time: the shortest resolved one, = tau_min / 1.89 with tau_min on the flat part
    # between the white/flicker and flicker/rate-random-walk crossovers
    lo, hi = (NG / (A.BI_FACTOR * BG)) ** 2, 3.0 * (A.BI_FACTOR * BG / KG) ** 2
    for tau, key in ((nz.gyro_bias_tau, "gyro_bias_corr_time"), (nz.accel_bias_tau, "accel_bias_corr_time")):
        assert tau == float(np.min(nf[key]))
        assert 0.5 * lo / A.GM_PEAK_TAU < tau < 2 * hi / A.GM_PEAK_TAU, (tau, lo, hi)
    assert nz.gyro_bias_tau != fc0.noise.gyro_bias_tau                 # the preset's 1 h is replaced
    # the turn-on bias is not in an Allan record: the initial uncertainty stays the preset's
    mems = filter_noise(get_preset("mems"))
    assert np.allclose(fc.init_gyro_bias_std, np.maximum(nz.gyro_bias_sigma, mems.gyro_bias_sigma))
    assert np.allclose(fc.init_accel_bias_std, np.maximum(nz.accel_bias_sigma, mems.accel_bias_sigma))

    # the filter uses them: white PSDs N^2, Gauss-Markov driving PSD 2 sigma^2 / tau, -1/tau
    lay = fc.layout()
    P0, q, inv_tau = _initial_covariance(fc, lay)
    assert np.allclose(q[lay.PHI_ID:lay.PHI_ID + 3], np.asarray(nz.gyro_arw) ** 2, rtol=1e-12)
    assert np.allclose(q[lay.BG_ID:lay.BG_ID + 3], 2 * np.asarray(nz.gyro_bias_sigma) ** 2 / nz.gyro_bias_tau,
                       rtol=1e-12)
    assert np.allclose(q[lay.BA_ID:lay.BA_ID + 3], 2 * np.asarray(nz.accel_bias_sigma) ** 2 / nz.accel_bias_tau,
                       rtol=1e-12)
    assert np.allclose(inv_tau[lay.BG_ID:lay.BG_ID + 3], -1.0 / nz.gyro_bias_tau)
    assert np.allclose(np.diag(P0)[lay.BG_ID:lay.BG_ID + 3], fc.init_gyro_bias_std ** 2)


def test_gauss_markov_peak_constant():
    tt = np.logspace(-1, 2, 30001)
    g = A.gauss_markov_adev(tt, 1.0, 1.0)
    assert abs(g.max() - A.GM_PEAK_ADEV) < 1e-4 and abs(tt[np.argmax(g)] - A.GM_PEAK_TAU) < 0.01


def test_bounded_terms_keep_the_section_s_model():
    """A term the record only bounds does not enter the filter: NaN axes keep [imu]'s sigma."""
    nf = {"gyro_bias_instability": np.array([1e-4, 2e-4, 3e-4]), "gyro_bias_corr_time": np.array([5.0, 6.0, 7.0]),
          "status": {"gyro_bias_instability": ["resolved", "upper bound", "resolved"],
                     "gyro_bias_corr_time": ["lower bound"] * 3}}
    gm = A.gauss_markov_noise(nf)
    assert set(gm) == {"gyro_bias_sigma"}
    assert np.isnan(gm["gyro_bias_sigma"][1])
    assert np.allclose(gm["gyro_bias_sigma"][[0, 2]], A.BI_FACTOR * np.array([1e-4, 3e-4]) / A.GM_PEAK_ADEV)
