"""NMEA 0183 GNSS receiver logs (GGA or GNS, RMC, VTG, GST, GSA; ZDA for the date) -> GnssData.

Sentences are split and typed with :mod:`pynmea2`; the checksum of every sentence is
verified here first (XOR of the characters between ``$`` and ``*``, two upper-case hex
digits; NMEA 0183 v4.10 section 5.3.1), and every field the reader uses is converted and
range-checked here so that a bad value raises :class:`~terranav.core.exceptions.InputError`
naming the file, the 1-based line and the field (``"GGA.altitude"``).

Epochs
------
A receiver writes one burst of sentences per fix. Sentences with a UTC time (GGA, GNS,
RMC, GST, ZDA) belong to the epoch of that time; sentences without one (VTG, GSA) belong to
the epoch of the closest preceding time-stamped sentence (the order of u-blox, SiRF and
NovAtel bursts: the time-stamped RMC/GGA come first). A sentence without a time before
any time-stamped sentence is counted as ``orphan`` and not used. An epoch needs a GGA
(position and height) or, failing that, a GNS (the multi-constellation fix many receivers
write instead: the same position, height and HDOP; its mode indicator, one letter per
constellation, is mapped to the GGA quality of the best letter: R RTK fixed 4, F RTK float
5, P precise 3, D differential 2, A autonomous 1, E estimated 6, M manual 7, S simulator 8,
N none 0; counted as ``position_from_gns``). With both, the GGA is used. Epochs without either (e.g. RMC only) are counted
(``no_gga``) and dropped, as are fixes of quality 0 / 6 (estimated) / 7 (manual) /
8 (simulator) (``no_fix``, configurable with ``accept_quality``) and RMC status ``V``
(``rmc_void``).

Time
----
GGA gives the UTC time of day only. The date comes from RMC (``ddmmyy``) or ZDA; the
day count is unwrapped at midnight (a time-of-day step back of more than 12 h is the next
day), so one date anywhere in the log dates every epoch, and ``t`` is UNIX seconds (UTC;
NMEA time is UTC, so no leap-second correction is needed). Without any date in the file
and without ``date=...``, ``t`` is UTC seconds since 00:00 of the first day (time base
says so). Time going backwards, or two different positions for the same time, raise
InputError; an exact repeat of a sentence within an epoch is dropped and counted
(``duplicate_sentence``).

Uncertainty
-----------
``std_ned`` is GST's standard deviations of the latitude, longitude and altitude errors
when an epoch has a GST with those fields; otherwise it is modelled from the DOPs with a
user equivalent range error (UERE): ``sigma_N = sigma_E = UERE * HDOP / sqrt(2)`` (HDOP
scales the horizontal DRMS, split equally over the two axes) and
``sigma_D = UERE * VDOP`` (VDOP from GSA) or ``UERE * HDOP * vdop_per_hdop`` without GSA
(Misra & Enge, *Global Positioning System*, 2nd ed., section 6.1.3). ``uere_m`` may be a
number or a mapping fix quality -> UERE (e.g. ``{1: 4.0, 2: 1.5, 4: 0.03, 5: 0.3}``):
one UERE for all qualities is a poor model for RTK fixes and the report says so when
RTK fixes were given HDOP-based sigmas. ``NmeaResult.std_source`` tells per epoch which
model was used.

Velocity
--------
Speed over ground (RMC knots, else VTG km/h / knots) and course over ground (true, deg)
give ``v_N = s cos(c)``, ``v_E = s sin(c)``. NMEA has no vertical velocity: ``v_D`` is
0 with ``vel_std[:, 2] = vel_sigma_down`` (default 0.5 m/s, a land-vehicle bound); the
horizontal ``vel_std`` is ``vel_sigma`` (default 0.2 m/s per axis; NMEA gives no speed
accuracy). Speed 0 without a course is a valid zero velocity. ``GnssData.vel_n`` is set
only when every returned epoch has a velocity (the filter cannot use partial rows);
otherwise it is None, the report says how many epochs lacked one, and
``NmeaResult.vel_n``/``vel_valid`` keep the per-epoch values.

Geodesy
-------
``lla[:, 2]`` is the ellipsoidal height ``GGA altitude (MSL) + geoidal separation``. When
the separation field is empty the height is the MSL altitude and the report notes it.
Latitude and longitude are WGS-84 as given (the datum of a receiver's output; DTM
sentences are not applied).
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import pynmea2

from ..core.exceptions import InputError
from ..core.types import GnssData
from ._common import ReadReport, excerpt, read_text, report_gaps
from ..core.units import KMH, KNOT  # noqa: F401  (1 km/h and 1 knot in m/s)

USED_TYPES = ("GGA", "GNS", "RMC", "VTG", "GST", "GSA", "ZDA")
TIMED_TYPES = ("GGA", "GNS", "RMC", "GST", "ZDA")
#: GNS mode letter -> GGA fix quality, best first (NMEA 0183 v4.10, GNS field 6)
GNS_MODE_QUALITY = {"R": 4, "F": 5, "P": 3, "D": 2, "A": 1, "E": 6, "M": 7, "S": 8, "N": 0}
DEFAULT_ACCEPT_QUALITY = (1, 2, 3, 4, 5, 9)   #: GPS, DGPS, PPS, RTK fixed, RTK float, WAAS/SBAS
_EPOCH_ORD = _dt.date(1970, 1, 1).toordinal()
#: longest line accepted (NMEA 0183 sentences are at most 82 characters; proprietary ones longer)
MAX_SENTENCE_BYTES = 4096


def checksum(body: str) -> int:
    """NMEA checksum: XOR of the characters of ``body`` (between ``$`` and ``*``), as pynmea2
    computes it (:meth:`pynmea2.NMEASentence.checksum`)."""
    return int(pynmea2.NMEASentence.checksum(body))


def make_sentence(body: str) -> str:
    """``"GPGGA,..."`` -> ``"$GPGGA,...*hh"`` with the checksum appended."""
    return f"${body}*{checksum(body):02X}"


@dataclass
class NmeaResult:
    """What :func:`read_nmea` returns.

    ``gnss`` (GnssData, antenna positions, UNIX or seconds-of-day time); ``report``;
    per returned epoch: ``fix_quality`` (GGA quality indicator), ``num_sats`` (GGA
    satellites in use), ``hdop`` (GGA), ``pdop``/``vdop`` (GSA, NaN without),
    ``fix_type`` (GSA 1/2/3, 0 without), ``std_source`` ("gst" or "dop"), ``vel_n``
    (N, 3, NaN where unknown) and ``vel_valid``, ``line`` (file line of the epoch's GGA),
    ``talker`` (GGA talker id, e.g. "GP", "GN").
    """

    gnss: GnssData
    report: ReadReport
    fix_quality: np.ndarray
    num_sats: np.ndarray
    hdop: np.ndarray
    pdop: np.ndarray
    vdop: np.ndarray
    fix_type: np.ndarray
    std_source: np.ndarray
    vel_n: np.ndarray
    vel_valid: np.ndarray
    line: np.ndarray
    talker: np.ndarray
    meta: dict = field(default_factory=dict)


class _Epoch:
    __slots__ = ("tod", "line", "gga", "gns", "rmc", "vtg", "gst", "gsa", "date", "sentences")

    def __init__(self, tod, line):
        self.tod = tod
        self.line = line
        self.gga = self.gns = self.rmc = self.vtg = self.gst = self.gsa = None
        self.date = None
        self.sentences = set()


class _Sentence:
    """One checked sentence: pynmea2 message plus the location for error messages."""

    __slots__ = ("msg", "type", "line", "src", "names")

    def __init__(self, msg, typ, line, src):
        self.msg = msg
        self.type = typ
        self.line = line
        self.src = src
        self.names = [f[1] for f in msg.fields]

    def raw(self, name: str) -> str:
        i = self.names.index(name)
        return self.msg.data[i].strip() if i < len(self.msg.data) else ""

    def err(self, message: str, name: str | None) -> InputError:
        return InputError(message, self.src, line=self.line, field=f"{self.type}.{name}" if name else self.type)

    def num(self, name: str, lo: float = -math.inf, hi: float = math.inf, required: bool = True,
            integer: bool = False):
        s = self.raw(name)
        if s == "":
            if required:
                raise self.err("empty field", name)
            return None
        try:
            v = int(s) if integer else float(s)
        except ValueError:
            raise self.err(f"not a{'n integer' if integer else ' number'}: {excerpt(s)}", name) from None
        if not math.isfinite(v):
            raise self.err(f"non-finite value {excerpt(s)}", name)
        if not lo <= v <= hi:
            raise self.err(f"value {s} outside [{lo:g}, {hi:g}]", name)
        return v

    def tod(self, name: str = "timestamp") -> float:
        """UTC time of day ``hhmmss[.sss]`` -> seconds."""
        s = self.raw(name)
        if len(s) < 6 or not s[:6].isdigit() or (len(s) > 6 and (s[6] != "." or not s[7:].isdigit())):
            raise self.err(f"not a UTC time hhmmss.ss: {excerpt(s)}", name)
        hh, mm, ss = int(s[0:2]), int(s[2:4]), float(s[4:])
        if hh > 23 or mm > 59 or ss >= 61.0:
            raise self.err(f"clock field out of range in {excerpt(s)}", name)
        return hh * 3600.0 + mm * 60.0 + ss

    def angle(self, name: str, dir_name: str, deg_digits: int, hemis: str):
        """``ddmm.mmmm`` (``dddmm.mmmm`` for longitude) + hemisphere -> signed degrees, or
        None when both fields are empty (no fix)."""
        s, d = self.raw(name), self.raw(dir_name)
        if s == "" and d == "":
            return None
        if s == "":
            raise self.err("empty field", name)
        head = s.split(".")[0]
        if not (s.replace(".", "", 1).isdigit() and len(head) in (deg_digits + 2, deg_digits + 1, deg_digits)
                and len(head) >= 3):
            raise self.err(f"not a {'d' * deg_digits}mm.mmmm angle: {excerpt(s)}", name)
        deg = int(head[:-2])
        minutes = float(s[len(head) - 2:])
        lim = 90 if deg_digits == 2 else 180
        if minutes >= 60.0 or deg + minutes / 60.0 > lim:
            raise self.err(f"angle out of range: {excerpt(s)}", name)
        if d not in hemis:
            raise self.err(f"hemisphere must be {' or '.join(hemis)}, got {excerpt(d)}", dir_name)
        v = deg + minutes / 60.0
        return -v if d == hemis[1] else v

    def date(self, name: str = "datestamp"):
        s = self.raw(name)
        if s == "":
            return None
        if len(s) != 6 or not s.isdigit():
            raise self.err(f"not a date ddmmyy: {excerpt(s)}", name)
        dd, mo, yy = int(s[0:2]), int(s[2:4]), int(s[4:6])
        year = 2000 + yy if yy < 80 else 1900 + yy          # NMEA two-digit year; GPS era from 1980
        try:
            return _dt.date(year, mo, dd)
        except ValueError:
            raise self.err(f"invalid date {excerpt(s)}", name) from None


def _split(line: str, line_no: int, src: str, require_checksum: bool):
    """Verify framing and checksum; returns the pynmea2 message, or None for a sentence of a
    type pynmea2 does not know (the caller counts it)."""
    s = line.strip()
    if not s.startswith("$"):
        raise InputError(f"not an NMEA sentence (must start with '$', starts with {excerpt(s[:1])})", src, line=line_no)
    star = s.rfind("*")
    if star < 0:
        if require_checksum:
            raise InputError("checksum missing ('*hh' at the end of the sentence)", src, line=line_no,
                             field="checksum")
        body = s[1:]
    else:
        body, given = s[1:star], s[star + 1:]
        if len(given) != 2 or any(c not in "0123456789ABCDEFabcdef" for c in given):
            raise InputError(f"malformed checksum {excerpt(given)} (expected two hex digits)", src, line=line_no,
                             field="checksum")
        want = checksum(body)
        if int(given, 16) != want:
            raise InputError(f"checksum mismatch: sentence says {given.upper()}, computed {want:02X} "
                             "(corrupted or truncated sentence)", src, line=line_no, field="checksum")
    if "," not in body or len(body.split(",", 1)[0]) < 4:
        raise InputError(f"malformed sentence: no address field in {excerpt(s, 40)}", src, line=line_no,
                         field="address")
    try:
        return pynmea2.parse("$" + body + (f"*{checksum(body):02X}"))
    except pynmea2.SentenceTypeError:
        return None
    except (pynmea2.ParseError, ValueError, IndexError, AttributeError, TypeError) as e:
        raise InputError(f"malformed NMEA sentence ({excerpt(e.args[0] if e.args else e)})", src,
                         line=line_no) from None


def _date_unix_day(d: _dt.date) -> int:
    return d.toordinal() - _EPOCH_ORD


def read_nmea(path, *, uere_m: float | Mapping[int, float] = 3.0, vdop_per_hdop: float = 1.6,
              vel_sigma: float = 0.2, vel_sigma_down: float = 0.5, date=None,
              accept_quality=DEFAULT_ACCEPT_QUALITY, on_error: str = "raise", require_checksum: bool = True,
              gap_factor: float = 1.5, text=None) -> NmeaResult:
    """Read an NMEA 0183 log into GNSS fixes (module docstring: epochs, time, sigmas).

    Parameters
    ----------
    path : file name (also the name used in messages when ``text`` is given).
    uere_m : user equivalent range error [m] for DOP-based sigmas; a number or a mapping
        GGA fix quality -> UERE.
    vdop_per_hdop : VDOP/HDOP ratio used when an epoch has no GSA.
    vel_sigma, vel_sigma_down : 1-sigma of the horizontal velocity components and of the
        (unmeasured, set to 0) down velocity [m/s].
    date : ``datetime.date`` or ``"YYYY-MM-DD"`` of the first epoch, used when the log has no
        RMC/ZDA date (a date in the file takes precedence; a conflicting one is an error).
    accept_quality : GGA fix qualities kept (others are counted as ``no_fix`` and dropped).
    on_error : ``"raise"`` (default): the first malformed sentence (framing, checksum,
        field) raises InputError; ``"skip"``: it is dropped, counted (``bad_sentence``) and
        listed with its line in the report.
    require_checksum : sentences without ``*hh`` are malformed (NMEA 0183 makes the
        checksum mandatory for all these sentence types).

    Raises
    ------
    InputError
        Naming the file, the line and the field (``"GGA.lat"``, ``"checksum"``, ``"time"``).
    """
    if on_error not in ("raise", "skip"):
        raise InputError(f"on_error must be 'raise' or 'skip', got {on_error!r}", field="on_error")
    if isinstance(uere_m, Mapping):
        uere_map = {int(k): float(v) for k, v in uere_m.items()}
        if not all(v > 0 and math.isfinite(v) for v in uere_map.values()):
            raise InputError("UERE values must be positive", field="uere_m")
    else:
        if not (float(uere_m) > 0 and math.isfinite(float(uere_m))):
            raise InputError(f"UERE must be positive, got {uere_m!r}", field="uere_m")
        uere_map = None
    for nm, v in (("vdop_per_hdop", vdop_per_hdop), ("vel_sigma", vel_sigma), ("vel_sigma_down", vel_sigma_down)):
        if not (float(v) > 0 and math.isfinite(float(v))):
            raise InputError(f"{nm} must be positive, got {v!r}", field=nm)
    if isinstance(date, str):
        try:
            date = _dt.date.fromisoformat(date)
        except ValueError:
            raise InputError(f"date must be YYYY-MM-DD, got {date!r}", field="date") from None
    accept_quality = set(int(q) for q in accept_quality)

    txt, src = read_text(path, text, max_line=MAX_SENTENCE_BYTES)
    lines = txt.splitlines()
    report = ReadReport(source=src)
    epochs: list[_Epoch] = []
    cur: _Epoch | None = None
    n_sent = 0
    n_bad_listed = 0

    def reject(e: InputError):
        nonlocal n_bad_listed
        if on_error == "raise":
            raise e
        report.counts["bad_sentence"] += 1
        if n_bad_listed < 20:
            report.issues.append(f"bad_sentence: {e}; dropped")
        n_bad_listed += 1

    for i, raw in enumerate(lines):
        line_no = i + 1
        if not raw.strip():
            continue
        n_sent += 1
        try:
            msg = _split(raw, line_no, src, require_checksum)
        except InputError as e:
            reject(e)
            continue
        if msg is None or not isinstance(msg, pynmea2.TalkerSentence) or msg.sentence_type not in USED_TYPES:
            typ = raw.strip()[1:].split(",", 1)[0]
            report.counts[f"ignored_{typ[2:] if len(typ) == 5 else typ}"] += 1
            continue
        snt = _Sentence(msg, msg.sentence_type, line_no, src)
        key = raw.strip()
        try:
            if snt.type in TIMED_TYPES:
                tod = snt.tod()
                if cur is None or tod != cur.tod:
                    if cur is not None and tod < cur.tod and cur.tod - tod < 43200.0:
                        raise InputError(f"time goes backwards: {cur.tod:.3f} s of day (line {cur.line}) then "
                                         f"{tod:.3f}", src, line=line_no, field=f"{snt.type}.timestamp")
                    cur = _Epoch(tod, line_no)
                    epochs.append(cur)
            if cur is None:
                report.counts["orphan"] += 1
                report.issues.append(f"orphan: line {line_no}: {snt.type} before the first time-stamped "
                                     "sentence; not used")
                continue
            if key in cur.sentences:
                report.add("duplicate_sentence", f"line {line_no}: repeat of an identical {snt.type} sentence "
                                                 "of the same epoch; dropped")
                continue
            cur.sentences.add(key)
            _parse_into(cur, snt)
        except InputError as e:
            reject(e)
            continue
    report.n_read = len(epochs)
    if n_sent == 0:
        raise InputError("empty file: no NMEA sentences", src, line=1)
    if not epochs:
        raise InputError("no time-stamped sentence (GGA/RMC/GST/ZDA) in the file", src, line=1)

    # --- day unwrapping and dates ------------------------------------------------------
    tod = np.array([e.tod for e in epochs])
    day = np.zeros(len(epochs), dtype=np.int64)
    d = np.diff(tod)
    day[1:] = np.cumsum(d < -43200.0)
    base = None            # UNIX day number of day index 0
    base_line = None
    for k, e in enumerate(epochs):
        if e.date is None:
            continue
        b = _date_unix_day(e.date) - int(day[k])
        if base is None:
            base, base_line = b, e.line
        elif b != base:
            raise InputError(f"date {e.date.isoformat()} does not continue the date of line {base_line} "
                             "(dates must advance only at midnight)", src, line=e.line, field="date")
    if base is None and date is not None:
        base = _date_unix_day(date)
        time_base = f"UNIX seconds (UTC); date {date.isoformat()} given by the caller (no RMC/ZDA date in the file)"
    elif base is not None:
        if date is not None and _date_unix_day(date) != base:
            raise InputError(f"date={date.isoformat()} conflicts with the file's date "
                             f"{_dt.date.fromordinal(base + _EPOCH_ORD).isoformat()}", src, line=base_line,
                             field="date")
        time_base = "UNIX seconds (UTC; date from RMC/ZDA)"
    else:
        time_base = "UTC seconds since 00:00 of the first day (no date in the file: no RMC/ZDA, none given)"
    t_all = day * 86400.0 + tod + (base * 86400.0 if base is not None else 0.0)

    # --- per-epoch validity ---------------------------------------------------------------
    keep = []
    n_no_gga = n_no_fix = n_void = 0
    for k, e in enumerate(epochs):
        if e.gga is None and e.gns is not None:
            e.gga = e.gns
            report.counts["position_from_gns"] += 1
        if e.gga is None:
            n_no_gga += 1
            if n_no_gga <= 20:
                report.issues.append(f"no_gga: epoch at line {e.line} (t of day {e.tod:.3f} s) has no GGA "
                                     "or GNS (no height); dropped")
            continue
        q = e.gga["quality"]
        if q not in accept_quality or e.gga["lat"] is None:
            n_no_fix += 1
            if n_no_fix <= 20:
                report.issues.append(f"no_fix: line {e.gga['line']}: {e.gga['type']} fix quality {q}"
                                     + (" without position" if e.gga["lat"] is None else "") + "; dropped")
            continue
        if e.rmc is not None and e.rmc["status"] == "V":
            n_void += 1
            if n_void <= 20:
                report.issues.append(f"rmc_void: line {e.rmc['line']}: RMC status V (void) for this epoch; dropped")
            continue
        keep.append(k)
    for name, n in (("no_gga", n_no_gga), ("no_fix", n_no_fix), ("rmc_void", n_void)):
        if n:
            report.counts[name] += n
            if n > 20:
                report.issues.append(f"{name}: ... and {n - 20} more")
    if not keep:
        raise InputError(f"no usable fix: {len(epochs)} epochs, none with a valid GGA fix "
                         f"(no GGA {n_no_gga}, no fix {n_no_fix}, void {n_void})", src, line=epochs[0].line,
                         field="GGA")
    ep = [epochs[k] for k in keep]
    t = t_all[keep]
    n = len(ep)
    line_arr = np.array([e.gga["line"] for e in ep], dtype=np.int64)
    dt = np.diff(t)
    if np.any(dt <= 0):
        j = int(np.argmax(dt <= 0)) + 1
        raise InputError(f"time not increasing: {t[j - 1]:.3f} then {t[j]:.3f}", src, line=int(line_arr[j]),
                         field="GGA.timestamp")

    lat = np.array([e.gga["lat"] for e in ep])
    lon = np.array([e.gga["lon"] for e in ep])
    alt = np.array([e.gga["alt"] for e in ep])
    sep = np.array([np.nan if e.gga["sep"] is None else e.gga["sep"] for e in ep])
    no_sep = np.isnan(sep)
    h = alt + np.where(no_sep, 0.0, sep)
    if no_sep.any():
        report.note(f"{int(no_sep.sum())} of {n} epochs have no geoidal separation: their height is the MSL "
                    "altitude, not the ellipsoidal height")
    quality = np.array([e.gga["quality"] for e in ep], dtype=np.int64)
    nsat = np.array([-1 if e.gga["nsat"] is None else e.gga["nsat"] for e in ep], dtype=np.int64)
    hdop = np.array([np.nan if e.gga["hdop"] is None else e.gga["hdop"] for e in ep])
    pdop = np.array([np.nan if e.gsa is None or e.gsa["pdop"] is None else e.gsa["pdop"] for e in ep])
    vdop = np.array([np.nan if e.gsa is None or e.gsa["vdop"] is None else e.gsa["vdop"] for e in ep])
    fix_type = np.array([0 if e.gsa is None or e.gsa["fix_type"] is None else e.gsa["fix_type"] for e in ep],
                        dtype=np.int64)
    talker = np.array([e.gga["talker"] for e in ep])

    # --- sigmas -------------------------------------------------------------------------
    std = np.full((n, 3), np.nan)
    source = np.empty(n, dtype=object)
    n_rtk_dop = 0
    for k, e in enumerate(ep):
        g = e.gst
        if g is not None and None not in (g["lat"], g["lon"], g["alt"]) and min(g["lat"], g["lon"], g["alt"]) > 0:
            std[k] = (g["lat"], g["lon"], g["alt"])
            source[k] = "gst"
            continue
        if np.isnan(hdop[k]) or hdop[k] <= 0:
            raise InputError("no GST sigmas and no HDOP for this fix: its uncertainty is unknown", src,
                             line=int(line_arr[k]), field="GGA.horizontal_dil")
        if uere_map is not None:
            if int(quality[k]) not in uere_map:
                raise InputError(f"uere_m has no value for fix quality {int(quality[k])}", src,
                                 line=int(line_arr[k]), field="GGA.gps_qual")
            u = uere_map[int(quality[k])]
        else:
            u = float(uere_m)
            if quality[k] in (4, 5):
                n_rtk_dop += 1
        sh = u * hdop[k] / math.sqrt(2.0)
        sv = u * (vdop[k] if np.isfinite(vdop[k]) and vdop[k] > 0 else hdop[k] * vdop_per_hdop)
        std[k] = (sh, sh, sv)
        source[k] = "dop"
    n_gst = int(np.sum(source == "gst"))
    report.note(f"std_ned: GST at {n_gst} of {n} epochs; DOP model (UERE "
                f"{uere_map if uere_map is not None else float(uere_m)} m, sigma_N = sigma_E = UERE*HDOP/sqrt(2), "
                f"sigma_D = UERE*VDOP or UERE*HDOP*{vdop_per_hdop:g}) at {n - n_gst}")
    if n_rtk_dop:
        report.add("rtk_dop_sigma", f"{n_rtk_dop} RTK fixes (quality 4/5) got DOP-based sigmas with one UERE for "
                                    "all qualities: likely far too pessimistic; give uere_m per quality")

    # --- velocity -----------------------------------------------------------------------
    vel = np.full((n, 3), np.nan)
    for k, e in enumerate(ep):
        sog = cog = None
        if e.rmc is not None and e.rmc["sog"] is not None:
            sog, cog = e.rmc["sog"], e.rmc["cog"]
        elif e.vtg is not None and e.vtg["sog"] is not None:
            sog, cog = e.vtg["sog"], e.vtg["cog"]
        if sog is None:
            continue
        if cog is None:
            if sog == 0.0:
                vel[k] = (0.0, 0.0, 0.0)
            continue
        c = math.radians(cog)
        vel[k] = (sog * math.cos(c), sog * math.sin(c), 0.0)
    vel_valid = np.isfinite(vel).all(axis=1)
    if vel_valid.all():
        vel_n = vel.copy()
        vel_std = np.tile([vel_sigma, vel_sigma, vel_sigma_down], (n, 1)).astype(float)
        report.note(f"velocity from speed and course over ground (RMC/VTG); v_D = 0 (not in NMEA) with sigma "
                    f"{vel_sigma_down:g} m/s, horizontal sigma {vel_sigma:g} m/s (assumed: NMEA gives no accuracy)")
    else:
        vel_n = vel_std = None
        if vel_valid.any():
            report.add("velocity_missing", f"{int((~vel_valid).sum())} of {n} epochs have no speed/course: "
                                           "GnssData.vel_n not set (per-epoch values in NmeaResult.vel_n)",
                       n=int((~vel_valid).sum()))
        else:
            report.note("no RMC/VTG velocity in the file")
    report.n_returned = n
    report_gaps(t, report, factor=gap_factor, line_of=lambda j: int(line_arr[j]))
    report.note(f"time base: {time_base}")
    report.note(f"{n_sent} sentences, {len(epochs)} epochs, {n} fixes returned")
    lla = np.column_stack([np.radians(lat), np.radians(lon), h])
    gnss = GnssData(t, lla, std, vel_n, vel_std, source=src, time_base=time_base)
    return NmeaResult(gnss, report, quality, nsat, hdop, pdop, vdop, fix_type, source.astype(str), vel,
                      vel_valid, line_arr, talker, {"n_sentences": n_sent, "n_epochs": len(epochs)})


def _parse_into(ep: _Epoch, s: _Sentence) -> None:
    """Convert and check the fields of one sentence and store them in its epoch."""
    typ = s.type
    if typ == "GGA":
        if ep.gga is not None:
            raise s.err(f"second, different GGA for the same time (first at line {ep.gga['line']})", "timestamp")
        lat = s.angle("lat", "lat_dir", 2, "NS")
        lon = s.angle("lon", "lon_dir", 3, "EW")
        if (lat is None) != (lon is None):
            raise s.err("latitude and longitude must both be given or both be empty", "lon" if lon is None else "lat")
        quality = s.num("gps_qual", 0, 9, integer=True)
        nsat = s.num("num_sats", 0, 999, required=False, integer=True)
        hdop = s.num("horizontal_dil", 0.0, 99.99, required=False)
        alt = sep = None
        if lat is not None:
            alt = s.num("altitude", -1000.0, 20000.0, required=quality != 0)
            unit = s.raw("altitude_units")
            if alt is not None and unit != "M":
                raise s.err(f"altitude unit must be 'M' (metres), got {excerpt(unit)}", "altitude_units")
            sep = s.num("geo_sep", -200.0, 200.0, required=False)
            if sep is not None and s.raw("geo_sep_units") != "M":
                raise s.err(f"geoidal separation unit must be 'M', got {excerpt(s.raw('geo_sep_units'))}",
                            "geo_sep_units")
            if alt is None:
                lat = lon = None
        ep.gga = {"lat": lat, "lon": lon, "alt": alt, "sep": sep, "quality": quality, "nsat": nsat, "hdop": hdop,
                  "line": s.line, "talker": s.msg.talker, "type": "GGA"}
    elif typ == "GNS":
        if ep.gns is not None:
            raise s.err(f"second, different GNS for the same time (first at line {ep.gns['line']})", "timestamp")
        mode = s.raw("mode_indicator").upper()
        if not mode or any(c not in GNS_MODE_QUALITY for c in mode):
            raise s.err(f"mode indicator must be letters of {''.join(GNS_MODE_QUALITY)}, got {excerpt(mode)}",
                        "mode_indicator")
        quality = next(q for c, q in GNS_MODE_QUALITY.items() if c in mode)
        lat = s.angle("lat", "lat_dir", 2, "NS")
        lon = s.angle("lon", "lon_dir", 3, "EW")
        if (lat is None) != (lon is None):
            raise s.err("latitude and longitude must both be given or both be empty", "lon" if lon is None else "lat")
        nsat = s.num("num_sats", 0, 999, required=False, integer=True)
        hdop = s.num("hdop", 0.0, 99.99, required=False)
        alt = sep = None
        if lat is not None:
            alt = s.num("altitude", -1000.0, 20000.0, required=quality != 0)   # MSL, metres (no unit field)
            sep = s.num("geo_sep", -200.0, 200.0, required=False)
            if alt is None:
                lat = lon = None
        ep.gns = {"lat": lat, "lon": lon, "alt": alt, "sep": sep, "quality": quality, "nsat": nsat, "hdop": hdop,
                  "line": s.line, "talker": s.msg.talker, "type": "GNS"}
    elif typ == "RMC":
        status = s.raw("status")
        if status not in ("A", "V"):
            raise s.err(f"status must be A or V, got {excerpt(status)}", "status")
        d = s.date("datestamp")
        sog = s.num("spd_over_grnd", 0.0, 1000.0, required=False)
        cog = s.num("true_course", 0.0, 360.0, required=False)
        if d is not None:
            if ep.date is not None and ep.date != d:
                raise s.err(f"date {d} differs from {ep.date} given for the same epoch", "datestamp")
            ep.date = d
        ep.rmc = {"status": status, "sog": None if sog is None else sog * KNOT, "cog": cog, "line": s.line}
    elif typ == "VTG":
        if s.raw("faa_mode") == "N":
            ep.vtg = {"sog": None, "cog": None, "line": s.line}
            return
        kmh = s.num("spd_over_grnd_kmph", 0.0, 2000.0, required=False)
        kts = s.num("spd_over_grnd_kts", 0.0, 1000.0, required=False)
        for unit_name, want in (("spd_over_grnd_kmph_sym", "K"), ("spd_over_grnd_kts_sym", "N")):
            u = s.raw(unit_name)
            if u not in ("", want):
                raise s.err(f"unit must be {want!r}, got {excerpt(u)}", unit_name)
        cog = s.num("true_track", 0.0, 360.0, required=False)
        sog = kmh * KMH if kmh is not None else (kts * KNOT if kts is not None else None)
        ep.vtg = {"sog": sog, "cog": cog, "line": s.line}
    elif typ == "GST":
        ep.gst = {"lat": s.num("std_dev_latitude", 0.0, 1e5, required=False),
                  "lon": s.num("std_dev_longitude", 0.0, 1e5, required=False),
                  "alt": s.num("std_dev_altitude", 0.0, 1e5, required=False), "line": s.line}
    elif typ == "GSA":
        if ep.gsa is not None:      # one GSA per constellation (GNGSA): the DOPs are the combined ones
            return
        mode = s.raw("mode")
        if mode not in ("", "A", "M"):
            raise s.err(f"mode must be A or M, got {excerpt(mode)}", "mode")
        ep.gsa = {"fix_type": s.num("mode_fix_type", 1, 3, required=False, integer=True),
                  "pdop": s.num("pdop", 0.0, 99.99, required=False),
                  "hdop": s.num("hdop", 0.0, 99.99, required=False),
                  "vdop": s.num("vdop", 0.0, 99.99, required=False), "line": s.line}
    elif typ == "ZDA":
        day = s.num("day", 1, 31, required=False, integer=True)
        month = s.num("month", 1, 12, required=False, integer=True)
        year = s.num("year", 1980, 2200, required=False, integer=True)
        if None in (day, month, year):
            return
        try:
            d = _dt.date(year, month, day)
        except ValueError:
            raise s.err(f"invalid date {year}-{month}-{day}", "day") from None
        if ep.date is not None and ep.date != d:
            raise s.err(f"date {d} differs from {ep.date} given for the same epoch", "day")
        ep.date = d
