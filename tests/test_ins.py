"""Tests of the strapdown mechanization terranav.core.ins.

* the numba kernel ``ins_step_s`` against the plain-numpy ``ins_step_numpy`` for every
  option combination;
* ``mechanize`` bookkeeping (compensation, previous increments) against a Python loop of
  ``ins_step_numpy``; rates vs increments; allocation-free hot loop;
* a stationary INS fed the exact Earth-rate / gravity increments stays put;
* the shared KF-GINS-format benchmark (noiseless, 10 min): horizontal error < 1 mm;
* bad input raises InputError naming what is wrong.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from terranav.core import earth, ins, rotation
from terranav.core.exceptions import InputError
from terranav.core.types import ImuData

FLAG_NAMES = ("earth_rate", "transport_rate", "coriolis", "gravity", "coning_sculling")
ALL_OPTIONS = [dict(zip(FLAG_NAMES, flags), gravity_model=gm)
               for flags in itertools.product([False, True], repeat=5)
               for gm in ("somigliana", "grs80_series")]


def _opt_id(o):
    return ("-".join(k[:4] for k in FLAG_NAMES if o[k]) or "none") + "-" + o["gravity_model"][:4]


def _params_all_options():
    out = []
    for o in ALL_OPTIONS:
        marks = ()
        out.append(pytest.param(o, id=_opt_id(o), marks=marks))
    return out


def random_step_inputs(rng):
    """A random state at any latitude within 1.5 rad, heights -500 m..10 km, speeds up to
    50 m/s, any attitude; increments from tiny (1e-6 rad/s) to violent (5 rad/s)."""
    lat = rng.uniform(-1.5, 1.5)
    nav = ins.nav_from([lat, rng.uniform(-3.0, 3.0), rng.uniform(-500.0, 1e4)], rng.uniform(-50.0, 50.0, 3),
                       rng.uniform([-3.0, -1.5, -3.0], [3.0, 1.5, 3.0]))
    dt = float(rng.choice([0.005, 0.01, 0.1]))
    # midpoint-extrapolation memory: rates of lat, lon [rad/s], h [m/s] and v_n [m/s^2]
    mem = np.r_[rng.normal(0.0, 1e-5, 2), rng.normal(0.0, 1.0, 1), rng.normal(0.0, 1.0, 3)]
    rate = 10.0 ** rng.uniform(-6.0, np.log10(5.0))
    dth = rng.normal(0.0, rate, 3) * dt
    dv = (rng.normal(0.0, 3.0, 3) + [0.0, 0.0, -9.8]) * dt
    dth_p = dth + rng.normal(0.0, rate * 0.1, 3) * dt
    dv_p = dv + rng.normal(0.0, 0.3, 3) * dt
    return nav, mem, dth, dv, dth_p, dv_p, dt


# --- kernel vs numpy ----------------------------------------------------------------------
@pytest.mark.parametrize("opt", _params_all_options())
def test_kernel_matches_numpy_step(opt):
    """Agreement of the state *changes* over one step: position changes bit-identical
    in practice, velocity changes to 1e-12 of their size (measured 8e-14), quaternion
    to 1e-15 (measured 1.1e-16), the midpoint memory to 1e-12 (measured 4e-13)."""
    o = ins.InsOptions(**opt)
    oa = o.to_array()
    rng = np.random.default_rng(abs(hash(_opt_id(opt))) % 2**32)
    for _ in range(25):
        nav, mem, dth, dv, dth_p, dv_p, dt = random_step_inputs(rng)
        nav_np, mem_np = ins.ins_step_numpy(nav, mem, dth, dv, dth_p, dv_p, dt, o)
        nav_k, mem_k, fn = nav.copy(), mem.copy(), np.empty(3)
        ins.ins_step_s(nav_k, mem_k, dth, dv, dth_p, dv_p, dt, oa, fn)
        d_np, d_k = nav_np - nav, nav_k - nav
        for sl in (slice(0, 1), slice(1, 2), slice(2, 3), slice(3, 6)):
            scale = np.abs(d_np[sl]).max()
            assert np.abs(d_k[sl] - d_np[sl]).max() <= 1e-12 * scale + 1e-300, (sl, d_k[sl], d_np[sl])
        assert np.abs(nav_k[6:] - nav_np[6:]).max() <= 1e-15
        for sl in (slice(0, 3), slice(3, 6)):
            assert np.abs(mem_k[sl] - mem_np[sl]).max() <= 1e-12 * np.abs(mem_np[sl]).max()
        assert np.linalg.norm(nav_k[6:]) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("coning", [False, True])
def test_kernel_specific_force_output(coning):
    """``fn_out`` is the rotated velocity increment before gravity and Coriolis, i.e.
    the numpy step's velocity change (memory = rate times dt) when those two are off."""
    rng = np.random.default_rng(5)
    o = ins.InsOptions(gravity=False, coriolis=False, coning_sculling=coning)
    for _ in range(20):
        nav, mem, dth, dv, dth_p, dv_p, dt = random_step_inputs(rng)
        _, mem_np = ins.ins_step_numpy(nav, mem, dth, dv, dth_p, dv_p, dt, o)
        fn = np.empty(3)
        ins.ins_step_s(nav.copy(), mem.copy(), dth, dv, dth_p, dv_p, dt, ins.InsOptions(coning_sculling=coning)
                       .to_array(), fn)
        np.testing.assert_allclose(fn, mem_np[3:6] * dt, rtol=1e-13, atol=1e-300)


# --- mechanize ------------------------------------------------------------------------------
def turning_imu(n=2001, dt=0.01, seed=3, kind="increment"):
    """A smooth manoeuvring record (not physically consistent; only the arithmetic is
    tested): sinusoidal rates plus a steady turn."""
    rng = np.random.default_rng(seed)
    t = 1000.0 + np.arange(n) * dt
    w = 2 * np.pi * 0.5
    gyro = np.column_stack([0.05 * np.sin(w * t), 0.03 * np.cos(0.7 * w * t), 0.1 + 0.02 * np.sin(0.3 * w * t)])
    acc = np.column_stack([0.5 * np.cos(w * t), 0.3 * np.sin(1.3 * w * t), -9.8 + 0.2 * np.sin(w * t)])
    gyro = gyro + rng.normal(0, 1e-4, gyro.shape)
    acc = acc + rng.normal(0, 1e-3, acc.shape)
    if kind == "increment":
        return ImuData(t, gyro * dt, acc * dt, kind="increment", source="synthetic")
    return ImuData(t, gyro, acc, kind="rate", source="synthetic")


NAV0 = dict(lla=[np.radians(30.44), np.radians(114.47), 21.0], v_n=[8.0, 6.0, 0.1],
            rpy=np.radians([0.8, -1.5, 37.0]))


def test_mechanize_matches_python_loop_of_numpy_steps():
    """mechanize = compensation + ins_step over the rows, row 0 as the 'previous' increment."""
    imu = turning_imu(n=301)
    nav0 = ins.nav_from(**NAV0)
    bg, ba = np.array([1e-4, -2e-4, 3e-4]), np.array([0.01, -0.02, 0.03])
    sg, sa = np.array([1e-3, -5e-4, 2e-4]), np.array([-1e-3, 2e-3, 5e-4])
    o = ins.InsOptions(gravity_model="grs80_series")
    out = ins.mechanize(imu, nav0, o, gyro_bias=bg, accel_bias=ba, gyro_scale=sg, accel_scale=sa)
    assert out.shape == (301, ins.NAV_SIZE)
    np.testing.assert_array_equal(out[0], nav0)
    nav, mem = nav0.copy(), np.zeros(ins.MEM_SIZE)
    dt0 = imu.t[1] - imu.t[0]
    g_p, a_p = (imu.gyro[0] - bg * dt0) / (1 + sg), (imu.accel[0] - ba * dt0) / (1 + sa)
    worst = 0.0
    for k in range(1, len(imu)):
        dt = imu.t[k] - imu.t[k - 1]
        g_c, a_c = (imu.gyro[k] - bg * dt) / (1 + sg), (imu.accel[k] - ba * dt) / (1 + sa)
        nav, mem = ins.ins_step_numpy(nav, mem, g_c, a_c, g_p, a_p, dt, o)
        g_p, a_p = g_c, a_c
        worst = max(worst, np.abs(earth.lla_to_local_ne(out[k, :3], nav[:3])).max())
        np.testing.assert_allclose(out[k, 3:], nav[3:], rtol=0, atol=1e-11)
    assert worst < 1e-9  # metres after 3 s (measured ~1e-11)


def test_mechanize_compensation_removes_injected_errors():
    imu = turning_imu(n=1001)
    nav0 = ins.nav_from(**NAV0)
    clean = ins.mechanize(imu, nav0)
    bg, ba = np.array([2e-4, -1e-4, 5e-5]), np.array([0.05, -0.03, 0.02])
    sg, sa = np.array([2e-3, -1e-3, 4e-4]), np.array([1e-3, -2e-3, 3e-3])
    dt = np.diff(imu.t, prepend=imu.t[0] - (imu.t[1] - imu.t[0]))[:, None]
    dirty = ImuData(imu.t, imu.gyro * (1 + sg) + bg * dt, imu.accel * (1 + sa) + ba * dt, kind="increment")
    comp = ins.mechanize(dirty, nav0, gyro_bias=bg, accel_bias=ba, gyro_scale=sg, accel_scale=sa)
    ne = earth.lla_to_local_ne(comp[:, :3], clean[-1, :3]) - earth.lla_to_local_ne(clean[:, :3], clean[-1, :3])
    assert np.abs(ne).max() < 1e-8
    np.testing.assert_allclose(comp[:, 3:], clean[:, 3:], rtol=0, atol=1e-11)
    # and without the compensation the errors show (0.05 m/s^2 for 10 s -> metres)
    raw = ins.mechanize(dirty, nav0)
    assert np.abs(earth.lla_to_local_ne(raw[-1, :3], clean[-1, :3])).max() > 1.0


def test_mechanize_rates_equal_trapezoid_increments():
    rates = turning_imu(kind="rate")
    nav0 = ins.nav_from(**NAV0)
    dt = np.diff(rates.t)[:, None]
    dth = np.vstack([np.zeros(3), 0.5 * (rates.gyro[1:] + rates.gyro[:-1]) * dt])
    dv = np.vstack([np.zeros(3), 0.5 * (rates.accel[1:] + rates.accel[:-1]) * dt])
    dth[0], dv[0] = dth[1], dv[1]
    inc = ImuData(rates.t, dth, dv, kind="increment")
    np.testing.assert_array_equal(ins.mechanize(rates, nav0), ins.mechanize(inc, nav0))


def test_mechanize_rates_close_to_exact_increments():
    """Noise-free smooth rates vs their exact integrals: the trapezoidal increments are
    second-order accurate, so the two solutions differ by millimetres after 20 s."""
    n, dt = 2001, 0.01
    t = np.arange(n) * dt
    w = 2 * np.pi * 0.5
    gyro = np.column_stack([0.05 * np.sin(w * t), 0.03 * np.cos(w * t), 0.1 * np.ones(n)])
    acc = np.column_stack([0.5 * np.cos(w * t), 0.3 * np.sin(w * t), -9.79 * np.ones(n)])
    t0 = t - dt
    dth = np.column_stack([0.05 * (np.cos(w * t0) - np.cos(w * t)) / w, 0.03 * (np.sin(w * t) - np.sin(w * t0)) / w,
                           0.1 * dt * np.ones(n)])
    dv = np.column_stack([0.5 * (np.sin(w * t) - np.sin(w * t0)) / w, 0.3 * (np.cos(w * t0) - np.cos(w * t)) / w,
                          -9.79 * dt * np.ones(n)])
    nav0 = ins.nav_from(**NAV0)
    a = ins.mechanize(ImuData(t, gyro, acc, kind="rate"), nav0)
    b = ins.mechanize(ImuData(t, dth, dv, kind="increment"), nav0)
    d = earth.lla_to_local_ne(a[:, :3], b[-1, :3]) - earth.lla_to_local_ne(b[:, :3], b[-1, :3])
    assert np.hypot(d[:, 0], d[:, 1]).max() < 5e-3
    assert np.abs(a[:, 3:6] - b[:, 3:6]).max() < 5e-4
    # and the difference is not zero: the two input kinds are really treated differently
    assert np.abs(a[:, 3:6] - b[:, 3:6]).max() > 1e-7


def test_mechanize_writes_into_given_buffer():
    imu = turning_imu(n=101)
    nav0 = ins.nav_from(**NAV0)
    buf = np.full((101, ins.NAV_SIZE), np.nan)
    res = ins.mechanize(imu, nav0, out=buf)
    assert res is buf
    assert np.all(np.isfinite(buf))
    np.testing.assert_array_equal(buf, ins.mechanize(imu, nav0))


def test_hot_loop_is_allocation_free():
    """The number of numba (NRT) allocations of one mechanize_kernel call does not
    depend on the number of samples (measured 19 for 100 and for 20,000 samples)."""
    code = textwrap.dedent("""
        import numpy as np
        from numba.core.runtime import rtsys
        from terranav.core import ins
        res = []
        for n in (100, 20000):
            t = np.arange(n) * 0.01
            dth = np.full((n, 3), 1e-4); dv = np.tile([0.01, 0.0, -0.098], (n, 1))
            nav0 = ins.nav_from([0.5, 0.2, 100.0], [10.0, 0.0, 0.0], [0.0, 0.0, 0.3])
            out = np.empty((n, ins.NAV_SIZE)); z = np.zeros(3); opts = ins.InsOptions().to_array()
            args = (t, dth, dv, nav0, opts, z, z, z, z, dth[0].copy(), dv[0].copy(), out)
            ins.mechanize_kernel(*args)
            a0 = rtsys.get_allocation_stats()
            ins.mechanize_kernel(*args)
            a1 = rtsys.get_allocation_stats()
            res.append(a1.alloc - a0.alloc)
        print(res[0], res[1])
    """)
    env = dict(os.environ, NUMBA_NRT_STATS="1")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    small, large = map(int, r.stdout.split())
    assert small == large
    assert large < 40


# --- stationary INS -----------------------------------------------------------------------
@pytest.mark.parametrize("lat_deg,rpy_deg,model", [(30.44, (0.0, 0.0, 0.0), "somigliana"),
                                                   (30.44, (0.0, 0.0, 123.0), "grs80_series"),
                                                   (-62.0, (0.0, 0.0, -45.0), "somigliana"),
                                                   (80.0, (2.0, -3.0, 200.0), "grs80_series")])
def test_stationary_ins_with_exact_input_stays_put(lat_deg, rpy_deg, model):
    """At rest the body turns with the Earth: w_ib^b = C_nb w_ie^n, f^b = C_nb [0, 0, -g].
    Fed those increments (100 Hz, 60 s), the full mechanization must not move."""
    dt, n = 0.01, 6001
    lla0 = np.array([np.radians(lat_deg), np.radians(114.47), 250.0])
    C_bn = rotation.euler_to_dcm(np.radians(rpy_deg))
    w_b = C_bn.T @ earth.omega_ie_n(lla0[0])
    f_b = C_bn.T @ np.array([0.0, 0.0, -earth.gravity(lla0[0], lla0[2], model)])
    t = 5000.0 + np.arange(n) * dt
    imu = ImuData(t, np.tile(w_b * dt, (n, 1)), np.tile(f_b * dt, (n, 1)), kind="increment")
    nav0 = ins.nav_from(lla0, [0.0, 0.0, 0.0], np.radians(rpy_deg))
    out = ins.mechanize(imu, nav0, ins.InsOptions(gravity_model=model))
    ne = earth.lla_to_local_ne(out[:, :3], lla0)
    assert np.abs(ne).max() < 1e-3          # < 1 mm over 60 s
    assert np.abs(out[:, 3:6]).max() < 1e-6  # m/s
    att = rotation.quat_to_euler(out[:, 6:10]) - np.radians(rpy_deg)
    assert np.abs(rotation.wrap_angle(att)).max() < 1e-9  # rad


def test_stationary_ins_wrong_gravity_model_drifts_vertically():
    """The same, with the other gravity model in the mechanization: the ~1.4e-6 m/s^2
    difference integrates to ~1.4e-6 * 60^2 / 2 = 2.6 mm vertically -- proves the
    stationary test above is sensitive to micro-g level errors."""
    dt, n = 0.01, 6001
    lla0 = np.array([np.radians(30.44), np.radians(114.47), 250.0])
    f_b = np.array([0.0, 0.0, -earth.gravity(lla0[0], lla0[2], "grs80_series")])
    w_b = earth.omega_ie_n(lla0[0])
    imu = ImuData(np.arange(n) * dt, np.tile(w_b * dt, (n, 1)), np.tile(f_b * dt, (n, 1)), kind="increment")
    out = ins.mechanize(imu, ins.nav_from(lla0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
                        ins.InsOptions(gravity_model="somigliana"))
    dg = earth.gravity(lla0[0], lla0[2], "grs80_series") - earth.gravity(lla0[0], lla0[2], "somigliana")
    # h goes up (specific force exceeds the model's gravity): dh ~ +dg t^2 / 2 (vertical channel
    # instability adds a fraction of a percent over 60 s)
    assert out[-1, ins.H] - lla0[2] == pytest.approx(0.5 * dg * 60.0**2, rel=0.01)


# --- the shared KF-GINS-format benchmark -------------------------------------------------
def load_kfgins_imu(path: Path) -> ImuData:
    """imu.txt: t, dtheta xyz [rad], dvel xyz [m/s] (increments over (t[k-1], t[k]])."""
    a = np.loadtxt(path)
    assert a.ndim == 2 and a.shape[1] == 7, f"{path}: expected 7 columns, got {a.shape}"
    return ImuData(a[:, 0], a[:, 1:4], a[:, 4:7], kind="increment", source=str(path))


def load_kfgins_nav(path: Path):
    """truth.nav: week, t, lat, lon [deg], h [m], vN vE vD [m/s], roll pitch yaw [deg]
    -> t, lla [rad, rad, m], v_n, rpy [rad]."""
    a = np.loadtxt(path)
    assert a.ndim == 2 and a.shape[1] == 11, f"{path}: expected 11 columns, got {a.shape}"
    lla = np.column_stack([np.radians(a[:, 2]), np.radians(a[:, 3]), a[:, 4]])
    return a[:, 1], lla, a[:, 5:8], np.radians(a[:, 8:11])


@pytest.fixture(scope="module")
def bench_10min(bench_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("bench10")
    r = subprocess.run([sys.executable, str(bench_dir / "gen_kfgins_data.py"), "--duration", "600",
                        "--noiseless", "--outdir", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return load_kfgins_imu(out / "imu.txt"), load_kfgins_nav(out / "truth.nav")


def test_bench_noiseless_10min_reproduces_truth(bench_10min):
    """Issue 2: the noiseless run is reproduced to 1 mm horizontally over 10 minutes (the
    C++ reference does 0.14 mm). Measured here: 0.457 mm horizontal, 6.4 um vertical,
    2.5e-6 m/s velocity, 3.3e-8 deg attitude."""
    imu, (t, lla, v_n, rpy) = bench_10min
    assert len(imu) == len(t) == 120001
    np.testing.assert_array_equal(imu.t, t)
    nav0 = ins.nav_from(lla[0], v_n[0], rpy[0])
    out = ins.mechanize(imu, nav0, ins.InsOptions(gravity_model="grs80_series"))
    ne = earth.lla_to_local_ne(out[:, :3], lla[0]) - earth.lla_to_local_ne(lla, lla[0])
    horiz = np.hypot(ne[:, 0], ne[:, 1])
    assert horiz.max() < 1e-3                      # the number
    assert horiz.max() < 0.6e-3                    # regression guard just above the measured 0.457 mm
    assert np.abs(ne[:, 2]).max() < 5e-5           # measured 6.4e-6 m
    assert np.abs(out[:, 3:6] - v_n).max() < 5e-6  # measured 2.5e-6 m/s
    att = np.degrees(rotation.wrap_angle(rotation.quat_to_euler(out[:, 6:10]) - rpy))
    assert np.abs(att).max() < 1e-7                # degrees; measured 3.3e-8 (truth rounding 5e-9)
    # the vehicle really moved: ~5 km and 2 full left/right turn cycles
    assert np.hypot(*earth.lla_to_local_ne(lla[-1], lla[0])[:2]) > 1000.0


def test_bench_with_other_gravity_model_is_worse(bench_10min):
    """The benchmark is sensitive: with WGS-84 Somigliana gravity (1.4e-6 m/s^2 off) the
    10-min horizontal error grows beyond 1 mm (measured 6.4 mm) -- the test above is not
    passing by accident."""
    imu, (t, lla, v_n, rpy) = bench_10min
    out = ins.mechanize(imu, ins.nav_from(lla[0], v_n[0], rpy[0]), ins.InsOptions(gravity_model="somigliana"))
    ne = earth.lla_to_local_ne(out[:, :3], lla[0]) - earth.lla_to_local_ne(lla, lla[0])
    assert np.hypot(ne[:, 0], ne[:, 1]).max() > 2e-3


# --- bad input ----------------------------------------------------------------------------
def _good(n=50, dt=0.01):
    t = np.arange(n) * dt
    gyro = np.tile([0.01, -0.02, 0.1], (n, 1))
    acc = np.tile([0.3, 0.1, -9.8], (n, 1))
    return t, gyro, acc


@pytest.mark.parametrize("which,field", [("t", "time"), ("gyro", "gyro"), ("accel", "accel")])
def test_imu_nan_is_rejected_with_row(which, field):
    t, g, a = _good()
    arrays = dict(t=t, gyro=g, accel=a)
    if which == "t":
        arrays["t"][17] = np.nan
    else:
        arrays[which][17, 1] = np.nan
    with pytest.raises(InputError) as e:
        ImuData(arrays["t"], arrays["gyro"], arrays["accel"], source="imu.csv")
    assert e.value.field == field and e.value.line == 18 and e.value.source == "imu.csv"
    assert "non-finite" in str(e.value) and "line 18" in str(e.value) and field in str(e.value)


@pytest.mark.parametrize("bad", ["repeat", "backwards"])
def test_imu_non_increasing_time(bad):
    t, g, a = _good()
    t[20] = t[19] if bad == "repeat" else t[19] - 0.5
    with pytest.raises(InputError, match="time not increasing") as e:
        ImuData(t, g, a)
    assert e.value.line == 21 and e.value.field == "time"


@pytest.mark.parametrize("which,shape", [("gyro", (50, 2)), ("gyro", (3, 50)), ("accel", (50,)),
                                         ("accel", (50, 3, 1)), ("t", (50, 1))])
def test_imu_wrong_shapes(which, shape):
    t, g, a = _good()
    arrays = dict(t=t, gyro=g, accel=a)
    arrays[which] = np.zeros(shape)
    with pytest.raises(InputError, match=r"expected shape") as e:
        ImuData(arrays["t"], arrays["gyro"], arrays["accel"])
    assert e.value.field == {"t": "time"}.get(which, which)


def test_imu_length_mismatch_and_too_short():
    t, g, a = _good()
    with pytest.raises(InputError, match="lengths differ"):
        ImuData(t, g[:-1], a)
    with pytest.raises(InputError, match="at least 2"):
        ImuData(t[:1], g[:1], a[:1])
    with pytest.raises(InputError, match="kind"):
        ImuData(t, g, a, kind="rates")


def test_imu_gyro_in_degrees_is_rejected():
    t, g, a = _good()
    g[10] = [0.0, 0.0, 90.0]  # a 90 deg/s turn given in deg/s
    with pytest.raises(InputError, match="deg/s") as e:
        ImuData(t, g, a)
    assert e.value.field == "gyro"


def test_imu_increments_given_as_rates_are_rejected():
    t, g, a = _good()
    with pytest.raises(InputError, match="not a velocity increment") as e:
        ImuData(t, g, a, kind="increment")
    assert e.value.field == "accel"


def test_imu_rates_given_as_increments_are_rejected():
    t, g, a = _good()
    with pytest.raises(InputError, match="accel"):
        ImuData(t, g * 0.01, a * 0.01, kind="rate")


def test_imu_accel_in_g_is_rejected():
    """The unit check's own message says 'is it in g' but the median |f| of 1.0 passes the
    0.3 m/s^2 lower bound. A land vehicle's median specific-force magnitude is ~9.8."""
    t, g, a = _good()
    with pytest.raises(InputError, match="accel"):
        ImuData(t, g, a / 9.80665, kind="rate")


def test_imu_gyro_increments_in_degrees_are_rejected():
    """A 60 deg/s turn as degree increments at 100 Hz: 0.6 'rad' per 10 ms = 60 rad/s,
    beyond any 2000 deg/s gyro -- detectable like the rate check."""
    t, g, a = _good()
    dth_deg = np.degrees(g * 0.01)
    dth_deg[10:20, 2] = 60.0 * 0.01
    with pytest.raises(InputError, match="gyro"):
        ImuData(t, dth_deg, a * 0.01, kind="increment")


def test_imu_rates_given_as_increments_at_10hz_are_rejected():
    t, g, a = _good(dt=0.1)
    with pytest.raises(InputError, match="accel"):
        ImuData(t, g, a, kind="increment")


def test_nav_from_bad_input():
    with pytest.raises(InputError, match="not finite"):
        ins.nav_from([0.5, np.nan, 10.0], [0, 0, 0], [0, 0, 0])
    with pytest.raises(InputError, match="not finite"):
        ins.nav_from([0.5, 0.2, 10.0], [0, np.inf, 0], [0, 0, 0])
    with pytest.raises(InputError, match="degrees") as e:
        ins.nav_from([30.44, 114.47, 21.0], [0, 0, 0], [0, 0, 0])
    assert e.value.field == "lat"
    with pytest.raises(InputError, match="gravity model"):
        ins.InsOptions(gravity_model="egm96").to_array()


@pytest.mark.parametrize("kwargs,what", [
    (dict(lla=[0.5, 0.2], v_n=[0, 0, 0], rpy=[0, 0, 0]), "lla"),
    (dict(lla=[0.5, 0.2, 1.0], v_n=[0, 0], rpy=[0, 0, 0]), "v_n"),
    (dict(lla=[0.5, 0.2, 1.0], v_n=[0, 0, 0], q_bn=[1.0, 0, 0]), "q_bn"),
    (dict(lla=[0.5, 0.2, 1.0], v_n=[0, 0, 0]), "rpy"),
    # degrees that slip through the latitude check: Singapore (1.35 deg, 103.8 deg)
    (dict(lla=[1.35, 103.8, 15.0], v_n=[0, 0, 0], rpy=[0, 0, 0]), "lon"),
    # attitude in degrees (yaw 45 'rad')
    (dict(lla=[0.5, 0.2, 1.0], v_n=[0, 0, 0], rpy=[0.8, -1.5, 45.0]), "rpy"),
])
def test_nav_from_bad_input_not_yet_detected(kwargs, what):
    with pytest.raises(InputError, match=what):
        ins.nav_from(**kwargs)


def test_mechanize_bad_nav0_shape():
    imu = turning_imu(n=20)
    with pytest.raises(InputError, match="shape") as e:
        ins.mechanize(imu, np.zeros(9))
    assert e.value.field == "nav0"


@pytest.mark.parametrize("case", ["nan_nav0", "deg_nav0", "bias_shape", "bias_nan", "scale_minus_one",
                                  "not_imudata"])
def test_mechanize_bad_input_not_yet_detected(case):
    imu = turning_imu(n=20)
    nav0 = ins.nav_from(**NAV0)
    kw = {}
    if case == "nan_nav0":
        nav0[ins.VN] = np.nan
    elif case == "deg_nav0":
        nav0[ins.LAT] = 30.44
    elif case == "bias_shape":
        kw["gyro_bias"] = [1e-4, 2e-4]
    elif case == "bias_nan":
        kw["accel_bias"] = [0.0, np.nan, 0.0]
    elif case == "scale_minus_one":
        kw["accel_scale"] = [-1.0, 0.0, 0.0]
    elif case == "not_imudata":
        imu = (imu.t, imu.gyro, imu.accel)
    with pytest.raises(InputError):
        ins.mechanize(imu, nav0, **kw)


def test_misalignment_matrix_compensation_undoes_a_known_misalignment():
    """Corrupt a turning IMU record with a known non-orthogonal matrix T and bias; the
    mechanization with M = inv(T) reproduces the clean run."""
    imu = turning_imu(n=2000)
    nav0 = ins.nav_from(**NAV0)
    clean = ins.mechanize(imu, nav0)
    T = np.array([[1.0, 2e-3, -1e-3], [0.5e-3, 1.0005, 3e-3], [-2e-3, 1e-3, 0.999]])
    bg = np.array([1e-4, -2e-4, 3e-4])
    bad = ImuData(imu.t, imu.gyro @ T.T + bg * 0.01, imu.accel @ T.T, kind=imu.kind)  # increments, dt = 0.01 s
    fixed = ins.mechanize(bad, nav0, gyro_bias=bg, gyro_matrix=np.linalg.inv(T), accel_matrix=np.linalg.inv(T))
    raw = ins.mechanize(bad, nav0)
    assert np.abs(fixed[:, 3:6] - clean[:, 3:6]).max() < 1e-9
    assert np.abs(raw[:, 3:6] - clean[:, 3:6]).max() > 1e-3
    with pytest.raises(InputError, match="gyro_matrix"):
        ins.mechanize(bad, nav0, gyro_matrix=np.zeros((3, 3)))
