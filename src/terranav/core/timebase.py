"""Time bases at the edges: datetime64 / pandas time in, UTC, ISO 8601 and GPS time out.

Inside terranav every time stamp is a float64 number of seconds; what the seconds count
from is the stream's ``time_base`` text ("UNIX seconds (UTC)", "GPS seconds of week", a
boot clock, ...). This module converts at the edges:

- :func:`as_seconds` turns what users hand over (numpy datetime64, a pandas
  ``DatetimeIndex``/``Series``, timedelta64, or plain numbers) into seconds, and refuses
  numbers that are evidently not seconds (milli-, micro- or nanoseconds since the epoch);
- :func:`is_unix_utc` tells from a ``time_base`` whether the seconds are UNIX (UTC) time;
- :func:`unix_to_gps` gives GPS week and seconds of week for UNIX UTC seconds, with the
  leap seconds between GPS time and UTC (:data:`LEAP_SECONDS`);
- :func:`iso8601_utc` formats UNIX seconds as ISO 8601 UTC strings (vectorised);
- :func:`event_time_text` says when something happened for a person: seconds since the
  start, and the UTC time when the clock is UNIX time.

References
----------
.. [1] IS-GPS-200, section 3.3.4 (GPS time, week numbering from 1980-01-06 00:00:00 UTC).
.. [2] IERS Bulletin C (the leap seconds of UTC).
"""

from __future__ import annotations

import numpy as np

from .exceptions import InputError

#: UNIX time of the GPS epoch, 1980-01-06 00:00:00 UTC
GPS_EPOCH_UNIX = 315964800.0
SECONDS_PER_WEEK = 604800.0

#: (UNIX time from which it holds, GPS - UTC in seconds): the leap seconds inserted since
#: the GPS epoch (IERS Bulletin C); the last entry holds until the next announcement
LEAP_SECONDS = (
    (315964800.0, 0), (362793600.0, 1), (394329600.0, 2), (425865600.0, 3), (489024000.0, 4),
    (567993600.0, 5), (631152000.0, 6), (662688000.0, 7), (709948800.0, 8), (741484800.0, 9),
    (773020800.0, 10), (820454400.0, 11), (867715200.0, 12), (915148800.0, 13), (1136073600.0, 14),
    (1230768000.0, 15), (1341100800.0, 16), (1435708800.0, 17), (1483228800.0, 18),
)

#: numbers above this are not seconds of any clock a log uses (1e11 s is the year 5138;
#: UNIX milliseconds are ~1.7e12, microseconds ~1.7e15, nanoseconds ~1.7e18)
MAX_PLAUSIBLE_SECONDS = 1e11

_UNIX_MIN = 946684800.0          # 2000-01-01: smaller "UNIX" times are boot or simulated clocks


def as_seconds(t, name: str = "time", source=None) -> tuple[np.ndarray, str]:
    """Seconds (float64) and the time base they count in, from whatever time the user has.

    Parameters
    ----------
    t : array-like
        numpy ``datetime64`` (taken as UTC), a pandas ``DatetimeIndex`` or ``Series`` of
        datetimes (time-zone aware ones are converted to UTC; naive ones are taken as
        UTC), ``timedelta64`` (seconds from its zero), or numbers in seconds.
    name, source : str
        Field and stream named in errors.

    Returns
    -------
    seconds : (N,) float64
    time_base : str
        ``"UNIX seconds (UTC)"`` for datetimes, ``"seconds (from a timedelta)"`` for
        timedeltas, ``""`` for numbers (the caller's own base).

    Raises
    ------
    InputError
        Numbers larger than :data:`MAX_PLAUSIBLE_SECONDS`: the message says which unit
        they look like (ms, us or ns since the epoch) and how to pass them.
    """
    tz_note = ""
    dtype = getattr(t, "dtype", None)
    if dtype is not None and str(dtype).startswith("datetime64[") and "," in str(dtype):
        tz_note = " (converted from " + str(dtype).split(",", 1)[1].strip(" ]") + ")"
    try:                       # pandas objects (tz-aware or not) without importing pandas here
        if hasattr(t, "tz_convert") or hasattr(getattr(t, "dt", None), "tz_convert"):
            idx = t if hasattr(t, "tz_convert") else t.dt
            if idx.tz is not None:
                t = idx.tz_convert("UTC").tz_localize(None)
                t = getattr(t, "values", t)
    except (AttributeError, TypeError):
        pass
    a = np.asarray(t)
    if np.issubdtype(a.dtype, np.datetime64):
        if np.isnat(a).any():
            row = int(np.argmax(np.isnat(a)))
            raise InputError("missing time stamp (NaT)", source, line=row + 1, field=name)
        ns = a.astype("datetime64[ns]").astype(np.int64)
        return ns.astype(np.float64) * 1e-9, "UNIX seconds (UTC)" + tz_note
    if np.issubdtype(a.dtype, np.timedelta64):
        ns = a.astype("timedelta64[ns]").astype(np.int64)
        return ns.astype(np.float64) * 1e-9, "seconds (from a timedelta)"
    if a.dtype == object or a.dtype.kind in "USM":
        raise InputError(f"time stamps of type {a.dtype}: give seconds (numbers) or datetime64 "
                         "(pandas.to_datetime(..., utc=True))", source, field=name)
    s = np.asarray(a, dtype=np.float64)
    fin = s[np.isfinite(s)]
    if fin.size and float(np.max(np.abs(fin))) > MAX_PLAUSIBLE_SECONDS:
        big = float(np.max(np.abs(fin)))
        unit = "nanoseconds" if big > 1e17 else "microseconds" if big > 1e14 else "milliseconds"
        row = int(np.argmax(np.abs(np.where(np.isfinite(s), s, 0.0))))
        raise InputError(f"time stamp {big:.6g} is not a plausible number of seconds (looks like {unit} since "
                         "the epoch): divide it to seconds, or pass datetime64 values", source, line=row + 1,
                         field=name)
    return s, ""


def is_unix_utc(time_base: str, t=None) -> bool:
    """Whether seconds in ``time_base`` are UNIX time (UTC), judged by the text and, when
    given, by the values (UNIX times of real logs are after 2000)."""
    tb = (time_base or "").lower()
    if "unix" not in tb:
        return False
    if "not unix" in tb:
        return False
    if t is not None and len(t) and float(np.nanmin(t)) < _UNIX_MIN:
        return False
    return True


def gps_minus_utc(unix_s) -> np.ndarray:
    """GPS - UTC [s] (the leap seconds since 1980) at UNIX times ``unix_s``."""
    starts = np.array([s for s, _ in LEAP_SECONDS])
    offs = np.array([o for _, o in LEAP_SECONDS], dtype=np.float64)
    i = np.searchsorted(starts, np.asarray(unix_s, dtype=np.float64), side="right") - 1
    return offs[np.clip(i, 0, len(offs) - 1)]


def unix_to_gps(unix_s) -> tuple[np.ndarray, np.ndarray]:
    """GPS week and seconds of week for UNIX (UTC) seconds (leap seconds applied)."""
    u = np.asarray(unix_s, dtype=np.float64)
    if np.any(u < GPS_EPOCH_UNIX):
        raise InputError("UNIX time before the GPS epoch (1980-01-06) has no GPS week", field="time")
    g = u - GPS_EPOCH_UNIX + gps_minus_utc(u)
    week = np.floor(g / SECONDS_PER_WEEK)
    return week.astype(np.int64), g - week * SECONDS_PER_WEEK


def gps_to_unix(week, tow) -> np.ndarray:
    """UNIX (UTC) seconds of GPS week and seconds of week (inverse of :func:`unix_to_gps`)."""
    g = np.asarray(week, dtype=np.float64) * SECONDS_PER_WEEK + np.asarray(tow, dtype=np.float64)
    u_gps = g + GPS_EPOCH_UNIX                   # GPS time counted on the UNIX scale
    # the offset is a step function of UTC: evaluate it at the first estimate of UTC
    return u_gps - gps_minus_utc(u_gps - gps_minus_utc(u_gps))


def iso8601_utc(unix_s, digits: int = 6) -> np.ndarray:
    """ISO 8601 UTC strings (``2011-10-03T12:55:34.123456Z``) of UNIX seconds."""
    u = np.asarray(unix_s, dtype=np.float64)
    unit = {0: "s", 3: "ms", 6: "us", 9: "ns"}.get(digits)
    if unit is None:
        raise ValueError("digits must be 0, 3, 6 or 9")
    scale = 10.0 ** digits
    ticks = np.round(u * scale).astype(np.int64)
    s = np.datetime_as_string(ticks.astype(f"datetime64[{unit}]"), unit=unit)
    return np.char.add(s.astype(str), "Z")


def event_time_text(t_s: float, t0_s: float, time_base: str = "") -> str:
    """``t_s`` for a message: ``"t = +12.345 s"`` after ``t0_s`` (the run's first sample),
    with ``" (2011-10-03T12:55:34.123Z)"`` when ``time_base`` is UNIX (UTC) time -- never
    a bare ``1.71456e+09``."""
    t, t0 = float(t_s), float(t0_s)
    text = f"t = {t - t0:+.3f} s"
    if np.isfinite(t) and is_unix_utc(time_base, np.array([t])):
        text += f" ({iso8601_utc(np.array([t]), digits=3)[0]})"
    return text
