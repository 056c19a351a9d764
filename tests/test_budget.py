"""Error budget by superposition (terranav.estimation.budget): the sources' variances add up to the
all-sources run, the shares are consistent, the budget tells IMU grades apart, and the
command writes its files and rejects bad input in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from terranav.estimation.budget import ALL, GNSS_SOURCE, INIT_SOURCE, error_budget
from terranav.cli import app
from terranav.core.imu import ImuErrorModel, get_preset


@pytest.fixture(scope="module")
def mems():
    return error_budget("mems", duration_s=300.0, seeds=range(6), gnss_sigma_ned=(1.5, 1.5, 3.0))


def test_sources_add_in_variance(mems):
    # independent sources, a nearly linear filter: root sum of squares = the all-sources run
    assert 0.85 < mems.rss_over_total < 1.2, mems.table()
    shares = [r["variance_share"] for r in mems.rows if r["source"] != ALL]
    assert sum(shares) == pytest.approx(1.0) and all(s >= 0 for s in shares)
    assert mems.rows[-1]["source"] == ALL
    rmse = [r["horizontal_rmse_m"] for r in mems.rows[:-1]]
    assert rmse == sorted(rmse, reverse=True)
    names = {r["source"] for r in mems.rows}
    assert {GNSS_SOURCE, INIT_SOURCE, "gyro white noise (ARW)", "accelerometer bias (turn-on, in-run, rate random walk)"} <= names
    # the filter averages the fixes: below the 1-sigma horizontal noise of one fix (1.5 * sqrt(2) m)
    # the filter's own sigma matches the error it makes (measured 1.03 m against 0.94 m)
    assert 0.7 < mems.predicted_horizontal_sigma_m / mems.rows[-1]["horizontal_rmse_m"] < 1.5
    g = next(r for r in mems.rows if r["source"] == GNSS_SOURCE)
    assert g["horizontal_rmse_m"] < 1.5 * np.sqrt(2.0) and g["outage_max_m"] is None


@pytest.mark.slow
def test_budget_tells_imu_grades_apart():
    """Same drive, same 40 s outage. Measured: the IMU's share of the horizontal error variance
    is 0.8 % with a navigation-grade IMU (the initial yaw error 9.9 %, the GNSS noise the
    rest) and 13.6 % with MEMS; worst outage error 1.13 m against 9.5 m."""
    kw = dict(duration_s=300.0, seeds=range(6), gnss_sigma_ned=(1.5, 1.5, 3.0), outages=[(150.0, 40.0)])
    nav, mems = error_budget("navigation", **kw), error_budget("mems", **kw)

    def imu_share(b):
        return sum(r["variance_share"] for r in b.rows if r["source"] not in (ALL, GNSS_SOURCE, INIT_SOURCE))

    assert imu_share(nav) < 0.03 < 0.08 < imu_share(mems), (nav.table(), mems.table())
    assert nav.rows[-1]["outage_max_m"] < 0.3 * mems.rows[-1]["outage_max_m"]
    assert all(r["outage_max_m"] is not None and r["outage_max_m"] >= 0 for r in nav.rows)
    for b in (nav, mems):
        assert 0.8 < b.rss_over_total < 1.3, b.table()


def test_only_the_sources_a_model_has_are_listed():
    from terranav.core.filter_config import FilterConfig
    from terranav.core.imu import filter_noise

    mems = get_preset("mems")
    m = ImuErrorModel(name="arw only", gyro_arw=mems.gyro_arw)
    cfg = FilterConfig(noise=filter_noise(mems, scale_factors=False), use_gnss_velocity=False)
    b = error_budget(m, duration_s=120.0, seeds=range(2), config=cfg)
    assert {r["source"] for r in b.rows} == {"gyro white noise (ARW)", GNSS_SOURCE, INIT_SOURCE, ALL}


def test_budget_command(tmp_path):
    runner = CliRunner()
    r = runner.invoke(app, ["budget", "--out", str(tmp_path / "b"), "--duration", "120", "--seeds", "2",
                            "--outage", "60,20", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["settings"]["outages_s"] == [[60.0, 20.0]]
    assert json.loads((tmp_path / "b" / "budget.json").read_text())["rows"] == d["rows"]
    assert (tmp_path / "b" / "budget.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| source |" in (tmp_path / "b" / "budget.md").read_text()
    for args, frag in ((["--outage", "60"], "START,LENGTH"), (["--outage", "500,20"], "outside the drive"),
                       (["--imu", "potato"], "potato"), (["--gnss-sigma", "0"], "gnss-sigma")):
        r = runner.invoke(app, ["budget", "--out", str(tmp_path / "x"), "--duration", "120", "--seeds", "1", *args])
        lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
        assert r.exit_code == 2 and len(lines) == 1 and frag in lines[0], r.output


def test_budget_along_a_given_drive(tmp_path):
    """--trajectory: the budget along a drive from a solution file (here the turning drive,
    sampled at 10 Hz and written as a terranav solution CSV)."""
    from _sim_drives import turning_drive

    from terranav.io.writers import write_csv

    write_csv(tmp_path / "drive.csv", turning_drive().sample(10.0))
    runner = CliRunner()
    r = runner.invoke(app, ["budget", "--out", str(tmp_path / "b"), "--trajectory", str(tmp_path / "drive.csv"),
                            "--seeds", "2", "--outage", "60,20", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["settings"]["trajectory"].endswith("drive.csv")
    assert d["settings"]["duration_s"] == pytest.approx(175.6, abs=0.2)
    assert d["settings"]["trajectory_fit_residual"]["position_max_m"] < 0.05
    assert sum(r["variance_share"] for r in d["rows"] if r["source"] != ALL) == pytest.approx(1.0)


def test_budget_from_a_run_configuration(tmp_path):
    """--config: the IMU as the configuration's filter models it, its GNSS settings and its
    outage schedule."""
    runner = CliRunner()
    r = runner.invoke(app, ["simulate", "--out", str(tmp_path / "sim"), "--duration", "120", "-q"])
    assert r.exit_code == 0, r.output
    text = (tmp_path / "sim" / "config.toml").read_text().replace(
        '[imu]\npreset = "mems"',
        "[imu]\narw_deg_sqrth = 0.3\nvrw_mps_sqrth = 0.1\ngyro_bias_dph = 5.0\naccel_bias_mg = 1.0\n"
        "corr_time_s = 360.0\n\n[gnss]\nsigma_h_m = 2.0\nsigma_v_m = 4.0\nuse_velocity = true\nvel_sigma_mps = 0.2\n\n"
        "[outages]\nintervals = [[50.0, 20.0]]")
    assert "arw_deg_sqrth" in text
    (tmp_path / "run.toml").write_text(text)
    r = runner.invoke(app, ["budget", "--out", str(tmp_path / "b"), "--config", str(tmp_path / "run.toml"),
                            "--duration", "120", "--seeds", "2", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    st = d["settings"]
    assert st["imu"] == "simulated [imu]" and st["gnss_sigma_ned_m"] == [2.0, 2.0, 4.0]
    assert st["gnss_velocity_sigma_mps"] == 0.2 and st["outages_s"] == [[50.0, 20.0]]
    names = {r["source"] for r in d["rows"]}
    # the filter's model has no scale factors or quantization: neither does the simulated IMU
    assert not any("scale" in n or "quantization" in n for n in names)
    assert all(r["outage_max_m"] is not None for r in d["rows"])
