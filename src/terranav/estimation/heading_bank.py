"""Heading from nothing: a bank of filters over heading hypotheses (issue #18).

A moving vehicle's heading is not known at the first sample, and an extended Kalman
filter started tens of degrees off does not converge (its attitude-error model is
linear). The bank splits the unknown heading into ``n`` hypotheses ``yaw0 + 2 pi k / n``
(``k = 0 .. n-1``), so the true heading is within ``pi / n`` of one of them, and runs one
filter per hypothesis -- the run's own filter configuration and aiding (GNSS, odometer,
non-holonomic constraints), with a heading sigma of ``pi / n`` -- over the first
``window_s`` seconds. Each filter's innovations give the likelihood of the measurements
under its hypothesis (prediction-error decomposition, :func:`terranav.analysis.innovations.
innovation_neg2ll`); the hypothesis with the lowest ``-2 log L`` wins, and the run's
filter starts from it, re-linearized over the window (``refine``; post-processing) --
:class:`terranav.estimation.align.Alignment` at the first IMU sample, so the whole record
is navigated and the later time-offset estimation sees the whole drive. This is the
Gaussian-sum / multiple-model selection of [1]_ in its simplest, hard-decision form; [2]_
uses the same idea for GNSS/INS heading.

The other start quantities need no heading:

* position: the track fit of the fixes of the first ``fit_s`` seconds (:func:`_track_fit`:
  along the gyro-integrated heading change), evaluated at the first IMU sample (its
  standard error, plus the lever arm's length, whose direction is unknown);
* speed: the odometer at the start when there is one, else the fixes' velocity (reported,
  or from the same fit); each hypothesis moves along its body x axis,
  ``v_n = C_bn(yaw_k) [speed, 0, 0]``;
* roll and pitch: levelling the mean specific force of the first ``level_s`` seconds
  minus the vehicle's own acceleration in body axes, forward ``d speed / dt`` and lateral
  ``speed * w_z`` (both heading-free), :func:`terranav.estimation.align.level`.

References
----------
.. [1] D. L. Alspach, H. W. Sorenson, "Nonlinear Bayesian estimation using Gaussian sum
       approximations", IEEE Trans. Automatic Control 17(4), 439-448, 1972.
.. [2] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated Navigation
       Systems*, 2nd ed., 2013, sections 3.4.5 (multiple-hypothesis filtering) and 14.4.3
       (in-motion alignment).
.. [3] B. M. Bell, "The iterated Kalman smoother as a Gauss-Newton method", SIAM J.
       Optimization 4(3), 626-636, 1994.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..analysis.innovations import innovation_neg2ll
from ..core import earth, rotation
from ..core.exceptions import InputError
from ..core.filter_config import FilterConfig
from ..core.ins import nav_from
from ..core.types import GnssData, ImuData, OdometerData
from ..core.units import D2R
from ..engine.navigator import Navigator
from .align import Alignment, _rates, level

__all__ = ["heading_bank", "start_kinematics", "start_for_offset"]


def start_kinematics(imu: ImuData, gnss: GnssData, odometer: OdometerData | None = None, *, fit_s: float = 10.0,
                     level_s: float = 1.0, lever_arm_b=None, accel_bias_sigma: float = 0.0) -> dict:
    """Heading-free start quantities at ``imu.t[0]`` (module docstring): position (lla),
    horizontal speed, roll, pitch and their 1-sigmas.

    Returns
    -------
    dict
        ``lla0``, ``std_pos_m`` (3,), ``speed_mps``, ``std_speed_mps``, ``roll``, ``pitch``,
        ``std_tilt_rad``, ``speed_from`` ("odometer" / "gnss velocity" / "gnss positions").
    """
    t0 = float(imu.t[0])
    sel = np.flatnonzero((gnss.t >= t0 - 0.5) & (gnss.t <= t0 + fit_s))
    if sel.size < 3:
        raise InputError(f"heading bank: needs at least 3 GNSS fixes within {fit_s:g} s of the first IMU sample "
                         f"(t = {t0:.3f} s), found {sel.size}", gnss.source, field="t")
    w_b, f_b = _rates(imu)
    track = _track_fit(imu, w_b, f_b, gnss, sel)
    l_b = np.zeros(3) if lever_arm_b is None else np.asarray(lever_arm_b, float).reshape(3)
    std_pos = np.hypot(track["std_p0"], np.linalg.norm(l_b[:2]))          # lever arm of unknown direction
    lla0 = earth.local_ne_to_lla(track["p0"], gnss.lla[sel[0]])
    # speed and its rate of change at the start
    if odometer is not None and len(odometer) >= 2 and odometer.t[0] <= t0 + 1.0:
        m = (odometer.t >= t0 - 0.5) & (odometer.t <= t0 + level_s + 0.5)
        if odometer.std is not None:
            m &= odometer.std < 1.0                         # e.g. a first sample without an interval
        if m.sum() < 2:
            m = np.zeros(len(odometer), bool)
            m[:2] = True
        to, so = odometer.t[m] - t0, odometer.speed[m]
        slope = float(np.polyfit(to, so, 1)[0]) if np.ptp(to) > 0 else 0.0
        speed = float(np.abs(np.interp(0.0, to, so)))
        s_speed = 0.05 * speed + 0.1                          # scale error and noise of an odometer
        a_sigma = 0.2
        src = "odometer"
    elif gnss.vel_n is not None and np.isfinite(gnss.vel_n[sel]).all():
        vk = gnss.vel_n[sel, :2]
        sp = np.hypot(vk[:, 0], vk[:, 1])
        speed = float(sp[0])
        slope = float(np.polyfit(gnss.t[sel] - t0, sp, 1)[0])
        vs = gnss.vel_std[sel[0]] if gnss.vel_std is not None else np.full(3, 0.1)
        s_speed = float(np.hypot(vs[0], vs[1]))
        a_sigma = 0.3
        src = "gnss velocity"
    else:
        speed, slope, s_speed = track["speed"], track["accel"], track["std_speed"]
        w_z = float(np.max(np.abs(w_b[:max(2, int(np.searchsorted(imu.t, t0 + level_s))), 2])))
        a_sigma = float(np.hypot(0.3, s_speed * w_z))          # the centripetal term's error
        src = "gnss positions"
    k1 = max(2, int(np.searchsorted(imu.t, t0 + level_s)))
    f_mean = f_b[:k1].mean(axis=0)
    w_mean = w_b[:k1].mean(axis=0)
    a_b = np.array([slope, speed * w_mean[2], 0.0])          # forward, centripetal (FRD)
    roll, pitch = level(f_mean - a_b)
    g = float(np.linalg.norm(f_mean - a_b))
    s_tilt = float(np.hypot(a_sigma, accel_bias_sigma) / g)
    return {"lla0": lla0, "std_pos_m": std_pos, "speed_mps": speed, "std_speed_mps": s_speed, "roll": roll,
            "pitch": pitch, "std_tilt_rad": s_tilt, "speed_from": src, "fit_fixes": int(sel.size),
            "track_speed_mps": track["speed"]}


def _track_fit(imu: ImuData, w_b, f_b, gnss: GnssData, sel) -> dict:
    """Start position, speed and forward acceleration from the fixes ``sel``, heading-free.

    The gyros give the heading change since the start, ``dpsi(t)`` (vertical rate
    integrated; tilt and Earth rate neglected over a few seconds), the forward
    accelerometer the speed change up to the unknown pitch: ``s(t) = s0 + s1 t + F(t)``,
    ``F = int f_x dt`` (``s1`` absorbs ``-g sin(pitch)``). Along the unknown start course
    ``C = e^{i psi0}`` the horizontal track is::

        N + iE = N0 + iE0 + C (s0 int e^{i dpsi} dt + s1 int t e^{i dpsi} dt + int F e^{i dpsi} dt)

    linear in ``(N0, E0, s0, s1)`` for a given ``C`` and in ``(N0, E0, C)`` for given
    speeds: solved by alternating weighted least squares (a straight-line fit of the fixes
    underestimates the speed inside a turn by the chord). Only the speed and the position
    are used (not the course: the heading is the bank's)."""
    t0 = float(imu.t[0])
    tau_i = imu.t - t0
    dti = np.diff(tau_i)

    def cumint(y):
        return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * dti)])

    e = np.exp(1j * cumint(w_b[:, 2]))
    F = cumint(f_b[:, 0])
    tau = gnss.t[sel] - t0

    def at(y):
        return np.interp(tau, tau_i, y.real) + 1j * np.interp(tau, tau_i, y.imag)

    ic, jc, kc = at(cumint(e)), at(cumint(tau_i * e)), at(cumint(F * e))
    ne = earth.lla_to_local_ne(gnss.lla[sel], gnss.lla[sel[0]])
    std = gnss.std_ned[sel] if gnss.std_ned is not None else np.tile([3.0, 3.0, 5.0], (sel.size, 1))
    z = np.r_[ne[:, 0], ne[:, 1]]
    wgt = 1.0 / np.r_[std[:, 0], std[:, 1]]
    n = sel.size
    one, zero = np.ones(n), np.zeros(n)

    def solve(H, zz):
        Hw = H * wgt[:, None]
        x, *_ = np.linalg.lstsq(Hw, zz * wgt, rcond=None)
        return x, Hw

    # start: constant speed, linear in A + iB = s0 C
    H4 = np.vstack([np.column_stack([one, zero, ic.real, -ic.imag]), np.column_stack([zero, one, ic.imag, ic.real])])
    x, _ = solve(H4, z)
    C = complex(x[2], x[3])
    C = C / abs(C) if abs(C) > 0 else 1.0 + 0j
    s0, s1 = abs(complex(x[2], x[3])), 0.0
    use_s1 = n >= 4
    for _ in range(30):
        # speeds for the course C
        g1, g2 = C * ic, C * jc
        cols = [np.r_[one, zero], np.r_[zero, one], np.r_[g1.real, g1.imag]]
        cols += [np.r_[g2.real, g2.imag]] if use_s1 else []
        ck = C * kc
        xs, Hw = solve(np.column_stack(cols), z - np.r_[ck.real, ck.imag])
        s0, s1 = xs[2], (xs[3] if use_s1 else 0.0)
        # course for the speeds
        m = s0 * ic + s1 * jc + kc
        xc, _ = solve(np.vstack([np.column_stack([one, zero, m.real, -m.imag]),
                                 np.column_stack([zero, one, m.imag, m.real])]), z)
        Cn = complex(xc[2], xc[3])
        Cn = Cn / abs(Cn) if abs(Cn) > 0 else C
        done = abs(Cn - C) < 1e-10
        C = Cn
        if done:
            break
    g1, g2, ck = C * ic, C * jc, C * kc
    cols = [np.r_[one, zero], np.r_[zero, one], np.r_[g1.real, g1.imag]] + ([np.r_[g2.real, g2.imag]] if use_s1 else [])
    H = np.column_stack(cols)
    zz = z - np.r_[ck.real, ck.imag]
    xs, Hw = solve(H, zz)
    cov = np.linalg.pinv(Hw.T @ Hw)
    r = (zz - H @ xs) * wgt
    dof = max(1, len(z) - H.shape[1] - 2)
    chi2 = float(r @ r) / dof
    cov *= max(1.0, chi2)
    s0 = float(xs[2])
    s1 = float(xs[3]) if use_s1 else 0.0
    accel = s1 + float(np.mean(f_b[: max(2, int(np.searchsorted(imu.t, t0 + 1.0))), 0]))
    return {"p0": np.array([xs[0], xs[1], float(np.mean(ne[:, 2]))]),
            "std_p0": np.array([np.sqrt(cov[0, 0]), np.sqrt(cov[1, 1]), float(np.mean(std[:, 2]))]),
            "speed": abs(s0), "std_speed": float(np.sqrt(cov[2, 2])), "accel": accel, "track_chi2": chi2}


def _bank_config(cfg: FilterConfig, std9, nhc: bool) -> FilterConfig:
    """The bank's filter: ``cfg`` with the start sigmas ``std9`` (position, velocity,
    attitude) and, with ``nhc``, the non-holonomic constraints (no mounting states)."""
    std9 = np.asarray(std9, float)
    out = dataclasses.replace(cfg, init_pos_std=std9[0:3], init_vel_std=std9[3:6], init_att_std=std9[6:9],
                              smoother=False, output_cov_blocks=False)
    if nhc and not cfg.use_nhc:
        out = dataclasses.replace(out, use_nhc=True, estimate_mounting=False)
    return out


def _refine(imu_w, nav, cfg_k, gnss, odometer, aiding, passes: int, inflate: float):
    """``passes`` re-linearizations (filter + RTS smoother over ``imu_w`` from ``nav``
    with ``cfg_k``'s prior); returns the smoothed start and its sigmas times ``inflate``
    (at most the prior's)."""
    cfg_s = dataclasses.replace(cfg_k, smoother=True)
    std_prior = np.r_[cfg_k.init_pos_std, cfg_k.init_vel_std, cfg_k.init_att_std].astype(float)
    nav = np.array(nav, float)
    std0 = std_prior
    for _ in range(passes):
        sol = Navigator(cfg_s).run(imu_w, nav, gnss=gnss, odometer=odometer, aiding=aiding)
        nav = np.array(sol.smoothed_nav[0], float)
        # the smoothed sigma at the first update (before it the smoother keeps the prior)
        k = int(min(np.searchsorted(sol.t, sol.updates.t[0]), len(sol.t) - 1)) if len(sol.updates.t) else 0
        std0 = np.minimum(std_prior, inflate * np.asarray(sol.smoothed_std[k], float))
    return nav, std0


def start_for_offset(imu: ImuData, gnss: GnssData, odometer: OdometerData | None, config: FilterConfig,
                     alignment: Alignment, *, passes: int = 1, aiding=None):
    """``nav0(offset_s)`` for :func:`terranav.estimation.timecal.estimate_time_offset` after a
    bank start: the start re-linearized over the bank's window with the IMU re-timed by
    ``offset_s`` (``passes`` passes from ``alignment.nav0``, the bank's prior). A start
    fitted with the IMU as stamped would absorb the timing error of the opening manoeuvre
    and pull the offset towards zero."""
    from .timecal import apply_offset

    info = alignment.info
    cfg_k = _bank_config(config if config is not None else FilterConfig(), info["bank_prior_std"],
                         bool(info.get("bank_nhc")))
    t_a, t_b = info["bank_window_s"]
    inflate = float(info.get("bank_inflate", 1.5))
    cache = {}

    def nav0_of(offset_s):
        key = float(offset_s)
        if key not in cache:
            imu_w = apply_offset(imu, key).slice_time(t_a, t_b)
            cache[key] = _refine(imu_w, alignment.nav0, cfg_k, gnss, odometer, aiding, passes, inflate)[0]
        return cache[key]

    return nav0_of


def heading_bank(imu: ImuData, gnss: GnssData, odometer: OdometerData | None = None,
                 config: FilterConfig | None = None, *, n_headings: int = 12, yaw0: float = 0.0,
                 window_s: float = 20.0, fit_s: float = 10.0, level_s: float = 1.0, aiding=None,
                 speed_min: float = 1.0, refine: int = 2,
                 inflate: float = 1.5, nhc: bool = True) -> Alignment:
    """Start state at ``imu.t[0]`` of a moving vehicle whose heading is unknown.

    Parameters
    ----------
    imu : ImuData
        The run's IMU (the bank uses its first ``window_s`` seconds).
    gnss : GnssData
        The fixes the run uses (outages removed).
    odometer : OdometerData, optional
        The run's odometer (None in modes without it).
    config : FilterConfig
        The run's filter (noise, NHC, odometer states, lever arms); its initial attitude,
        velocity and position sigmas are replaced by the bank's.
    n_headings : int
        Hypotheses, spaced ``360 / n_headings`` deg; each starts with a heading sigma of
        half the spacing.
    yaw0 : float
        Heading of the first hypothesis [rad] (any value: the result must not depend on it).
    window_s : float
        Seconds of data over which the hypotheses are compared.
    fit_s, level_s : float
        :func:`start_kinematics`.
    aiding : dict, optional
        The run's own-stream sensors (``Navigator.run(aiding=...)``).
    refine : int
        Re-linearizations of the winner over the window (post-processing): the winner's
        filter and RTS smoother run over the window from the bank's prior and the start
        state becomes the smoothed one (one Gauss-Newton step of the iterated smoother per
        pass [3]_). An EKF started 10-15 deg off converges slowly (its attitude-error model
        is linear); the returned start is the last pass's smoothed state with its smoothed
        sigmas times ``inflate`` (the run's filter uses the window's fixes again). The
        forward solution inside the window then uses the window's data (at most
        ``window_s`` ahead); after it, the filter is causal. ``refine = 0``: the bank's
        winner with the bank's sigmas (a causal start).
    nhc : bool
        Apply the non-holonomic constraints (``config``'s sigmas, at ``config.nhc_rate``)
        in the bank's filters when the run's filter does not: the land vehicle's velocity
        lies along its body x axis, which ties the heading to the GNSS track (the in-motion
        fit's soft constraint, :func:`terranav.estimation.align.fit_in_motion`). The run's
        own filter stays as configured.
    inflate : float
        Factor on the smoothed start sigmas (>= sqrt(2) undoes the double use of the
        window's fixes when they carry all the information).
    speed_min : float
        Below this start speed [m/s] the heading is not observable from the motion and the
        bank refuses (InputError).

    Returns
    -------
    Alignment
        ``method="heading-bank"``, ``t0_s = imu.t[0]``, ``info["state_at"] = "start"``;
        ``info["bank_neg2ll"]`` holds every hypothesis' ``-2 log L`` and
        ``info["bank_yaw_deg"]`` its start heading, ``info["bank_margin"]`` the gap between
        the best and the second-best hypothesis that is not its neighbour.
    """
    if not (isinstance(n_headings, (int, np.integer)) and 3 <= n_headings <= 72):
        raise InputError(f"n_headings must be an integer in [3, 72], got {n_headings!r}", field="n_headings")
    if not window_s > 0:
        raise InputError(f"window_s must be > 0, got {window_s!r}", field="window_s")
    cfg = config if config is not None else FilterConfig()
    ba = float(np.max(np.atleast_1d(cfg.noise.accel_bias_sigma)))
    kin = start_kinematics(imu, gnss, odometer, fit_s=fit_s, level_s=level_s, lever_arm_b=cfg.lever_arm_gnss_b,
                           accel_bias_sigma=ba)
    speed = kin["speed_mps"]
    if speed < speed_min:
        raise InputError(f"heading bank: start speed {speed:.2f} m/s below {speed_min:g} m/s (heading unobservable "
                         "until the vehicle moves)", gnss.source, field="speed")
    s_yaw = np.pi / n_headings
    s_h = float(np.hypot(kin["std_speed_mps"], speed * s_yaw))
    std_vel = np.array([s_h, s_h, 0.3 + speed * kin["std_tilt_rad"]])
    std_att = np.array([kin["std_tilt_rad"], kin["std_tilt_rad"], s_yaw])
    std_pos = np.asarray(kin["std_pos_m"], float)
    cfg_k = _bank_config(cfg, np.r_[std_pos, std_vel, std_att], nhc)
    t0 = float(imu.t[0])
    imu_w = imu.slice_time(t0, t0 + window_s)
    yaws = rotation.wrap_angle(yaw0 + 2.0 * np.pi * np.arange(n_headings) / n_headings)
    navs, scores = [], []
    for yaw in yaws:
        C_bn = rotation.euler_to_dcm(np.array([[kin["roll"], kin["pitch"], yaw]]))[0]
        v0 = C_bn @ np.array([speed, 0.0, 0.0])
        v0[2] = 0.0
        nav0 = nav_from(kin["lla0"], v0, rpy=[kin["roll"], kin["pitch"], yaw])
        sol = Navigator(cfg_k).run(imu_w, nav0, gnss=gnss, odometer=odometer, aiding=aiding)
        u = sol.updates
        val, _ = innovation_neg2ll(u.nis, u.innovation_var)
        navs.append(nav0)
        scores.append(val if np.isfinite(val) else np.inf)
    scores = np.asarray(scores, float)
    best = int(np.argmin(scores))
    far = [k for k in range(n_headings) if min((k - best) % n_headings, (best - k) % n_headings) > 1]
    margin = float(np.min(scores[far]) - scores[best]) if far else float("nan")
    std_bank = np.r_[std_pos, std_vel, std_att]
    nav_best, std0 = _refine(imu_w, navs[best], cfg_k, gnss, odometer, aiding, int(refine), inflate)
    if refine:
        std_pos, std_vel, std_att = std0[0:3], std0[3:6], std0[6:9]
    info = {"state_at": "start", "bank_window_s": [t0, float(imu_w.t[-1])], "bank_n_headings": int(n_headings),
            "bank_yaw_deg": [float(y / D2R) for y in yaws], "bank_neg2ll": [float(s) for s in scores],
            "bank_best": best, "bank_margin": margin, "start_speed_mps": float(speed),
            "speed_from": kin["speed_from"], "track_speed_mps": kin["track_speed_mps"],
            "roll_deg": float(kin["roll"] / D2R), "pitch_deg": float(kin["pitch"] / D2R),
            "yaw_deg": float(rotation.quat_to_euler(nav_best[6:10][None])[0, 2] / D2R),
            "bank_yaw_best_deg": float(yaws[best] / D2R), "refine": int(refine), "bank_nhc": bool(cfg_k.use_nhc),
            "bank_prior_std": [float(x) for x in std_bank], "bank_inflate": float(inflate)}
    return Alignment(t0, nav_best, std_att, std_pos, std_vel, "heading-bank", info)
