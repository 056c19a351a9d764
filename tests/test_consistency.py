"""Statistical consistency of the GNSS/INS filter (METRICS.md, "Consistency").

Monte Carlo on simulated drives with known truth: 50 seeded runs of a two-minute drive
(turns, hills, speed changes), IMU errors drawn from the same model the filter is tuned
with (:func:`terranav.core.imu.filter_noise` of a grade preset), GNSS position and velocity
with a lever arm, initial navigation errors drawn from the filter's initial covariance.
At every IMU epoch (from 5 s on) the NEES of the position, velocity and attitude blocks
is averaged over the runs; at every GNSS epoch the NIS of the position and of the
velocity updates likewise. With R runs and d = 3 a consistent filter keeps the
run-average inside ``chi2.ppf([0.025, 0.975], R d) / R`` at 95 % of the epochs.

The NEES is the full form ``e^T P^-1 e`` of METRICS.md with the 3x3 position, velocity
and attitude blocks of the covariance (``FilterConfig.output_cov_blocks``; forward and
smoothed), :func:`terranav.analysis.evaluate.nees`. The diagonal approximation ``sum_i (e_i /
sigma_i)^2`` (what the tests used before the blocks were output) is printed beside it for
comparison but not asserted. The tests require (a) the average over epochs of the
run-averaged NEES/NIS inside the 95 % bounds of one epoch's run-average, (b) at least 60 %
(NEES) / 85 % (NIS) of the epochs inside the band, and check with a negative control
(unmodelled scale-factor and misalignment errors) that the test does detect an
inconsistent filter. The fraction in (b) is below 95 % even for a consistent filter:
attitude errors are correlated over tens of seconds, so the 50 runs' average wanders as a
whole (with the diagonal form and other seeds the attitude fraction measured 67-99 % while
the average over epochs stayed 2.9-3.4).

References
----------
.. [1] Y. Bar-Shalom, X. R. Li, T. Kirubarajan, *Estimation with Applications to
       Tracking and Navigation*, Wiley, 2001, section 5.4 (NEES/NIS tests).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from terranav.core import earth, ins, rotation
from terranav.analysis.evaluate import chi2_bounds, compare, nees
from terranav.core.exceptions import InputError
from terranav.core.filter_config import FilterConfig, ImuNoise
from terranav.core.imu import DEG_PER_H, DEG_PER_SQRT_H, IMU_PRESETS, MG, MPS_PER_SQRT_H, filter_noise, get_preset
from terranav.measurements import GNSS_POS, GNSS_VEL
from terranav.engine.navigator import Navigator
from terranav.sim import TrajectoryBuilder, corrupt_imu, ideal_imu, simulate_gnss

RUNS = 50
LEVER = np.array([0.5, 0.2, -1.0])
POS_STD = np.array([2.0, 2.0, 3.0])
VEL_STD = np.full(3, 0.1)
ATT_STD = np.radians([0.5, 0.5, 2.0])
GNSS_SIGMA = np.array([1.0, 1.0, 2.0])
GNSS_VEL_SIGMA = np.full(3, 0.1)
T_SCORE = 5.0


# --------------------------------------------------------------------------------------
# filter_noise: the datasheet -> filter mapping (fast)
# --------------------------------------------------------------------------------------
def test_filter_noise_maps_datasheet_units():
    m = IMU_PRESETS["mems"]  # 0.2 deg/sqrt(h), 0.1 m/s/sqrt(h), 2 (+1) deg/h, 2.5 (+0.5) mg, 300 s
    n = filter_noise("MEMS")
    assert isinstance(n, ImuNoise)
    assert n.gyro_arw == pytest.approx(0.2 * np.pi / 180 / 60)
    assert n.accel_vrw == pytest.approx(0.1 / 60)
    assert n.gyro_bias_sigma == pytest.approx(np.hypot(2.0, 1.0) * np.pi / 180 / 3600)
    assert n.accel_bias_sigma == pytest.approx(np.hypot(2.5, 0.5) * 9.80665e-3)
    assert n.gyro_bias_tau == n.accel_bias_tau == 300.0
    assert n.gyro_scale_sigma == pytest.approx(1000e-6)
    # an ImuErrorModel is accepted as well, and the instability alone on request
    n2 = filter_noise(m, include_turn_on=False)
    assert n2.gyro_bias_sigma == pytest.approx(1.0 * DEG_PER_H)
    assert n2.accel_bias_sigma == pytest.approx(0.5 * MG)
    # the same as the filter config's own datasheet constructor with the same numbers
    ds = ImuNoise.from_datasheet(0.2, 0.1, np.hypot(2.0, 1.0), accel_bias_mg=np.hypot(2.5, 0.5),
                                 gyro_scale_ppm=1000.0, accel_scale_ppm=1000.0, corr_time_s=300.0)
    for f in ("gyro_arw", "accel_vrw", "gyro_bias_sigma", "accel_bias_sigma", "gyro_bias_tau", "accel_scale_sigma"):
        assert float(getattr(n, f)) == pytest.approx(float(getattr(ds, f)), rel=1e-12), f
    assert DEG_PER_SQRT_H * 60 == pytest.approx(np.pi / 180) and MPS_PER_SQRT_H == pytest.approx(1 / 60)


def test_filter_noise_rejects_bad_input():
    with pytest.raises(InputError, match="unknown IMU preset"):
        filter_noise("no-such-imu")
    with pytest.raises(InputError, match="zero"):
        filter_noise("ideal")
    with pytest.raises(InputError):
        filter_noise(3.0)


# --------------------------------------------------------------------------------------
# Monte Carlo
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def drive():
    lla0 = np.array([np.radians(45.0), np.radians(7.0), 250.0])
    b = TrajectoryBuilder(lla0, yaw0=np.radians(30.0))
    (b.stand(2.0).accelerate(15.0, 10.0).cruise(10.0).turn(np.pi / 2, radius=50.0, bank=np.radians(2.0))
     .climb(0.05, 5.0).cruise(10.0).turn(-np.pi / 2, radius=80.0).climb(0.0, 5.0).accelerate(8.0, 6.0)
     .turn(np.pi, radius=30.0).accelerate(15.0, 6.0).cruise(20.0))
    traj = b.build()
    imu0, truth = ideal_imu(traj, 100.0)
    return traj, imu0, truth


def matched_model(preset: str, scale_factors: bool):
    """The preset with exactly the error terms the filter models: ARW, VRW, Gauss-Markov
    biases (turn-on folded into the stationary sigma, as :func:`filter_noise` does) and,
    for the 21-state form, scale factors."""
    m = get_preset(preset)
    return m.replace(gyro_bias_sigma=0.0, accel_bias_sigma=0.0,
                     gyro_bias_instability=m.gyro_bias_total_sigma, accel_bias_instability=m.accel_bias_total_sigma,
                     gyro_scale_sigma=m.gyro_scale_sigma if scale_factors else 0.0,
                     accel_scale_sigma=m.accel_scale_sigma if scale_factors else 0.0,
                     gyro_misalignment_sigma=0.0, accel_misalignment_sigma=0.0, gyro_nonorthogonality_sigma=0.0,
                     accel_nonorthogonality_sigma=0.0, gyro_quant=0.0, accel_quant=0.0, gyro_lsb=0.0,
                     accel_lsb=0.0)


def perturbed_nav0(truth, rng):
    """Truth at t0 plus an error drawn from the filter's initial covariance."""
    dr = rng.standard_normal(3) * POS_STD
    dv = rng.standard_normal(3) * VEL_STD
    phi = rng.standard_normal(3) * ATT_STD
    lla = truth.lla[0].copy()
    r_m, r_n = earth.radii(lla[:1])
    lla[0] += dr[0] / (r_m[0] + lla[2])
    lla[1] += dr[1] / ((r_n[0] + lla[2]) * np.cos(lla[0]))
    lla[2] -= dr[2]
    # C_bn_ins = (I - [phi x]) C_bn_true (errors.py)
    C = rotation.rotvec_to_dcm(-phi[None])[0] @ rotation.euler_to_dcm(truth.rpy[:1])[0]
    return ins.nav_from(lla, truth.v_n[0] + dv, q_bn=rotation.dcm_to_quat(C[None])[0])


def monte_carlo(drive, model, noise: ImuNoise, scale_factors: bool = False, runs: int = RUNS, seed: int = 1000,
                cov_every: int = 1, gnss_velocity: bool = True):
    traj, imu0, truth = drive
    cfg = FilterConfig(noise=noise, scale_factors=scale_factors, lever_arm_gnss_b=LEVER, init_pos_std=POS_STD,
                       init_vel_std=VEL_STD, init_att_std=ATT_STD, gnss_sigma_ned=GNSS_SIGMA,
                       gate_probability=1.0, smoother=True, cov_every=cov_every, output_cov_blocks=True)
    nav = Navigator(cfg)
    out = {k: [] for k in ("pos", "vel", "att", "s_pos", "s_vel", "s_att", "nis_pos", "nis_vel",
                           "diag_pos", "diag_vel", "diag_att", "diag_s_pos", "diag_s_vel", "diag_s_att")}
    rmse = {k: [] for k in ("h", "s_h", "yaw", "s_yaw", "vel", "s_vel")}
    for r in range(runs):
        rng = np.random.default_rng(seed + r)
        imu, _ = corrupt_imu(imu0, model, seed=rng)
        gnss = simulate_gnss(traj, 1.0, t_start=1.0, sigma_ned=GNSS_SIGMA, velocity=gnss_velocity,
                             vel_sigma=GNSS_VEL_SIGMA, lever_arm_b=LEVER, seed=rng).data
        sol = nav.run(imu, perturbed_nav0(truth, rng), gnss=gnss)
        for pre, smoothed in (("", False), ("s_", True)):
            es = compare(sol.trajectory(smoothed=smoothed), truth)
            assert sorted(es.cov) == ["att", "pos", "vel"]     # the full blocks reached evaluate
            for blk in ("pos", "vel", "att"):
                out[pre + blk].append(nees(es, blk))
                out["diag_" + pre + blk].append(nees(es, blk, diagonal=True))
            k = es.t >= T_SCORE
            rmse[pre + "h"].append(np.sqrt(np.mean(es.e_h[k] ** 2)))
            rmse[pre + "yaw"].append(np.sqrt(np.mean(es.att[k, 2] ** 2)))
            rmse[pre + "vel"].append(np.sqrt(np.mean(np.sum(es.vel[k] ** 2, axis=1))))
        u = sol.updates
        assert u.accepted.all()
        out["nis_pos"].append(u.nis[u.kind == GNSS_POS])
        out["nis_vel"].append(u.nis[u.kind == GNSS_VEL])
    k = truth.t >= T_SCORE
    avg = {name: np.mean(v, axis=0)[k] if not name.startswith("nis") else np.mean(v, axis=0)
           for name, v in out.items() if np.size(v)}
    return avg, {name: float(np.mean(v)) for name, v in rmse.items()}


def summary(avg, runs: int = RUNS):
    lo, hi = chi2_bounds(3, runs)
    return {name: (float(a.mean()), float(np.mean((a >= lo) & (a <= hi)))) for name, a in avg.items()}


def check_consistent(avg, label):
    lo, hi = chi2_bounds(3, RUNS)
    assert (lo, hi) == pytest.approx(tuple(chi2.ppf([0.025, 0.975], RUNS * 3) / RUNS))
    s = summary(avg)
    table = "\n".join(f"{label} {k:8s} mean {m:6.3f}  inside {f:5.1%}" for k, (m, f) in s.items())
    print(f"\n95% bounds of a {RUNS}-run average (d=3): [{lo:.3f}, {hi:.3f}]\n{table}")
    for name, (m, frac) in s.items():
        if name.startswith("diag_"):
            continue                   # the diagonal approximation: printed for comparison only
        assert lo <= m <= hi, f"{label}: average {name} {m:.3f} outside [{lo:.3f}, {hi:.3f}]\n{table}"
        assert frac >= (0.85 if name.startswith("nis") else 0.6), f"{label}: {name} inside only {frac:.1%}\n{table}"


@pytest.mark.slow
def test_mems_15_states_consistent_and_smoother_beats_forward(drive):
    avg, rmse = monte_carlo(drive, matched_model("mems", False), filter_noise("mems"))
    check_consistent(avg, "mems/15")
    assert rmse["s_h"] < 0.7 * rmse["h"], rmse
    assert rmse["s_vel"] < rmse["vel"], rmse
    assert rmse["s_yaw"] < rmse["yaw"], rmse


@pytest.mark.slow
def test_mems_21_states_consistent(drive):
    avg, rmse = monte_carlo(drive, matched_model("mems", True), filter_noise("mems"), scale_factors=True)
    check_consistent(avg, "mems/21")
    assert rmse["s_h"] < 0.7 * rmse["h"], rmse


@pytest.mark.slow
def test_tactical_15_states_consistent(drive):
    avg, rmse = monte_carlo(drive, matched_model("tactical", False), filter_noise("tactical"))
    check_consistent(avg, "tactical/15")
    assert rmse["s_h"] < 0.7 * rmse["h"], rmse


@pytest.mark.slow
@pytest.mark.parametrize("cov_every, gnss_velocity", [(10, True), (1, False)])
def test_mems_15_states_consistent_cov_every_10_and_position_only(drive, cov_every, gnss_velocity):
    """The covariance propagated every 10 IMU samples (the fast mode of
    benchmarks/bench_filter.py), and GNSS positions without velocities."""
    avg, rmse = monte_carlo(drive, matched_model("mems", False), filter_noise("mems"), cov_every=cov_every,
                            gnss_velocity=gnss_velocity)
    assert ("nis_vel" in avg) == gnss_velocity
    check_consistent(avg, f"mems/15 cov_every={cov_every} gnss_vel={gnss_velocity}")
    assert rmse["s_h"] < 0.7 * rmse["h"], rmse


@pytest.mark.slow
def test_unmodelled_errors_are_detected(drive):
    """Negative control: the full mems preset (scale factors 1000 ppm, misalignment
    0.05 deg, constant turn-on biases) against the 15-state filter: in the turns the
    unmodelled gyro errors (~1e-3 x 0.5 rad/s) dwarf the 2 deg/h bias, and the
    attitude NEES must leave the band."""
    avg, _ = monte_carlo(drive, get_preset("mems"), filter_noise("mems"), runs=RUNS)
    lo, hi = chi2_bounds(3, RUNS)
    s = summary(avg)
    assert s["att"][0] > hi and s["s_att"][0] > hi, s
