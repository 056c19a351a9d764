"""Fleet study (terranav.batch.fleet, `terranav fleet`): one row per drive from each run's
metrics, distributions over the fleet, Parquet + Markdown + HTML tables."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from terranav.batch.fleet import FLEET_STATISTICS, drive_summary, fleet_summary, write_fleet_tables
from conftest import REPO


def _row(name, rmse, *, outages=(), repairs=None, health=None, verdict="consistent", status="ok"):
    m = {"mode": "gnss-ins-odo", "horizontal_rmse_m": rmse, "cep95_m": 2 * rmse, "yaw_rmse_deg": 0.1,
         "smoothed": {"horizontal_rmse_m": rmse / 2}, "outages": [{"horizontal_error_max_m": x} for x in outages],
         "outage_percent_max": 0.5 if outages else None,
         "consistency": {"verdict": verdict, "readings": [f"NEES position {rmse}"] if verdict != "consistent" else []},
         "input_repairs": repairs or {}, "filter_health": health or {"reinit_gnss": 0, "untrusted_fraction": 0.0}}
    return {"run_id": name * 4, "name": name, "status": status, "error": "" if status == "ok" else "E: x",
            "params": {"config": f"/x/{name}.toml"}, "metrics": m if status == "ok" else {},
            "wall_time_s": 1.0, "cpu_time_s": 0.5}


def test_drive_summary_and_fleet_statistics_from_known_rows(tmp_path):
    rows = [_row("a", 1.0, outages=(3.0, 7.0), repairs={"imu": {"duplicate": 2, "gap": 1}, "gnss": {"nan": 4}},
                 health={"reinit_gnss": 1, "gnss_jump": 2, "cov_inflated": 0, "untrusted_fraction": 0.25}),
            _row("b", 2.0, verdict="inconsistent"), _row("c", 4.0, outages=(5.0,)),
            _row("d", 9.9, status="failed")]
    drives = [drive_summary(r) for r in rows]
    a = drives[0]
    assert a["outages"] == 2 and a["outage_horizontal_error_max_m"] == 7.0
    assert a["faults_repaired"] == 7 and a["repairs"] == "gnss: nan 4; imu: duplicate 2, gap 1"
    assert a["filter_events"] == 3 and a["untrusted_fraction"] == 25.0
    assert a["smoothed_horizontal_rmse_m"] == 0.5 and a["input"] == "/x/a.toml"
    assert math.isnan(drives[1]["outage_horizontal_error_max_m"]) and drives[1]["outages"] == 0
    assert drives[3]["status"] == "failed" and drives[3]["consistency"] == "-"
    assert math.isnan(drives[3]["horizontal_rmse_m"]) and math.isnan(drives[3]["faults_repaired"])
    s = fleet_summary(drives)
    assert (s["drives"], s["ok"], s["failed"]) == (4, 3, 1) and s["failures"] == [["d", "E: x"]]
    r = s["statistics"]["horizontal_rmse_m"]
    assert r["n"] == 3 and r["median"] == 2.0 and r["max"] == 4.0 and r["worst_drive"] == "c"
    assert r["p95"] == pytest.approx(np.percentile([1.0, 2.0, 4.0], 95))          # 3.8
    o = s["statistics"]["outage_horizontal_error_max_m"]
    assert o["n"] == 2 and o["median"] == 6.0 and o["worst_drive"] == "a"
    assert s["consistency"] == {"consistent": 2, "inconsistent": 1}
    assert s["faults_repaired"] == 7 and s["filter_events"] == 3
    files = write_fleet_tables(tmp_path, drives, s, title="t")
    import pandas as pd

    df = pd.read_parquet(files["parquet"])
    assert list(df["drive"]) == ["a", "b", "c", "d"] and df["horizontal_rmse_m"].iloc[2] == 4.0
    assert df["faults_repaired"].isna().tolist() == [False, False, False, True]
    md = files["markdown"].read_text()
    assert "| a | ok | gnss-ins-odo |" in md and "| horizontal RMSE [m] | 3 | 2.000 | 3.800 | 4.000 | c |" in md
    assert "- d: E: x" in md and "- b (inconsistent): NEES position 2.0" in md
    assert drives[1]["consistency_reading"] == "NEES position 2.0" and a["consistency_reading"] == ""
    assert "<td>inconsistent</td>" in files["html"].read_text()
    assert json.loads(files["json"].read_text())["summary"]["ok"] == 3


def test_cli_fleet_over_two_small_drives_and_a_broken_one(tmp_path, shared_data):
    """`terranav fleet` on the shipped configurations of two short KITTI drives (in this
    process) plus a configuration whose input is missing: two rows with the accuracy each
    run's own metrics give, the broken drive listed as failed (exit 1), the tables written;
    a second call resumes every finished drive."""
    from typer.testing import CliRunner

    from terranav.batch import read_dataset, rows_from_table
    from terranav.cli.main import app

    shared_data("kitti_raw_2011_09_26_drive_0001_extract")
    shared_data("kitti_raw_2011_09_26_drive_0013_sync")
    bad = tmp_path / "broken.toml"
    bad.write_text((REPO / "examples" / "kitti_0001_city.toml").read_text()
                   .replace("../../shared/data/kitti_raw_2011_09_26_drive_0001_extract", str(tmp_path / "nothing")))
    cfgs = [str(REPO / "examples" / "kitti_0001_city.toml"), str(REPO / "examples" / "kitti_0013_sync.toml")]
    out = tmp_path / "fleet"
    runner = CliRunner()
    res = runner.invoke(app, ["fleet", *cfgs, str(bad), "--out", str(out), "--in-process", "-q"])
    assert res.exit_code == 1, res.output
    assert "FAILED" in res.output and "broken" in res.output
    import pandas as pd

    df = pd.read_parquet(out / "fleet.parquet")
    assert list(df["drive"]) == ["kitti_0001_city", "kitti_0013_sync", "broken"]
    assert list(df["status"]) == ["ok", "ok", "failed"]
    stored = {r["name"]: r for r in rows_from_table(read_dataset(out / "metrics"))}
    for _, d in df.iloc[:2].iterrows():
        m = stored[d["drive"]]["metrics"]
        assert d["horizontal_rmse_m"] == m["horizontal_rmse_m"]
        assert d["smoothed_horizontal_rmse_m"] == m["smoothed"]["horizontal_rmse_m"]
        assert d["consistency"] == m["consistency"]["verdict"]
        # real drives, simulated 3 m GNSS: the fused solution beats its own GNSS input
        assert d["horizontal_rmse_m"] < 0.6 * d["gnss_horizontal_rmse_m"]
        assert d["mode"] in ("gnss-ins-odo", "gnss-ins") and d["distance_m"] > 100
    summary = json.loads((out / "fleet.json").read_text())["summary"]
    assert summary["ok"] == 2 and summary["failed"] == 1
    assert summary["statistics"]["horizontal_rmse_m"]["max"] == df["horizontal_rmse_m"].iloc[:2].max()
    md = (out / "fleet.md").read_text()
    assert "| kitti_0013_sync | ok |" in md and "## Failed drives" in md
    assert (out / "fleet.html").read_text().count("<tr>") == 1 + 3 + 1 + len(FLEET_STATISTICS)
    # again: the finished drives are taken from the dataset, the broken one is tried again
    res2 = runner.invoke(app, ["fleet", *cfgs, str(bad), "--out", str(out), "--in-process", "--json"])
    assert res2.exit_code == 1
    js = json.loads(res2.output)
    assert js["skipped"] == 2 and js["fleet"]["ok"] == 2
    assert pd.read_parquet(out / "fleet.parquet")["horizontal_rmse_m"].iloc[:2].tolist() == \
        df["horizontal_rmse_m"].iloc[:2].tolist()
