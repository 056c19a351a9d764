"""Fuzzing and round trips of the KF-GINS text formats (IMU increments, GNSS, nav result,
IMU errors) and of the solution CSV writer (issue #7).

Valid files are written with terranav's own writers, then mutated line- and field-wise
(NaN/inf/text, truncation, dropped/duplicated fields and lines, swaps, blank and junk
lines, CRLF). Every input must load into valid streams or raise InputError naming the file
and the line. Round trips: random data -> writer -> reader equals the data to the format's
precision."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from _fuzz_mutate import mutated_lines
from terranav.core import rotation
from terranav.core.exceptions import ConfigError, InputError
from terranav.io import kfgins, writers
from terranav.core.types import GnssData, ImuData, Trajectory

FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
T0 = 456250.0


def _imu(n=40, dt=0.01):
    t = T0 + dt * np.arange(n)
    rng = np.random.default_rng(1)
    dth = rng.normal(0, 1e-4, (n, 3))
    dv = np.tile([0.0, 0.0, -9.8 * dt], (n, 1)) + rng.normal(0, 1e-4, (n, 3))
    return ImuData(t, dth, dv, kind="increment", source="sim")


def _gnss(n=8):
    t = T0 + 1.0 + np.arange(n)
    lla = np.column_stack([np.radians(30.44 + 1e-5 * np.arange(n)), np.radians(114.47 + 2e-5 * np.arange(n)),
                           20.0 + 0.1 * np.arange(n)])
    return GnssData(t, lla, np.tile([0.8, 0.9, 1.5], (n, 1)), source="sim")


def _traj(n=10, std=False):
    k = np.arange(n)
    t = T0 + 0.1 * k
    lla = np.column_stack([np.radians(30.44 + 1e-6 * k), np.radians(114.47 - 1e-6 * k), 20.0 + 0.01 * k])
    v = np.column_stack([5.0 + 0.1 * k, -1.0 + 0 * k, 0.01 * k])
    rpy = np.radians(np.column_stack([0.5 + 0 * k, -1.5 + 0.1 * k, 170.0 + 3.0 * k]))
    s = {"pos_ned": np.full((n, 3), 0.5), "att": np.full((n, 3), 1e-3)} if std else {}
    return Trajectory(t, lla, v, rpy, source="sim", std=s)


def _lines(writer, obj, **kw):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "f.txt"
        writer(p, obj, **kw)
        return p.read_text().splitlines()


IMU_LINES = _lines(writers.write_kfgins_imu, _imu())
GNSS_LINES = _lines(writers.write_kfgins_gnss, _gnss())
NAV_LINES = _lines(kfgins.write_nav, _traj())
ERR_LINES = ["# t gb(3) ab(3) gs(3) as(3)"] + [
    f"{T0 + k:.3f} 10.0 -5.0 2.0 300.0 -150.0 20.0 1000.0 -500.0 100.0 200.0 -300.0 50.0" for k in range(6)]
CSV_LINES = _lines(writers.write_csv, _traj(std=True))


def _n_data_lines(text, comment=None):
    return sum(1 for ln in text.splitlines() if ln.strip() and not (comment and ln.lstrip().startswith(comment)))


def _call(fn, text, name="fuzz.txt", **kw):
    """Run a reader on ``text``: the result, or None after checking the InputError."""
    try:
        out = fn(name, text=text, **kw)
    except (InputError, ConfigError) as e:
        assert isinstance(e, InputError) and e.message, e
        assert e.source == name, e
        n_lines = max(len(text.splitlines()), 1) if isinstance(text, str) else None
        if e.line is not None and n_lines is not None:
            assert 1 <= e.line <= n_lines + 1, e
        event(f"InputError line={'yes' if e.line is not None else 'no'}")
        return None
    event("loaded")
    return out


def _check_times(t):
    assert np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)
    assert np.all((t >= 0) & (t <= 7 * 86400 + 1))


@FUZZ
@given(mutated_lines(IMU_LINES))
def test_imu_mutated(text):
    r = _call(kfgins.read_imu, text)
    if r is not None:
        imu, rep = r
        _check_times(imu.t)
        assert imu.kind == "increment" and imu.gyro.shape == imu.accel.shape == (len(imu), 3)
        assert np.all(np.isfinite(imu.gyro)) and np.all(np.isfinite(imu.accel))
        assert rep.n_read == rep.n_returned == len(imu) == _n_data_lines(text)


@FUZZ
@given(mutated_lines(GNSS_LINES))
def test_gnss_mutated(text):
    r = _call(kfgins.read_gnss, text)
    if r is not None:
        g, rep = r
        _check_times(g.t)
        assert np.all(np.isfinite(g.lla)) and np.all(np.abs(g.lla[:, 0]) <= np.pi / 2)
        assert np.all(np.abs(g.lla[:, 1]) <= np.pi) and np.all(g.std_ned > 0)
        assert rep.n_read == rep.n_returned == len(g) == _n_data_lines(text)


@FUZZ
@given(mutated_lines(NAV_LINES))
def test_nav_mutated(text):
    r = _call(kfgins.read_nav, text)
    if r is not None:
        nav, rep = r
        _check_times(nav.t)
        for a in (nav.lla, nav.v_n, nav.rpy):
            assert a.shape == (len(nav), 3) and np.all(np.isfinite(a))
        assert np.all(np.abs(nav.rpy) <= np.pi + 1e-12) and np.all(np.abs(nav.lla[:, 1]) <= np.pi)
        assert rep.n_read == rep.n_returned == len(nav) == _n_data_lines(text)


@FUZZ
@given(mutated_lines(ERR_LINES))
def test_imu_errors_mutated(text):
    r = _call(kfgins.read_imu_errors, text)
    if r is not None:
        d, rep = r
        n = rep.n_read
        assert rep.n_returned == n == _n_data_lines(text, "#")
        for k in ("gyro_bias", "accel_bias", "gyro_scale", "accel_scale"):
            assert d[k].shape == (n, 3) and np.all(np.isfinite(d[k]))
        if d["t"] is not None:
            _check_times(d["t"])


@FUZZ
@given(mutated_lines(CSV_LINES, sep=","))
def test_solution_csv_mutated(text):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "sol.csv"
        p.write_bytes(text.encode("utf-8", "surrogatepass"))
        try:
            tr = writers.read_csv(p)
        except (InputError, ConfigError) as e:
            assert isinstance(e, InputError) and e.source == str(p), e
            return
    assert np.all(np.isfinite(tr.t)) and np.all(np.diff(tr.t) > 0)
    for a in (tr.lla, tr.v_n, tr.rpy):
        assert a.shape == (len(tr), 3) and np.all(np.isfinite(a))


@FUZZ
@given(st.binary(max_size=300), st.sampled_from(["imu", "gnss", "nav", "err"]))
def test_random_bytes(data, which):
    fn = {"imu": kfgins.read_imu, "gnss": kfgins.read_gnss, "nav": kfgins.read_nav,
          "err": kfgins.read_imu_errors}[which]
    _call(fn, data)


# --- round trips -----------------------------------------------------------------------------
finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def trajectories(draw, max_n=12):
    n = draw(st.integers(1, max_n))
    t0 = draw(st.floats(0.0, 6e5, **finite))
    steps = draw(st.lists(st.floats(1e-3, 100.0, **finite), min_size=n - 1, max_size=n - 1))
    t = t0 + np.concatenate([[0.0], np.cumsum(steps)])
    assume(t[-1] <= 7 * 86400.0)
    lat = draw(st.lists(st.floats(-89.9, 89.9, **finite), min_size=n, max_size=n))
    lon = draw(st.lists(st.floats(-180.0, 180.0, **finite), min_size=n, max_size=n))
    h = draw(st.lists(st.floats(-500.0, 9000.0, **finite), min_size=n, max_size=n))
    v = draw(st.lists(st.floats(-300.0, 300.0, **finite), min_size=3 * n, max_size=3 * n))
    roll = draw(st.lists(st.floats(-180.0, 180.0, **finite), min_size=n, max_size=n))
    pitch = draw(st.lists(st.floats(-89.99, 89.99, **finite), min_size=n, max_size=n))
    yaw = draw(st.lists(st.floats(-720.0, 720.0, **finite), min_size=n, max_size=n))
    week = draw(st.integers(0, 5000))
    return Trajectory(t, np.column_stack([np.radians(lat), np.radians(lon), h]), np.reshape(v, (n, 3)),
                      np.radians(np.column_stack([roll, pitch, yaw])), source="rt"), week


def _ang_err(a, b):
    return np.abs(rotation.wrap_angle(np.asarray(a) - np.asarray(b)))


@FUZZ
@given(trajectories())
def test_nav_round_trip(case):
    traj, week = case
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "x.nav"
        kfgins.write_nav(p, traj, week=week)
        back, rep = kfgins.read_nav(p)
    assert len(back) == len(traj) == rep.n_returned and np.all(back.extra["week"] == week)
    assert np.allclose(back.t, traj.t, rtol=0, atol=5.1e-5)                       # %.4f
    assert np.all(_ang_err(back.lla[:, :2], traj.lla[:, :2]) <= np.radians(5.1e-12))   # %.11f deg
    assert np.allclose(back.lla[:, 2], traj.lla[:, 2], rtol=0, atol=5.1e-5)
    assert np.allclose(back.v_n, traj.v_n, rtol=0, atol=5.1e-7)
    assert np.all(_ang_err(back.rpy, traj.rpy) <= np.radians(5.1e-9) + 1e-15)     # %.8f deg, yaw wrapped


@FUZZ
@given(st.integers(2, 30), st.floats(1e-3, 0.1, **finite), st.floats(0.0, 6e5, **finite), st.integers(0, 10**6))
def test_imu_round_trip(n, dt, t0, seed):
    dt = round(dt, 4)
    rng = np.random.default_rng(seed)
    t = np.round(t0, 4) + dt * np.arange(n)
    dth = rng.normal(0, 0.5, (n, 3)) * dt
    dv = rng.normal(0, 3.0, (n, 3)) * dt + [0.0, 0.0, -9.8 * dt]
    imu = ImuData(t, dth, dv, kind="increment", source="rt")
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "imu.txt"
        writers.write_kfgins_imu(p, imu)
        back, rep = kfgins.read_imu(p)
    assert rep.n_returned == n and np.allclose(back.t, t, rtol=0, atol=5.1e-5)
    assert np.allclose(back.gyro, dth, rtol=1e-12, atol=0) and np.allclose(back.accel, dv, rtol=1e-12, atol=0)


@FUZZ
@given(trajectories(), st.lists(st.floats(1e-3, 1e4, **finite), min_size=3, max_size=3))
def test_gnss_round_trip(case, sd):
    traj, _ = case
    assume(np.all(np.diff(np.round(traj.t, 3)) > 0))
    g = GnssData(traj.t, traj.lla, np.tile(sd, (len(traj), 1)), source="rt")
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "gnss.txt"
        writers.write_kfgins_gnss(p, g)
        back, rep = kfgins.read_gnss(p)
    assert rep.n_returned == len(g) and np.allclose(back.t, g.t, rtol=0, atol=5.1e-4)
    assert np.all(_ang_err(back.lla[:, :2], g.lla[:, :2]) <= np.radians(5.1e-11))
    assert np.allclose(back.lla[:, 2], g.lla[:, 2], rtol=0, atol=5.1e-5)
    assert np.allclose(back.std_ned, g.std_ned, rtol=0, atol=5.1e-5)


@FUZZ
@given(trajectories(), st.booleans())
def test_solution_csv_round_trip(case, with_std):
    traj, _ = case
    n = len(traj)
    if with_std:
        traj.std = {"pos_ned": np.full((n, 3), 0.25), "vel_ned": np.full((n, 3), 0.01),
                    "att": np.full((n, 3), 1e-3), "pos_horizontal": np.linspace(0.1, 1.0, n)}
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "sol.csv"
        writers.write_csv(p, traj)
        back = writers.read_csv(p)
    assert len(back) == n and np.all(np.abs(back.t - traj.t) <= 5e-10 + 2 * np.spacing(traj.t))   # %.9f
    assert np.all(_ang_err(back.lla[:, :2], traj.lla[:, :2]) <= np.radians(5.1e-12))
    assert np.allclose(back.lla[:, 2], traj.lla[:, 2], rtol=0, atol=5.1e-5)
    assert np.allclose(back.v_n, traj.v_n, rtol=1e-9, atol=1e-12)
    assert np.all(_ang_err(back.rpy, traj.rpy) <= 1e-9)
    assert set(back.std) == set(traj.std)
    for k, v in traj.std.items():
        assert np.allclose(back.std[k], v, rtol=1e-9)


def test_unmutated_files_read():
    assert len(kfgins.read_imu("f", text="\n".join(IMU_LINES))[0]) == 40
    assert len(kfgins.read_gnss("f", text="\n".join(GNSS_LINES))[0]) == 8
    assert len(kfgins.read_nav("f", text="\n".join(NAV_LINES))[0]) == 10
    assert kfgins.read_imu_errors("f", text="\n".join(ERR_LINES))[1].n_read == 6


# --- regressions of bugs the fuzzing found --------------------------------------------------
def _set_cell(line, j, value):
    parts = line.split(",")
    parts[j] = value
    return ",".join(parts)


def test_solution_csv_reader_validates(tmp_path):
    """writers.read_csv accepted duplicate/backward time stamps, latitudes beyond 90 deg,
    negative sigmas and duplicate columns (it parsed numbers only)."""
    p = tmp_path / "s.csv"
    writers.write_csv(p, _traj(std=True))
    lines = p.read_text().splitlines()
    cases = {"dup_time": (lambda L: L[:2] + [L[1]] + L[2:], 3, "time_s"),
             "lat": (lambda L: L[:4] + [L[4].replace("30.44000300000", "95.0")] + L[5:], 5, "lat_deg"),
             "neg_std": (lambda L: L[:3] + [_set_cell(L[3], 10, "-0.5")] + L[4:], 4, "std_pos_n_m"),
             "dup_col": (lambda L: [L[0].replace("std_pos_e_m", "std_pos_n_m")] + L[1:], 1, "std_pos_n_m")}
    for name, (mut, line, fld) in cases.items():
        q = tmp_path / f"{name}.csv"
        q.write_text("\n".join(mut(list(lines))) + "\n")
        with pytest.raises(InputError) as e:
            writers.read_csv(q)
        assert (e.value.line, e.value.field, e.value.source) == (line, fld, str(q)), name


def test_writers_refuse_what_their_readers_reject(tmp_path):
    """write_nav / write_kfgins_imu / write_kfgins_gnss wrote time stamps that collapse at the
    format's decimals and sigmas that round to 0: files their own readers reject."""
    tr = _traj()
    tr.t[3] = tr.t[2] + 2e-5
    with pytest.raises(InputError) as e:
        kfgins.write_nav(tmp_path / "a.nav", tr)
    assert e.value.line == 4 and not (tmp_path / "a.nav").exists()
    imu = _imu()
    imu.t[5] = imu.t[4] + 1e-5
    with pytest.raises(InputError) as e:
        writers.write_kfgins_imu(tmp_path / "i.txt", imu)
    assert e.value.line == 6
    g = _gnss()
    g.std_ned[2, 1] = 1e-5
    with pytest.raises(InputError) as e:
        writers.write_kfgins_gnss(tmp_path / "g.txt", g)
    assert e.value.line == 3 and e.value.field == "std_ned" and not (tmp_path / "g.txt").exists()
