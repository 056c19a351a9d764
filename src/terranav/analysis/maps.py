"""Maps of a run: the layers (solution coloured by its horizontal error, reference, GNSS fixes,
outages) for KML / GeoJSON (:mod:`terranav.io.geo`) and the report's interactive Leaflet map.

The report's map is an HTML fragment: Leaflet's script and style sheet load from the unpkg
CDN and the OpenStreetMap tiles from tile.openstreetmap.org in the reader's browser; the
layers' data are embedded in the page as JSON (each layer thinned evenly to at most
:data:`terranav.io.geo.MAX_POINTS` points, coordinates rounded to 1e-7 deg, about 1 cm), so
the report stays one file. Without a connection (Leaflet not loaded) the map's box is
replaced by a one-line note and the report's ENU trajectory figure, always present, is the
map. A local-frame run (``init = "local"``: no absolute position) gets no map.
"""

from __future__ import annotations

import json

import numpy as np

from ..core.types import GnssData, Trajectory
from ..io.geo import MAX_POINTS, MapLayers, decimate
from .compare import ErrorSeries

LEAFLET_VERSION = "1.9.4"
LEAFLET_CSS = f"https://unpkg.com/leaflet@{LEAFLET_VERSION}/dist/leaflet.css"
LEAFLET_JS = f"https://unpkg.com/leaflet@{LEAFLET_VERSION}/dist/leaflet.js"
OSM_TILES = "https://tile.openstreetmap.org/{z}/{x}/{y}.png"

#: colours of the horizontal-error classes (low to high), and their number
ERROR_COLORS = ("#1a9850", "#91cf60", "#d9ef8b", "#fee08b", "#fc8d59", "#d73027")


def error_at_epochs(solution: Trajectory, errors: ErrorSeries) -> np.ndarray:
    """Horizontal error of ``solution`` at its own epochs [m]: ``errors.e_h`` (at the
    reference's epochs) interpolated linearly in time; NaN outside the reference's span."""
    t = np.asarray(solution.t, float)
    if len(errors.t) == 0:
        return np.full(len(t), np.nan)
    e = np.interp(t, errors.t, errors.e_h)
    e[(t < errors.t[0]) | (t > errors.t[-1])] = np.nan
    return e


def map_layers(solution: Trajectory, reference: Trajectory | None = None, gnss: GnssData | None = None,
               outages=(), errors: ErrorSeries | None = None, name: str = "terranav track") -> MapLayers:
    """The :class:`~terranav.io.geo.MapLayers` of a run (errors from :func:`~terranav.analysis.compare.compare`)."""
    err = error_at_epochs(solution, errors) if errors is not None else None
    return MapLayers(solution, reference, gnss, [(float(a), float(b)) for a, b in outages], err, name)


def _latlon(lla, idx) -> list:
    d = np.round(np.degrees(lla[idx, :2]), 7)
    return d.tolist()


def map_data(layers: MapLayers, max_points: int | None = MAX_POINTS) -> dict:
    """The JSON the report's map draws: ``solution`` [[lat, lon, error_m or null], ...],
    ``reference`` / ``gnss`` [[lat, lon], ...], ``outages`` [{"t0", "t1", "path"}, ...] and
    the error classes' upper bounds ``error_bounds_m`` (equal steps up to the 95th
    percentile, the last class open)."""
    sol = layers.solution
    idx = decimate(len(sol), max_points)
    pts = _latlon(sol.lla, idx)
    err = layers.error_h_m[idx] if layers.error_h_m is not None else None
    if err is not None:
        pts = [[a, b, (round(float(e), 3) if np.isfinite(e) else None)] for (a, b), e in zip(pts, err)]
    data = {"max_points": max_points, "solution": pts, "solution_name": layers.name,
            "reference": None, "gnss": None, "outages": [], "error_bounds_m": None}
    if err is not None and np.isfinite(err).any():
        top = float(np.nanpercentile(err, 95)) or float(np.nanmax(err)) or 1.0
        n = len(ERROR_COLORS)
        data["error_bounds_m"] = [round(top * (k + 1) / (n - 1), 3) for k in range(n - 1)]
    if layers.reference is not None:
        data["reference"] = _latlon(layers.reference.lla, decimate(len(layers.reference), max_points))
    if layers.gnss is not None and len(layers.gnss.t):
        data["gnss"] = _latlon(layers.gnss.lla, decimate(len(layers.gnss.t), max_points))
    for a, b, tr in layers.outage_tracks():
        data["outages"].append({"t0_s": a, "t1_s": b, "path": _latlon(tr.lla, decimate(len(tr), max_points))})
    return data


_SCRIPT = """
(function () {
  var box = document.getElementById("tn-map"), note = document.getElementById("tn-map-offline");
  if (typeof L === "undefined") { box.style.display = "none"; note.style.display = "block"; return; }
  var d = JSON.parse(document.getElementById("tn-map-data").textContent);
  var map = L.map(box);
  L.tileLayer("%(tiles)s", {maxZoom: 19,
    attribution: '&copy; <a href="https://www.openstreetmap.org/copyright">OpenStreetMap</a> contributors'}).addTo(map);
  var colors = %(colors)s, over = {}, all = [];
  function cls(e) {
    if (e === null || d.error_bounds_m === null) return -1;
    for (var k = 0; k < d.error_bounds_m.length; k++) if (e <= d.error_bounds_m[k]) return k;
    return colors.length - 1;
  }
  if (d.reference) { over["reference"] = L.polyline(d.reference, {color: "#222", weight: 3, opacity: 0.6}).addTo(map);
                     all = all.concat(d.reference); }
  var sol = L.layerGroup(), run = [], c0 = null;
  function flush(c) { if (run.length > 1) L.polyline(run, {color: c < 0 ? "#2166ac" : colors[c], weight: 3}).addTo(sol); }
  for (var i = 0; i < d.solution.length; i++) {
    var p = d.solution[i], c = cls(p.length > 2 ? p[2] : null);
    if (c !== c0 && run.length) { run.push([p[0], p[1]]); flush(c0); run = []; }
    run.push([p[0], p[1]]); c0 = c;
  }
  flush(c0); sol.addTo(map); all = all.concat(d.solution.map(function (p) { return [p[0], p[1]]; }));
  over["solution" + (d.error_bounds_m ? " (coloured by horizontal error)" : "")] = sol;
  if (d.gnss) { var g = L.layerGroup();
    d.gnss.forEach(function (p) { L.circleMarker(p, {radius: 2, color: "#ff7f00", weight: 1}).addTo(g); });
    over["GNSS fixes"] = g; }
  if (d.outages.length) { var o = L.layerGroup();
    d.outages.forEach(function (q, k) { L.polyline(q.path, {color: "#e7298a", weight: 7, opacity: 0.5})
      .bindTooltip("GNSS outage " + (k + 1) + ": " + (q.t1_s - q.t0_s).toFixed(1) + " s").addTo(o); });
    o.addTo(map); over["GNSS outages"] = o; }
  L.control.layers(null, over, {collapsed: false}).addTo(map);
  if (d.error_bounds_m) {
    var lg = L.control({position: "bottomright"});
    lg.onAdd = function () { var div = L.DomUtil.create("div", "tn-legend"), lo = 0, h = "<b>horizontal error</b><br>";
      for (var k = 0; k < colors.length; k++) { var hi = d.error_bounds_m[k];
        h += '<i style="background:' + colors[k] + '"></i> ' + lo.toFixed(2) + (hi === undefined ? "+ m" : "&ndash;" + hi.toFixed(2) + " m") + "<br>";
        lo = hi; }
      div.innerHTML = h; return div; };
    lg.addTo(map);
  }
  map.fitBounds(L.latLngBounds(all), {padding: [10, 10]});
})();
"""

_STYLE = (".tn-legend{background:#fff;padding:4px 8px;font:12px sans-serif;line-height:16px}"
          ".tn-legend i{display:inline-block;width:14px;height:10px;margin-right:4px}")


def leaflet_html(layers: MapLayers, max_points: int | None = MAX_POINTS) -> str:
    """The report's map section body: Leaflet from its CDN, the layers as embedded JSON
    (:func:`map_data`) and the drawing script; a note shown instead when Leaflet did not load."""
    data = json.dumps(map_data(layers, max_points), allow_nan=False, separators=(",", ":"))
    data = data.replace("</", "<\\/")          # no premature </script> inside the JSON
    script = _SCRIPT % {"tiles": OSM_TILES, "colors": json.dumps(list(ERROR_COLORS))}
    return "\n".join([
        f'<link rel="stylesheet" href="{LEAFLET_CSS}" crossorigin="">',
        f"<style>{_STYLE}</style>",
        '<div id="tn-map" style="height:520px;max-width:1100px"></div>',
        '<p id="tn-map-offline" class="small" style="display:none">The interactive map needs a connection '
        "(Leaflet from unpkg.com, tiles from openstreetmap.org); the trajectory figure below shows the same "
        "tracks on the local east/north plane.</p>",
        f'<script type="application/json" id="tn-map-data">{data}</script>',
        f'<script src="{LEAFLET_JS}" crossorigin=""></script>',
        f"<script>{script}</script>"])
