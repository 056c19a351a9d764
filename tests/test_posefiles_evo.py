"""TUM / KITTI-odometry pose files, and terranav's metrics against evo's on a real run."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import rotation
from terranav.analysis.evaluate import compare, position_metrics
from terranav.io.posefiles import enu_poses, read_kitti_poses, read_tum, write_kitti_poses, write_tum
from terranav.core.types import Trajectory


def _traj(n=200):
    t = 1317652458.0 + np.arange(n) * 0.1
    lat = np.radians(49.0) + np.linspace(0, 1e-4, n)
    lon = np.radians(8.4) + np.linspace(0, 2e-4, n)
    rpy = np.column_stack([np.radians(2) * np.sin(t), np.radians(-1.5) * np.cos(t), np.linspace(-3.0, 3.0, n)])
    return Trajectory(t, np.column_stack([lat, lon, 110 + np.linspace(0, 5, n)]), np.zeros((n, 3)), rpy,
                      time_base="UNIX seconds (UTC)")


@pytest.mark.parametrize("fmt", ["tum", "kitti"])
def test_round_trip(tmp_path, fmt):
    tr = _traj()
    p = tmp_path / f"s.{fmt}"
    (write_tum if fmt == "tum" else write_kitti_poses)(p, tr)
    back = (read_tum if fmt == "tum" else read_kitti_poses)(p)
    np.testing.assert_allclose(back.t, tr.t, atol=1e-6)
    np.testing.assert_allclose(back.lla[:, :2], tr.lla[:, :2], atol=1e-11)      # ~0.1 mm
    np.testing.assert_allclose(back.lla[:, 2], tr.lla[:, 2], atol=1e-5)
    d = rotation.wrap_angle(back.rpy - tr.rpy)
    assert np.abs(d).max() < 1e-7


def test_enu_flu_conventions():
    """Heading north-east, level: the FLU x axis points north-east in ENU, z up."""
    tr = Trajectory(np.array([0.0, 1.0]), np.tile(np.radians([45.0, 7.0, 0.0]), (2, 1)), np.zeros((2, 3)),
                    np.array([[0, 0, np.pi / 4]] * 2))
    p, C, _ = enu_poses(tr)
    np.testing.assert_allclose(C[0] @ [1, 0, 0], [np.sqrt(0.5), np.sqrt(0.5), 0], atol=1e-12)
    np.testing.assert_allclose(C[0] @ [0, 0, 1], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(C[0] @ [0, 1, 0], [-np.sqrt(0.5), np.sqrt(0.5), 0], atol=1e-12)  # left = NW


def test_bad_pose_files_name_the_line(tmp_path):
    from terranav.core.exceptions import InputError

    p = tmp_path / "x.tum"
    p.write_text("# origin lat_deg 49 lon_deg 8 height_m 0\n0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0\n")
    with pytest.raises(InputError, match="line 3"):
        read_tum(p)
    p.write_text("0 0 0 0 0 0 0 1\n")
    with pytest.raises(InputError, match="origin"):
        read_tum(p)
    p.write_text("# origin lat_deg 49 lon_deg 8 height_m 0\n0 0 0 0 0 0 0 2\n")
    with pytest.raises(InputError, match="norm"):
        read_tum(p)


def test_ape_agrees_with_evo_on_a_real_kitti_run(tmp_path, shared_data):
    """evo's APE (translation, no alignment) on the TUM files terranav writes equals
    terranav's 3-D position RMSE (METRICS.md epochs: the reference's) to 1 mm."""
    from evo.core import metrics as evo_metrics
    from evo.core import sync as evo_sync
    from evo.tools import file_interface

    from terranav.core import ins
    from terranav.core.filter_config import FilterConfig, ImuNoise
    from terranav.io.kitti import read_oxts, simulate_gnss
    from terranav.engine.navigator import Navigator

    k = read_oxts(shared_data("kitti_raw_2011_09_26_drive_0001_extract"))
    gnss = simulate_gnss(k.reference, rate_hz=1.0, sigma_h=3.0, sigma_v=5.0, seed=0)
    nav0 = ins.nav_from(k.reference.lla[0], k.reference.v_n[0], k.reference.rpy[0])
    cfg = FilterConfig(noise=ImuNoise.from_datasheet(0.2, 0.05, 2.0, accel_bias_mg=0.25))
    sol = Navigator(cfg).run(k.imu, nav0, gnss=gnss).trajectory()
    e = compare(sol, k.reference)
    m = position_metrics(e)
    rmse3 = float(np.sqrt(m["horizontal_rmse_m"] ** 2 + m["vertical_rmse_m"] ** 2))
    origin = k.reference.lla[0]
    write_tum(tmp_path / "ref.tum", k.reference, origin)
    write_tum(tmp_path / "est.tum", sol, origin)
    ref = file_interface.read_tum_trajectory_file(str(tmp_path / "ref.tum"))
    est = file_interface.read_tum_trajectory_file(str(tmp_path / "est.tum"))
    ref, est = evo_sync.associate_trajectories(ref, est, max_diff=1e-4)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    assert len(ref.timestamps) == len(e.t)
    got = ape.get_statistic(evo_metrics.StatisticsType.rmse)
    print(f"evo APE RMSE {got:.6f} m, terranav 3-D RMSE {rmse3:.6f} m over {len(e.t)} epochs")
    assert got == pytest.approx(rmse3, abs=1e-3)


@pytest.mark.parametrize("length_m", [100.0, 400.0])
def test_relative_error_agrees_with_evo_rpe_on_a_real_kitti_run(tmp_path, shared_data, length_m):
    """terranav's KITTI-style relative translation error (METRICS.md) against evo's RPE
    (translation part, delta in metres of the reference path, all pairs) on the TUM files
    terranav writes of a KITTI 0042 run. The per-segment error is the same quantity in both
    (the norm of the relative-pose translation difference, independent of the body axes);
    segments start at every epoch in both (terranav's ``step=1``; METRICS.md's figure starts at
    every 10th); the segment end differs by the rule -- terranav: the first epoch beyond L, evo:
    the epoch closest to L, kept when within ``rel_delta_tol`` (2 % here; evo's default 10 %
    keeps segments up to 10 % short near the end, which biased evo's mean by 3.7 % at 400 m).
    So the means agree to the one-epoch spread of the ends, not to 1e-6 (measured: 100 m
    1.7617 % vs evo 1.7276 %, 400 m 1.3398 % vs 1.3043 %: terranav 2.0 / 2.7 % higher, its
    segments never shorter than L)."""
    from evo.core import metrics as evo_metrics
    from evo.core import sync as evo_sync
    from evo.tools import file_interface

    from terranav.analysis.metrics import relative_translation_error
    from terranav.core import ins
    from terranav.core.filter_config import FilterConfig, ImuNoise
    from terranav.engine.navigator import Navigator
    from terranav.io.kitti import read_oxts, simulate_gnss

    k = read_oxts(shared_data("kitti_raw_2011_10_03_drive_0042_extract"))
    gnss = simulate_gnss(k.reference, rate_hz=1.0, sigma_h=3.0, sigma_v=5.0, seed=0)
    nav0 = ins.nav_from(k.reference.lla[0], k.reference.v_n[0], k.reference.rpy[0])
    cfg = FilterConfig(noise=ImuNoise.from_datasheet(0.2, 0.05, 2.0, accel_bias_mg=0.25))
    sol = Navigator(cfg).run(k.imu, nav0, gnss=gnss).trajectory()
    e = compare(sol, k.reference)
    ours = relative_translation_error(e, lengths=[length_m], step=1)
    origin = k.reference.lla[0]
    write_tum(tmp_path / "ref.tum", k.reference, origin)
    write_tum(tmp_path / "est.tum", sol, origin)
    ref = file_interface.read_tum_trajectory_file(str(tmp_path / "ref.tum"))
    est = file_interface.read_tum_trajectory_file(str(tmp_path / "est.tum"))
    ref, est = evo_sync.associate_trajectories(ref, est, max_diff=1e-4)
    assert len(ref.timestamps) == len(e.t)
    rpe = evo_metrics.RPE(evo_metrics.PoseRelation.translation_part, delta=length_m,
                          delta_unit=evo_metrics.Unit.meters, all_pairs=True, rel_delta_tol=0.02)
    rpe.process_data((ref, est))
    evo_percent = 100.0 * rpe.get_statistic(evo_metrics.StatisticsType.mean) / length_m
    print(f"L = {length_m:g} m: evo RPE {evo_percent:.4f} % ({len(rpe.error)} pairs), terranav "
          f"{ours['relative_translation_error_percent']:.4f} % ({ours['relative_segments']} segments)")
    assert ours["relative_segments"] > 100 and len(rpe.error) > 100
    assert ours["relative_translation_error_percent"] == pytest.approx(evo_percent, rel=0.04)
    assert ours["relative_translation_error_percent"] >= evo_percent
