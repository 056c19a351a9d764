"""Navigation faults (issue #13 "Navigation faults", issue #15 point 4), on simulated drives
with injected faults: a GNSS receiver far off is never re-initialized onto and every epoch
it affects is flagged untrusted with an honest sigma; a filter that really diverged still
re-initializes; an IMU data gap with the other sensors running keeps its stamps, a clock
jump of every stream is still re-based, and an undecidable step keeps the stamps and is
flagged."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _sim_drives import horizontal_error, tactical_streams  # noqa: E402
from _sim_drives import tactical_config as config  # noqa: E402

from terranav.core import earth  # noqa: E402
from terranav.engine.filter_kernel import FL_IMU_GAP, FL_REINIT, FL_UNTRUSTED  # noqa: E402
from terranav.io import writers  # noqa: E402
from terranav.engine.navigator import Navigator  # noqa: E402
from terranav.engine.streaming import StreamNavigator  # noqa: E402
from terranav.core.types import GnssData  # noqa: E402


@pytest.fixture(scope="module")
def drive():
    return tactical_streams(100.0, seed=21)




@pytest.fixture(scope="module")
def far_off(drive):
    """The receiver 1000 km north for 20 s (fixes at 40.0 .. 59.8 s)."""
    imu, gnss, _, truth, nav0 = drive
    lla = gnss.lla.copy()
    bad = (gnss.t >= 40.0) & (gnss.t < 60.0)
    lla[bad, 0] += 1.0e6 / float(earth.radii(lla[0, 0])[0])
    sol = Navigator(config()).run(imu, nav0, gnss=GnssData(gnss.t, lla, gnss.std_ned, gnss.vel_n, gnss.vel_std))
    return sol, truth, int(bad.sum())


def test_receiver_1000_km_off_for_20_s_is_not_reinitialized_onto(far_off):
    sol, truth, n_bad = far_off
    kc = sol.info["health"]["counters"]
    assert kc["reinit_gnss"] == 0 and not (sol.flags & FL_REINIT).any()
    assert kc["gnss_jump"] >= 1 and kc["reinit_refused"] == 1
    bad_upd = (sol.updates.kind == 0) & (sol.updates.t >= 40.0) & (sol.updates.t < 60.0)
    assert bad_upd.sum() == n_bad and not sol.updates.accepted[bad_upd].any()
    err = horizontal_error(sol.nav, truth.lla)
    sig_h = np.hypot(sol.std[:, 0], sol.std[:, 1])
    t = sol.t
    affected = (t >= 40.0) & (t < 60.0)
    # every epoch coasting on the rejected fixes is flagged; trusted again after them
    assert (sol.flags[affected] & FL_UNTRUSTED).all()
    assert not (sol.flags[(t > 60.5) & (t < 90.0)] & FL_UNTRUSTED).any()
    # the solution stays on the INS (metres, not 1000 km) and its stated sigma is honest
    print(f"\n1000 km fault: max horizontal error {err[affected].max():.3f} m, max error / sigma_h "
          f"{(err[affected] / sig_h[affected]).max():.2f}, sigma_h at the end {sig_h[affected][-1]:.3f} m")
    assert err[affected].max() < 2.0
    assert (err[affected] < 3.0 * sig_h[affected]).all()


def test_untrusted_column_written_to_solution_csv(far_off, tmp_path):
    sol = far_off[0]
    p = tmp_path / "solution.csv"
    writers.write_csv(p, sol.trajectory())
    header = p.read_text().split("\n", 1)[0].split(",")
    assert "untrusted" in header and "flags" in header
    back = writers.read_csv(p)
    u = (sol.flags & FL_UNTRUSTED) != 0
    assert np.array_equal(back.extra["untrusted"] != 0, u) and u.sum() > 90
    assert np.array_equal(back.extra["flags"].astype(np.int64), sol.flags)


def test_really_diverged_filter_is_reinitialized(drive):
    """Initial position 500 m off with a stated 1 m sigma: the fixes are consistent with
    each other and far beyond their noise, so the filter re-initializes onto them."""
    imu, gnss, _, truth, nav0 = drive
    nav_bad = nav0.copy()
    nav_bad[0] += 500.0 / float(earth.radii(nav0[0])[0])
    sol = Navigator(config()).run(imu, nav_bad, gnss=gnss)
    kc = sol.info["health"]["counters"]
    assert kc["reinit_gnss"] == 1
    ev = [e for e in sol.info["health"]["events"] if e["kind"] == "reinit_gnss"]
    t_re = ev[0]["t_s"]
    assert t_re < 5.0
    err = horizontal_error(sol.nav, truth.lla)
    t = sol.t
    assert err[t < t_re].min() > 100.0 and (sol.flags[(t > 0.5) & (t < t_re)] & FL_UNTRUSTED).all()
    assert err[t > t_re + 5.0].max() < 2.0
    assert not (sol.flags[t > t_re + 5.0] & FL_UNTRUSTED).any()


def _merged(imu, gnss, odo, imu_keep=None, imu_shift=None, aid_shift=None):
    """Messages in arrival (time) order: (t, order, kind, payload)."""
    msgs = []
    for k in range(len(imu.t)):
        if imu_keep is not None and not imu_keep[k]:
            continue
        tk = imu.t[k] + (imu_shift(imu.t[k]) if imu_shift else 0.0)
        msgs.append((imu.t[k], 1, "imu", (tk, imu.gyro[k], imu.accel[k])))
    if gnss is not None:
        for i in range(len(gnss.t)):
            ti = gnss.t[i] + (aid_shift(gnss.t[i]) if aid_shift else 0.0)
            msgs.append((gnss.t[i], 0, "gnss", (ti, gnss.lla[i], gnss.std_ned[i], gnss.vel_n[i], gnss.vel_std[i])))
    if odo is not None:
        for i in range(len(odo.t)):
            ti = odo.t[i] + (aid_shift(odo.t[i]) if aid_shift else 0.0)
            msgs.append((odo.t[i], 0, "odo", (ti, odo.speed[i], None if odo.std is None else odo.std[i])))
    msgs.sort(key=lambda m: (m[0], m[1]))
    return msgs


def _stream(msgs, nav0, health=None):
    sn = StreamNavigator(config(), nav0, imu_kind="increment", health=health)
    push = {"imu": sn.push_imu, "gnss": sn.push_gnss, "odo": sn.push_odometer}
    for _, _, kind, p in msgs:
        push[kind](*p)
    return sn


def test_imu_data_gap_with_gnss_running_keeps_the_stamps(drive):
    """10 s without IMU data (against max_gap_s = 5 s) while GNSS and odometer run on: a
    data gap, not a clock jump -- every output keeps its own stamp."""
    imu, gnss, odo, truth, nav0 = drive
    keep = ~((imu.t > 30.0) & (imu.t <= 40.0))
    sn = _stream(_merged(imu, gnss, odo, imu_keep=keep), nav0)
    assert sn.rejections["imu_data_gap"] == 1 and sn.rejections["imu_clock_jump"] == 0
    assert sn._clock_offset == 0.0
    sol = sn.solution()
    assert np.array_equal(sol.t, imu.t[keep])
    err = horizontal_error(sol.nav, truth.lla[keep])
    t = sol.t
    k_gap = int(np.searchsorted(t, 40.0))
    assert sol.flags[k_gap] & FL_IMU_GAP
    # untrusted for as long again as the gap lasted (the attitude re-converges)
    assert (sol.flags[(t >= 40.0) & (t < 50.0)] & FL_UNTRUSTED).all()
    print(f"\n10 s IMU data gap: horizontal error at the stamped time just after it {err[k_gap]:.3f} m, "
          f"max over 40-60 s {err[(t > 40.0) & (t < 60.0)].max():.3f} m")
    # (taken as a clock jump, every later output was stamped 10 s early: 110-150 m off at
    # its stamp on this drive)
    assert err[k_gap] < 10.0 and err[(t > 48.0) & (t < 100.0)].max() < 2.0


def test_clock_jump_of_every_stream_is_rebased(drive):
    """Every clock +1000 s from 30 s on: a clock jump (no aiding stamped inside the step,
    aiding on the jumped clock): re-based, the solution continuous."""
    imu, gnss, odo, truth, nav0 = drive
    shift = lambda tt: 1000.0 if tt > 30.0 else 0.0  # noqa: E731
    sn = _stream(_merged(imu, gnss, odo, imu_shift=shift, aid_shift=shift), nav0)
    assert sn.rejections["imu_clock_jump"] == 1 and sn.rejections["imu_data_gap"] == 0
    assert abs(sn._clock_offset + 1000.0) < 0.02
    sol = sn.solution()
    assert len(sol.t) == len(imu.t) and np.diff(sol.t).max() < 0.03
    err = horizontal_error(sol.nav, truth.lla)
    assert err[sol.t > 35.0].max() < 2.0
    assert sol.info["rejected_inputs"].get("gnss_too_late", 0) == 0


def test_ambiguous_forward_step_keeps_the_stamps_and_flags(drive):
    """IMU alone (no other clock to compare with) steps 10 s forward: ambiguous; the stamps
    of the source are kept and the step is flagged."""
    imu, _, _, _, nav0 = drive
    n = int(np.searchsorted(imu.t, 25.0))
    keep = ~((imu.t > 10.0) & (imu.t <= 20.0))
    keep[n:] = False
    sn = _stream(_merged(imu, None, None, imu_keep=keep), nav0)
    assert sn.rejections["imu_gap_ambiguous"] == 1 and sn.rejections["imu_clock_jump"] == 0
    sol = sn.solution()
    assert np.array_equal(sol.t, imu.t[keep])
    k_gap = int(np.searchsorted(sol.t, 20.0))
    assert sol.flags[k_gap] & FL_IMU_GAP and (sol.flags[k_gap:] & FL_UNTRUSTED).all()
    assert any(e["kind"] == "imu_gap_ambiguous" for e in sol.info["health"]["events"])


def test_checkpoint_inside_a_data_gap_resumes_bit_identically(drive, tmp_path):
    """Saved while the IMU is silent and while the samples after the step are held for
    evidence: the resumed run takes the same decision and the same numbers."""
    imu, gnss, odo, _, nav0 = drive
    keep = ~((imu.t > 30.0) & (imu.t <= 40.0))
    keep[int(np.searchsorted(imu.t, 50.0)):] = False
    msgs = _merged(imu, gnss, odo, imu_keep=keep)
    full = _stream(msgs, nav0)
    t_msg = np.array([m[0] for m in msgs])
    first_after = int(np.nonzero((t_msg > 40.0) & np.array([m[2] == "imu" for m in msgs]))[0][0])
    for split in (int(np.searchsorted(t_msg, 35.0)), first_after + 2):
        sn = _stream(msgs[:split], nav0)
        path = tmp_path / f"gap{split}.npz"
        sn.save(path)
        sn2 = StreamNavigator.resume(path, config())
        push = {"imu": sn2.push_imu, "gnss": sn2.push_gnss, "odo": sn2.push_odometer}
        for _, _, kind, p in msgs[split:]:
            push[kind](*p)
        assert sn2.state.equal(full.state) and sn2.rejections == full.rejections
        a, b = sn2.solution(), full.solution()
        np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_array_equal(a.nav, b.nav)
        np.testing.assert_array_equal(a.flags, b.flags)


def test_streamed_far_off_receiver_equals_batch(drive, far_off):
    """The GNSS supervision is in the kernel: the streamed run of the 1000 km fault gives
    the batch numbers and flags."""
    imu, gnss, _, _, nav0 = drive
    lla = gnss.lla.copy()
    bad = (gnss.t >= 40.0) & (gnss.t < 60.0)
    lla[bad, 0] += 1.0e6 / float(earth.radii(lla[0, 0])[0])
    g2 = GnssData(gnss.t, lla, gnss.std_ned, gnss.vel_n, gnss.vel_std)
    sol_s = _stream(_merged(imu, g2, None), nav0).solution()
    sol_b = far_off[0]
    np.testing.assert_allclose(sol_s.nav, sol_b.nav, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol_s.std, sol_b.std, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(sol_s.flags, sol_b.flags)
    assert sol_s.info["health"]["counters"] == sol_b.info["health"]["counters"]


def test_persistent_shift_is_followed_once_the_possible_drift_covers_it(drive):
    """A receiver shifted 100 m for good (a datum change, or the INS was wrong): refused
    while the drift possible since the last good fix is smaller than the shift, then
    re-initialized onto it (logged and flagged, never silent)."""
    imu, gnss, _, truth, nav0 = drive
    lla = gnss.lla.copy()
    shifted = gnss.t >= 30.0
    lla[shifted, 1] += 100.0 / (float(earth.radii(lla[0, 0])[1]) * np.cos(lla[0, 0]))
    sol = Navigator(config()).run(imu, nav0, gnss=GnssData(gnss.t, lla, gnss.std_ned, gnss.vel_n, gnss.vel_std))
    h = sol.info["health"]
    assert h["counters"]["reinit_gnss"] == 1 and h["counters"]["gnss_jump"] == 1
    t_re = next(e["t_s"] for e in h["events"] if e["kind"] == "reinit_gnss")
    # drift bound 5 sigma + 0.5 T + 0.05 T^2 reaches 100 m after about 30-40 s
    assert 55.0 < t_re < 80.0
    t = sol.t
    assert (sol.flags[(t >= 30.0) & (t <= t_re)] & FL_UNTRUSTED).all()
    assert (sol.flags[(t >= t_re) & (t < t_re + 0.01)] & FL_REINIT).any()
    ne_s = earth.lla_to_local_ne(sol.nav[:, :3], truth.lla[0])
    ne_t = earth.lla_to_local_ne(truth.lla, truth.lla[0])
    east_off = ne_s[:, 1] - ne_t[:, 1]
    assert np.abs(east_off[(t > 31.0) & (t < t_re)]).max() < 2.0        # on the INS while refused
    assert np.abs(east_off[t > t_re + 5.0] - 100.0).max() < 2.0          # on the shifted fixes after
