"""Fuzzing of the NMEA and CSV readers (issue #7): random and mutated input must either load
into valid streams or raise the documented InputError -- never anything else.

Mutations are applied to valid files built here (no shared data needed), and the NMEA
mutations are re-checksummed half of the time so that the field parsers, not only the
checksum test, see the damage."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import _nmea_writer as w
from _fuzz_mutate import line_op, mutated_lines
from terranav.core.exceptions import InputError
from terranav.io import nmea
from terranav.io.table import TableSpec, read_mapped

FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                derandomize=True)

T0 = 1533226488.299


def _valid_nmea(n=6):
    out = []
    for k in range(n):
        t = T0 + 0.1 * k
        lat, lon = 37.721 + 1e-5 * k, -122.4723
        # odd epochs carry their position in a GNS instead of a GGA
        fix = w.gga(t, lat, lon, 60.0, -32.3) if k % 2 == 0 else w.gns(t, lat, lon, 60.0, -32.3, mode="AD")
        out += [w.rmc(t, lat, lon, 8.0, 2.0), w.vtg(8.0, 2.0), fix, w.gsa(), w.gst(t, 1.2, 0.9, 2.5)]
    return out


NMEA_LINES = _valid_nmea()
TOKENS = ["", "nan", "NaN", "inf", "-inf", "1e309", "-0", "abc", "999999999", "0x1F", "1,2", "*", "$", "\x00",
          "é", " ", "-", "+", ".", "12.34.5", "99", "A", "V", "N", "S", "E", "W", "M", "F", "K", "3760.0",
          "235960.00", "320818", "-5", "1e-300", "٣"]


def _check_nmea_result(r):
    g = r.gnss
    assert len(g) == r.report.n_returned <= r.report.n_read
    assert np.all(np.diff(g.t) > 0) and np.all(np.isfinite(g.t)) and np.all(np.isfinite(g.lla))
    assert np.all(g.std_ned > 0)
    assert len(r.fix_quality) == len(r.hdop) == len(r.line) == len(g)


def _read_nmea(text, **kw):
    try:
        r = nmea.read_nmea("fuzz.nmea", text=text, **kw)
    except InputError as e:
        assert e.source == "fuzz.nmea" or e.source is None
        assert str(e)
        return None
    _check_nmea_result(r)
    return r


@FUZZ
@given(st.text(max_size=400))
def test_nmea_random_text(text):
    _read_nmea(text)


@FUZZ
@given(st.binary(max_size=300))
def test_nmea_random_bytes(data):
    _read_nmea(data)


@st.composite
def mutated_nmea(draw):
    lines = list(NMEA_LINES)
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["field", "char", "truncate", "delete", "duplicate", "swap", "junk"]))
        s = lines[i]
        if op == "field":
            star = s.rfind("*")
            body = s[1:star] if star > 0 else s[1:]
            parts = body.split(",")
            j = draw(st.integers(0, len(parts) - 1))
            parts[j] = draw(st.sampled_from(TOKENS) | st.text(max_size=8))
            body = ",".join(parts)
            lines[i] = w.cs(body) if draw(st.booleans()) else "$" + body + (s[star:] if star > 0 else "")
        else:
            lines = line_op(draw, lines, i, op)
    sep = draw(st.sampled_from(["\n", "\r\n"]))
    return sep.join(lines) + sep


@FUZZ
@given(mutated_nmea(), st.sampled_from(["raise", "skip"]))
def test_nmea_mutated(text, on_error):
    _read_nmea(text, on_error=on_error)


def test_nmea_unmutated_reads():
    r = _read_nmea("\n".join(NMEA_LINES) + "\n")
    assert r is not None and len(r.gnss) == 6 and set(r.std_source) == {"gst"}


# --- CSV ------------------------------------------------------------------------------------
GNSS_SPEC = TableSpec.from_dict({
    "kind": "gnss", "columns": {"t": "t", "lat": "lat", "lon": "lon", "h": "h", "std_h": "sh", "std_v": "sv",
                                "vel_n": "vn", "vel_e": "ve", "vel_d": "vd", "status": "q"},
    "units": {"lat": "deg", "lon": "deg", "vel_n": "km/h", "vel_e": "km/h", "vel_d": "km/h"},
    "status_valid": [1, 2], "vel_std_ned": [0.1, 0.1, 0.2]})
IMU_SPEC = TableSpec.from_dict({
    "kind": "imu", "columns": {"t": "time_ms", "gyro_x": "gx", "gyro_y": "gy", "gyro_z": "gz", "accel_x": "ax",
                               "accel_y": "ay", "accel_z": "az"},
    "units": {"t": "ms", "gyro_x": "deg/s", "gyro_y": "deg/s", "gyro_z": "deg/s", "accel_x": "g", "accel_y": "g",
              "accel_z": "g"}})


def _valid_gnss_csv(n=12):
    rows = ["# logger v1", "t,lat,lon,h,sh,sv,vn,ve,vd,q,comment"]
    for k in range(n):
        rows.append(f"{1000 + 0.2 * k:.1f},{48.1 + 1e-5 * k:.7f},{11.5 + 2e-5 * k:.7f},{520 + 0.1 * k:.2f},1.5,3.0,"
                    f"{36.0 + k:.1f},{-3.6:.1f},0.0,{1 + k % 2},\"ok, fine\"")
    return rows


def _valid_imu_csv(n=40):
    rows = ["time_ms,gx,gy,gz,ax,ay,az"]
    for k in range(n):
        rows.append(f"{10 * k},{0.5 * np.sin(k):.5f},0.1,-0.2,0.01,-0.02,-1.0")
    return rows


GNSS_ROWS = _valid_gnss_csv()
IMU_ROWS = _valid_imu_csv()


def _read_csv(text, spec, **changes):
    if changes:
        spec = TableSpec.from_dict({**{k: v for k, v in spec.__dict__.items()}, **changes})
    try:
        s, rep = read_mapped("fuzz.csv", spec, text=text)
    except InputError as e:
        assert str(e)
        return None
    assert len(s) == rep.n_returned <= rep.n_read + 0
    assert np.all(np.diff(s.t) > 0) and np.all(np.isfinite(s.t))
    if spec.kind == "gnss":
        assert np.all(np.isfinite(s.lla)) and np.all(s.std_ned > 0) and np.all(np.isfinite(s.vel_n))
    else:
        assert np.all(np.isfinite(s.gyro)) and np.all(np.isfinite(s.accel))
    return s


@FUZZ
@given(st.text(max_size=400), st.sampled_from(["gnss", "imu"]))
def test_csv_random_text(text, kind):
    _read_csv(text, GNSS_SPEC if kind == "gnss" else IMU_SPEC)


@FUZZ
@given(st.binary(max_size=300))
def test_csv_random_bytes(data):
    _read_csv(data, GNSS_SPEC)


def mutated_csv(rows):
    """Mutated CSV text: the line/field mutations shared by every text-reader fuzz test."""
    return mutated_lines(rows, sep=",")


@FUZZ
@given(mutated_csv(GNSS_ROWS), st.sampled_from(["raise", "drop"]), st.sampled_from(["raise", "drop"]))
def test_csv_gnss_mutated(text, on_bad_row, on_time_error):
    _read_csv(text, GNSS_SPEC, on_bad_row=on_bad_row, on_time_error=on_time_error)


@FUZZ
@given(mutated_csv(IMU_ROWS), st.sampled_from(["raise", "drop"]), st.sampled_from(["raise", "drop"]))
def test_csv_imu_mutated(text, on_bad_row, on_time_error):
    _read_csv(text, IMU_SPEC, on_bad_row=on_bad_row, on_time_error=on_time_error)


@pytest.mark.parametrize("rows, spec", [(GNSS_ROWS, GNSS_SPEC), (IMU_ROWS, IMU_SPEC)])
def test_csv_unmutated_reads(rows, spec):
    s = _read_csv("\n".join(rows) + "\n", spec)
    assert s is not None and len(s) == len(rows) - (2 if spec.kind == "gnss" else 1)
