"""Robustness of the streaming and batch navigators under timing faults, sensor faults and
bad data (issue 7): every bad input is detected, rejected or flagged, counted and
reported; no solution is lost (no NaN, bounded error against the simulated truth)."""

from __future__ import annotations

import numpy as np
import pytest
from _sim_drives import horizontal_error, tactical_streams
from _sim_drives import tactical_config as config

from terranav.core import earth
from terranav.engine.filter_kernel import (FL_COV_REPAIRED, FL_IMU_GAP, FL_REINIT, FL_RESTORED, FL_SATURATED,
                                    FL_STUCK, FL_UNTRUSTED, SM_P, SV_NAV)
from terranav.engine.health import HealthConfig
from terranav.engine.navigator import Navigator
from terranav.engine.streaming import StreamNavigator
from terranav.core.types import GnssData, ImuData


@pytest.fixture(scope="module")
def drive():
    return tactical_streams(180.0, seed=11)




def test_fault_campaign_streaming(drive):
    """One run with every fault kind injected; the table of what was tried and caught."""
    imu, gnss, odo, truth, nav0 = drive
    rng = np.random.default_rng(0)
    N = len(imu.t)
    t = imu.t
    # ---- IMU stream with faults: (arrival time, order, kind, payload)
    nan_rows = set(rng.choice(np.arange(1000, 2000), 20, replace=False).tolist())
    dup_rows = set(rng.choice(np.arange(2000, 3000), 15, replace=False).tolist())
    glitch_rows = set(rng.choice(np.arange(3000, 4000), 10, replace=False).tolist())
    gap = set(range(5000, 5150))                          # 1.5 s IMU gap
    stuck = range(6000, 6080)                             # frozen output for 0.8 s
    jump_from = 9000                                      # IMU and aiding clock +1000 s from here
    JUMP = 1000.0
    msgs = []
    for k in range(N):
        if k in gap:
            continue
        g, a = imu.gyro[k].copy(), imu.accel[k].copy()
        if k in stuck:
            g, a = imu.gyro[stuck[0]].copy(), imu.accel[stuck[0]].copy()
        tk = t[k] + (JUMP if k >= jump_from else 0.0)
        if k in nan_rows:
            (g if k % 2 else a)[k % 3] = np.nan if k % 4 else np.inf
        msgs.append((tk, 1, "imu", (tk, g, a)))
        if k in dup_rows:
            msgs.append((tk, 1, "imu", (tk, g, a)))
        if k in glitch_rows:
            msgs.append((tk, 1, "imu", (tk - 5.0, g, a)))
    # ---- GNSS with faults
    lla = gnss.lla.copy()
    M = len(gnss)
    outl = rng.choice(np.arange(50, 300), 15, replace=False)
    rm = float(earth.radii(lla[0, 0])[0])
    lla[outl, 0] += 40.0 / rm                              # multipath outliers, 40 m north
    jump = (gnss.t >= 100.0) & (gnss.t < 115.0)
    lla[jump, 0] += 60.0 / rm                              # receiver jump, 60 m for 15 s
    stuck_g = (gnss.t >= 130.0) & (gnss.t < 132.0)
    i0 = int(np.argmax(stuck_g))
    lla[stuck_g] = lla[i0 - 1]                             # receiver repeating its last fix
    late = (gnss.t >= 140.0) & (gnss.t < 150.0)
    too_late = (gnss.t >= 150.0) & (gnss.t < 152.0)
    for i in range(M):
        ti = gnss.t[i] + (JUMP if gnss.t[i] >= t[jump_from] else 0.0)
        arr = ti + (0.3 if late[i] else 2.5 if too_late[i] else 0.0)
        msgs.append((arr, 0, "gnss", (ti, lla[i], gnss.std_ned[i], gnss.vel_n[i], gnss.vel_std[i])))
    bad_gnss = [("nan", (50.0, [np.nan, lla[0, 1], 100.0])), ("range", (51.0, [2.0, lla[0, 1], 100.0])),
                ("sigma", (52.0, lla[0], [0.0, 1.0, 1.0])), ("dup", (gnss.t[300], lla[300], gnss.std_ned[300]))]
    for _, (ti, l, *rest) in bad_gnss:
        msgs.append((ti + 0.001, 0, "gnss", (ti, np.asarray(l, float), *(rest or [None]))))
    # ---- odometer with wheel slip and bad values
    sp = odo.speed.copy()
    slip = (odo.t >= 60.0) & (odo.t < 63.0)
    sp[slip] *= 1.6
    for i in range(len(odo)):
        ti = odo.t[i] + (JUMP if odo.t[i] >= t[jump_from] else 0.0)
        msgs.append((ti, 0, "odo", (ti, sp[i], None if odo.std is None else odo.std[i])))
    msgs.append((70.0, 0, "odo", (70.0, np.nan, 0.1)))
    msgs.append((71.0, 0, "odo", (71.0, 1e4, 0.1)))
    msgs.sort(key=lambda m: (m[0], m[1]))

    hc = HealthConfig(gyro_range_rps=0.25, latency_s=1.0)
    sn = StreamNavigator(config(), nav0, imu_kind="increment", health=hc)
    for _, _, kind, p in msgs:
        if kind == "imu":
            sn.push_imu(*p)
        elif kind == "gnss":
            sn.push_gnss(*p)
        else:
            sn.push_odometer(*p)
    sol = sn.solution()
    rej = sn.rejections
    counts = sol.updates.counts()
    kc = sn.state.counters()
    flags = sol.flags
    table = {
        "imu_nonfinite": (len(nan_rows), rej["imu_nonfinite"]),
        "imu_duplicate": (len(dup_rows), rej["imu_duplicate"]),
        "imu_time_glitch": (len(glitch_rows), rej["imu_time_glitch"]),
        "imu_clock_jump": (1, rej["imu_clock_jump"]),
        "imu_gap (1.5 s)": (1, kc["imu_gap"]),
        "gnss bad values": (3, rej["gnss_nonfinite"] + rej["gnss_out_of_range"]),
        "gnss_duplicate": (1, rej["gnss_duplicate"]),
        "gnss_too_late": (int(too_late.sum()), rej["gnss_too_late"]),
        "odometer bad values": (2, rej["odometer_nonfinite"] + rej["odometer_out_of_range"]),
    }
    print("\nfault                      injected  detected")
    for k, (inj, det) in table.items():
        print(f"{k:26s} {inj:8d} {det:9d}")
        assert det == inj, k
    # frozen IMU output flagged, saturated samples flagged
    assert kc["imu_stuck"] >= len(stuck) - hc.stuck_samples
    assert (flags & FL_STUCK).any() and (flags & FL_SATURATED).any()
    # the stuck receiver (the fix before the window and the window's fixes are identical):
    # from the gnss_stuck_fixes-th identical fix on, rejected
    assert rej["gnss_stuck"] == int(stuck_g.sum()) + 1 - (hc.gnss_stuck_fixes - 1)
    # long gap flagged (the fixes inside it are accepted: degraded ends there), untrusted
    gap_epoch = (flags & FL_IMU_GAP) > 0
    assert gap_epoch.sum() == 1 and (flags[gap_epoch] & FL_UNTRUSTED).all()
    # multipath outliers gated; the 60 m receiver jump: detected as a jump (the INS cannot
    # drift 60 m in 0.2 s), its fixes stay rejected, no re-initialization onto them, and
    # every epoch while they are rejected is flagged untrusted
    g = counts["gnss_pos"]
    assert g["rejected"] >= len(outl) + int(jump.sum())
    assert kc["reinit_gnss"] == 0 and not (flags & FL_REINIT).any()
    assert kc["gnss_jump"] >= 1 and kc["reinit_refused"] >= 1
    t_out = sol.t
    in_jump = (t_out >= 100.3) & (t_out < 115.0)
    assert (flags[in_jump] & FL_UNTRUSTED).all()
    # wheel slip: odometer updates rejected by the innovation gate
    ok_odo = sol.updates.accepted[(sol.updates.kind == 2) & (sol.updates.t >= 60.0) & (sol.updates.t < 63.0)]
    assert (~ok_odo).sum() >= 10
    # late fixes (0.3 s) re-processed from stored states
    assert sn.rollbacks >= int(late.sum())
    # no solution lost: every epoch finite, and the error back to metres after the faults
    assert np.isfinite(sol.nav).all() and np.isfinite(sol.std).all()
    kept = np.array([k for k in range(N) if k not in gap and k not in nan_rows])
    assert len(sol.t) == len(kept)
    err = horizontal_error(sol.nav, truth.lla[kept])
    t_k = t[kept]
    assert err[(t_k > 20) & (t_k < 95)].max() < 6.0
    print(f"horizontal error while the receiver is 60 m off: max {err[(t_k >= 100) & (t_k < 116)].max():.2f} m")
    assert err[(t_k >= 100) & (t_k < 116)].max() < 6.0
    assert err[t_k > 165].max() < 6.0
    # everything is in the health log of the solution
    h = sol.info["health"]
    for kind in ("imu_nonfinite", "imu_clock_jump", "imu_gap", "gnss_jump", "reinit_refused", "gnss_too_late",
                 "imu_stuck"):
        assert h["counts"].get(kind, 0) > 0, kind


def test_batch_run_reports_gap_and_gnss_jump(drive):
    """The batch run has the same supervision: gap flag, a GNSS jump kept rejected (not
    re-initialized onto), untrusted flags, health log."""
    imu, gnss, _, truth, nav0 = drive
    keep = (imu.t < 50.0) | (imu.t > 52.0)
    imu_g = ImuData(imu.t[keep], imu.gyro[keep], imu.accel[keep], kind="increment")
    lla = gnss.lla.copy()
    j = (gnss.t >= 100.0) & (gnss.t < 120.0)
    lla[j, 1] += 80.0 / (float(earth.radii(lla[0, 0])[1]) * np.cos(lla[0, 0]))
    g2 = GnssData(gnss.t, lla, gnss.std_ned, gnss.vel_n, gnss.vel_std)
    sol = Navigator(config()).run(imu_g, nav0, gnss=g2)
    h = sol.info["health"]
    assert h["counters"]["imu_gap"] == 1 and h["counters"]["reinit_gnss"] == 0
    assert h["flags"]["imu_gap"] == 1 and h["flags"]["reinit"] == 0
    ev = [e for e in h["events"] if e["kind"] == "gnss_jump"]
    assert 100.0 <= ev[0]["t_s"] < 100.5 and ev[0]["measurement"] == "gnss_pos" and ev[0]["value"] > 70.0
    assert any(e["kind"] == "reinit_refused" and 100.0 < e["t_s"] < 103.0 for e in h["events"])
    # every epoch with the jumped fixes rejected is untrusted; trusted again after
    fl = sol.flags
    assert (fl[(sol.t >= 100.2) & (sol.t < 120.0)] & FL_UNTRUSTED).all()
    assert not (fl[(sol.t > 121.0) & (sol.t < 150.0)] & FL_UNTRUSTED).any()
    err = horizontal_error(sol.nav, truth.lla[keep])
    assert err[(sol.t >= 100.0) & (sol.t < 125.0)].max() < 5.0
    # std grows over the gap; the gap epoch is untrusted
    k = int(np.searchsorted(sol.t, 52.0))
    assert sol.std[k, 3] > 3 * sol.std[k - 1, 3] and fl[k] & FL_UNTRUSTED
    assert np.isfinite(sol.nav).all()


def test_short_gap_not_flagged(drive):
    imu, gnss, _, _, nav0 = drive
    keep = (imu.t < 50.0) | (imu.t > 50.3)
    imu_g = ImuData(imu.t[keep], imu.gyro[keep], imu.accel[keep], kind="increment")
    sol = Navigator(config()).run(imu_g, nav0, gnss=gnss)
    assert sol.info["health"]["counters"]["imu_gap"] == 0 and not (sol.flags & FL_IMU_GAP).any()


def test_indefinite_covariance_repaired_and_nan_state_restored(drive):
    """Faults inside the filter state: a covariance made indefinite, then a NaN state."""
    imu, gnss, _, truth, nav0 = drive
    hc = HealthConfig(check_every=10)
    sn = StreamNavigator(config(), nav0, imu_kind="increment", health=hc)
    gi = 0

    def push_until(t_end):
        nonlocal gi
        for k in np.nonzero((imu.t > (sn.current.t_s if sn.current else -1)) & (imu.t <= t_end))[0]:
            while gi < len(gnss) and gnss.t[gi] <= imu.t[k]:
                sn.push_gnss(gnss.t[gi], gnss.lla[gi], gnss.std_ned[gi], gnss.vel_n[gi], gnss.vel_std[gi])
                gi += 1
            sn.push_imu(imu.t[k], imu.gyro[k], imu.accel[k])

    push_until(30.0)
    P = sn.state.sm[SM_P]
    P[3, 4] = P[4, 3] = 10.0 * np.sqrt(P[3, 3] * P[4, 4])   # |correlation| = 10: not PD
    push_until(31.0)
    assert sn.state.counters()["cov_repaired"] == 1
    assert np.linalg.eigvalsh(sn.state.P).min() > 0
    sn.state.sv[SV_NAV + 3] = np.nan                          # velocity becomes NaN
    push_until(60.0)
    kc = sn.state.counters()
    assert kc["state_restored"] == 1 and kc["reinit_gnss"] == 1
    sol = sn.solution()
    assert ((sol.flags & FL_COV_REPAIRED) > 0).sum() == 1 and ((sol.flags & FL_RESTORED) > 0).sum() == 1
    assert np.isfinite(sol.nav).all()
    err = horizontal_error(sol.nav, truth.lla[:len(sol.t)])
    assert err[-100:].max() < 6.0


def test_nan_measurement_through_raw_event_path_is_rejected(drive):
    """A NaN that gets past the front end (raw event rows) is caught in the kernel."""
    imu, gnss, _, _, nav0 = drive
    sn = StreamNavigator(config(), nav0, imu_kind="increment")
    assert sn.push_event(1.0, 0, [np.nan, 0.0, 0.0, 1.0, 1.0, 1.0]) is None
    assert sn.rejections["event_invalid"] == 1
    n = 3000
    sol = Navigator(config()).run(ImuData(imu.t[:n], imu.gyro[:n], imu.accel[:n], kind="increment"), nav0,
                                  extra_events=[(np.array([5.0]), np.array([0]),
                                                 np.array([[np.nan, 0.0, 0.0, 1.0, 1.0, 1.0]]))])
    assert sol.info["health"]["counters"]["event_invalid"] == 1
    assert not sol.updates.accepted.any() and np.isfinite(sol.nav).all()
