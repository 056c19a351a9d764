"""Streaming navigation (terranav.engine.streaming) against the batch run on the same simulated
drive: in-order pushes, packets, late and out-of-order measurements, every state layout,
and checkpoint / resume (terranav.engine.checkpoint)."""

from __future__ import annotations

import numpy as np
import pytest
from _sim_drives import tactical_streams

from terranav.core import ins
from terranav.engine.checkpoint import load_state, save_state
from terranav.core.exceptions import ConfigError, InputError
from terranav.core.filter_config import FilterConfig
from terranav.core.imu import filter_noise
from terranav.engine.navigator import Navigator
from terranav.engine.streaming import GnssFix, ImuSample, OdometerSample, StreamNavigator


@pytest.fixture(scope="module")
def drive():
    """120 s of a simulated drive: tactical IMU at 100 Hz, 5 Hz GNSS (pos + vel), 10 Hz odometer."""
    return tactical_streams(120.0, seed=3)


def config(**kw):
    base = dict(noise=filter_noise("tactical", scale_factors=kw.get("scale_factors", False)),
                init_att_std=np.radians([0.1, 0.1, 0.5]), init_pos_std=np.full(3, 1.0),
                init_vel_std=np.full(3, 0.1))
    base.update(kw)
    return FilterConfig(**base)


def messages(imu, gnss, odo, gnss_delay=0.0, odo_delay=0.0):
    """All samples as push messages, ordered by arrival (measurement time + delay;
    IMU samples arrive at their stamp, aiding before an IMU sample of the same time)."""
    msgs = [(imu.t[k], 1, ImuSample(imu.t[k], imu.gyro[k], imu.accel[k])) for k in range(len(imu.t))]
    if gnss is not None:
        msgs += [(gnss.t[i] + gnss_delay, 0, GnssFix(gnss.t[i], gnss.lla[i], gnss.std_ned[i], gnss.vel_n[i],
                                                     gnss.vel_std[i])) for i in range(len(gnss))]
    if odo is not None:
        sd = odo.std if odo.std is not None else [None] * len(odo)
        msgs += [(odo.t[i] + odo_delay, 0, OdometerSample(odo.t[i], odo.speed[i], sd[i])) for i in range(len(odo))]
    msgs.sort(key=lambda m: (m[0], m[1]))
    return [m[2] for m in msgs]


def stream(cfg, nav0, msgs, **kw):
    sn = StreamNavigator(cfg, nav0, imu_kind="increment", **kw)
    for m in msgs:
        sn.push(m)
    return sn


def assert_same(sol_s, sol_b, tol=1e-9):
    assert sol_s.nav.shape == sol_b.nav.shape
    np.testing.assert_allclose(sol_s.nav, sol_b.nav, rtol=0, atol=tol)
    np.testing.assert_allclose(sol_s.std, sol_b.std, rtol=0, atol=tol)
    np.testing.assert_array_equal(sol_s.flags, sol_b.flags)
    np.testing.assert_array_equal(sol_s.updates.kind, sol_b.updates.kind)
    np.testing.assert_array_equal(sol_s.updates.accepted, sol_b.updates.accepted)
    np.testing.assert_allclose(sol_s.updates.nis, sol_b.updates.nis, rtol=0, atol=tol)


LAYOUTS = {
    "15": dict(),
    "21+smoother": dict(scale_factors=True, smoother=True),
    "TD+OS+MA+NHC": dict(estimate_time_offset=True, estimate_odometer_scale=True, estimate_mounting=True,
                         use_nhc=True),
    "open-loop, P every 10": dict(closed_loop=False, cov_every=10),
}


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_stream_equals_batch(drive, name):
    imu, gnss, odo, truth, nav0 = drive
    cfg = config(**LAYOUTS[name])
    sol_b = Navigator(cfg).run(imu, nav0, gnss=gnss, odometer=odo)
    sn = stream(cfg, nav0, messages(imu, gnss, odo))
    sol_s = sn.solution()
    assert sn.rollbacks == 0
    assert sn.rejections == {}
    assert_same(sol_s, sol_b)
    # the per-push solution is the batch solution at that epoch
    np.testing.assert_array_equal(sn.current.nav, sol_b.nav[-1])
    if cfg.smoother:
        np.testing.assert_allclose(sol_s.smoothed_nav, sol_b.smoothed_nav, rtol=0, atol=1e-9)
    # and it is a sane solution: within a few metres of the truth
    err = np.abs(sol_s.nav[:, 0] - truth.lla[:, 0]) * 6.4e6
    assert err.max() < 10.0


def test_late_and_out_of_order_measurements_equal_batch(drive):
    """GNSS 0.25 s late, odometer 0.12 s late (so arriving out of order with respect to
    the GNSS and the IMU): re-processed from stored states, the final solution equals
    the batch run."""
    imu, gnss, odo, _, nav0 = drive
    cfg = config()
    sol_b = Navigator(cfg).run(imu, nav0, gnss=gnss, odometer=odo)
    sn = stream(cfg, nav0, messages(imu, gnss, odo, gnss_delay=0.25, odo_delay=0.12))
    assert sn.rollbacks > len(gnss) // 2
    assert sn.rejections == {}
    assert_same(sn.solution(), sol_b)


def test_too_late_measurements_rejected_and_counted(drive):
    imu, gnss, odo, _, nav0 = drive
    from terranav.engine.health import HealthConfig
    cfg = config()
    sn = stream(cfg, nav0, messages(imu, gnss, None, gnss_delay=1.5), health=HealthConfig(latency_s=1.0))
    # newest IMU sample when a fix arrives: 10 ms before its arrival (or the last one)
    newest = np.minimum(gnss.t + 1.49, imu.t[-1])
    assert sn.rejections["gnss_too_late"] == int(np.sum(newest - gnss.t > 1.0 + 1e-9))
    assert sn.accepted["gnss"] == len(gnss) - sn.rejections["gnss_too_late"]
    assert np.isfinite(sn.current.nav).all()


def test_packets_equal_single_samples(drive):
    imu, gnss, odo, _, nav0 = drive
    cfg = config()
    ref = stream(cfg, nav0, messages(imu, gnss, odo)).solution()
    sn = StreamNavigator(cfg, nav0, imu_kind="increment")
    gi = oi = 0
    K = 37
    for k0 in range(0, len(imu.t), K):
        k1 = min(len(imu.t), k0 + K)
        while gi < len(gnss) and gnss.t[gi] <= imu.t[k1 - 1]:
            sn.push_gnss(gnss.t[gi], gnss.lla[gi], gnss.std_ned[gi], gnss.vel_n[gi], gnss.vel_std[gi])
            gi += 1
        while oi < len(odo) and odo.t[oi] <= imu.t[k1 - 1]:
            sn.push_odometer(odo.t[oi], odo.speed[oi], None if odo.std is None else odo.std[oi])
            oi += 1
        sn.push_imu_block(imu.t[k0:k1], imu.gyro[k0:k1], imu.accel[k0:k1])
    assert_same(sn.solution(), ref, tol=0.0)


def test_rate_kind_stream_equals_batch(drive):
    imu, gnss, odo, _, nav0 = drive
    dt = np.diff(imu.t, prepend=imu.t[0] - 0.01)[:, None]
    from terranav.core.types import ImuData
    imu_r = ImuData(imu.t, imu.gyro / dt, imu.accel / dt, kind="rate")
    cfg = config()
    sol_b = Navigator(cfg).run(imu_r, nav0, gnss=gnss)
    sn = StreamNavigator(cfg, nav0, imu_kind="rate")
    for m in messages(imu_r, gnss, None):
        sn.push(m)
    assert_same(sn.solution(), sol_b)


@pytest.mark.parametrize("keep_history", [True, False])
def test_checkpoint_resume_is_bit_identical(drive, tmp_path, keep_history):
    imu, gnss, odo, _, nav0 = drive
    cfg = config(smoother=keep_history)
    msgs = messages(imu, gnss, odo, gnss_delay=0.2)
    full = stream(cfg, nav0, msgs, keep_history=keep_history)
    half = len(msgs) // 2 + 3
    sn = stream(cfg, nav0, msgs[:half], keep_history=keep_history)
    path = tmp_path / "nav.ckpt.npz"
    sn.save(path)
    assert not [p for p in tmp_path.iterdir() if p.name != path.name]  # no temporary left behind
    del sn
    sn2 = StreamNavigator.resume(path, cfg)
    for m in msgs[half:]:
        sn2.push(m)
    assert sn2.state.equal(full.state)
    np.testing.assert_array_equal(sn2.current.nav, full.current.nav)
    assert sn2.update_counts() == full.update_counts()
    if keep_history:
        a, b = sn2.solution(), full.solution()
        np.testing.assert_array_equal(a.nav, b.nav)
        np.testing.assert_array_equal(a.std, b.std)
        np.testing.assert_array_equal(a.smoothed_nav, b.smoothed_nav)
        np.testing.assert_array_equal(a.updates.nis, b.updates.nis)


def test_checkpoint_refuses_other_config_and_garbage(drive, tmp_path):
    imu, gnss, odo, _, nav0 = drive
    cfg = config()
    sn = stream(cfg, nav0, messages(imu, gnss, odo)[:500])
    path = tmp_path / "a.npz"
    sn.save(path)
    with pytest.raises(ConfigError):
        StreamNavigator.resume(path, config(gnss_vel_sigma=0.3))
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError):
        StreamNavigator.resume(bad, cfg)
    save_state(tmp_path / "s.npz", sn.state, cfg)
    st = load_state(tmp_path / "s.npz", cfg)
    assert st.equal(sn.state)
    with pytest.raises(InputError):
        load_state(path, cfg)  # a stream checkpoint is not a bare state


def test_unsupported_streaming_config():
    nav0 = ins.nav_from([0.7, 1.3, 100.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ConfigError):
        StreamNavigator(FilterConfig(zupt_source="imu"), nav0)
    with pytest.raises(ConfigError):
        StreamNavigator(FilterConfig(odometer_max_rate=10.0), nav0)
    with pytest.raises(InputError):
        StreamNavigator(FilterConfig(), nav0).push("imu")


@pytest.mark.parametrize("K", [1, 7, 10, 100])
def test_faulty_packets_equal_faulty_single_samples(drive, K):
    """IMU faults (NaN, duplicate and backward stamps, a 0.3 s gap, frozen output) inside
    packets: same solution and the same rejection counts as pushing the same faulty stream
    one sample at a time (to rounding: a packet that spans the gap holds the increments in
    one vectorized step, measured 2e-12 apart)."""
    imu, gnss, odo, _, nav0 = drive
    n = 6000
    t, g, a = imu.t[:n].copy(), imu.gyro[:n].copy(), imu.accel[:n].copy()
    g[1234] = np.nan                                   # non-finite sample
    t[2345] = t[2344]                                  # duplicate stamp
    t[3456] = t[3455] - 0.004                          # backward stamp
    keep = np.ones(n, bool)
    keep[4000:4030] = False                            # a 0.3 s gap
    g[5000:5012] = g[4999]                             # frozen output
    a[5000:5012] = a[4999]
    t, g, a = t[keep], g[keep], a[keep]
    cfg = config()

    def run(packet):
        sn = StreamNavigator(cfg, nav0, imu_kind="increment")
        gi = 0
        for k0 in range(0, len(t), packet):
            k1 = min(len(t), k0 + packet)
            while gi < len(gnss) and gnss.t[gi] <= t[k1 - 1]:
                sn.push_gnss(gnss.t[gi], gnss.lla[gi], gnss.std_ned[gi], gnss.vel_n[gi], gnss.vel_std[gi])
                gi += 1
            if packet == 1:
                sn.push_imu(t[k0], g[k0], a[k0])
            else:
                sn.push_imu_block(t[k0:k1], g[k0:k1], a[k0:k1])
        return sn

    single, packets = run(1), run(K)
    assert_same(packets.solution(), single.solution(), tol=1e-9)
    assert packets.rejections == single.rejections
    rej = single.rejections
    assert sum(rej.values()) >= 3 if isinstance(rej, dict) else len(rej) >= 3
    assert np.all(np.isfinite(single.solution().nav))


def test_compiled_entry_call_equals_dispatcher_call(drive, monkeypatch):
    """The per-push kernel call goes through run_filter's compiled entry point (no per-call
    argument typing, terranav.engine.compile_stage.compiled_entry); the result is the one of
    the plain dispatcher call, bit for bit, with late GNSS (re-processing) included."""
    from terranav.engine import streaming
    from terranav.engine.filter_kernel import run_filter

    imu, gnss, odo, _, nav0 = drive
    cfg = config(use_nhc=True, estimate_odometer_scale=True)
    msgs = messages(imu, gnss, odo, gnss_delay=0.15)
    fast = stream(cfg, nav0, msgs)
    assert fast._entry is not None and fast._entry is not run_filter   # the entry point was used
    monkeypatch.setattr(streaming, "compiled_entry", lambda dispatcher, args: None)   # every call typed
    plain = stream(cfg, nav0, msgs)
    assert plain._entry is None
    assert fast.rollbacks == plain.rollbacks > 0
    assert fast.state.equal(plain.state)
    a, b = fast.solution(), plain.solution()
    assert_same(a, b, tol=0.0)
    np.testing.assert_array_equal(a.updates.innovation, b.updates.innovation)
