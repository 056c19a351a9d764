"""Maps of a run (issue #17 point 3): KML gx:Track with one folder per layer, GeoJSON with
per-point time and error, the report's Leaflet map with the layers' data."""

from __future__ import annotations

import dataclasses
import json
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from terranav.analysis import evaluate as ev
from terranav.analysis.maps import error_at_epochs, leaflet_html, map_data, map_layers
from terranav.analysis.report import RunInfo, write_report
from terranav.core.timebase import iso8601_utc
from terranav.io import geo

from test_report import scenario

NS = {"k": "http://www.opengis.net/kml/2.2", "gx": "http://www.google.com/kml/ext/2.2"}


@pytest.fixture(scope="module")
def run():
    ref, sols, g, _, outages = scenario()
    sol = dataclasses.replace(sols["fused"], time_base="UNIX seconds (UTC)")
    e = ev.compare(sol, ref, name="fused")
    return sol, ref, g, outages, e


def _folders(root):
    return {f.find("k:name", NS).text: f for f in root.iter(f"{{{NS['k']}}}Folder")}


def test_kml_is_a_timed_track_per_layer(run, tmp_path):
    sol, ref, g, outages, e = run
    layers = map_layers(sol, ref, g, outages, e, name="fused")
    p = tmp_path / "solution.kml"
    geo.write_kml(p, layers)
    root = ET.parse(p).getroot()
    assert root.tag == f"{{{NS['k']}}}kml"
    folders = _folders(root)
    assert set(folders) == {"reference", "solution", "gnss", "outages"}
    track = folders["solution"].find(".//gx:Track", NS)
    when = [w.text for w in track.findall("k:when", NS)]
    coords = [c.text.split() for c in track.findall("gx:coord", NS)]
    assert len(when) == len(coords) == len(sol)
    assert when[0] == str(iso8601_utc([sol.t[0]], 3)[0]) and when[0].endswith("Z")
    lon, lat, h = map(float, coords[100])
    assert (lat, lon) == pytest.approx(tuple(np.degrees(sol.lla[100, :2])), abs=1e-9)
    err = [float(v.text) for v in track.findall(".//gx:SimpleArrayData[@name='error_h_m']/gx:value", NS)]
    assert np.allclose(err, error_at_epochs(sol, e), atol=1e-3)
    # the scenario's solution equals the reference's epochs: the error is compare's e_h
    assert np.allclose(err, e.e_h, atol=1e-3) and max(err) > 3.0
    ref_track = folders["reference"].find(".//gx:Track", NS)
    assert len(ref_track.findall("k:when", NS)) == len(ref_track.findall("gx:coord", NS)) == len(ref)
    fixes = folders["gnss"].findall(".//k:Placemark", NS)
    assert len(fixes) == len(g.t) and all(f.find("k:TimeStamp/k:when", NS) is not None for f in fixes)
    spans = folders["outages"].findall(".//k:TimeSpan", NS)
    assert [(s.find("k:begin", NS).text, s.find("k:end", NS).text) for s in spans] == \
        [tuple(str(x) for x in iso8601_utc(list(o), 3)) for o in outages]
    # no reference: the solution alone, still timed
    geo.write_kml(p, geo.MapLayers(sol))
    assert set(_folders(ET.parse(p).getroot())) == {"solution"}


def test_kml_and_geojson_layers_are_bounded(run, tmp_path):
    sol, ref, g, outages, e = run
    layers = map_layers(sol, ref, g, outages, e)
    geo.write_kml(tmp_path / "a.kml", layers, max_points=300)
    track = _folders(ET.parse(tmp_path / "a.kml").getroot())["solution"].find(".//gx:Track", NS)
    when = track.findall("k:when", NS)
    assert len(when) == len(track.findall("gx:coord", NS)) == 300
    assert when[-1].text == str(iso8601_utc([sol.t[-1]], 3)[0])          # first and last kept
    geo.write_geojson(tmp_path / "a.geojson", layers, max_points=300)
    doc = json.loads((tmp_path / "a.geojson").read_text())
    assert len([f for f in doc["features"] if f["properties"]["layer"] == "solution_epoch"]) == 300
    d = map_data(layers, max_points=300)
    assert len(d["solution"]) == len(d["reference"]) == 300


def test_geojson_has_lon_lat_order_time_and_error(run, tmp_path):
    sol, ref, g, outages, e = run
    p = tmp_path / "solution.geojson"
    geo.write_geojson(p, map_layers(sol, ref, g, outages, e, name="fused"))
    doc = json.loads(p.read_text())
    assert doc["type"] == "FeatureCollection"
    by = {}
    for f in doc["features"]:
        by.setdefault(f["properties"]["layer"], []).append(f)
    assert set(by) == {"solution", "reference", "solution_epoch", "gnss", "outage"}
    line = by["solution"][0]
    c = np.array(line["geometry"]["coordinates"])
    assert line["geometry"]["type"] == "LineString" and len(c) == len(sol)
    assert np.allclose(c[:, 0], np.degrees(sol.lla[:, 1]), atol=1e-9)     # lon first
    assert np.allclose(c[:, 1], np.degrees(sol.lla[:, 0]), atol=1e-9)
    assert line["properties"]["coordTimes"][0] == str(iso8601_utc([sol.t[0]], 3)[0])
    assert np.allclose(line["properties"]["error_h_m"], e.e_h, atol=1e-3)
    pts = by["solution_epoch"]
    assert len(pts) == len(sol)
    k = 700
    assert pts[k]["properties"]["time"] == str(iso8601_utc([sol.t[k]], 3)[0])
    assert pts[k]["properties"]["time_s"] == pytest.approx(sol.t[k])
    assert pts[k]["properties"]["error_h_m"] == pytest.approx(e.e_h[k], abs=1e-3)
    assert pts[k]["properties"]["std_h_m"] == pytest.approx(np.hypot(*sol.std["pos"][k, :2]), abs=1e-9)
    assert len(by["gnss"]) == len(g.t)
    (o,) = by["outage"]
    assert o["properties"]["length_s"] == pytest.approx(outages[0][1] - outages[0][0])
    # a clock without a date: time null, seconds kept
    rel = dataclasses.replace(sol, time_base="seconds since the start of the log")
    geo.write_geojson(p, geo.MapLayers(rel))
    d2 = json.loads(p.read_text())
    epoch = [f for f in d2["features"] if f["properties"]["layer"] == "solution_epoch"]
    assert epoch[0]["properties"]["time"] is None and epoch[0]["properties"]["time_s"] == pytest.approx(rel.t[0])


def test_report_has_the_interactive_map_with_its_layers(run, tmp_path):
    sol, ref, g, outages, e = run
    info = RunInfo(title="t", reference="OXTS", simulated="GNSS noise")
    write_report(tmp_path / "report.html", info, ref, {"fused": sol}, gnss=g, outages=outages, write_png=False)
    html = (tmp_path / "report.html").read_text()
    assert '<div id="tn-map"' in html and "L.map(" in html
    assert 'alt="Trajectory map"' in html                     # the ENU figure stays (offline fallback)
    m = re.search(r'<script type="application/json" id="tn-map-data">(.*?)</script>', html, re.S)
    d = json.loads(m.group(1))
    assert len(d["solution"]) == len(sol) and len(d["reference"]) == len(ref) and len(d["gnss"]) == len(g.t)
    assert d["solution"][300][:2] == pytest.approx(list(np.degrees(sol.lla[300, :2])), abs=1e-7)
    assert d["solution"][300][2] == pytest.approx(e.e_h[300], abs=1e-3)
    assert len(d["outages"]) == 1 and len(d["error_bounds_m"]) == 5
    # self-contained apart from Leaflet's CDN and the OSM tiles
    urls = set(re.findall(r'(?:src|href)="(https?://[^"]+)"', html))
    loads = urls - {"https://www.openstreetmap.org/copyright"}      # the tiles' attribution link, not a load
    assert loads == {"https://unpkg.com/leaflet@1.9.4/dist/leaflet.css", "https://unpkg.com/leaflet@1.9.4/dist/leaflet.js"}
    assert "https://tile.openstreetmap.org/" in html
    # a local-frame run: no map
    write_report(tmp_path / "local.html", info, ref, {"fused": sol}, gnss=g, outages=outages, write_png=False,
                 geographic=False)
    assert "tn-map" not in (tmp_path / "local.html").read_text()


def test_map_json_cannot_close_the_script(run):
    sol, *_ = run
    html = leaflet_html(geo.MapLayers(sol, name="</script><script>alert(1)</script>"))
    body = html.split('id="tn-map-data">', 1)[1].split("</script>", 1)[0]
    assert json.loads(body)["solution_name"].startswith("</script>")
