"""NMEA reader options in the run configuration (issue #17 point 6): date, UERE, accepted fix
qualities, and on_error = "skip" -- a corrupt sentence counted and reported, not fatal."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from terranav.config import load_config
from terranav.core.exceptions import ConfigError, InputError
from terranav.io.nmea import checksum
from terranav.pipeline import input_repairs, load_inputs

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _nmea_writer as w  # noqa: E402


def _config(tmp_path, extra: str) -> Path:
    p = tmp_path / "run.toml"
    p.write_text(f'[run]\nmode = "gnss"\n[inputs.gnss]\nformat = "nmea"\npath = "fix.nmea"\n{extra}\n')
    return p


@pytest.fixture
def nmea_log(tmp_path, shared_data):
    text, rows = w.husky_nmea(shared_data("robot_localization_husky_test1") / "gps_fix.csv", n=40)
    lines = text.splitlines()
    lines[10] = lines[10][:-3] + ("00" if lines[10][-2:] != "00" else "11")    # a corrupt checksum
    (tmp_path / "fix.nmea").write_text("\n".join(lines) + "\n")
    return rows


def test_a_corrupt_sentence_is_fatal_by_default(tmp_path, nmea_log):
    with pytest.raises(InputError, match="line 11.*checksum"):
        load_inputs(load_config(_config(tmp_path, "")))


def test_on_error_skip_counts_and_reports_it(tmp_path, nmea_log):
    inp = load_inputs(load_config(_config(tmp_path, 'on_error = "skip"\nuere_m = 2.0\naccept_quality = [1, 2]')))
    assert input_repairs(inp)["gnss"]["bad_sentence"] == 1
    assert any("line 11" in s for s in inp.reports["gnss"].issues)
    assert len(inp.gnss) >= len(nmea_log) - 1
    # accept_quality without 2 (the Husky's SBAS fixes): every fix dropped, said in one line
    with pytest.raises(InputError):
        load_inputs(load_config(_config(tmp_path, 'on_error = "skip"\naccept_quality = [1]')))


def test_nmea_keys_are_checked(tmp_path):
    with pytest.raises(ConfigError, match="inputs.gnss.date"):
        load_config(_config(tmp_path, 'date = "3 May"'))
    p = tmp_path / "k.toml"
    p.write_text('[run]\nmode = "gnss"\n[inputs.gnss]\nformat = "kfgins"\npath = "g.txt"\non_error = "skip"\n')
    with pytest.raises(ConfigError, match="only for format 'nmea'"):
        load_config(p)


def test_checksum_is_pynmea2_s():
    body = "GPGGA,000001.00,3015.0000,N,11428.0000,E,1,08,0.9,21.0,M,0.0,M,,"
    # the test writer's own XOR (written independently of terranav) gives the same digits
    assert checksum(body) == int(w.cs(body)[-2:], 16)
    assert checksum("") == 0 and checksum("A") == ord("A")
