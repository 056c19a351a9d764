"""The Gauss-Markov GNSS position error state (FilterConfig.gnss_bias_sigma) and GNSS
fix thinning (FilterConfig.gnss_max_rate), on simulated drives with known truth.

5 Hz fixes whose error is 0.3 m white noise plus a 1.5 m Gauss-Markov process with a
60 s correlation time: as white updates (the total sigma per fix) the filter averages
the correlated errors away and its position sigma collapses far below its error; with
the error modelled as a state (the true sigma and time) the NEES, the NIS and the
likelihood are those of a consistent filter."""

from __future__ import annotations

import numpy as np
import pytest

from _sim_drives import tactical_config, turning_drive
from conftest import REPO
from terranav.analysis.compare import compare
from terranav.analysis.innovations import innovation_neg2ll
from terranav.analysis.nees_nis import nees
from terranav.core import ins
from terranav.core.errors import StateLayout
from terranav.core.imu import IMU_PRESETS
from terranav.engine.navigator import Navigator
from terranav.sensors.gnss_pos import thin_fixes
from terranav.sensors.registry import CODE
from terranav.sim.gnss import simulate_gnss
from terranav.sim.imu import corrupt_imu, ideal_imu

WHITE = np.array([0.3, 0.3, 0.6])
BIAS = np.array([1.5, 1.5, 3.0])
TAU = 60.0
SEEDS = range(4)


def test_thin_fixes_keeps_one_fix_per_interval():
    rng = np.random.default_rng(0)
    t = 100.0 + np.arange(0, 60.0, 0.1) + rng.uniform(-0.004, 0.004, 600)   # 10 Hz, jittered stamps
    keep = thin_fixes(t, 1.0)
    assert keep[0] and keep.sum() == 60
    assert np.all(np.diff(t[keep]) >= 0.99 - 0.01) and np.all(np.diff(t[keep]) < 1.1)
    assert thin_fixes(t, 100.0).all()                    # above the fix rate: every fix
    assert thin_fixes(np.zeros(0), 1.0).size == 0


def test_layout_of_the_bias_block():
    lay = StateLayout(time_offset=True, mounting=True, gnss_bias=True)
    assert lay.GB_ID == lay.MA_ID + 2 and lay.n == lay.GB_ID + 3
    assert lay.names()[lay.GB_ID:] == ["gnss_bias_N", "gnss_bias_E", "gnss_bias_D"]
    assert StateLayout().GB_ID == -1 and lay.to_array()[-1] == lay.GB_ID


def _runs(model_bias: bool):
    traj = turning_drive()
    imu0, truth = ideal_imu(traj, 100.0)
    nav0 = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    cfg = tactical_config(use_gnss_velocity=False, gate_probability=1.0,
                          gnss_bias_sigma=BIAS.copy() if model_bias else None, gnss_bias_tau=TAU)
    nav = Navigator(cfg)
    out = {"nees": [], "nis": [], "neg2ll": [], "sig_n": [], "err_n": []}
    for s in SEEDS:
        imu, _ = corrupt_imu(imu0, IMU_PRESETS["tactical"], seed=300 + s)
        std = WHITE if model_bias else np.sqrt(WHITE**2 + BIAS**2)
        g = simulate_gnss(traj, 5.0, t_start=1.0, sigma_ned=WHITE, bias_sigma_ned=BIAS, bias_corr_time=TAU,
                          report_std=std, seed=400 + s).data
        sol = nav.run(imu, nav0, gnss=g)
        e = compare(sol.trajectory(), truth)
        k = e.t >= 30.0
        out["nees"].append(np.mean(nees(e, "pos")[k]))
        out["sig_n"].append(np.sqrt(np.mean(e.std["pos"][k, 0] ** 2)))
        out["err_n"].append(np.sqrt(np.mean(e.ned[k, 0] ** 2)))
        u = sol.updates
        m = u.kind == CODE["gnss_pos"]
        out["nis"].append(np.mean(u.nis[m]))
        out["neg2ll"].append(innovation_neg2ll(u.nis[m], u.innovation_var[m])[0])
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.mark.slow
def test_gauss_markov_gnss_error_state_is_consistent():
    white = _runs(model_bias=False)
    gm = _runs(model_bias=True)
    # white updates: the 5 Hz fixes are averaged as if independent, the position sigma
    # falls far below the error (NEES >> 3) and the NIS far below 3 (the fix sigma counts
    # the slowly varying part every time)
    assert white["nees"].mean() > 10.0
    assert white["nis"].mean() < 1.0
    # the error as a state: NEES and NIS near their dimension, the sigma covers the error
    assert 1.0 <= gm["nees"].mean() <= 6.0, gm["nees"]
    assert 1.5 <= gm["nis"].mean() <= 4.5, gm["nis"]
    assert 0.5 <= gm["err_n"].mean() / gm["sig_n"].mean() <= 1.6
    # and the innovations are more likely under the true model, seed by seed
    assert np.all(gm["neg2ll"] < white["neg2ll"])


def _example_with_gnss(**keys):
    from terranav.config import load_config, parse_config

    d = load_config(REPO / "examples" / "comma2k19_highway.toml").model_dump(exclude_none=True)
    base = d.pop("base_dir")
    for k in ("bias_sigma_h_m", "bias_sigma_v_m", "bias_corr_time_s", "max_rate_hz"):
        d["gnss"].pop(k, None)
    d["gnss"].update(keys)
    return parse_config(d, base_dir=base)


def test_config_keys_set_the_state_and_the_thinning():
    fc = _example_with_gnss(bias_sigma_h_m=1.0, bias_sigma_v_m=2.0, bias_corr_time_s=120.0,
                            max_rate_hz=2.0).filter_config()
    np.testing.assert_array_equal(fc.gnss_bias_sigma, [1.0, 1.0, 2.0])
    assert fc.gnss_bias_tau == 120.0 and fc.gnss_max_rate == 2.0 and fc.layout().GB_ID >= 0
    plain = _example_with_gnss().filter_config()
    assert plain.gnss_bias_sigma is None and plain.gnss_max_rate is None and plain.layout().GB_ID == -1
    with pytest.raises(Exception, match="bias_sigma_h_m and gnss.bias_sigma_v_m"):
        _example_with_gnss(bias_sigma_h_m=1.0)
