"""Simulated drives shared by several test modules."""

from __future__ import annotations

import numpy as np

from terranav.sim.trajectory import TrajectoryBuilder

D2R = np.pi / 180.0


def turning_drive():
    """A ~3-minute land-vehicle drive from 8 m/s with six turns (radii 25-50 m) and three
    speed changes, at 43.25 N, 76.95 E, 800 m: excitation for biases and time offsets."""
    lla0 = np.array([43.25 * D2R, 76.95 * D2R, 800.0])
    return (TrajectoryBuilder(lla0, yaw0=0.3, speed0=8.0)
            .cruise(10.0).turn(np.pi / 2, radius=40.0).accelerate(15.0, accel=1.5).cruise(15.0)
            .turn(-np.pi, radius=30.0).cruise(10.0).turn(np.pi / 3, rate=0.2).accelerate(8.0, accel=1.0)
            .turn(-np.pi / 2, radius=25.0).cruise(10.0).turn(np.pi, radius=35.0).accelerate(14.0, accel=1.2)
            .turn(-np.pi / 2, radius=50.0).cruise(10.0).build())


def tuning_drives(n: int = 8):
    """``n`` 3-minute drives (:func:`turning_drive`) with MEMS-like Gauss-Markov biases of a
    60 s correlation time and no other IMU error, GNSS position and velocity at 1 Hz (IMU
    seeds 100.., GNSS seeds 200..): ``(data, true)``, the :class:`TuningData` list and the
    FilterConfig whose model holds exactly (tests/test_tuning.py, benchmarks/tuning_table.py)."""
    from dataclasses import replace

    from terranav.core import ins
    from terranav.core.filter_config import FilterConfig
    from terranav.core.imu import filter_noise, get_preset
    from terranav.estimation import tuning
    from terranav.sim.gnss import simulate_gnss
    from terranav.sim.imu import corrupt_imu, ideal_imu

    traj = turning_drive()
    imu_true, truth = ideal_imu(traj, 100.0, kind="increment")
    model = replace(get_preset("mems"), gyro_scale_sigma=0.0, accel_scale_sigma=0.0, gyro_misalignment_sigma=0.0,
                    accel_misalignment_sigma=0.0, gyro_nonorthogonality_sigma=0.0,
                    accel_nonorthogonality_sigma=0.0, gyro_bias_sigma=0.0, accel_bias_sigma=0.0,
                    gyro_bias_instability=20.0 * D2R / 3600.0, accel_bias_instability=2e-3 * 9.81,
                    gyro_bias_corr_time=60.0, accel_bias_corr_time=60.0)
    nav0 = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    data = []
    for s in range(n):
        imu, _ = corrupt_imu(imu_true, model, seed=100 + s)
        g = simulate_gnss(traj, 1.0, sigma_ned=(1.0, 1.0, 2.0), velocity=True, vel_sigma=(0.05, 0.05, 0.1),
                          seed=200 + s).data
        data.append(tuning.TuningData(imu, nav0, gnss=g))
    true = FilterConfig(noise=filter_noise(model, scale_factors=False), use_gnss_velocity=True,
                        init_att_std=np.array([0.1, 0.1, 0.5]) * D2R)
    return data, true


def tactical_streams(duration_s: float, seed: int):
    """The demo drive over ``duration_s`` with a tactical IMU at 100 Hz (errors: ``seed``),
    5 Hz GNSS position and velocity (``seed + 1``) and a 10 Hz odometer with 0.05 m/s noise
    (``seed + 2``): ``(imu, gnss, odometer, truth, nav0)``, nav0 the truth at the start."""
    from terranav.core import ins
    from terranav.core.imu import IMU_PRESETS
    from terranav.sim.gnss import simulate_gnss
    from terranav.sim.imu import corrupt_imu, ideal_imu
    from terranav.sim.odometer import simulate_odometer
    from terranav.sim.trajectory import demo_drive

    traj = demo_drive(duration_s)
    imu0, truth = ideal_imu(traj, 100.0)
    imu, _ = corrupt_imu(imu0, IMU_PRESETS["tactical"], seed=seed)
    gnss = simulate_gnss(traj, 5.0, velocity=True, seed=seed + 1).data
    odo = simulate_odometer(traj, 10.0, speed_noise_std=0.05, seed=seed + 2).data
    nav0 = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    return imu, gnss, odo, truth, nav0


def tactical_config(**kw):
    """The robustness tests' filter: tactical IMU noise (no scale factors), tight initial
    sigmas (0.1/0.1/0.5 deg, 1 m, 0.1 m/s); ``kw`` overrides any FilterConfig field."""
    from terranav.core.filter_config import FilterConfig
    from terranav.core.imu import filter_noise

    base = dict(noise=filter_noise("tactical", scale_factors=False), init_att_std=np.radians([0.1, 0.1, 0.5]),
                init_pos_std=np.full(3, 1.0), init_vel_std=np.full(3, 0.1))
    base.update(kw)
    return FilterConfig(**base)


def horizontal_error(nav, truth_lla):
    """Horizontal distance [m] between the positions of ``nav`` (N, >=3) and the truth."""
    from terranav.core import earth

    ne = earth.lla_to_local_ne(nav[:, :3], truth_lla[0]) - earth.lla_to_local_ne(truth_lla, truth_lla[0])
    return np.hypot(ne[:, 0], ne[:, 1])


#: a robot-grade MEMS IMU (consumer-class gyro, uncalibrated turn-on bias), datasheet units
INDOOR_IMU = dict(arw_deg_sqrth=0.3, vrw_mps_sqrth=0.1, gyro_bias_dph=20.0, accel_bias_mg=5.0,
                  gyro_bias_instability_dph=5.0, accel_bias_instability_mg=0.5, corr_time_s=600.0)


def indoor_imu_model():
    from terranav.core.imu import ImuErrorModel

    return ImuErrorModel.from_datasheet("indoor_mems", **INDOOR_IMU)


def indoor_robot(duration_s: float = 600.0, seed: int = 0, odo_scale_error: float = 0.005):
    """An indoor robot (issue #19): 1 m/s legs of 8 s, a 90 deg turn (radius 1.5 m, left and
    right in turn) between them, a stop of 6 s after every second leg, for ``duration_s``; a
    MEMS IMU (:data:`INDOOR_IMU`, 100 Hz) and wheel encoders (10 Hz, 0.5 % scale error, 0.02 m/s
    noise). Returns ``(traj, imu, imu_errors, odometer, truth)`` (``truth`` sampled at 10 Hz)."""
    from terranav.sim.imu import corrupt_imu, ideal_imu
    from terranav.sim.odometer import simulate_odometer

    lla0 = np.array([48.1 * D2R, 11.6 * D2R, 520.0])
    b = TrajectoryBuilder(lla0, yaw0=0.4, speed0=0.0).stand(5.0)
    t, k = 5.0, 0
    while t < duration_s - 40.0:
        b = b.accelerate(1.0, duration=1.0).cruise(8.0).turn((1 if k % 2 == 0 else -1) * np.pi / 2, radius=1.5)
        b = b.cruise(8.0)
        t += 1.0 + 8.0 + 2.4 + 8.0
        if k % 2 == 1:
            b = b.stop(duration=1.0, hold=6.0)
            t += 7.0
        k += 1
    traj = b.stop(duration=1.0, hold=5.0).build()
    imu0, _ = ideal_imu(traj, 100.0)
    imu, err = corrupt_imu(imu0, indoor_imu_model(), seed=seed)
    odo = simulate_odometer(traj, 10.0, scale_error=odo_scale_error, speed_noise_std=0.02, seed=1000 + seed).data
    return traj, imu, err, odo, traj.sample(10.0)


def indoor_runs(seed: int = 0, odo_scale_error: float = 0.005, zupt_cases=(True, False), **filter_keys) -> dict:
    """:func:`indoor_robot` navigated without GNSS (INS + wheel odometer + NHC, started from
    the truth), with and without ZUPT/ZARU at the stops: ``{True/False: dict}`` with the drift
    figures (:func:`terranav.estimation.local_start.drift_metrics` against the truth) and
    the z-gyro bias: estimate, truth and filter sigma at the end [deg/h]. The ZARU sigma is
    the gyro's white noise per 100 Hz sample (ARW x sqrt(100 Hz)). ``odo_scale_error``: the
    encoders' true scale error; ``filter_keys`` replace FilterConfig keys; the odometer scale
    estimate and sigma at the end are ``odo_scale_est`` / ``odo_scale_sigma``."""
    import math

    from terranav.core import ins
    from terranav.core.filter_config import FilterConfig
    from terranav.core.imu import filter_noise
    from terranav.engine.navigator import Navigator
    from terranav.estimation.local_start import drift_metrics

    traj, imu, err, odo, truth = indoor_robot(seed=seed, odo_scale_error=odo_scale_error)
    dph = 180.0 / math.pi * 3600.0
    out = {}
    for zupt in zupt_cases:
        keys = dict(noise=filter_noise(indoor_imu_model(), scale_factors=False),
                    init_pos_std=np.full(3, 0.01), init_vel_std=np.full(3, 0.02),
                    init_att_std=np.full(3, 0.5 * D2R), use_nhc=True, nhc_sigma_lateral=0.05,
                    nhc_sigma_vertical=0.05, odometer_sigma=0.05, estimate_odometer_scale=True,
                    odometer_scale_sigma=0.01, zupt=zupt,
                    zaru_sigma=INDOOR_IMU["arw_deg_sqrth"] * D2R / 60.0 * 10.0)
        cfg = FilterConfig(**{**keys, **filter_keys})
        sol = Navigator(cfg).run(imu, ins.nav_from(truth.lla[0], truth.v_n[0], rpy=truth.rpy[0]), odometer=odo)
        u = sol.updates
        j = u.names.index("bg_z")
        d = drift_metrics(sol.trajectory(), truth)
        d.update({"bg_z_est_dph": float(u.estimates[-1, j] * dph), "bg_z_true_dph": float(err.gyro_bias[-1, 2] * dph),
                  "bg_z_sigma_dph": float(u.std[-1, j] * dph), "updates": u.counts()})
        k = u.names.index("odo_scale")
        d.update({"odo_scale_est": float(u.estimates[-1, k]), "odo_scale_sigma": float(u.std[-1, k])})
        out[zupt] = d
    return out


def straight_heading_runs(n_runs: int = 50, *, correlated: bool = True, speed_mps: float = 2.0,
                          duration_s: float = 60.0, heading_std_deg: float = 10.0, tilt_std_deg: float = 0.5,
                          seed: int = 0, stops: bool = False, lat_deg: float = 48.1, **filter_keys) -> dict:
    """Monte Carlo of the heading without heading information (issue #19): a straight drive at
    constant ``speed_mps`` (indoor MEMS IMU, :data:`INDOOR_IMU`, 100 Hz; wheel encoders 10 Hz,
    0.02 m/s noise), navigated INS + odometer + NHC (no ZUPT, no GNSS) from the true position
    with a heading error drawn from N(0, ``heading_std_deg``) and the initial velocity the true
    body-frame speed rotated by the wrong heading (as a start from the odometer does). The
    initial velocity-attitude covariance is :func:`terranav.estimation.local_start.
    velocity_attitude_cov` (``correlated``) or the diagonal one without the cross term
    (horizontal velocity sigma ``speed x heading sigma``, the earlier initialisation);
    ``filter_keys`` replace FilterConfig fields (e.g. ``yaw_nullspace_reset=True``).
    ``stops``: instead of the straight drive, a stop-and-go drive of the same length at
    ``speed_mps`` with 90 deg turns (radius 3 m) and a 6 s stop (slow 0.5 m/s^2 stop)
    after every second leg, so that a ZUPT (``zupt=True``) sees the INS velocity while the
    vehicle creeps below the standstill speed; ``lat_deg``: the latitude of the drive.

    Returns ``{"t": (T,) s, "err": (n_runs, T) heading error [rad], "std": (n_runs, T) stated
    heading sigma [rad]}`` at 0, 1, 2, 5, 10, 20, 40, 60, 120, 180 s (those within the drive)."""
    import dataclasses
    import math

    from terranav.core import ins
    from terranav.core.filter_config import FilterConfig
    from terranav.core.imu import filter_noise
    from terranav.core.rotation import euler_to_dcm
    from terranav.engine.navigator import Navigator
    from terranav.estimation.local_start import velocity_attitude_cov
    from terranav.sim.imu import corrupt_imu, ideal_imu
    from terranav.sim.odometer import simulate_odometer

    lla0 = np.array([lat_deg * D2R, 11.6 * D2R, 520.0])
    b = TrajectoryBuilder(lla0, yaw0=0.4, speed0=speed_mps)
    if stops:
        leg = 0
        while sum(sg.duration for sg in b.segments) < duration_s - 20.0:
            b = b.cruise(5.0).turn((-1) ** leg * np.pi / 2, radius=3.0)
            if leg % 2:
                b = b.stop(decel=0.5, hold=6.0).accelerate(speed_mps, accel=0.5)
            leg += 1
        b = b.cruise(max(duration_s - sum(sg.duration for sg in b.segments), 1.0))
    else:
        b = b.cruise(duration_s)
    traj = b.build()
    imu0, truth = ideal_imu(traj, 100.0)
    ts = np.array([x for x in (0.0, 1.0, 2.0, 5.0, 10.0, 20.0, 40.0, 60.0, 120.0, 180.0) if x <= duration_s - 0.5])
    rng = np.random.default_rng(seed)
    s_psi = heading_std_deg * D2R
    att_std = np.array([tilt_std_deg * D2R, tilt_std_deg * D2R, s_psi])
    vel_std_b = np.full(3, 0.05)
    err = np.empty((n_runs, len(ts)))
    std = np.empty((n_runs, len(ts)))
    for r in range(n_runs):
        imu, _ = corrupt_imu(imu0, indoor_imu_model(), seed=seed + 1 + r)
        odo = simulate_odometer(traj, 10.0, speed_noise_std=0.02, seed=seed + 1001 + r).data
        # the simulated odometer's first sample has no interval (speed 0): not a standstill
        odo = dataclasses.replace(odo, t=odo.t[1:], speed=odo.speed[1:],
                                  std=None if odo.std is None else odo.std[1:])
        rpy0 = truth.rpy[0] + rng.standard_normal(3) * att_std
        C_bn = euler_to_dcm(rpy0)
        v_n0 = C_bn @ (euler_to_dcm(truth.rpy[0]).T @ truth.v_n[0])
        if correlated:
            cov = velocity_attitude_cov(v_n0, C_bn, att_std, vel_std_b)
            extra = dict(init_vel_att_cov=cov, init_vel_std=np.sqrt(np.diag(cov)[:3]))
        else:
            v_std = vel_std_b.copy()
            v_std[:2] = np.maximum(v_std[:2], speed_mps * s_psi)
            extra = dict(init_vel_std=v_std)
        keys = dict(noise=filter_noise(indoor_imu_model(), scale_factors=False), init_pos_std=np.full(3, 0.01),
                    init_att_std=att_std, use_nhc=True, nhc_sigma_lateral=0.1, nhc_sigma_vertical=0.1,
                    odometer_sigma=0.05, gate_probability=1.0, zupt=False, **extra)
        cfg = FilterConfig(**{**keys, **filter_keys})
        tr = Navigator(cfg).run(imu, ins.nav_from(truth.lla[0], v_n0, rpy=rpy0), odometer=odo).trajectory()
        i = np.searchsorted(tr.t - tr.t[0], ts)
        j = np.searchsorted(truth.t, tr.t[i])
        e = tr.rpy[i, 2] - truth.rpy[np.minimum(j, len(truth.t) - 1), 2]
        err[r] = (e + math.pi) % (2 * math.pi) - math.pi
        std[r] = tr.std["att"][i, 2]
    return {"t": ts, "err": err, "std": std}
