"""Cold starts end to end (issue #18), asserted on the rows benchmarks/cold_start_table.py
prints: static starts per IMU grade preset (levelling and gyrocompassing against the truth
and their sigmas; a MEMS heading counts as unknown until the vehicle moves), the KITTI 0042
self-initialized runs from random first heading hypotheses, and `terranav demo` started from
its own sensors. Targets that are not met are strict xfails whose reason carries the measured
figures."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import DATA, require_path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import accuracy  # noqa: E402
import cold_start_table as cst  # noqa: E402


@pytest.fixture(scope="module")
def static():
    return cst.static_rows(seeds=range(3))


def test_static_navigation_grade_gyrocompasses_within_the_target(static):
    sec = 1.0 / np.cos(np.radians(cst.STATIC_LAT_DEG))
    for name in ("navigation", "tactical"):
        for r in static[name]:
            assert r["method"] == "static-level+gyrocompass" and r["heading_known_from_s"] == 0.0
            assert abs(r["gyrocompass_err_deg"]) < 4.0 * r["gyrocompass_sigma_deg"], r
            assert np.all(np.abs(r["tilt_err_deg"]) < 4.0 * r["tilt_sigma_deg"]), r
    assert max(r["gyrocompass_sigma_deg"] for r in static["navigation"]) <= 0.1 * sec


def test_static_mems_heading_is_unknown_until_motion(static):
    """A MEMS gyro's bias (2 deg/h against the 10.6 deg/h horizontal Earth rate) makes its
    gyrocompass sigma >> 2 deg: the heading comes from the GNSS course once the vehicle
    moves, and only from then on is the solution marked aligned."""
    for r in static["mems"]:
        assert r["method"] == "static-level+gnss-course"
        assert r["gyrocompass_sigma_deg"] > 2.0
        assert r["heading_known_from_s"] > cst.STATIC_S - 1.0
        assert abs(r["yaw_err_deg"]) < 4.0 * r["yaw_sigma_deg"], r
        assert np.all(np.abs(r["tilt_err_deg"]) < 4.0 * r["tilt_sigma_deg"]), r


# --- KITTI 0042 ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def kitti():
    require_path(DATA / accuracy.KITTI)
    return cst.kitti_rows(draws=3, progress=None)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["gnss-ins", "gnss-ins-odo"])
def test_kitti_heading_from_any_first_hypothesis(kitti, mode):
    """Three first hypotheses drawn from [-180, 180): the same start, the yaw error below 2 deg
    from 10 s on, the smoothed RMSE over the whole drive within 10 % of the reference-initialized
    smoother (measured, 20 draws: gnss-ins 0.667-0.668 against 0.624 m, gnss-ins-odo
    1.046-1.068 against 1.073 m)."""
    r = kitti[mode]
    ref = r["reference"]
    for b in r["bank"]:
        assert b["align"] == "heading-bank" and b["start_s"] == 0.0
        assert b["aligned_column"] == 1.0          # the solution's `aligned` column: known from the start
        assert b["yaw_max_from_10s_deg"] < cst.YAW_10S_DEG, b
        assert b["bank_margin"] > 10.0
    assert np.ptp([b["fwd_rmse_from_10s_m"] for b in r["bank"]]) < 0.05
    # the former in-motion fit starts after its 10 s window (the first seconds not navigated);
    # without the odometer its heading is worse for long after (5.9 deg max from 10 s)
    assert r["fit"]["start_s"] > 10.0
    assert ref["aligned_column"] is None           # only init = "self" runs carry the column
    if mode == "gnss-ins":
        assert max(b["yaw_max_from_10s_deg"] for b in r["bank"]) < r["fit"]["yaw_max_from_10s_deg"]


ODO_BLOCKS_WHY = ("measured 2026-12-21 after the KITTI template's 0.5 Hz odometer blocks and NHC vertical 0.5 m/s (issue #15, chosen on the GNSS likelihood): the reference-initialized gnss-ins-odo run improved (forward from 10 s 1.053 m, smoothed 0.574 m) and the bank's start did not (1.452 m, 0.914 m; 1.404-1.443 m and 1.046-1.068 m against 1.466 m / 1.073 m with the 10 Hz odometer)")


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["gnss-ins", pytest.param("gnss-ins-odo", marks=pytest.mark.xfail(
    strict=True, reason=ODO_BLOCKS_WHY))])
def test_kitti_cold_start_smoother_within_ten_percent(kitti, mode):
    """The smoothed RMSE over the whole drive (start included) within 10 % of the
    reference-initialized smoother."""
    r = kitti[mode]
    for b in r["bank"]:
        assert b["smooth_rmse_m"] <= cst.RMSE_RATIO * r["reference"]["smooth_rmse_m"], (b, r["reference"])


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=ODO_BLOCKS_WHY)
def test_kitti_odometer_cold_start_forward_within_ten_percent(kitti):
    r = kitti["gnss-ins-odo"]
    for b in r["bank"]:
        assert b["fwd_rmse_from_10s_m"] <= cst.RMSE_RATIO * r["reference"]["fwd_rmse_from_10s_m"], b


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured (benchmarks/cold_start_table.py, 20 draws): gnss-ins forward from "
                   "10 s 1.529-1.532 m against 1.172 m reference-initialized (target 1.289): the cold start is "
                   "about 1.1 deg / 0.3 m/s off the reference start at the first sample, which the OXTS-grade INS "
                   "carries (the reference start with the cold start's sigmas: 1.294 m)")
def test_kitti_gnss_ins_cold_start_forward_within_ten_percent(kitti):
    r = kitti["gnss-ins"]
    for b in r["bank"]:
        assert b["fwd_rmse_from_10s_m"] <= cst.RMSE_RATIO * r["reference"]["fwd_rmse_from_10s_m"], b


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured (benchmarks/cold_start_table.py, 20 draws): yaw error max from 30 s "
                   "1.29 deg (gnss-ins) / 0.93 deg (gnss-ins-odo) against 0.5; the reference-initialized runs "
                   "themselves reach 0.54 / 0.74 deg there")
def test_kitti_yaw_below_half_a_degree_from_30s(kitti):
    for mode, r in kitti.items():
        for b in r["bank"]:
            assert b["yaw_max_from_30s_deg"] < cst.YAW_30S_DEG, (mode, b)


# --- terranav demo ---------------------------------------------------------------------------
@pytest.mark.slow
def test_demo_cold_starts_from_its_own_sensors():
    """`terranav demo` (run_fusion_demo, init = "self" by default): the heading within 2 deg of
    the reference from 10 s on, forward/smoothed RMSE and the outage maximum within 10 % of the
    former reference-initialized start (measured 0.753 / 0.739 / 1.640 m against
    0.799 / 0.761 / 1.567 m)."""
    rows = cst.demo_rows()
    ref, own = rows["reference"], rows["self"]
    assert own["alignment"]["method"] == "heading-bank"
    assert own["yaw_max_from_10s_deg"] < 2.0
    for k in ("fwd_rmse_m", "smooth_rmse_m", "outage_max_m"):
        assert own[k] <= cst.RMSE_RATIO * ref[k], (k, own[k], ref[k])
