"""Map layers of a run as KML (time-stamped ``gx:Track``) and GeoJSON (per-point time and error).

The layers (:class:`MapLayers`): the solution (with its horizontal error against the
reference at each epoch when a reference exists, and its own horizontal 1-sigma when the
solution carries position sigmas), the reference, the GNSS fixes and the GNSS outages
(the stretch of the reference -- or of the solution without a reference -- inside each
outage). Every layer is thinned evenly to at most ``max_points`` points (default 20,000)
so a 10-hour drive still opens in Google Earth or a browser.

KML (OGC KML 2.2 with the Google ``gx`` extension): one ``Folder`` per layer
(``reference``, ``solution``, ``gnss``, ``outages``); the solution and the reference are
``gx:Track`` elements, one ``when`` per ``gx:coord`` (Google Earth's time slider plays
them), the solution's errors as ``gx:SimpleArrayData`` of the ``terranav_epoch`` schema;
GNSS fixes are ``Point`` placemarks with a ``TimeStamp``, outages ``LineString``
placemarks with a ``TimeSpan``.

GeoJSON (RFC 7946, coordinates [lon, lat, height]): one ``LineString`` per track layer
whose properties carry ``coordTimes`` (ISO 8601 UTC, the convention of togeojson) and,
for the solution, ``error_h_m``; with ``points=True`` also one ``Point`` per solution epoch
with ``time``, ``time_s``, ``error_h_m``, ``std_h_m`` and the attitude; one ``Point`` per
GNSS fix and one ``LineString`` per outage (``start`` / ``end``).

Times: UNIX (UTC) time bases are written as ISO 8601 UTC. Any other clock (seconds since
the start of a log, GPS seconds of week) has no date: KML's ``when`` then counts those
seconds from 1970-01-01T00:00:00Z (the time slider still plays, the dates mean nothing and
the document's description says so); GeoJSON writes ``time`` as ``null`` and keeps
``time_s``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from xml.sax.saxutils import escape

import numpy as np

from ..core import rotation
from ..core.exceptions import InputError
from ..core.timebase import is_unix_utc, iso8601_utc
from ..core.types import GnssData, Trajectory
from ._common import atomic_open

#: default bound on the points of one layer
MAX_POINTS = 20000

#: KML colours (aabbggrr) of the layers
KML_COLORS = {"reference": "ff00aa00", "solution": "ff0000ff", "gnss": "ffffaa00", "outages": "ff00ffff"}


def decimate(n: int, max_points: int | None) -> np.ndarray:
    """Indices of at most ``max_points`` of ``n`` epochs, evenly spread, first and last kept."""
    if max_points is None or n <= max_points:
        return np.arange(n)
    if max_points < 2:
        raise InputError("max_points must be >= 2", field="max_points")
    return np.unique(np.round(np.linspace(0, n - 1, max_points)).astype(int))


@dataclass
class MapLayers:
    """What a map of a run shows.

    Attributes
    ----------
    solution : Trajectory
    reference : Trajectory or None
    gnss : GnssData or None
        The fixes the filter was given.
    outages : list of (t0_s, t1_s)
        Absolute GNSS outage intervals [s].
    error_h_m : ndarray (N,) or None
        Horizontal error of the solution at its own epochs [m] (NaN outside the reference),
        :func:`terranav.analysis.compare.compare`'s ``e_h`` interpolated to the solution.
    name : str
    """

    solution: Trajectory
    reference: Trajectory | None = None
    gnss: GnssData | None = None
    outages: list = field(default_factory=list)
    error_h_m: np.ndarray | None = None
    name: str = "terranav track"

    def __post_init__(self):
        if self.error_h_m is not None:
            self.error_h_m = np.asarray(self.error_h_m, dtype=float).reshape(-1)
            if len(self.error_h_m) != len(self.solution):
                raise InputError(f"error_h_m has {len(self.error_h_m)} rows, the solution {len(self.solution)}",
                                 self.solution.source, field="error_h_m")

    @property
    def absolute_time(self) -> bool:
        """Whether the solution's seconds are UNIX (UTC) time."""
        return is_unix_utc(self.solution.time_base, self.solution.t)

    def std_h_m(self) -> np.ndarray | None:
        """The solution's own horizontal 1-sigma [m] (``hypot`` of north and east), if present."""
        s = self.solution.std
        if "pos_horizontal" in s:
            return np.asarray(s["pos_horizontal"], float).reshape(-1)
        key = "pos_ned" if "pos_ned" in s else "pos" if "pos" in s else None
        if key is not None:
            a = np.asarray(s[key], float)
            return np.hypot(a[:, 0], a[:, 1])
        return None

    def outage_tracks(self) -> list[tuple[float, float, Trajectory]]:
        """(t0, t1, the stretch of the reference -- or of the solution -- inside it) per outage."""
        base = self.reference if self.reference is not None else self.solution
        out = []
        for a, b in self.outages:
            m = (base.t >= a) & (base.t <= b)
            if m.sum() >= 2:
                out.append((float(a), float(b), base.slice(m)))
        return out


def _check_finite(traj: Trajectory):
    bad = ~np.isfinite(np.column_stack([traj.t, traj.lla])).all(axis=1)
    if bad.any():
        raise InputError("non-finite value cannot be written", traj.source, line=int(np.argmax(bad)) + 1,
                         field="lla" if np.isfinite(traj.t[int(np.argmax(bad))]) else "time")


def _times(t, absolute: bool) -> np.ndarray:
    # without a date the seconds count from 1970-01-01 (module docstring): KML's when needs a dateTime
    return iso8601_utc(np.asarray(t, float), 3)


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


# --------------------------------------------------------------------------------------
# KML
# --------------------------------------------------------------------------------------
def _kml_track(f, name, traj: Trajectory, idx, style, altitude_mode, when, arrays=()):
    lat, lon, h = np.degrees(traj.lla[idx, 0]), np.degrees(traj.lla[idx, 1]), traj.lla[idx, 2]
    f.write(f"<Placemark>\n<name>{escape(name)}</name>\n<styleUrl>#{style}</styleUrl>\n"
            f"<gx:Track>\n<altitudeMode>{altitude_mode}</altitudeMode>\n")
    f.write("".join(f"<when>{w}</when>\n" for w in when))
    f.write("".join(f"<gx:coord>{a:.9f} {b:.9f} {c:.3f}</gx:coord>\n" for a, b, c in zip(lon, lat, h)))
    if arrays:
        f.write('<ExtendedData>\n<SchemaData schemaUrl="#terranav_epoch">\n')
        for key, vals in arrays:
            f.write(f'<gx:SimpleArrayData name="{key}">\n')
            f.write("".join(f"<gx:value>{'' if not np.isfinite(v) else f'{v:.3f}'}</gx:value>\n" for v in vals))
            f.write("</gx:SimpleArrayData>\n")
        f.write("</SchemaData>\n</ExtendedData>\n")
    f.write("</gx:Track>\n</Placemark>\n")


def write_kml(path, layers: MapLayers, *, altitude_mode: str = "clampToGround", max_points: int | None = MAX_POINTS,
              width: float = 3.0) -> None:
    """The layers as KML: one folder each, the tracks as time-stamped ``gx:Track`` (module docstring).

    ``altitude_mode`` defaults to ``clampToGround`` because terranav heights are ellipsoidal
    and KML's "absolute" means above mean sea level. Written atomically.
    """
    if altitude_mode not in ("clampToGround", "relativeToGround", "absolute"):
        raise InputError(f"unknown KML altitude mode {altitude_mode!r}", field="altitude_mode")
    sol = layers.solution
    _check_finite(sol)
    if layers.reference is not None:
        _check_finite(layers.reference)
    absolute = layers.absolute_time
    clock = ("UNIX (UTC) time" if absolute else
             f"no date: '{sol.time_base or 'seconds'}' counted from 1970-01-01T00:00:00Z")
    with atomic_open(path) as f:
        f.write('<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2" '
                'xmlns:gx="http://www.google.com/kml/ext/2.2">\n<Document>\n')
        f.write(f"<name>{escape(layers.name)}</name>\n")
        f.write(f"<description>{escape(str(sol.source))}; t = {sol.t[0]:.3f} .. {sol.t[-1]:.3f} s; times: "
                f"{escape(clock)}; each layer thinned to at most {max_points} points</description>\n")
        for key, col in KML_COLORS.items():
            f.write(f'<Style id="{key}"><IconStyle><color>{col}</color><scale>0.5</scale></IconStyle>'
                    f"<LineStyle><color>{col}</color><width>{width:g}</width></LineStyle></Style>\n")
        f.write('<Schema id="terranav_epoch">\n'
                '<gx:SimpleArrayField name="error_h_m" type="float"><displayName>horizontal error [m]'
                '</displayName></gx:SimpleArrayField>\n'
                '<gx:SimpleArrayField name="std_h_m" type="float"><displayName>horizontal 1 sigma [m]'
                '</displayName></gx:SimpleArrayField>\n</Schema>\n')
        if layers.reference is not None:
            ref = layers.reference
            idx = decimate(len(ref), max_points)
            f.write("<Folder>\n<name>reference</name>\n")
            _kml_track(f, "reference", ref, idx, "reference", altitude_mode, _times(ref.t[idx], absolute))
            f.write("</Folder>\n")
        idx = decimate(len(sol), max_points)
        arrays = []
        if layers.error_h_m is not None:
            arrays.append(("error_h_m", layers.error_h_m[idx]))
        sh = layers.std_h_m()
        if sh is not None:
            arrays.append(("std_h_m", sh[idx]))
        f.write("<Folder>\n<name>solution</name>\n")
        _kml_track(f, layers.name, sol, idx, "solution", altitude_mode, _times(sol.t[idx], absolute), arrays)
        f.write("</Folder>\n")
        if layers.gnss is not None and len(layers.gnss.t):
            g = layers.gnss
            gi = decimate(len(g.t), max_points)
            when = _times(g.t[gi], absolute)
            lat, lon, h = np.degrees(g.lla[gi, 0]), np.degrees(g.lla[gi, 1]), g.lla[gi, 2]
            f.write("<Folder>\n<name>gnss</name>\n")
            f.write("".join(f"<Placemark><styleUrl>#gnss</styleUrl><TimeStamp><when>{w}</when></TimeStamp>"
                            f"<Point><altitudeMode>{altitude_mode}</altitudeMode>"
                            f"<coordinates>{a:.9f},{b:.9f},{c:.3f}</coordinates></Point></Placemark>\n"
                            for w, a, b, c in zip(when, lon, lat, h)))
            f.write("</Folder>\n")
        tracks = layers.outage_tracks()
        if layers.outages:
            f.write("<Folder>\n<name>outages</name>\n")
            for k, (a, b, tr) in enumerate(tracks, 1):
                ti = decimate(len(tr), max_points)
                t01 = _times(np.array([a, b]), absolute)
                f.write(f"<Placemark><name>GNSS outage {k}: {b - a:.1f} s</name><styleUrl>#outages</styleUrl>"
                        f"<TimeSpan><begin>{t01[0]}</begin><end>{t01[1]}</end></TimeSpan>\n"
                        f"<LineString><tessellate>1</tessellate><altitudeMode>{altitude_mode}</altitudeMode>"
                        "<coordinates>\n")
                f.write("".join(f"{np.degrees(tr.lla[i, 1]):.9f},{np.degrees(tr.lla[i, 0]):.9f},"
                                f"{tr.lla[i, 2]:.3f}\n" for i in ti))
                f.write("</coordinates></LineString></Placemark>\n")
            f.write("</Folder>\n")
        f.write("</Document>\n</kml>\n")


# --------------------------------------------------------------------------------------
# GeoJSON
# --------------------------------------------------------------------------------------
def _coords(traj_lla, idx):
    lat, lon, h = np.degrees(traj_lla[idx, 0]), np.degrees(traj_lla[idx, 1]), traj_lla[idx, 2]
    return [[round(float(a), 9), round(float(b), 9), round(float(c), 3)] for a, b, c in zip(lon, lat, h)]


def write_geojson(path, layers: MapLayers, *, max_points: int | None = MAX_POINTS, points: bool = True) -> None:
    """The layers as a GeoJSON FeatureCollection (module docstring). Written atomically."""
    sol = layers.solution
    _check_finite(sol)
    absolute = layers.absolute_time

    def iso(t):
        return [str(s) for s in iso8601_utc(t, 3)] if absolute else [None] * len(t)

    feats = []
    idx = decimate(len(sol), max_points)
    sc = _coords(sol.lla, idx)
    err = layers.error_h_m[idx] if layers.error_h_m is not None else None
    sh = layers.std_h_m()
    sh = sh[idx] if sh is not None else None
    props = {"layer": "solution", "name": layers.name, "source": str(sol.source), "time_base": str(sol.time_base),
             "t_start_s": float(sol.t[0]), "t_end_s": float(sol.t[-1]), "n_points": len(idx),
             "coordTimes": iso(sol.t[idx]), "time_s": [float(x) for x in sol.t[idx]]}
    if err is not None:
        props["error_h_m"] = [_num(x) for x in err]
    feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": sc}, "properties": props})
    if layers.reference is not None:
        ref = layers.reference
        _check_finite(ref)
        ri = decimate(len(ref), max_points)
        feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": _coords(ref.lla, ri)},
                      "properties": {"layer": "reference", "source": str(ref.source), "n_points": len(ri),
                                     "coordTimes": iso(ref.t[ri]), "time_s": [float(x) for x in ref.t[ri]]}})
    if points:
        rpy = np.degrees(sol.rpy[idx])
        times = iso(sol.t[idx])
        for k, i in enumerate(idx):
            feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": sc[k]},
                          "properties": {"layer": "solution_epoch", "time": times[k], "time_s": float(sol.t[i]),
                                         "error_h_m": _num(err[k]) if err is not None else None,
                                         "std_h_m": _num(sh[k]) if sh is not None else None,
                                         "roll_deg": _num(rpy[k, 0]), "pitch_deg": _num(rpy[k, 1]),
                                         "yaw_deg": _num(float(rotation.wrap_deg(rpy[k, 2])))}})
    if layers.gnss is not None and len(layers.gnss.t):
        g = layers.gnss
        gi = decimate(len(g.t), max_points)
        gc, gt = _coords(g.lla, gi), iso(g.t[gi])
        feats += [{"type": "Feature", "geometry": {"type": "Point", "coordinates": gc[k]},
                   "properties": {"layer": "gnss", "time": gt[k], "time_s": float(g.t[i])}}
                  for k, i in enumerate(gi)]
    for k, (a, b, tr) in enumerate(layers.outage_tracks(), 1):
        ti = decimate(len(tr), max_points)
        t01 = iso(np.array([a, b]))
        feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": _coords(tr.lla, ti)},
                      "properties": {"layer": "outage", "name": f"GNSS outage {k}", "start": t01[0], "end": t01[1],
                                     "start_s": a, "end_s": b, "length_s": b - a}})
    doc = {"type": "FeatureCollection", "features": feats}
    with atomic_open(path) as f:
        json.dump(doc, f, allow_nan=False)
        f.write("\n")
