"""Plausibility warnings (issue #17 point 7): a gyro in deg/s mapped as rad/s, axes that
are not FRD and a heading off the GNSS course are found from the data and reported with the
likely fix -- in the summary, metrics.json and the report -- while a correctly configured
simulated drive gives none."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
from typer.testing import CliRunner

from terranav.analysis import plausibility as P
from terranav.cli import app
from terranav.core.imu import get_preset
from terranav.core.types import ImuData, Trajectory
from terranav.core.units import RAD2DEG
from terranav.sim.gnss import simulate_gnss
from terranav.sim.imu import corrupt_imu, ideal_imu
from terranav.sim.trajectory import demo_drive, truth_to_trajectory

runner = CliRunner()


@pytest.fixture(scope="module")
def drive():
    """300 s of the simulated demo drive (stand-still start, turns, stops): a MEMS IMU,
    1 Hz GNSS with velocity, and the true trajectory as the 'solution'."""
    traj = demo_drive(duration=300.0)
    imu, _ = corrupt_imu(ideal_imu(traj, 100.0)[0], get_preset("mems"), seed=0)
    gnss = simulate_gnss(traj, 1.0, velocity=True, seed=1).data
    truth = truth_to_trajectory(traj.evaluate(np.arange(0.0, traj.duration, 0.1)))
    return imu, gnss, truth


def _scaled(imu, gyro=1.0, axes=(1.0, 1.0, 1.0)):
    s = np.asarray(axes)
    return ImuData(imu.t, imu.gyro * gyro * s, imu.accel * s, kind=imu.kind, source="scaled", time_base=imu.time_base)


def test_a_right_configuration_gives_no_warning(drive):
    imu, gnss, truth = drive
    assert P.check_run(imu, gnss, truth, {"reinit_gnss": 0}) == []


def test_degrees_taken_as_radians_are_found(drive):
    imu, gnss, truth = drive
    ws = {w.check: w for w in P.check_run(_scaled(imu, gyro=np.degrees(1.0)), gnss)}
    assert "turn_rate" in ws
    assert 45.0 < ws["turn_rate"].value < 70.0          # the factor 57.3
    assert 'units gyro_* = "deg/s"' in ws["turn_rate"].fix
    ws = {w.check: w for w in P.check_run(_scaled(imu, gyro=np.radians(1.0)), gnss)}
    assert ws["turn_rate"].value < 0.05 and '"rad/s"' in ws["turn_rate"].fix


def test_gyro_at_rest_and_impossible_turns_without_gnss(drive):
    imu, _, _ = drive
    t, g, a = P.imu_rates(imu)
    assert P.check_gyro_at_rest(t, g, a) is None and P.check_turn_rates(t, g, a) is None
    # a 2 deg/s bias read as rad/s: 2 rad/s at rest
    w = P.check_gyro_at_rest(t, g + [np.radians(2.0) * RAD2DEG, 0.0, 0.0], a)
    assert w is not None and w.value == pytest.approx(2.0, rel=0.05)
    # the drive's turns (up to ~0.2 rad/s) in deg/s read as rad/s exceed any vehicle
    w = P.check_turn_rates(t, g * RAD2DEG, a)
    assert w is not None and w.value > P.MAX_TURN_RATE


def test_axes_not_frd_are_found(drive):
    imu, _, _ = drive
    _, _, a = P.imu_rates(_scaled(imu, axes=(1.0, -1.0, -1.0)))       # FLU given as FRD
    w = P.check_gravity_axis(a)
    assert w.check == "gravity_axis" and "+z" in w.message and 'axes = "flu"' in w.fix
    w = P.check_gravity_axis(a[:, [2, 1, 0]])                          # z and x swapped
    assert "x axis" in w.message
    w = P.check_gravity_axis(a / 9.80665)                              # in g, declared m/s^2
    assert w.check == "accel_magnitude" and '"g"' in w.fix


def test_heading_off_the_course_is_found(drive):
    _, gnss, truth = drive
    assert P.check_course(truth, gnss) is None
    off = Trajectory(truth.t, truth.lla, truth.v_n, truth.rpy + [0.0, 0.0, np.radians(90.0)])
    w = P.check_course(off, gnss)
    assert w is not None and 80.0 < w.value < 100.0
    assert P.check_reinits({"reinit_gnss": 7}).value == 7 and P.check_reinits({"reinit_gnss": 1}) is None


def _table_config(tmp_path, gyro_unit):
    """`terranav simulate`'s drive with the IMU as a CSV table of rates, the gyro in deg/s,
    mapped with ``gyro_unit``."""
    res = runner.invoke(app, ["simulate", "--out", str(tmp_path / "sim"), "--duration", "180", "-q"])
    assert res.exit_code == 0, res.output
    v = np.loadtxt(tmp_path / "sim" / "imu.txt")
    dt = np.diff(v[:, 0], prepend=v[0, 0] - 0.01)
    rows = np.column_stack([v[:, 0], np.degrees(v[:, 1:4] / dt[:, None]), v[:, 4:7] / dt[:, None]])
    np.savetxt(tmp_path / "imu.csv", rows, delimiter=",", header="t,wx_dps,wy_dps,wz_dps,ax,ay,az", comments="",
               fmt="%.10g")
    units = f'{{ gyro_x = "{gyro_unit}", gyro_y = "{gyro_unit}", gyro_z = "{gyro_unit}" }}'
    cfg = tmp_path / f"run_{gyro_unit.replace('/', '')}.toml"
    cfg.write_text(textwrap.dedent(f'''\
        [run]
        name = "table-{gyro_unit.replace('/', '')}"
        mode = "gnss-ins"
        init = "reference"
        [inputs.imu]
        format = "table"
        path = "imu.csv"
        [inputs.imu.table]
        columns = {{ t = "t", gyro_x = "wx_dps", gyro_y = "wy_dps", gyro_z = "wz_dps", accel_x = "ax", accel_y = "ay", accel_z = "az" }}
        units = {units}
        [inputs.gnss]
        format = "kfgins"
        path = "sim/gnss.txt"
        [inputs.reference]
        format = "kfgins"
        path = "sim/truth.nav"
        [imu]
        preset = "mems"
        [output]
        report = true
        formats = ["csv", "tum", "kitti"]
        '''))
    return cfg


def test_the_run_reports_a_gyro_in_degrees_mapped_as_radians(tmp_path):
    """The issue's case end to end: deg/s declared rad/s used to finish with exit 0, metres
    of error and GNSS re-initializations without a word. Now the summary, metrics.json and
    the report say what is wrong and what to change; declared right, no warning."""
    wrong = _table_config(tmp_path, "rad/s")
    res = runner.invoke(app, ["run", str(wrong), "--out", str(tmp_path / "wrong")])
    assert res.exit_code == 0, res.output
    assert "warning: the gyro turns" in res.output and 'units gyro_* = "deg/s"' in res.output
    m = json.loads((tmp_path / "wrong" / "metrics.json").read_text())
    assert "turn_rate" in {w["check"] for w in m["plausibility"]}
    html = (tmp_path / "wrong" / "report.html").read_text()
    assert "Plausibility warnings" in html and "deg/s" in html
    right = _table_config(tmp_path, "deg/s")
    res = runner.invoke(app, ["run", str(right), "--out", str(tmp_path / "right"), "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    assert s["warnings"] == []
    assert s["horizontal_rmse_m"] < 1.5
    # [output] formats = ["csv", "tum", "kitti"]: the pose files hold the solution
    from terranav.io.posefiles import read_kitti_poses, read_tum
    from terranav.io.writers import read_csv

    sol = read_csv(tmp_path / "right" / "solution.csv")
    for poses in (read_tum(tmp_path / "right" / "solution.tum"),
                  read_kitti_poses(tmp_path / "right" / "solution.kitti")):
        assert len(poses) == len(sol) and np.abs(poses.t - sol.t).max() < 1e-6
        assert np.abs(poses.lla[:, :2] - sol.lla[:, :2]).max() * 6.4e6 < 1e-4
