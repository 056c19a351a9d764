"""One orchestration path (issue #14, item 3): `terranav kitti` builds a run configuration
from the shipped example and runs it through the pipeline of `terranav run`; the KITTI
settings live in examples/kitti_0042_highway.toml only."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from terranav.cli import app

runner = CliRunner()
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TEMPLATE = EXAMPLES / "kitti_0042_highway.toml"
SHIPPED_AS = "--outages every=180,length=60,first=30 --smoother".split()

#: metrics that must agree between the two doors (everything but wall times and names)
SAME = ("horizontal_rmse_m", "vertical_rmse_m", "horizontal_max_m", "cep50_m", "cep95_m", "yaw_rmse_deg",
        "gnss_horizontal_rmse_m", "outages", "imu_samples", "time_offset", "init_velocity_offset_s",
        "reference_velocity_offset_s", "nees_vel_mean", "innovations",
        "consistency", "updates", "gnss_fixes_used", "gnss_rate_hz", "gnss_sigma_v_m", "odometer_scale_error")


def _example_for(drive: Path, tmp_path: Path) -> Path:
    """The shipped example, its drive replaced by ``drive`` (text edit: no terranav code)."""
    text = TEMPLATE.read_text()
    old = "../../shared/data/kitti_raw_2011_10_03_drive_0042_extract"
    assert text.count(old) >= 2          # [inputs.imu] and [inputs.reference] (and a comment)
    p = tmp_path / "example.toml"
    p.write_text(text.replace(old, str(drive)))
    return p


def _both_doors(drive: Path, toml: Path, tmp_path: Path):
    a, b = tmp_path / "run", tmp_path / "kitti"
    res = runner.invoke(app, ["run", str(toml), "--out", str(a), "-q"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["kitti", str(drive), "--out", str(b), "-q", *SHIPPED_AS])
    assert res.exit_code == 0, res.output
    return a, b


def _assert_same(a: Path, b: Path):
    for f in ("solution.csv", "solution_smoothed.csv", "solution.kml"):
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    for k in SAME:
        assert ma.get(k) == mb.get(k), k
    assert ma["smoothed"]["horizontal_rmse_m"] == mb["smoothed"]["horizontal_rmse_m"]
    return ma


def test_kitti_command_and_run_give_the_same_solution_bit_for_bit(shared_data, tmp_path):
    """On the 12 s city drive (its 60 s outage starts after the drive ends)."""
    drive = shared_data("kitti_raw_2011_09_26_drive_0001_extract")
    a, b = _both_doors(drive, _example_for(drive, tmp_path), tmp_path)
    m = _assert_same(a, b)
    assert m["time_offset"]["offset_s"] != 0.0 and m["init"] == "reference" and m["outages"] == []


@pytest.mark.slow
def test_shipped_example_and_kitti_command_one_answer_on_0042(shared_data, tmp_path):
    """`terranav run examples/kitti_0042_highway.toml` = `terranav kitti <0042> --outages
    every=180,length=60,first=30 --smoother`. Measured: 1.744 m forward, 1.311 m smoothed,
    outage max 4.14 m, yaw 0.465 deg, IMU offset +11.6 ms (before the settings moved into the
    example: 2.697 m / 6.31 m by `terranav run`, different settings by `terranav kitti`)."""
    drive = shared_data("kitti_raw_2011_10_03_drive_0042_extract")
    a, b = _both_doors(drive, TEMPLATE, tmp_path)
    m = _assert_same(a, b)
    assert len(m["outages"]) == 1
    assert m["horizontal_rmse_m"] < 2.0 and m["outages"][0]["horizontal_error_max_m"] < 5.0


def test_kitti_examples_share_the_template_settings():
    """The filter side of every KITTI example is the template's (one set of settings).

    Except the odometer of a run without GNSS: the template's 0.5 Hz odometer blocks (and NHC
    vertical 0.5 m/s) were chosen on the GNSS innovations' likelihood, which such a run does not
    have; dead reckoning keeps the 10 Hz odometer (kitti_0042_no_gnss: end error 1.72 m = 0.066 %
    of 2601 m at 10 Hz, 21.4 m = 0.82 % with the template's blocks, 2026-12-21)."""
    ref = tomllib.loads(TEMPLATE.read_text())
    for p in sorted(EXAMPLES.glob("kitti_*.toml")):
        d = tomllib.loads(p.read_text())
        no_gnss = "gnss" not in d["inputs"]
        for table in ("imu", "gnss", "odometer", "filter"):
            if table == "odometer" and no_gnss:
                other = {k: v for k, v in ref[table].items() if k not in ("max_rate_hz", "nhc_sigma_vertical_mps")}
                assert d[table] == other, (p.name, table)
                continue
            assert d[table] == ref[table], (p.name, table)


def test_kitti_filter_config_is_the_template_and_run_kitti_is_the_pipeline(shared_data):
    from terranav.experiments import kitti as ke
    from terranav.config import load_config, parse_config
    from terranav.pipeline import run_config

    drive = shared_data("kitti_raw_2011_09_26_drive_0001_extract")
    for mode in ("gnss-ins", "gnss-ins-odo"):
        d = tomllib.loads(TEMPLATE.read_text())
        d["run"]["mode"] = mode
        want = parse_config(d, base_dir=EXAMPLES).filter_config()
        got = ke.kitti_filter_config(mode)
        for f in ("gyro_arw", "accel_vrw", "gyro_bias_sigma", "accel_bias_sigma", "gyro_bias_tau", "accel_bias_tau"):
            assert np.array_equal(getattr(got.noise, f), getattr(want.noise, f)), f
        assert np.array_equal(got.init_vel_std, want.init_vel_std) and got.use_nhc == want.use_nhc
    assert ke.KITTI_TIMECAL_FIT_RISE == tomllib.loads(TEMPLATE.read_text())["run"]["time_offset_fit_rise"]
    # the in-process API (batch, Monte Carlo) is the same run as the configuration
    m = ke.run_kitti(drive, mode="gnss-ins", seed=3, time_offset=0.05)
    cfg = ke.kitti_run_config(drive, mode="gnss-ins", seed=3, time_offset=0.05)
    res = run_config(cfg, None)
    assert res.files == {}
    assert m["horizontal_rmse_m"] == res.metrics["horizontal_rmse_m"] and m["seed"] == 3
    assert m["time_offset"] == {"offset_s": 0.05, "method": "configured"}
    assert load_config(TEMPLATE).run.time_offset == "estimate"


def test_one_definition_of_the_modes_and_of_levelling():
    from terranav.estimation import align
    from terranav.cli import main as cli
    from terranav import config
    from terranav.experiments import demo, kitti as kitti_experiment

    assert cli.KITTI_MODES is config.MODES and kitti_experiment.MODES is config.MODES
    assert set(config.RunSection.model_fields["mode"].annotation.__args__) == set(config.MODES)
    f = np.array([0.3, -0.2, -9.7])
    a = np.array([0.1, 0.05, 0.0])
    assert demo.level_from_specific_force(f, a) == align.level(f - a)
    assert demo.level_from_specific_force(f) == align.level(f)
