"""terranav run with [output] formats = ["kml", "geojson"] (issue #17 point 3): the files hold
every solution row with its time and error, the GNSS fixes the run used and its outage; the
report has the map; a local-frame configuration cannot ask for them."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from typer.testing import CliRunner

from terranav.cli.main import app
from terranav.config import load_config
from terranav.core.exceptions import ConfigError

NS = {"k": "http://www.opengis.net/kml/2.2", "gx": "http://www.google.com/kml/ext/2.2"}


def test_run_writes_the_map_files_and_the_report_map(tmp_path):
    runner = CliRunner()
    sim = tmp_path / "sim"
    assert runner.invoke(app, ["simulate", "--out", str(sim), "--duration", "90", "-q"]).exit_code == 0
    cfg = sim / "config.toml"
    cfg.write_text(cfg.read_text() + '\n[outages]\nintervals = [[40.0, 60.0]]\n\n[output]\n'
                   'formats = ["csv", "kml", "geojson"]\n')
    res = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path / "out"), "-q"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "out"
    sol = np.genfromtxt(out / "solution.csv", delimiter=",", names=True)
    m = json.loads((out / "metrics.json").read_text())
    root = ET.parse(out / "solution.kml").getroot()
    folders = {f.find("k:name", NS).text: f for f in root.iter(f"{{{NS['k']}}}Folder")}
    assert set(folders) == {"reference", "solution", "gnss", "outages"}
    track = folders["solution"].find(".//gx:Track", NS)
    assert len(track.findall("k:when", NS)) == len(track.findall("gx:coord", NS)) == len(sol) > 8000
    err = [float(v.text) for v in track.findall(".//gx:SimpleArrayData[@name='error_h_m']/gx:value", NS)]
    # the error layer is the run's own horizontal error: its RMS is metrics.json's
    assert np.sqrt(np.mean(np.square(err))) == pytest.approx(m["horizontal_rmse_m"], rel=0.02)
    assert len(folders["gnss"].findall("k:Placemark", NS)) == m["gnss_fixes_used"]
    assert len(folders["outages"].findall("k:Placemark", NS)) == 1
    doc = json.loads((out / "solution.geojson").read_text())
    line = next(f for f in doc["features"] if f["properties"]["layer"] == "solution")
    c = np.array(line["geometry"]["coordinates"])
    np.testing.assert_allclose(c[:, 0], sol["lon_deg"], atol=1e-8)
    np.testing.assert_allclose(c[:, 1], sol["lat_deg"], atol=1e-8)
    assert len([f for f in doc["features"] if f["properties"]["layer"] == "gnss"]) == m["gnss_fixes_used"]
    html = (out / "report.html").read_text()
    assert '<div id="tn-map"' in html and 'id="tn-map-data"' in html


def test_local_frame_refuses_map_formats(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[run]\nmode = "ins"\ninit = "local"\n[inputs.imu]\nformat = "kfgins"\npath = "imu.txt"\n'
                 '[imu]\npreset = "mems"\n[output]\nformats = ["csv", "kml"]\n')
    with pytest.raises(ConfigError, match="'kml' needs absolute positions"):
        load_config(p)
