"""Consistency of the shipped configurations on real data (issue #15): the bands
benchmarks/consistency_table.py reports, asserted. Each run is what a user gets from
``terranav run examples/X.toml`` or ``terranav kitti <0042> --mode M`` (the run
configuration the CLI builds), through :func:`terranav.pipeline.run_config`.

Forward NEES of a 3-dof block <= 6 (twice its dimension), GNSS position NIS within [1, 6]."""

from __future__ import annotations

from pathlib import Path

import pytest

from terranav.config import load_config
from terranav.experiments.kitti import kitti_run_config
from terranav.pipeline import run_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
KITTI = "kitti_raw_2011_10_03_drive_0042_extract"


def _example(name, dataset, shared_data):
    shared_data(dataset)
    return run_config(load_config(EXAMPLES / f"{name}.toml"), None).metrics


def _kitti(mode, shared_data):
    drive = shared_data(KITTI)
    cfg = kitti_run_config(drive, mode=mode, seed=0, time_offset="estimate", smoother=True, write_report=False)
    return run_config(cfg, None).metrics


@pytest.fixture(scope="module")
def kitti_gnss_ins(request):
    return _kitti("gnss-ins", request.getfixturevalue("shared_data"))


@pytest.fixture(scope="module")
def kitti_gnss_ins_odo(request):
    return _kitti("gnss-ins-odo", request.getfixturevalue("shared_data"))


@pytest.fixture(scope="module")
def shared_data():
    from conftest import DATA, require_path

    return lambda name: require_path(DATA / name)


@pytest.mark.slow
def test_kitti_gnss_ins_default_is_consistent_and_accurate(kitti_gnss_ins):
    m = kitti_gnss_ins
    # measured (seed 0): 1.126 m, yaw 0.253 deg, NEES 2.03 / 2.16 / 4.55 (velocity 4.36 with the
    # OXTS velocity scored as stamped, 52 ms off the clock of its position)
    assert m["horizontal_rmse_m"] <= 1.2 and m["yaw_rmse_deg"] <= 0.3
    # velocity_clock = "imu": the reference velocity is scored with the IMU's estimated offset
    assert m["reference_velocity_offset_s"] == pytest.approx(m["time_offset"]["offset_s"], abs=1e-12)
    for b in ("pos", "vel", "att"):
        assert m[f"nees_{b}_mean"] <= 6.0, b
    assert 1.0 <= m["innovations"]["by_type"]["gnss_pos"]["nis_mean"] <= 6.0


@pytest.mark.slow
def test_kitti_gnss_ins_odo_default_position_and_attitude(kitti_gnss_ins_odo):
    m = kitti_gnss_ins_odo
    # odometer and NHC as 0.5 Hz block means: measured 1.03 m (was 1.42), NEES pos 2.86 (10.1),
    # attitude 5.68 (31.3), yaw 0.233 deg (0.453); the IMU time offset as in gnss-ins (52 ms, was 11)
    assert m["horizontal_rmse_m"] <= 1.2
    assert m["nees_pos_mean"] <= 6.0 and m["nees_att_mean"] <= 6.0
    assert 0.04 <= m["time_offset"]["offset_s"] <= 0.065


@pytest.mark.slow
def test_kitti_gnss_ins_odo_default_velocity(kitti_gnss_ins_odo):
    # measured 2.82: the horizontal velocity errors 0.085 / 0.064 m/s against sigmas 0.086 / 0.072
    # (6.29 with the OXTS velocity as stamped: 0.092 / 0.099 m/s, its 52 ms lag is |a| x 52 ms in turns)
    assert kitti_gnss_ins_odo["nees_vel_mean"] <= 6.0


@pytest.mark.slow
def test_kitti_smoothed_position_and_velocity_nees(kitti_gnss_ins, kitti_gnss_ins_odo):
    # measured smoothed NEES pos / vel: gnss-ins 3.19 / 4.84 (velocity 12.7 as stamped),
    # gnss-ins-odo 3.26 / 6.18 (18.4): the gnss-ins-odo velocity is the xfail below
    for m in (kitti_gnss_ins, kitti_gnss_ins_odo):
        assert m["smoothed"]["nees_pos_mean"] <= 6.0
    assert kitti_gnss_ins["smoothed"]["nees_vel_mean"] <= 6.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured 6.18 (18.4 with the OXTS velocity as stamped): the smoothed "
                   "horizontal velocity errors 0.038 / 0.030 m/s against sigmas 0.024 / 0.022, slow (lag-3 s "
                   "autocorrelation 0.8-0.9), so not the reference's noise (issue #15, open)")
def test_kitti_gnss_ins_odo_smoothed_velocity_nees(kitti_gnss_ins_odo):
    assert kitti_gnss_ins_odo["smoothed"]["nees_vel_mean"] <= 6.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured smoothed attitude NEES 9.71 (gnss-ins) and 13.5 (gnss-ins-odo): "
                   "roll/pitch errors 0.025-0.029 deg against sigmas 0.015-0.017 deg, yaw 0.22 against "
                   "0.11-0.14 deg, at the OXTS RT3003's own 0.03 / 0.1 deg (1 sigma); with that reference "
                   "covariance added to P the NEES would be 2.9 / 3.5; the target stays (issue #15, open)")
def test_kitti_smoothed_attitude_nees(kitti_gnss_ins, kitti_gnss_ins_odo):
    for m in (kitti_gnss_ins, kitti_gnss_ins_odo):
        assert m["smoothed"]["nees_att_mean"] <= 6.0


@pytest.mark.slow
def test_kitti_example_outage_sigma_covers_the_end_error(shared_data):
    m = _example("kitti_0042_highway", KITTI, shared_data)
    (o,) = m["outages"]
    # the stated horizontal 1-sigma at the end of the 60 s outage covers the error there
    assert o["horizontal_error_end_m"] <= o["horizontal_sigma_end_m"]
    assert m["nees_pos_mean"] <= 6.0 and m["nees_att_mean"] <= 6.0


@pytest.mark.slow
def test_comma2k19_position_nees_and_gnss_nis(shared_data):
    m = _example("comma2k19_highway", "comma2k19_example_segment", shared_data)
    # Gauss-Markov GNSS error state: measured NEES 1.44 (smoothed 1.48), NIS 1.51, 0.675 m
    assert m["nees_pos_mean"] <= 9.0 and m["smoothed"]["nees_pos_mean"] <= 9.0
    assert 1.0 <= m["innovations"]["by_type"]["gnss_pos"]["nis_mean"] <= 6.0
    assert m["horizontal_rmse_m"] <= 0.747          # no worse than the white-noise model


@pytest.fixture(scope="module")
def cpet(request):
    return _example("cpet_rover", "cpet_planetary_rover_run3", request.getfixturevalue("shared_data"))


@pytest.mark.slow
def test_cpet_imu_mounting(cpet):
    # the IMU x axis points to the right (rotation_deg yaw 90): roll/pitch RMSE 1.0 / 1.5 deg
    # (6.0 / 5.2 before), attitude NEES 362 (6810), still below the GPS (0.884 against 0.950 m)
    assert cpet["roll_rmse_deg"] < 2.0 and cpet["pitch_rmse_deg"] < 2.0
    assert cpet["nees_att_mean"] < 1000.0
    assert cpet["horizontal_rmse_m"] < cpet["gnss_horizontal_rmse_m"]


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured NEES pos 133, GPS NIS 0.19 with white 20 Hz fixes; the Gauss-Markov "
                   "GPS state meets both only with a latency state (7.1, 1.82) that runs to -1.15 s against the "
                   "likelihood's 0 s, with yaw 3.2 -> 5.9 deg; alone it gives NEES 14.1 and 1.08 m (> GPS 0.95 m)")
def test_cpet_position_nees_and_gnss_nis(cpet):
    assert cpet["nees_pos_mean"] <= 9.0
    assert 1.0 <= cpet["innovations"]["by_type"]["gnss_pos"]["nis_mean"] <= 6.0
