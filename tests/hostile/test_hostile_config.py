"""Hostile run configurations and KITTI options (issue 13, "Tracebacks where a one-line
error is promised: Configuration" and ``kitti --gnss-rate``): NaN / inf / negative values,
rates and outage schedules that size huge allocations, outages covering every fix, deeply
nested or huge TOML. Every case is one ConfigError line naming the key and the allowed
range; the ones that used to allocate or crash run through the CLI in a bounded child."""

from __future__ import annotations

import copy

import pytest
from _harness import assert_refused, run_cli

from terranav.config import (MAX_NHC_RATE_HZ, MAX_OUTAGE_INTERVALS, MAX_SIM_GNSS_RATE_HZ, MAX_SIM_ODOMETER_RATE_HZ,
                             MAX_TOML_DEPTH, MIN_OUTAGE_EVERY_S, load_config, parse_config)
from terranav.core.exceptions import ConfigError

KITTI_0001 = "kitti_raw_2011_09_26_drive_0001_extract"
NAN, INF = float("nan"), float("inf")

BASE = {
    "run": {"mode": "gnss-ins"},
    "inputs": {"imu": {"format": "kfgins", "path": "imu.txt"}, "gnss": {"format": "simulate"},
               "odometer": {"format": "simulate"}, "reference": {"format": "kfgins", "path": "truth.nav"}},
    "imu": {"preset": "tactical"},
}

TOML_HEAD = """[run]
mode = "gnss-ins"
[inputs.imu]
format = "kfgins"
path = "imu.txt"
[inputs.gnss]
format = "kfgins"
path = "gnss.txt"
[inputs.reference]
format = "kfgins"
path = "truth.nav"
[imu]
preset = "tactical"
"""


def _with(section: str, key: str, value) -> dict:
    d = copy.deepcopy(BASE)
    cur = d
    parts = section.split(".")
    for p in parts:
        cur = cur.setdefault(p, {})
    cur[key] = value
    return d


# (section, key, value, words in the message); every case the issue lists and the sigmas
CASES = [
    ("filter", "init_pos_std_m", [NAN, 1.0, 1.0], "in (0, 1e+06] m, got nan"),
    ("filter", "init_att_std_deg", [INF, 1.0, 1.0], "in (0, 180] deg, got inf"),
    ("filter", "init_vel_std_mps", [0.1, -0.1, 0.1], "in (0, 1000] m/s, got -0.1"),
    ("odometer", "mounting_pitch_yaw_deg", [NAN, 0.0], "in [-90, 90] deg, got nan"),
    ("inputs.gnss", "rate_hz", INF, f"in (0, {MAX_SIM_GNSS_RATE_HZ:g}] Hz, got inf"),
    ("inputs.gnss", "rate_hz", 1e9, f"in (0, {MAX_SIM_GNSS_RATE_HZ:g}] Hz, got 1000000000.0"),
    ("inputs.odometer", "rate_hz", 1e8, f"in (0, {MAX_SIM_ODOMETER_RATE_HZ:g}] Hz"),
    ("odometer", "nhc_rate_hz", 1e7, f"in (0, {MAX_NHC_RATE_HZ:g}] Hz"),
    ("outages", "every_s", 1e-6, "in [1, 1e+07] s, got 1e-06"),
    ("outages", "intervals", [[1.0, 1.0]] * (MAX_OUTAGE_INTERVALS + 1), f"at most {MAX_OUTAGE_INTERVALS}"),
    ("outages", "intervals", [[NAN, 10.0]], "got nan"),
    ("gnss", "sigma_h_m", -3.0, "in (0, 1e+06] m, got -3.0"),
    ("gnss", "vel_sigma_mps", 0.0, "in (0, 1000] m/s"),
    ("gnss", "lever_arm_m", [0.0, INF, 0.0], "in [-100, 100] m, got inf"),
    ("odometer", "sigma_mps", -0.1, "got -0.1"),
    ("odometer", "nhc_sigma_lateral_mps", NAN, "got nan"),
    ("filter", "zupt_sigma_mps", -1.0, "got -1.0"),
    ("filter", "gate_probability", NAN, "in (0.5, 1]"),
    ("inputs.gnss", "sigma_h_m", -1.0, "got -1.0"),
    ("inputs.odometer", "noise_mps", INF, "in [0, 100] m/s"),
    ("imu", "corr_time_h", INF, "in (0, 1e+06] h"),
    ("run", "start_s", NAN, "in [0, 1e+07] s"),
    ("run", "time_offset", NAN, "within +-10"),
]


@pytest.mark.parametrize("section, key, value, words", CASES, ids=[f"{c[0]}.{c[1]}={str(c[2])[:12]}" for c in CASES])
def test_config_numbers_are_validated_with_the_range(section, key, value, words):
    with pytest.raises(ConfigError) as ei:
        parse_config(_with(section, key, value), source="cfg.toml")
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith("cfg.toml: ")
    assert f"{section}.{key}" in msg, msg
    assert words in msg, msg


def test_periodic_outages_covering_every_fix_are_refused():
    d = _with("outages", "every_s", 10.0)
    d["outages"]["length_s"] = 10.0
    with pytest.raises(ConfigError, match="shorter than the period"):
        parse_config(d, source="cfg.toml")
    d["outages"]["length_s"] = 9.0
    assert parse_config(d).outages.spec() == {"length": 9.0, "every": 10.0}


@pytest.mark.parametrize("body, words", [
    ("[outages]\nintervals = " + "[" * 5000 + "]" * 5000 + "\n", f"deeper than {MAX_TOML_DEPTH}"),
    ("x = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n", f"deeper than {MAX_TOML_DEPTH}"),
    ("[outages]\nintervals = [" + ",".join(["[1.0, 1.0]"] * 60_000) + "]\n", "table headers"),
])
def test_deep_or_huge_toml_refused_before_parsing(tmp_path, body, words):
    """Nesting that made tomllib raise RecursionError, and a list of 60 000 arrays (a
    million took tomllib 58 s and 406 MB): refused by the text scan."""
    p = tmp_path / "c.toml"
    p.write_text(TOML_HEAD + body)
    with pytest.raises(ConfigError) as ei:
        load_config(p)
    assert words in str(ei.value) and "line " in str(ei.value) and "\n" not in str(ei.value)


def test_brackets_in_strings_and_comments_do_not_count(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(TOML_HEAD.replace('preset = "tactical"', 'preset = "tactical"  # ' + "[" * 100)
                 .replace('mode = "gnss-ins"', 'mode = "gnss-ins"\ntitle = "' + "{[" * 100 + '"'))
    assert load_config(p).run.title.startswith("{[{[")


def test_cli_nan_sigma_is_one_line(tmp_path):
    """``terranav run --check``: NaN in a TOML array (was LinAlgError at run time)."""
    from typer.testing import CliRunner

    from terranav.cli import app

    p = tmp_path / "c.toml"
    p.write_text(TOML_HEAD + "[filter]\ninit_pos_std_m = [nan, 1.0, 1.0]\n")
    r = CliRunner().invoke(app, ["run", "--check", str(p)])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "filter.init_pos_std_m" in lines[0] and "got nan" in lines[0], r.output


def test_cli_million_outage_intervals_bounded(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(TOML_HEAD + "[outages]\nintervals = [" + ",".join(["[1.0, 1.0]"] * 1_000_000) + "]\n")
    assert_refused(run_cli(["run", "--check", p], tmp_path), contains="more than 50000 arrays")


def test_kitti_gnss_rate_and_outage_schedule_bounded(tmp_path, shared_data):
    """``kitti --gnss-rate 1e9`` (was an allocation error) and ``--outages every=1e-6``
    (was 7.2 GB after 132 s) on a real 11 s drive: one line each. The outages become the
    run configuration's ``[outages]`` table (``terranav kitti`` builds a RunConfig), so its
    bound on the period (MIN_OUTAGE_EVERY_S) refuses the schedule before any interval is made."""
    drive = shared_data(KITTI_0001)
    o = run_cli(["kitti", drive, "--out", tmp_path / "o", "--gnss-rate", "1e9", "--quiet"], tmp_path)
    assert_refused(o, contains=f"--gnss-rate: expected a finite number in (0, {MAX_SIM_GNSS_RATE_HZ:g}] Hz")
    o = run_cli(["kitti", drive, "--out", tmp_path / "o2", "--mode", "gnss-ins", "--outages",
                 "every=1e-6,length=1e-7,first=0", "--no-report", "--quiet"], tmp_path)
    assert_refused(o, contains=f"outages.every_s': expected a finite number in [{MIN_OUTAGE_EVERY_S:g}, ")
    # explicit intervals: the configuration's count bound
    many = ",".join(f"{k}:0.5" for k in range(MAX_OUTAGE_INTERVALS + 1))
    o = run_cli(["kitti", drive, "--out", tmp_path / "o3", "--mode", "gnss-ins", "--outages", many,
                 "--no-report", "--quiet"], tmp_path)
    assert_refused(o, contains=f"at most {MAX_OUTAGE_INTERVALS}")


def test_run_with_outages_covering_every_fix(tmp_path):
    """Explicit outages over the whole record: one line (was a ValueError traceback). A
    GNSS-only run on a generated 20-fix KF-GINS file (reading is not what is tested)."""
    g = tmp_path / "gnss.txt"
    g.write_text("".join(f"{100000 + k:.3f} 30.5 114.3 20.0 1.0 1.0 2.0\n" for k in range(20)))
    p = tmp_path / "c.toml"
    p.write_text('[run]\nmode = "gnss"\n[inputs.gnss]\nformat = "kfgins"\npath = "gnss.txt"\n'
                 '[outages]\nintervals = [[0.0, 1000.0]]\n[output]\nreport = false\n')
    o = run_cli(["run", p, "--out", tmp_path / "o", "--quiet"], tmp_path)
    assert_refused(o, contains="every GNSS fix falls inside an outage")


@pytest.mark.parametrize("field, value, words", [
    ("init_pos_std", [NAN, 1.0, 1.0], "filter.init_pos_std: expected 3 finite numbers in [0, 1e+06], got [nan"),
    ("init_att_std", [INF, 0.1, 0.1], "filter.init_att_std: expected 3 finite numbers in [0, 6.28319]"),
    ("mounting_pitch_yaw", [NAN, 0.0], "filter.mounting_pitch_yaw: expected 2 finite numbers"),
    ("gnss_sigma_ned", [-3.0, 3.0, 5.0], "got [-3.0, 3.0, 5.0]"),
    ("nhc_rate", 1e8, "filter.nhc_rate: expected a finite number in (0, 1000], got 100000000.0"),
    ("gate_probability", NAN, "filter.gate_probability"),
    ("cov_every", 0, "filter.cov_every: expected an integer in [1, 10000]"),
])
def test_filter_config_validated_at_construction(field, value, words):
    """The Python API and batch overrides (``filter_config_with``) build FilterConfig
    directly: the same checks, with the range, at construction."""
    import dataclasses

    from terranav.batch.tasks import filter_config_with
    from terranav.core.filter_config import FilterConfig

    with pytest.raises(ConfigError) as ei:
        dataclasses.replace(FilterConfig(), **{field: value})
    assert words in str(ei.value)
    with pytest.raises(ConfigError):
        filter_config_with(FilterConfig(), {field: value})


def test_health_config_bounds_the_ring_and_snapshots():
    from terranav.engine.health import HealthConfig

    for kw, words in ((dict(latency_s=1e9), "health.latency_s: expected a finite number in (0, 600]"),
                      (dict(snapshot_every=10**8), "health.snapshot_every: expected an integer in [1, 10000]"),
                      (dict(max_gap_s=NAN), "health.max_gap_s"), (dict(clock_confirm=0), "[1, 10000], got 0")):
        with pytest.raises(ConfigError, match=None) as ei:
            HealthConfig(**kw).validate()
        assert words in str(ei.value), str(ei.value)


def test_batch_toml_and_kitti_runs_are_bounded(tmp_path):
    """Batch files and ``--set`` values get the nesting check; kitti batch runs the rate limits."""
    from terranav.batch import expand_items, parse_assignment
    from terranav.batch.tasks import kitti_task

    bf = tmp_path / "b.toml"
    bf.write_text('[batch]\nkind = "kitti"\n[batch.params]\ndrive_dir = "x"\nouttages = ' + "[" * 3000 + "]" * 3000)
    with pytest.raises(ConfigError, match="nested deeper"):
        expand_items([str(bf)])
    with pytest.raises(ConfigError, match="nested deeper"):
        parse_assignment("outages=" + "[" * 3000 + "]" * 3000)
    with pytest.raises(ConfigError, match=r"gnss_rate: expected a finite number in \(0, 100\] Hz, got 1000000000.0"):
        kitti_task({"drive_dir": str(tmp_path), "gnss_rate": 1e9}, None)
