"""terranav run --check / config --check validate what a run would trip over later (issue
#17): a table's mapping (keys and fields by the TableSpec rules, columns against the file's
header) and the input files; and `terranav config --example` runs as written from any folder."""

from __future__ import annotations

import json
import textwrap

import pytest
from typer.testing import CliRunner

from terranav.cli import app

runner = CliRunner()

HEADER = "t_s,wx,wy,wz,ax,ay,az\n"
COLUMNS = 't = "t_s", gyro_x = "wx", gyro_y = "wy", gyro_z = "wz", accel_x = "ax", accel_y = "ay"'


def _config(tmp_path, table: str, name: str = "run.toml"):
    (tmp_path / "imu.csv").write_text(HEADER + "0.00,0,0,0,0,0,-9.8\n0.01,0,0,0,0,0,-9.8\n")
    p = tmp_path / name
    p.write_text(textwrap.dedent('''\
        [run]
        mode = "ins"
        init = "given"
        init_lat_deg = 49.0
        init_lon_deg = 8.4
        [inputs.imu]
        format = "table"
        path = "imu.csv"
        [inputs.imu.table]
        ''') + table + '\n[imu]\npreset = "mems"\n')
    return p


@pytest.mark.parametrize("command", [["run", "--check"], ["config", "--check"]])
@pytest.mark.parametrize("table, named", [
    (f'columns = {{ {COLUMNS} }}', "inputs.imu.table.columns.accel_z"),                   # accel_z not mapped
    (f'colums = {{ {COLUMNS}, accel_z = "az" }}', "inputs.imu.table.colums"),             # misspelt key
    (f'columns = {{ {COLUMNS}, accel_z = "a_z" }}', "no column 'a_z' (mapped to accel_z)"),  # not in the header
    (f'columns = {{ {COLUMNS}, accel_z = "az" }}\nunits = {{ gyro_x = "furlong" }}', "inputs.imu.table.units.gyro_x"),
])
def test_check_refuses_a_bad_table_mapping(tmp_path, command, table, named):
    cfg = _config(tmp_path, table)
    res = runner.invoke(app, command + [str(cfg)])
    assert res.exit_code == 2, res.output
    line = res.output.strip()
    assert line.startswith("terranav: error:") and len(line.splitlines()) == 1, line
    assert named in line


def test_check_accepts_a_good_mapping_and_names_the_inputs(tmp_path):
    cfg = _config(tmp_path, f'columns = {{ {COLUMNS}, accel_z = "az" }}')
    res = runner.invoke(app, ["run", "--check", str(cfg), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["valid"] is True
    res = runner.invoke(app, ["run", "--check", str(cfg)])
    assert "valid (ins)" in res.output and "imu.csv" in res.output


def test_check_refuses_a_missing_input_file(tmp_path):
    cfg = _config(tmp_path, f'columns = {{ {COLUMNS}, accel_z = "az" }}')
    (tmp_path / "imu.csv").unlink()
    res = runner.invoke(app, ["run", "--check", str(cfg)])
    assert res.exit_code == 2 and "inputs.imu.path: file or folder not found" in res.output


def test_the_example_runs_as_written_from_another_folder(tmp_path, monkeypatch):
    """`terranav config --example > run.toml; terranav run run.toml --out o` in a folder of
    its own: the example's inputs are the packaged comma2k19 sample, found from anywhere.
    It is examples/comma2k19_highway.toml on the packaged copy: measured forward 0.747 m
    RMSE against comma's pose (u-blox fixes 1.551 m), 30 s outage 1.230 m."""
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, ["config", "--example"])
    assert res.exit_code == 0
    (tmp_path / "run.toml").write_text(res.output)
    assert runner.invoke(app, ["run", "--check", "run.toml"]).exit_code == 0
    res = runner.invoke(app, ["run", "run.toml", "--out", "o", "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    assert s["horizontal_rmse_m"] < 1.5
    assert s["outage_horizontal_error_max_rms_m"] < 3.0
    assert (tmp_path / "o" / "report.html").stat().st_size > 0
