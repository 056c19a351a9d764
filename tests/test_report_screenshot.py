"""The DOM checks of benchmarks/report_screenshot.py (issue #17 acceptance bullet 3) on saved
HTML strings: a page whose map Leaflet drew with every layer passes; an offline page, a
missing layer, a figure that did not decode and a page whose check never ran fail, each with
its own message. (The script itself needs Chromium and Leaflet; it is run by hand and its
numbers are in the report.)"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

SPEC = importlib.util.spec_from_file_location(
    "report_screenshot", Path(__file__).resolve().parents[1] / "benchmarks" / "report_screenshot.py")
shot = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(shot)

DATA = {"solution": [[1.0, 2.0, 0.1], [1.1, 2.1, 0.5]], "reference": [[1.0, 2.0], [1.1, 2.1]],
        "gnss": [[1.0, 2.0], [1.05, 2.05], [1.1, 2.1]], "outages": [{"t0_s": 1, "t1_s": 2, "path": [[1, 2], [1, 2]]}],
        "error_bounds_m": [0.2, 0.4, 0.6, 0.8, 1.0]}
REPORT = ('<html><body><div id="tn-map"></div><p id="tn-map-offline" style="display:none">x</p>'
          '<script type="application/json" id="tn-map-data">{}</script>'
          '<figure><img alt="Trajectory" src="data:image/png;base64,AA"></figure>'
          '<figure><img alt="Position error" src="data:image/png;base64,AA"></figure></body></html>')


def _dom(strokes=("#222", "#1a9850", "#d73027", "#ff7f00", "#ff7f00", "#ff7f00", "#e7298a"), cls="leaflet-container",
         offline="display:none", images=(("Trajectory", 640), ("Position error", 640)), check=True, data=DATA):
    paths = "".join(f'<path class="leaflet-interactive" stroke="{s}" d="M0 0L1 1"></path>' for s in strokes)
    tiles = '<img class="leaflet-tile" src="https://tile.openstreetmap.org/1/1/1.png">'
    figs = "".join(f'<figure><img alt="{a}" src="data:image/png;base64,AA"></figure>' for a, _ in images)
    chk = {"images": [{"alt": a, "complete": True, "w": w, "h": w // 2} for a, w in images], "height": 4000,
           "ticked": ["GNSS fixes"]}
    return ("<html><head></head><body>"
            f'<div id="tn-map" class="{cls}"><div class="leaflet-pane">{tiles}<svg><g>{paths}</g></svg></div>'
            '<div class="leaflet-control-layers"><label><input type="checkbox" checked=""><span>GNSS fixes</span>'
            "</label></div></div>"
            f'<p id="tn-map-offline" style="{offline}">offline</p>'
            f'<script type="application/json" id="tn-map-data">{json.dumps(data)}</script>{figs}'
            + (f'<pre id="tn-shot-check" style="display: none;">{json.dumps(chk)}</pre>' if check else "")
            + "</body></html>")


def test_a_drawn_map_with_every_layer_and_decoded_figures_passes():
    counts, fails = shot.check_dom(_dom(), REPORT)
    assert fails == []
    assert counts["map_initialised"] is True
    assert counts["SVG paths: solution"] == 2 and counts["SVG paths: reference"] == 1
    assert counts["SVG paths: GNSS fixes"] == 3 and counts["SVG paths: GNSS outages"] == 1
    assert counts["figures referenced"] == 2 and counts["figures decoded"] == 2
    assert counts["page height [px]"] == 4000


def test_offline_page_fails():
    counts, fails = shot.check_dom(_dom(strokes=(), cls="", offline="display:block"), REPORT)
    assert counts["map_initialised"] is False
    assert any("not initialised" in f for f in fails) and any("offline note" in f for f in fails)
    assert sum("has data but no SVG path" in f for f in fails) == 4


def test_a_missing_layer_and_a_wrong_marker_count_fail():
    _, fails = shot.check_dom(_dom(strokes=("#222", "#1a9850", "#ff7f00", "#ff7f00", "#ff7f00")), REPORT)
    assert fails == ["map layer 'GNSS outages' has data but no SVG path"]
    _, fails = shot.check_dom(_dom(strokes=("#222", "#1a9850", "#ff7f00", "#e7298a")), REPORT)
    assert fails == ["GNSS fixes: 1 circle markers for 3 fixes"]


def test_undecoded_or_missing_figures_fail():
    _, fails = shot.check_dom(_dom(images=(("Trajectory", 640), ("Position error", 0))), REPORT)
    assert fails == ["figure 'Position error' not decoded (naturalWidth 0)"]
    _, fails = shot.check_dom(_dom(images=(("Trajectory", 640),)), REPORT)
    assert fails == ["1 images in the page, 2 in the report"]
    _, fails = shot.check_dom(_dom(check=False), REPORT)
    assert fails == ["the page's load-event check (#tn-shot-check) did not run"]


def test_no_map_and_no_figures_fail():
    _, fails = shot.check_dom("<html><body><p>nothing</p></body></html>")
    assert "no map container #tn-map in the page" in fails
    assert "the report references no figure" in fails and "no embedded map data (#tn-map-data)" in fails


def test_serving_copy_replaces_the_cdn_and_adds_the_check(tmp_path):
    from terranav.analysis.maps import LEAFLET_CSS, LEAFLET_JS

    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "report.html").write_text(f'<html><head><link href="{LEAFLET_CSS}"></head><body>'
                                     f'<script src="{LEAFLET_JS}"></script></body></html>')
    leaf = tmp_path / "leaf"
    leaf.mkdir()
    (leaf / "leaflet.js").write_text("var L = {};")
    root = shot.serving_copy(rep, leaf, tmp_path / "w")
    html = (root / "report.html").read_text()
    assert "unpkg.com" not in html and "/_leaflet/leaflet.js" in html and "/_leaflet/leaflet.css" in html
    assert 'id = "tn-shot-check"' in html or "tn-shot-check" in html
    assert (root / "_leaflet" / "leaflet.js").read_text() == "var L = {};"
