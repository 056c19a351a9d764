"""Real-data GNSS/INS accuracy targets of issue #3, asserted on the very rows that
benchmarks/accuracy.py prints (docs/accuracy.md). Every figure is computed with
terranav.analysis.evaluate (METRICS.md). The shared-bench hour against the C++ reference is asserted
by tests/test_filter.py::test_one_hour_matches_cpp_reference_within_two_percent (not
repeated here); benchmarks/accuracy.py puts it in the table.

Targets that are not met are strict xfails whose reason carries the measured figures."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from conftest import DATA, require_path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import accuracy  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def comma_rows():
    require_path(DATA / accuracy.COMMA)
    return accuracy.comma2k19_rows()


@pytest.fixture(scope="module")
def cpet_rows():
    require_path(DATA / accuracy.CPET)
    return accuracy.cpet_rows()


@pytest.fixture(scope="module")
def kitti_rows():
    return accuracy.kitti_rows(folder=require_path(DATA / accuracy.KITTI))


# --- comma2k19 ------------------------------------------------------------------------------
def test_comma2k19_rows_run_the_shipped_examples(comma_rows):
    assert [r.control for r in comma_rows] == [True, False, False]
    assert "examples/comma2k19_gnss_ins.toml with filter.estimate_time_offset = false" in comma_rows[0].configuration
    assert comma_rows[1].configuration.endswith("[terranav run examples/comma2k19_gnss_ins.toml]")
    assert comma_rows[2].configuration.endswith("[terranav run examples/comma2k19_highway.toml]")


def test_comma2k19_gnss_input_is_the_documented_ublox_figure(comma_rows):
    for r in comma_rows:
        assert r.gnss_rmse_m == pytest.approx(1.47, abs=0.01)     # PROVENANCE: u-blox vs reference 1.47 m


def test_comma2k19_fixes_as_stamped_are_late_negative_control(comma_rows):
    """Without time calibration the fused solution is no better than the fixes: the
    along-track error the arrival stamps carry (~70 ms at 17 m/s) is systematic."""
    r = comma_rows[0]
    assert r.met is False
    assert r.fwd_rmse_m > r.gnss_rmse_m


def test_comma2k19_latency_state_beats_ublox(comma_rows):
    """examples/comma2k19_gnss_ins.toml as shipped (measured 1.097 m forward, 1.009 m
    smoothed, latency 50 +- 12 ms; GNSS 1.477 m; with the u-blox error state of issue #15:
    0.897 / 0.662 m as white fixes)."""
    r = comma_rows[1]
    assert r.met
    assert r.fwd_rmse_m <= r.gnss_rmse_m
    assert r.smooth_rmse_m < r.gnss_rmse_m
    lat = r.info["gnss_latency_state_s"]
    assert 0.02 < lat < 0.15 and r.info["gnss_latency_state_std_s"] < 0.03


def test_comma2k19_shipped_highway_example_beats_ublox(comma_rows):
    """examples/comma2k19_highway.toml as shipped, its 30 s outage included (measured
    0.675 m forward, 0.535 m smoothed; 0.747 / 0.665 m as white fixes)."""
    r = comma_rows[2]
    assert r.met
    assert r.fwd_rmse_m <= r.gnss_rmse_m and r.smooth_rmse_m < r.gnss_rmse_m
    assert len(r.info["outages"]) == 1
    lat = r.info["gnss_latency_state_s"]
    assert 0.02 < lat < 0.15 and r.info["gnss_latency_state_std_s"] < 0.03


@pytest.mark.xfail(strict=True, reason="measured (benchmarks/accuracy.py): offset removed, forward 0.567 m "
                   "(comma2k19_gnss_ins) / 0.802 m (comma2k19_highway, 30 s outage) against 0.356 m for the fixes; "
                   "smoothed 0.282 / 0.269 m (met). Only the former hand-built row with the fixes re-timed by two "
                   "timecal profiles (position and velocity latency apart) met it (0.224 / 0.248 vs 0.342 m); no run "
                   "configuration key gives a GNSS stream its own latency")
def test_comma2k19_offset_removed_beats_ublox(comma_rows):
    ok = [r.offset_removed["fwd_rmse_m"] < r.offset_removed["gnss_rmse_m"]
          and r.offset_removed["smooth_rmse_m"] < r.offset_removed["gnss_rmse_m"] for r in comma_rows[1:]]
    assert any(ok), [(r.offset_removed["fwd_rmse_m"], r.offset_removed["smooth_rmse_m"]) for r in comma_rows[1:]]


def test_comma2k19_timecal_profiles_give_each_stream_its_latency():
    """The u-blox position and speed/bearing velocity have different latencies, each
    estimated from its own innovations (IMU + GNSS only) on the prepared run of
    examples/comma2k19_gnss_ins.toml with the latency state off: positions from a
    position-only run, velocities from the velocity innovations. ``offset_s`` is the IMU's
    latency w.r.t. the stream, so the stream's latency is ``-offset_s``."""
    from dataclasses import replace

    from terranav.estimation import timecal
    from terranav.config import load_config
    from terranav.measurements import GNSS_POS, GNSS_VEL
    from terranav.pipeline import prepare_run

    require_path(DATA / accuracy.COMMA)
    cfg = accuracy.with_keys(load_config(accuracy.EXAMPLES / "comma2k19_gnss_ins.toml"),
                             {"filter": {"estimate_time_offset": False}})
    p = prepare_run(cfg)
    rp = timecal.estimate_time_offset(p.imu, p.gnss, p.nav0, replace(p.filter_config, use_gnss_velocity=False),
                                      search_s=(-0.3, 0.3), kinds=[GNSS_POS])
    rv = timecal.estimate_time_offset(p.imu, p.gnss, p.nav0, p.filter_config, search_s=(-0.3, 0.3), kinds=[GNSS_VEL])
    vel, pos = -rv.offset_s, -rp.offset_s
    # the speed/bearing velocity lags more than the position (u-blox smoothing), both late
    assert 0.08 < vel < 0.25 and rv.std_s < 0.04, rv
    assert 0.0 < pos < vel, rp


# --- CPET -----------------------------------------------------------------------------------
def test_cpet_imu_start_recovered_without_the_reference():
    """IMU + GPS only: coarse by matching the integrated yaw rate to the GPS course
    (io.cpet.estimate_imu_start), fine by the likelihood profile on the prepared run of
    examples/cpet_rover.toml with that start. The PROVENANCE's value came from the
    ground-truth yaw rate, and its analysis says the innovations are flat within +-0.1 s
    and worse 1-2 s away."""
    from dataclasses import replace

    from terranav.estimation import timecal
    from terranav.config import load_config
    from terranav.io import cpet
    from terranav.pipeline import prepare_run

    folder = require_path(DATA / accuracy.CPET)
    imu_rel, _ = cpet.read_imu(folder / "imu.csv")
    gps, _ = cpet.read_gps(folder / "gps.csv")
    coarse = cpet.estimate_imu_start(imu_rel, gps).t0_unix
    cfg = load_config(accuracy.EXAMPLES / "cpet_rover.toml")
    cfg.inputs.imu.t0_unix = float(coarse)
    p = prepare_run(cfg)
    res = timecal.estimate_time_offset(p.imu, p.gnss, p.nav0, replace(p.filter_config, cov_every=4),
                                       search_s=(-1.5, 1.5), coarse_step_s=0.1, fine_step_s=0.02)
    start = coarse - res.offset_s           # a sample stamped t was measured at t - offset on the GPS clock
    assert abs(start - cpet.IMU_T0_UNIX_ESTIMATE) < 1.0, (coarse, res)
    assert res.std_s < 0.2 and not res.at_bound, res


def test_cpet_rows_run_the_shipped_example(cpet_rows):
    assert [r.control for r in cpet_rows] == [True, False]
    assert "examples/cpet_rover.toml with odometer.nhc_without_odometer = false" in cpet_rows[0].configuration
    assert cpet_rows[1].configuration.endswith("[terranav run examples/cpet_rover.toml]")


def test_cpet_gnss_ins_without_nhc_negative_control(cpet_rows):
    """PROVENANCE: heading is unobservable on the 0.35 m/s rover without constraints."""
    r = cpet_rows[0]
    assert r.met is False and r.fwd_rmse_m >= r.gnss_rmse_m


def test_cpet_gnss_ins_nhc_below_gps(cpet_rows):
    r = cpet_rows[1]
    assert r.gnss_rmse_m == pytest.approx(0.95, abs=0.01)           # PROVENANCE: rover GPS 0.95 m
    assert r.met
    assert r.fwd_rmse_m < r.gnss_rmse_m
    assert r.smooth_rmse_m < r.gnss_rmse_m
    # NHC makes heading observable: measured yaw 3.18 deg against 5.77 deg without NHC. (The
    # former factor of 4 came from the mis-mounted IMU, x axis taken as forward, which left
    # GNSS/INS alone far worse: 3.67 against > 14.7 deg; issue #15, examples/cpet_rover.toml)
    assert r.fwd_yaw_rmse_deg < 0.7 * cpet_rows[0].fwd_yaw_rmse_deg


# --- KITTI ----------------------------------------------------------------------------------
def _kitti_check(r):
    f_lim = min(1.2, 0.35 * r.gnss_rmse_m)
    return {"fwd": r.fwd_rmse_m <= f_lim, "smoother": r.smooth_rmse_m <= 0.7, "yaw": r.fwd_yaw_rmse_deg <= 0.3}


def test_kitti_timecal_offset_matches_provenance(kitti_rows):
    tc = kitti_rows[0].info["timecal"]
    assert 0.03 < tc["offset_s"] < 0.08     # PROVENANCE: IMU lags by ~55 ms (measured +52.4 ms)
    # the wide parabola (fit_rise) gives a finite formal sigma (12.3 ms measured)
    assert 0.005 < tc["std_s"] < 0.03 and not tc["at_bound"]


def test_kitti_reference_init_targets(kitti_rows):
    """Measured (benchmarks/accuracy.py, seed 0): forward 1.126 m, smoother 0.624 m, yaw
    0.253 deg with the timecal offset +52.4 ms, the OXTS velocity re-timed with the IMU and
    the likelihood-chosen noise of examples/kitti_0042_highway.toml (seeds 0-9: mean forward
    1.499 m)."""
    r = kitti_rows[0]
    ok = _kitti_check(r)
    assert all(ok.values()), (ok, r.fwd_rmse_m, r.smooth_rmse_m, r.fwd_yaw_rmse_deg)


def test_run_kitti_reproduces_the_benchmark_row(kitti_rows):
    """`terranav kitti --mode gnss-ins --time-offset estimate --smoother` runs the same
    experiment: same offset, same figures, the initial velocity re-timed with the IMU."""
    from terranav.experiments.kitti import run_kitti

    m = run_kitti(require_path(DATA / accuracy.KITTI), mode="gnss-ins", time_offset="estimate", smoother=True,
                  write_report=False)
    r = kitti_rows[0]
    assert m["time_offset"]["offset_s"] == pytest.approx(r.info["timecal"]["offset_s"], abs=1e-12)
    assert m["init_velocity_offset_s"] == m["time_offset"]["offset_s"]
    assert m["horizontal_rmse_m"] == pytest.approx(r.fwd_rmse_m, rel=1e-9)
    assert m["smoothed"]["horizontal_rmse_m"] == pytest.approx(r.smooth_rmse_m, rel=1e-9)
    assert m["yaw_rmse_deg"] == pytest.approx(r.fwd_yaw_rmse_deg, rel=1e-9)


def test_kitti_self_initialized_runs_are_reported_and_beat_the_fixes(kitti_rows):
    """Nothing from the reference, the time offset included (estimated over the whole drive
    after the heading-bank start, the start re-fitted per candidate: -3.6 +- 39.7 ms and
    -65.0 +- 26.5 ms measured). Measured through the pipeline (`terranav kitti --init self`,
    run.align = "bank", the default), scored from 10 s: GNSS/INS 1.529 m forward, 0.676 m
    smoothed, yaw 0.498 deg; with NHC (odometer.nhc_without_odometer: no mounting states)
    1.520 m, 1.139 m, 0.862 deg (GNSS input 4.542 m). With the former in-motion fit
    (run.align = "fit"): 1.900 / 0.604 / 1.464 and 1.781 / 1.278 / 0.998."""
    assert len(kitti_rows) == 4
    for r in kitti_rows[1:3]:
        assert "self-initialized" in r.configuration and "align" in r.info
        assert r.info["align"]["method"] == "heading-bank"
        assert r.fwd_rmse_m < 0.45 * r.gnss_rmse_m, r
        assert r.smooth_rmse_m < 0.3 * r.gnss_rmse_m, r
        # the bank's start: the heading right from the first sample (the fit's was 1.46 deg rms)
        assert r.fwd_yaw_rmse_deg < 1.0, r
    assert kitti_rows[1].smooth_rmse_m < 0.25 * kitti_rows[1].gnss_rmse_m


def test_kitti_shipped_example_row(kitti_rows):
    """`terranav run examples/kitti_0042_highway.toml` as shipped (GNSS/INS/odometry, one 60 s
    outage). Measured: 1.378 m forward, 0.665 m smoothed, yaw 0.212 deg, outage max 2.44 m
    (odometer/NHC as 0.5 Hz blocks, issue #15; 1.744 / 1.311 m, 0.465 deg, 4.14 m at 10 Hz)."""
    r = kitti_rows[3]
    assert "kitti_0042_highway.toml" in r.configuration and len(r.info["outages"]) == 1
    assert r.fwd_rmse_m < 0.5 * r.gnss_rmse_m and r.smooth_rmse_m < r.fwd_rmse_m
    assert r.info["outages"][0]["horizontal_error_max_m"] < 5.0


@pytest.mark.xfail(strict=True, reason="measured (benchmarks/accuracy.py, align = bank, time offset estimated "
                   "over the whole drive after it): fwd 1.529 m (target 1.2), smoother 0.676 m (0.7, met), yaw "
                   "0.498 deg (0.3), scored from 10 s; the cold start differs from the reference start by about "
                   "1.1 deg of yaw and 0.3 m/s at the first sample, which the OXTS-grade INS carries for a long "
                   "time (benchmarks/cold_start_table.py diagnostic: the reference start with the cold start's "
                   "sigmas 1.294 m, with its position 1.215 m)")
def test_kitti_self_initialized_meets_the_reference_init_targets(kitti_rows):
    ok = _kitti_check(kitti_rows[1])
    assert all(ok.values()), ok
