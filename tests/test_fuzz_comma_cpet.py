"""Fuzzing of the comma2k19 and CPET CSV readers (issue #7): the first rows of the packaged
comma2k19 sample (src/terranav/data/comma2k19) and of the CPET run 3 files (../shared) are
mutated cell- and line-wise; every input must load into valid streams with one row per
data line, or raise InputError naming the file and the line."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from _fuzz_mutate import mutated_lines
from conftest import DATA
from terranav.core.exceptions import ConfigError, InputError
from terranav.io import comma2k19, cpet

FUZZ = settings(max_examples=100, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
N_ROWS = 25


def _head(text, n=N_ROWS):
    return text.splitlines()[:n + 1]


DEMO = {k: _head(comma2k19.demo_files().joinpath(f).read_text()) for k, f in comma2k19.FILES.items()}
CPET_DIR = DATA / "cpet_planetary_rover_run3"
CPET = ({k: _head((CPET_DIR / f).read_text()) for k, f in (("imu", "imu.csv"), ("gps", "gps.csv"),
                                                          ("reference", "ground_truth_pose.csv"))}
        if CPET_DIR.exists() else None)

COMMA_READERS = {"imu": comma2k19.read_imu, "can_speed": comma2k19.read_can_speed,
                 "gnss": comma2k19.read_gnss_fix, "gnss_utc": lambda p, text: comma2k19.read_gnss_fix(
                     p, text=text, time="utc"), "reference": comma2k19.read_ground_truth}
CPET_READERS = {"imu": cpet.read_imu, "imu_t0": lambda p, text: cpet.read_imu(p, text=text, t0_unix="estimate"),
                "gps": cpet.read_gps, "reference": cpet.read_ground_truth}


def _n_rows(text):
    lines = text.splitlines()
    return sum(1 for ln in lines[1:] if ln.strip())


def _call(fn, text, name):
    try:
        out = fn(name, text=text)
    except (InputError, ConfigError) as e:
        assert isinstance(e, InputError) and e.message, e
        assert e.source == name, e
        if e.line is not None:
            assert 1 <= e.line <= max(len(text.splitlines()), 1) + 1, e
        event(f"InputError line={'yes' if e.line is not None else 'no'}")
        return None
    event("loaded")
    return out


def _check_stream(obj, rep, text):
    n = len(obj)
    assert rep.n_read == rep.n_returned == n == _n_rows(text)
    assert np.all(np.isfinite(obj.t)) and np.all(np.diff(obj.t) > 0)
    for name in ("gyro", "accel", "lla", "std_ned", "vel_n", "vel_std", "v_n", "rpy", "speed", "std"):
        a = getattr(obj, name, None)
        if a is not None and not isinstance(a, dict):          # Trajectory.std is a dict of arrays
            assert len(a) == n and np.all(np.isfinite(a)), name
    for a in (getattr(obj, "std", None) or {}).values() if isinstance(getattr(obj, "std", None), dict) else ():
        assert len(a) == n and np.all(np.isfinite(a))
    if hasattr(obj, "rpy"):
        assert np.all(np.abs(obj.rpy) <= np.pi + 1e-12)
    if hasattr(obj, "lla"):
        assert np.all(np.abs(obj.lla[:, 0]) <= np.pi / 2) and np.all(np.abs(obj.lla[:, 1]) <= np.pi)
    if hasattr(obj, "gyro"):
        assert obj.gyro.shape == obj.accel.shape == (n, 3) and np.all(np.abs(obj.gyro) <= 35.0)
        assert 7.0 < np.median(np.linalg.norm(obj.accel, axis=1)) < 13.0                      # m/s^2
    if hasattr(obj, "speed"):
        assert np.all((obj.speed >= 0) & (obj.speed <= 90.0))


@FUZZ
@given(st.data(), st.sampled_from(sorted(COMMA_READERS)))
def test_comma2k19_mutated(data, which):
    key = "gnss" if which == "gnss_utc" else which
    text = data.draw(mutated_lines(DEMO[key], sep=","))
    r = _call(COMMA_READERS[which], text, f"comma2k19/{comma2k19.FILES[key]}")
    if r is not None:
        _check_stream(*r, text)


@FUZZ
@given(st.binary(max_size=300), st.sampled_from(sorted(COMMA_READERS)))
def test_comma2k19_random_bytes(blob, which):
    _call(COMMA_READERS[which], blob, "comma2k19/x.csv")


@pytest.mark.skipif(CPET is None, reason=f"CPET data missing: {CPET_DIR}")
@FUZZ
@given(st.data(), st.sampled_from(sorted(CPET_READERS)))
def test_cpet_mutated(data, which):
    key = "imu" if which.startswith("imu") else which
    text = data.draw(mutated_lines(CPET[key], sep=","))
    r = _call(CPET_READERS[which], text, f"cpet/{key}.csv")
    if r is not None:
        _check_stream(*r, text)


def test_unmutated_slices_read():
    for which, fn in COMMA_READERS.items():
        key = "gnss" if which == "gnss_utc" else which
        text = "\n".join(DEMO[key]) + "\n"
        obj, rep = fn("x.csv", text=text)
        assert len(obj) == N_ROWS, which
    if CPET is not None:
        for which, fn in CPET_READERS.items():
            key = "imu" if which.startswith("imu") else which
            obj, rep = fn("x.csv", text="\n".join(CPET[key]) + "\n")
            assert len(obj) == N_ROWS, which
