"""The command line: the demo end to end, and a clean exit code 2 on bad input."""

from __future__ import annotations

import json

import pytest

from typer.testing import CliRunner

from terranav.cli import app

runner = CliRunner()


def test_demo_writes_report_solution_and_metrics(tmp_path):
    out = tmp_path / "demo"
    res = runner.invoke(app, ["demo", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    for f in ("report.html", "solution.csv", "metrics.json", "ins_demo.png", "position_error.png"):
        assert (out / f).stat().st_size > 0, f
    html = (out / "report.html").read_text()
    assert "<img" in html and "data:image/png;base64," in html
    fwd = summary["fusion"]["GNSS/INS/odometry forward"]
    smo = summary["fusion"]["GNSS/INS/odometry smoothed"]
    # a 30 s outage on a phone IMU with the CAN speed as odometer (NHC, scale, mounting and
    # GNSS latency estimated; CAN as 10 Hz block means), started from its own sensors (heading
    # bank, issue #18): measured forward RMSE 0.753 m, outage max 1.640 m, smoothed 0.739 m
    # (from the reference pose: 0.80 / 1.57 / 0.76 m; 2.49 m outage max without the latency
    # state, 17.5 m without the odometer) -- against a camera-pose reference ~1.4 m from the antenna
    assert fwd["outage_horizontal_error_max_rms_m"] < 2.5
    assert fwd["horizontal_rmse_m"] < 1.2
    assert fwd["horizontal_max_m"] < 4.0
    assert smo["horizontal_rmse_m"] < fwd["horizontal_rmse_m"]
    # INS-only drift over 30 s of a phone IMU is tens of metres
    assert 5.0 < summary["ins_only"]["final_horizontal_drift_m"] < 200.0
    metrics = json.loads((out / "metrics.json").read_text())
    assert "GNSS/INS/odometry forward" in metrics


def test_bad_input_exits_2_without_traceback(tmp_path):
    bad = tmp_path / "static.csv"
    bad.write_text("time_s,ax,ay,az,gx,gy,gz\n0.0,0,0,9.8,0,0,0\n0.01,0,0,abc,0,0,0\n")
    res = runner.invoke(app, ["allan", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert "line 3" in res.output


def test_kitti_command_is_deterministic_and_writes_everything(tmp_path, shared_data):
    drive = shared_data("kitti_raw_2011_09_26_drive_0001_extract")
    outs = []
    for k, seed in enumerate((0, 0, 1)):
        out = tmp_path / f"k{k}"
        res = runner.invoke(app, ["kitti", str(drive), "--out", str(out), "--seed", str(seed), "--json",
                                  "--no-report" if k else "--smoother"])
        assert res.exit_code == 0, res.output
        outs.append(json.loads(res.output))
    assert outs[0]["horizontal_rmse_m"] == outs[1]["horizontal_rmse_m"]      # same seed, same result
    assert outs[0]["horizontal_rmse_m"] != outs[2]["horizontal_rmse_m"]
    m = outs[0]
    assert m["mode"] == "gnss-ins-odo" and m["gnss_rate_hz"] == 1.0 and m["gnss_sigma_v_m"] == 5.0
    assert m["odometer_scale_error"] == 0.005 and m["init"] == "reference" and m["outages"] == []
    for f in ("solution.csv", "metrics.json", "report.html", "trajectory_map.png", "position_error.png"):
        assert (tmp_path / "k0" / f).stat().st_size > 0, f
    assert json.loads((tmp_path / "k0" / "metrics.json").read_text())["horizontal_rmse_m"] == m["horizontal_rmse_m"]
    # GNSS/INS/odometry beats its own (simulated) GNSS input by far on this 12 s drive
    assert m["horizontal_rmse_m"] < 0.5 * m["gnss_horizontal_rmse_m"]


def test_config_example_and_check(tmp_path):
    import tomllib
    res = runner.invoke(app, ["config", "--example"])
    assert res.exit_code == 0
    tomllib.loads(res.output)
    p = tmp_path / "ex.toml"
    p.write_text(res.output)
    res = runner.invoke(app, ["config", "--check", str(p)])
    assert res.exit_code == 0 and "valid" in res.output


def test_evaluate_and_convert(tmp_path, shared_data):
    drive = shared_data("kitti_raw_2011_09_26_drive_0013_sync")
    out = tmp_path / "k"
    assert runner.invoke(app, ["kitti", str(drive), "--out", str(out), "--mode", "gnss-ins", "-q",
                               "--no-report"]).exit_code == 0
    res = runner.invoke(app, ["evaluate", str(out / "solution.csv"), str(drive), "--json"])
    assert res.exit_code == 0, res.output
    ev = json.loads(res.output)
    ref = json.loads((out / "metrics.json").read_text())
    # the solution read back from solution.csv scores as the run scored itself
    assert ev["horizontal_rmse_m"] == pytest.approx(ref["horizontal_rmse_m"], rel=1e-6)
    for suffix in (".kml", ".geojson", ".nav", ".parquet"):
        res = runner.invoke(app, ["convert", str(out / "solution.csv"), str(tmp_path / f"s{suffix}"), "-q"])
        assert res.exit_code == 0, res.output
        assert (tmp_path / f"s{suffix}").stat().st_size > 0


@pytest.mark.slow
def test_kitti_default_command_estimates_the_imu_latency_and_meets_the_targets(tmp_path, shared_data):
    """`terranav kitti <0042> --mode gnss-ins --seed 0` with no other flags: the IMU time
    offset is estimated by default (measured +52.4 +- 12.3 ms) and reported; forward
    1.126 m, yaw 0.253 deg (targets 1.2 m / 0.3 deg); without it 1.679 m / 0.707 deg."""
    drive = shared_data("kitti_raw_2011_10_03_drive_0042_extract")
    out = tmp_path / "k42"
    res = runner.invoke(app, ["kitti", str(drive), "--out", str(out), "--mode", "gnss-ins", "--seed", "0",
                              "--no-report"])
    assert res.exit_code == 0, res.output
    assert "IMU time offset (estimated, removed): +5" in res.output
    m = json.loads((out / "metrics.json").read_text())
    to = m["time_offset"]
    assert 0.03 < to["offset_s"] < 0.08 and 0.0 < to["std_s"] < 0.03
    assert m["horizontal_rmse_m"] <= 1.2
    assert m["yaw_rmse_deg"] <= 0.3


def test_version_option_and_command():
    from terranav import __version__

    for args in (["--version"], ["version"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 0 and res.output.strip() == __version__, (args, res.output)
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0 and "--version" in res.output and "run" in res.output


def test_help_texts_keep_their_units():
    """Unit brackets in help texts render (before: rich markup swallowed "[m]" and "[s]")."""
    res = runner.invoke(app, ["simulate", "--help"])
    assert res.exit_code == 0
    assert "length of the drive [s]" in res.output and "1 sigma [m]" in res.output
