"""The command line: the demo end to end, and a clean exit code 2 on bad input."""

from __future__ import annotations

import json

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
    # a 30 s outage on a phone IMU with the CAN speed as odometer (NHC, scale and mounting
    # estimated): metres (measured 2.6 m max; 17.5 m without the odometer); smoother better
    assert fwd["outage_horizontal_error_max_rms_m"] < 8.0
    assert fwd["horizontal_max_m"] < 10.0
    assert smo["horizontal_rmse_m"] < fwd["horizontal_rmse_m"]
    assert summary["wall_time_s"] < 60.0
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
