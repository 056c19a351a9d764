"""Malformed input through the command line: every case ends with one clear error line
and exit code 2, never a traceback."""

from __future__ import annotations

import shutil
from functools import reduce
from pathlib import Path

import pytest
from typer.testing import CliRunner

from terranav.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """A 60 s simulated drive in KF-GINS formats with its config.toml."""
    d = tmp_path_factory.mktemp("sim")
    res = runner.invoke(app, ["simulate", "--out", str(d), "--duration", "60", "--imu-rate", "50", "-q"])
    assert res.exit_code == 0, res.output
    return d


def _copy(sim, tmp_path):
    d = tmp_path / "case"
    shutil.copytree(sim, d)
    return d


def _expect_error(args, *fragments):
    res = runner.invoke(app, [str(a) for a in args])
    out = res.output.strip()
    assert res.exit_code == 2, out
    assert "Traceback" not in out
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("terranav: error:"), out
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


def _edit_line(path: Path, lineno: int, fn):
    lines = path.read_text().splitlines(keepends=True)
    lines[lineno - 1] = fn(lines[lineno - 1])
    path.write_text("".join(lines))


def test_simulated_config_runs(sim, tmp_path):
    res = runner.invoke(app, ["run", str(sim / "config.toml"), "--out", str(tmp_path / "o"), "--json"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "o" / "metrics.json").is_file() and (tmp_path / "o" / "report.html").is_file()


def test_truncated_line(sim, tmp_path):
    d = _copy(sim, tmp_path)
    _edit_line(d / "imu.txt", 101, lambda s: s[: len(s) // 2] + "\n")
    _expect_error(["run", d / "config.toml", "--out", tmp_path / "o"], "imu.txt", "line 101")


def test_wrong_field_count(sim, tmp_path):
    d = _copy(sim, tmp_path)
    _edit_line(d / "gnss.txt", 5, lambda s: s.rstrip("\n") + " 1.0 2.0\n")
    _expect_error(["run", d / "config.toml", "--out", tmp_path / "o"], "gnss.txt", "line 5")


def test_nan_value(sim, tmp_path):
    d = _copy(sim, tmp_path)
    _edit_line(d / "imu.txt", 7, lambda s: " ".join(s.split()[:3] + ["nan"] + s.split()[4:]) + "\n")
    _expect_error(["run", d / "config.toml", "--out", tmp_path / "o"], "imu.txt", "line 7")


def test_text_in_numeric_field(sim, tmp_path):
    d = _copy(sim, tmp_path)
    _edit_line(d / "truth.nav", 20, lambda s: " ".join(s.split()[:4] + ["abc"] + s.split()[5:]) + "\n")
    _expect_error(["run", d / "config.toml", "--out", tmp_path / "o"], "truth.nav", "line 20")


def test_non_monotonic_time(sim, tmp_path):
    d = _copy(sim, tmp_path)
    lines = (d / "gnss.txt").read_text().splitlines(keepends=True)
    lines[9], lines[10] = lines[10], lines[9]
    (d / "gnss.txt").write_text("".join(lines))
    _expect_error(["run", d / "config.toml", "--out", tmp_path / "o"], "gnss.txt", "line 11")


def test_empty_file(sim, tmp_path):
    d = _copy(sim, tmp_path)
    (d / "imu.txt").write_text("")
    _expect_error(["run", d / "config.toml", "--out", tmp_path / "o"], "imu.txt", "empty")


def test_wrong_units_g_for_mps2(sim, tmp_path):
    d = _copy(sim, tmp_path)
    lines = (d / "imu.txt").read_text().splitlines()
    out = []
    for ln in lines:                       # velocity increments written in g*s instead of m/s
        p = ln.split()
        out.append(" ".join(p[:4] + [f"{float(x) / 9.80665:.12e}" for x in p[4:7]]))
    (d / "imu.txt").write_text("\n".join(out) + "\n")
    _expect_error(["run", d / "config.toml", "--out", tmp_path / "o"], "imu.txt", "specific force")


def test_wrong_units_in_a_table_header(tmp_path, shared_data):
    src = shared_data("comma2k19_example_segment")
    bad = tmp_path / "imu.csv"
    text = (src / "imu.csv").read_text().splitlines()
    text[0] = text[0].replace("acc_f_mps2", "acc_f_g")
    bad.write_text("\n".join(text[:200]) + "\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[run]\nmode = "ins"\ninit = "gnss"\n[inputs.imu]\nformat = "comma2k19"\npath = "{bad}"\n'
                   f'[inputs.gnss]\nformat = "comma2k19"\npath = "{src / "gnss_ublox_fix.csv"}"\n'
                   '[imu]\npreset = "mems"\n')
    _expect_error(["run", cfg, "--out", tmp_path / "o"], "imu.csv", "line 1", "acc_f_mps2")


def _nmea(body: str) -> str:
    cs = reduce(lambda a, c: a ^ ord(c), body, 0)
    return f"${body}*{cs:02X}\r\n"


def test_bad_nmea_checksum(sim, tmp_path):
    d = _copy(sim, tmp_path)
    good = _nmea("GPGGA,000001.00,3015.0000,N,11428.0000,E,1,08,0.9,21.0,M,0.0,M,,")
    bad = good.replace("*", "*0") if False else good[:-4] + ("00" if good[-4:-2] != "00" else "11") + "\r\n"
    (d / "fix.nmea").write_text(good + bad)
    cfg = (d / "config.toml").read_text().replace('format = "kfgins"\npath = "gnss.txt"',
                                                  'format = "nmea"\npath = "fix.nmea"')
    (d / "config.toml").write_text(cfg)
    msg = _expect_error(["run", d / "config.toml", "--out", tmp_path / "o"], "fix.nmea")
    assert "checksum" in msg.lower()


@pytest.mark.parametrize("patch, fragment", [
    ('[output]\nformat = ["csv"]\n', "output.format"),
    ('[run]\nmode = "gps"\n', "run.mode"),
    ('[imu]\nvrw_mps_sqrth = "fast"\n', "imu"),
    ('[[run]]\n', "not valid TOML"),
])
def test_bad_config(sim, tmp_path, patch, fragment):
    d = _copy(sim, tmp_path)
    text = (d / "config.toml").read_text()
    if patch.startswith("[run]"):
        text = text.replace('mode = "gnss-ins"', 'mode = "gps"')
    elif patch.startswith("[imu]"):
        text = text.replace('preset = "mems"', 'vrw_mps_sqrth = "fast"')
    else:
        text = text + patch
    (d / "config.toml").write_text(text)
    _expect_error(["run", d / "config.toml", "--out", tmp_path / "o"], fragment)
    _expect_error(["run", "--check", d / "config.toml"], fragment)


def test_missing_files(tmp_path):
    _expect_error(["run", tmp_path / "nope.toml"], "not found")
    _expect_error(["evaluate", tmp_path / "a.csv", tmp_path / "b.csv"], "a.csv")
    _expect_error(["kitti", tmp_path / "nodrive", "--out", tmp_path / "o"], "nodrive")


def test_kitti_wrong_field_count_and_bad_options(tmp_path, shared_data):
    src = shared_data("kitti_raw_2011_09_26_drive_0013_sync")
    d = tmp_path / "drive"
    shutil.copytree(src / "oxts", d / "oxts")
    f = d / "oxts" / "data" / "0000000003.txt"
    f.write_text(" ".join(f.read_text().split()[:29]) + "\n")
    _expect_error(["kitti", d, "--out", tmp_path / "o"], "0000000003.txt", "expected 30 fields")
    _expect_error(["kitti", src, "--out", tmp_path / "o", "--outages", "every=x"], "outages")
    _expect_error(["kitti", src, "--out", tmp_path / "o", "--gnss-sigma", "-1"], "--gnss-sigma", "(0, 1e+06]")


def test_tune_bad_requests(sim, tmp_path):
    cfg = sim / "config.toml"
    _expect_error(["tune", cfg, "-p", "imu.accel_bias", "--out", tmp_path / "t"], "cannot tune", "imu.accel_bias_mg")
    _expect_error(["tune", cfg, "-p", "imu.accel_bias_mg", "-p", "imu.accel_bias_mg", "--out", tmp_path / "t"],
                  "twice")
    _expect_error(["tune", cfg, "-p", "imu.accel_bias_mg", "--score", "nis", "--out", tmp_path / "t"], "score")
    _expect_error(["tune", tmp_path / "missing.toml", "-p", "imu.accel_bias_mg", "--out", tmp_path / "t"],
                  "missing.toml")
    assert not (tmp_path / "t" / "tuned_config.toml").exists()
