"""terranav convert / evaluate on the files terranav writes (issue #17): UNIX time into a
KF-GINS .nav as GPS week + seconds of week and back, Parquet read back, a missing output
folder created, and plain numbers (no numpy reprs) in the one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from terranav.cli import app
from terranav.core.timebase import unix_to_gps
from terranav.core.types import Trajectory
from terranav.io.kfgins import read_nav
from terranav.io.writers import read_csv, write_csv

runner = CliRunner()

#: the first stamp of KITTI 2011_10_03_drive_0042 (UNIX seconds, UTC)
T0_UNIX = 1317652458.1544


def _trajectory(t0: float, n: int = 50, time_base: str = "UNIX seconds (UTC)") -> Trajectory:
    """A straight drive north-east at 10 m/s (a closed form, no filter involved)."""
    t = t0 + 0.1 * np.arange(n)
    lat = np.radians(49.0) + 1e-7 * np.arange(n)
    lon = np.radians(8.4) + 1.5e-7 * np.arange(n)
    lla = np.column_stack([lat, lon, 115.0 + 0.01 * np.arange(n)])
    v_n = np.tile([7.0, 7.1, -0.1], (n, 1))
    rpy = np.column_stack([np.full(n, 0.01), np.full(n, -0.02), np.linspace(0.7, 0.8, n)])
    return Trajectory(t, lla, v_n, rpy, source="synthetic", time_base=time_base)


@pytest.fixture
def unix_solution(tmp_path):
    p = tmp_path / "solution.csv"
    write_csv(p, _trajectory(T0_UNIX))
    return p


def test_unix_solution_to_nav_writes_gps_week_and_converts_back(unix_solution, tmp_path):
    nav = tmp_path / "sol.nav"
    res = runner.invoke(app, ["convert", str(unix_solution), str(nav)])
    assert res.exit_code == 0, res.output
    week, tow = unix_to_gps(T0_UNIX + 0.1 * np.arange(50))
    traj, _ = read_nav(nav)
    # 2011-10-03 14:34:18 UTC is GPS week 1656 (15 leap seconds then): not week 0 with UNIX seconds
    assert set(traj.extra["week"].astype(int)) == {int(week[0])} and int(week[0]) == 1656
    assert traj.t == pytest.approx(tow, abs=1e-4)
    assert traj.t[0] < 604800.0
    back = tmp_path / "back.csv"
    res = runner.invoke(app, ["convert", str(nav), str(back)])
    assert res.exit_code == 0, res.output
    a, b = read_csv(unix_solution), read_csv(back)
    assert np.abs(np.degrees(b.lla[:, :2] - a.lla[:, :2])).max() < 1e-10
    assert np.abs(b.rpy - a.rpy).max() < 1e-9


def test_nav_with_unix_seconds_is_refused_in_plain_numbers(tmp_path):
    bad = tmp_path / "bad.nav"
    bad.write_text(f"0 {T0_UNIX:.4f} 49.0 8.4 115.0 1 1 0 0 0 45\n")
    res = runner.invoke(app, ["convert", str(bad), str(tmp_path / "x.csv")])
    assert res.exit_code == 2
    line = res.output.strip()
    assert line.startswith("terranav: error:") and len(line.splitlines()) == 1
    assert "1317652458.1544" in line and "np.float64" not in line


def test_evaluate_error_has_no_numpy_repr(unix_solution, tmp_path):
    """A solution in seconds of week against a reference in UNIX time: no common span, said
    with the two spans as plain numbers."""
    sow = tmp_path / "sow.csv"
    write_csv(sow, _trajectory(400000.0, time_base="GPS seconds of week"))
    res = runner.invoke(app, ["evaluate", str(sow), str(unix_solution)])
    assert res.exit_code == 2, res.output
    assert "np.float64" not in res.output and "400000" in res.output


def test_parquet_solution_reads_back(unix_solution, tmp_path):
    pq = tmp_path / "sol.parquet"
    assert runner.invoke(app, ["convert", str(unix_solution), str(pq), "-q"]).exit_code == 0
    back = tmp_path / "back.csv"
    res = runner.invoke(app, ["convert", str(pq), str(back)])
    assert res.exit_code == 0, res.output
    a, b = read_csv(unix_solution), read_csv(back)
    assert np.array_equal(a.t, b.t)
    assert np.abs(np.degrees(b.lla[:, :2] - a.lla[:, :2])).max() < 1e-10
    assert np.abs(b.v_n - a.v_n).max() < 1e-12
    assert np.abs(b.rpy - a.rpy).max() < 1e-9
    # evaluate takes the Parquet file too: against itself every error is zero
    res = runner.invoke(app, ["evaluate", str(pq), str(unix_solution), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["horizontal_rmse_m"] < 1e-6


def test_parquet_carries_utc_and_gps_time(tmp_path):
    """A UNIX-time solution's Parquet file has the time as a UTC timestamp and as GPS week /
    seconds of week (issue #17 point 1), the same as Trajectory.to_dataframe's."""
    import pandas as pd

    from terranav.io.writers import write_parquet

    pq = tmp_path / "sol.parquet"
    a = _trajectory(T0_UNIX)
    write_parquet(pq, a)
    df = pd.read_parquet(pq)
    assert str(df["time_utc"].dt.tz) == "UTC"
    assert df["time_utc"].iloc[0] == pd.Timestamp("2011-10-03 14:34:18.154400", tz="UTC")
    dt_s = (df["time_utc"] - df["time_utc"].iloc[0]).dt.total_seconds().to_numpy()
    assert np.abs(dt_s - (a.t - a.t[0])).max() < 1e-6
    week, tow = unix_to_gps(a.t)
    assert np.array_equal(df["gps_week"].to_numpy(), week) and np.abs(df["gps_tow_s"].to_numpy() - tow).max() < 1e-9
    assert week[0] == 1656 and abs(tow[0] - 138873.1544) < 1e-6      # 15 leap seconds in 2011
    assert np.array_equal(a.to_dataframe().index.to_numpy(), df["time_utc"].to_numpy())
    # a solution on a clock that is not UNIX time gets neither
    pq2 = tmp_path / "sow.parquet"
    write_parquet(pq2, _trajectory(400000.0, time_base="GPS seconds of week"))
    assert not {"time_utc", "gps_week", "gps_tow_s"} & set(pd.read_parquet(pq2).columns)


def test_convert_creates_the_output_folder(unix_solution, tmp_path):
    out = tmp_path / "newdir" / "deeper" / "x.parquet"
    res = runner.invoke(app, ["convert", str(unix_solution), str(out)])
    assert res.exit_code == 0, res.output
    assert out.stat().st_size > 0
    (tmp_path / "afile").write_text("x")
    res = runner.invoke(app, ["convert", str(unix_solution), str(tmp_path / "afile" / "x.csv")])
    assert res.exit_code == 2 and res.output.startswith("terranav: error:")


@pytest.mark.parametrize("suffix", [".tum", ".kitti"])
def test_convert_to_and_from_pose_files(unix_solution, tmp_path, suffix):
    """TUM / KITTI-odometry poses (ENU of the first epoch, origin written beside them) and
    back: the same positions (to the 1 um of the files' digits), attitudes and times."""
    poses = tmp_path / f"sol{suffix}"
    res = runner.invoke(app, ["convert", str(unix_solution), str(poses)])
    assert res.exit_code == 0, res.output
    back = tmp_path / "back.csv"
    res = runner.invoke(app, ["convert", str(poses), str(back)])
    assert res.exit_code == 0, res.output
    a, b = read_csv(unix_solution), read_csv(back)
    assert np.abs(b.t - a.t).max() < 1e-6
    assert np.abs(b.lla[:, :2] - a.lla[:, :2]).max() * 6.4e6 < 1e-5      # metres on the ground
    assert np.abs(b.lla[:, 2] - a.lla[:, 2]).max() < 1e-5
    assert np.abs(b.rpy - a.rpy).max() < 1e-7
