"""CAN yaw-rate sensor (terranav.sensors.yaw_rate): the measurement model on a case
worked by hand, the calibration on simulated CAN data with known geometry, the low-speed
cut, configuration and reader errors, and the calibration on the real comma2k19 segment.
The registry-wide Jacobian test (tests/test_sensors.py) covers H against finite
differences on ``example_row()``."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import earth, ins, rotation
from terranav.core.errors import StateLayout
from terranav.core.exceptions import ConfigError, InputError
from terranav.core.filter_config import FilterConfig
from terranav.engine.kernel_layout import FOPTS_SIZE
from terranav.sensors import yaw_rate as yr
from terranav.sensors._common import EventContext
from terranav.sensors.dispatch import build_measurement_s
from terranav.sensors.inputs import SensorStream, validate_sections
from terranav.core.types import GnssData, ImuData


def _settings(**kw):
    base = {"format": "csv", "path": "can.csv"}
    base.update(kw)
    return validate_sections({"yaw_rate": base})["yaw_rate"]


def test_measurement_by_hand():
    # no mounting state: the row's mounting is used; level, heading north
    lay = StateLayout(scale_factors=True)
    lat = np.radians(37.7)
    nav = ins.nav_from([lat, -2.1, 30.0], [17.0, 0.0, 0.0], np.zeros(3))
    C = rotation.quat_to_dcm(nav[6:10])
    assert np.allclose(C, np.eye(3))
    th, ps = np.radians(3.5), 0.0
    w_b = np.array([0.01, -0.02, 0.05])
    data = yr.example_row()
    data[:4] = [0.048, 0.003, th, ps]
    y = np.zeros(3)
    H = np.zeros((3, lay.n))
    R = np.zeros((3, 3))
    m = build_measurement_s(yr.KIND, data, nav, np.zeros(lay.n), lay.to_array(), C, w_b, np.zeros(3),
                            np.zeros(FOPTS_SIZE), y, H, R)
    assert m == 1
    om = earth.OMEGA_IE
    # vehicle z axis in the body frame (pitch only): [sin th, 0, cos th]
    r_ins = np.sin(th) * (w_b[0] - om * np.cos(lat)) + np.cos(th) * (w_b[2] + om * np.sin(lat))
    assert y[0] == pytest.approx(r_ins - 0.048, abs=1e-12)
    assert R[0, 0] == pytest.approx(0.003**2)
    assert np.allclose(H[0, lay.BG_ID:lay.BG_ID + 3], [np.sin(th), 0.0, np.cos(th)])
    assert np.allclose(H[0, lay.SG_ID:lay.SG_ID + 3], [np.sin(th) * w_b[0], 0.0, np.cos(th) * w_b[2]])
    # the attitude term is of the size of the Earth rate
    assert np.all(np.abs(H[0, lay.PHI_ID:lay.PHI_ID + 3]) < 2 * om)
    # sigma <= 0: no measurement
    data[1] = 0.0
    assert build_measurement_s(yr.KIND, data, nav, np.zeros(lay.n), lay.to_array(), C, w_b, np.zeros(3),
                               np.zeros(FOPTS_SIZE), y, H, R) == 0


def test_attitude_term_matches_finite_differences_at_earth_rate_scale():
    """The attitude part of H is of the size of the Earth rate (7e-5 rad/s), below the
    registry-wide finite-difference tolerance (2e-3): checked here to a thousandth of it
    (a wrong sign or a transposed C_bn there passes tests/test_sensors.py)."""
    from terranav.engine.filter_kernel import apply_correction_s

    lay = StateLayout(scale_factors=True, mounting=True)
    la = lay.to_array()
    nav = ins.nav_from([0.8, 0.15, 120.0], [12.0, -7.0, 0.4], np.radians([3.0, -2.0, -30.0]))
    est = np.zeros(lay.n)
    est[lay.MA_ID:lay.MA_ID + 2] = [0.06, -0.02]
    w_b = np.array([0.05, -0.08, 0.3])
    data = yr.example_row()

    def measure(x):
        n = nav.copy()
        apply_correction_s(n, -x, la)
        y = np.zeros(3)
        H = np.zeros((3, lay.n))
        R = np.zeros((3, 3))
        C = rotation.quat_to_dcm(n[6:10])
        assert build_measurement_s(yr.KIND, data, n, est, la, C, w_b, np.zeros(3), np.zeros(FOPTS_SIZE),
                                   y, H, R) == 1
        return y[0], H[0]

    _, H = measure(np.zeros(lay.n))
    Hp = H[lay.PHI_ID:lay.PHI_ID + 3]
    om = earth.OMEGA_IE
    # not trivially zero: a real, Earth-rate-sized entry is being checked
    assert 0.1 * om < np.max(np.abs(Hp)) < 2 * om
    J = np.zeros(3)
    h = 1e-4
    for j in range(3):
        dx = np.zeros(lay.n)
        dx[lay.PHI_ID + j] = h
        J[j] = (measure(dx)[0] - measure(-dx)[0]) / (2 * h)
    assert np.allclose(J, Hp, rtol=0, atol=1e-3 * om), (J, Hp)


def _simulated_drive(source, gain, offset, lag, seed=0, T=120.0, bias=6e-4):
    """IMU (level, vehicle = body axes), CAN at 83 Hz and GNSS course at 10 Hz for a car
    weaving at 8-20 m/s. CAN: steering quantised to 0.1 deg or wheel speeds to
    0.01 km/h; the CAN yaw rate is ``gain (x - offset v)`` ``lag`` seconds before the
    body's (the car responds after the steering)."""
    rng = np.random.default_rng(seed)
    ti = np.arange(0.0, T, 0.0096)
    r = lambda t: 0.06 * np.sin(2 * np.pi * t / 9.0) + 0.03 * np.sin(2 * np.pi * t / 3.7 + 1.0)
    v = lambda t: 14.0 + 6.0 * np.sin(2 * np.pi * t / 47.0)
    gyro = np.zeros((len(ti), 3))
    gyro[:, 2] = r(ti) + bias + rng.normal(0, 2.5e-3, len(ti))
    imu = ImuData(ti, gyro, np.tile([0.0, 0.0, -9.81], (len(ti), 1)), kind="rate")
    tc = np.arange(0.3, T - 0.3, 0.012)
    vc = v(tc)
    rc = r(tc + lag)                       # steering leads the yaw rate
    x = rc / gain + offset * vc            # r = gain (x - offset v)
    vals = {"speed_mps": np.round(vc / 0.0027778) * 0.0027778}
    if source == "steering":
        delta = x / vc
        vals["steering_angle_rad"] = np.radians(np.round(np.degrees(delta) / 0.1) * 0.1)
    else:
        vl = vc + 0.5 * x
        vr = vc - 0.5 * x
        vals["wheel_rl_mps"] = np.round(vl / 0.0027778) * 0.0027778
        vals["wheel_rr_mps"] = np.round(vr / 0.0027778) * 0.0027778
    stream = SensorStream(tc, vals, "sim")
    tg = np.arange(0.5, T - 0.5, 0.1)
    fine = np.arange(0.0, T, 0.001)
    psi = np.interp(tg, fine, np.cumsum(r(fine)) * 0.001) + rng.normal(0, np.radians(0.3), len(tg))
    vel = np.c_[v(tg) * np.cos(psi), v(tg) * np.sin(psi), np.zeros(len(tg))]
    gnss = GnssData(tg, np.tile([0.65, -2.1, 30.0], (len(tg), 1)), vel_n=vel)
    return imu, stream, gnss


@pytest.mark.parametrize("source,gain,offset,lag", [("steering", -1.0 / (15.0 * 2.7), np.radians(-0.4), 0.08),
                                                     ("wheels", 1.0 / 1.6, 1.5e-3, 0.0)])
def test_calibration_recovers_geometry_offset_and_lag(source, gain, offset, lag):
    imu, stream, gnss = _simulated_drive(source, gain, offset, lag)
    # an outage in the middle: those fixes are not used
    mask = ~((gnss.t > 40.0) & (gnss.t < 70.0))
    st = _settings(source=source, wheelbase_m=2.7)
    cal = yr.calibrate(stream, imu, st, gnss, mask)
    assert cal["gain"] == pytest.approx(gain, rel=0.03)
    assert cal["lag_s"] == pytest.approx(lag, abs=0.02)
    assert cal["offset_source"].startswith("GNSS course") and "2 runs" in cal["offset_source"]
    # the offset as a yaw rate at the mean speed, to 5e-5 rad/s (0.1 deg over 30 s)
    assert abs(gain * (cal["offset"] - offset) * 14.0) < 5e-5
    # what the filter compares: mean IMU minus CAN is the gyro bias
    assert cal["imu_minus_can_mean"] == pytest.approx(6e-4, abs=1e-4)
    # sigma: the gyro noise of one trapezoidal increment (2.5e-3 / sqrt 2) dominates, plus
    # the CAN quantisation
    assert 1.7e-3 < cal["sigma"] < 3e-3
    if source == "steering":
        assert cal["steering_ratio"] == pytest.approx(15.0, rel=0.03)
    else:
        assert cal["track_m"] == pytest.approx(1.6, rel=0.03)


def test_events_skip_slow_samples_and_carry_mounting():
    imu, stream, gnss = _simulated_drive("steering", -1.0 / 40.0, 0.0, 0.0, T=60.0)
    slow = stream.t < 10.0
    stream.values["speed_mps"] = np.where(slow, 1.0, stream.values["speed_mps"])
    cfg = FilterConfig()
    cfg.mounting_pitch_yaw = np.array([0.05, -0.01])
    st = _settings(min_speed_mps=3.0)
    ctx = EventContext(imu, cfg, {"yaw_rate": stream, "gnss": gnss}, None, {"yaw_rate": st})
    (t, d), = yr.events(ctx)
    assert len(t) > 400 and t.min() > 9.9
    assert np.all(np.diff(t) > 0.09)        # 10 Hz block means
    assert np.all(d[:, yr.ED_SIGMA] == yr.last_calibration["sigma"]) and d[0, yr.ED_SIGMA] > 0
    assert np.allclose(d[:, yr.ED_MOUNT_PITCH], 0.05) and np.allclose(d[:, yr.ED_MOUNT_YAW], -0.01)
    # no stream configured: no rows
    assert yr.events(EventContext(imu, cfg, {}, None, {})) == []


def test_config_errors_name_section_and_key(tmp_path):
    with pytest.raises(ValueError, match=r"\[sensors.yaw_rate\]: key 'max_rate_hz'"):
        _settings(max_rate_hz=0.0)
    with pytest.raises(ValueError, match=r"\[sensors.yaw_rate\]: key 'source'"):
        _settings(source="gyro")
    with pytest.raises(ValueError, match=r"\[sensors.yaw_rate\]: key 'trak_m': unknown key"):
        _settings(trak_m=1.6)
    with pytest.raises(ValueError, match=r"\[sensors.yaw_rate\]: key 'format'"):
        _settings(format="rosbag")
    from terranav.config import load_config

    p = tmp_path / "run.toml"
    p.write_text('[run]\nmode = "ins"\n[inputs.imu]\nformat = "comma2k19"\npath = "imu.csv"\n'
                 '[sensors.yaw_rate]\nformat = "csv"\npath = "can.csv"\nmin_speed_mps = -1.0\n')
    with pytest.raises(ConfigError, match=r"sensors.yaw_rate.*min_speed_mps"):
        load_config(p)


def test_reader_errors_name_file_and_column(tmp_path):
    p = tmp_path / "can.csv"
    p.write_text("t_s,speed_mps,wheel_rl_mps\n0.0,10,10\n0.1,10,10\n")
    with pytest.raises(InputError, match="wheel_rr_mps"):
        yr.read(_settings(source="wheels"), p)
    p.write_text("t_s,speed_mps,steering_angle_deg\n0.0,10,1\n0.0,10,1\n")
    with pytest.raises(InputError, match="time must increase"):
        yr.read(_settings(), p)
    p.write_text("t_s,speed_mps,steering_angle_deg\n0.0,10,1\n0.1,10,2\n")
    s, rep = yr.read(_settings(), p)
    assert np.allclose(s.values["steering_angle_rad"], np.radians([1, 2])) and rep.n_returned == 2


def test_real_comma2k19_calibration(shared_data):
    """The calibration on the real segment: steering gain, lag, steering zero from the
    u-blox course with the example's outage removed; the implied gyro z bias (mean IMU
    minus CAN yaw rate) checked against the one the reference implies (the reference is
    used here only to check, never by the calibration)."""
    from terranav.io import comma2k19 as c2k

    seg = shared_data("comma2k19_example_segment")
    imu, _ = c2k.read_imu(seg / "imu.csv")
    gnss, _ = c2k.read_gnss_fix(seg / "gnss_ublox_fix.csv")
    ref, _ = c2k.read_ground_truth(seg / "ground_truth_pose.csv")
    st = validate_sections({"yaw_rate": {"format": "comma2k19", "path": str(seg / "can_speed.csv"),
                                         "wheelbase_m": 2.66}})["yaw_rate"]
    stream, rep = yr.read(st, seg / "can_speed.csv")
    assert len(stream) > 4900 and "steering_angle_rad" in stream.values
    t0 = imu.t[0]
    mask = ~((gnss.t >= t0 + 25.0) & (gnss.t <= t0 + 55.0))
    cal = yr.calibrate(stream, imu, st, gnss, mask)
    # left turns positive on the Toyota CAN: negative gain about the down axis; an
    # effective ratio well above the RAV4's ~14 (understeer at 8-20 m/s)
    assert cal["gain"] < 0 and 18.0 < cal["steering_ratio"] < 35.0
    assert 0.0 <= cal["lag_s"] <= 0.15
    assert "2 runs" in cal["offset_source"]
    assert np.degrees(cal["offset"]) == pytest.approx(-0.18, abs=0.05)
    assert 2e-3 < cal["sigma"] < 5e-3
    # the CAN yaw rate follows the gyro: correlation of the block rates
    r_imu = yr.imu_vehicle_z_rate(imu)
    rb = np.interp(cal["t"], imu.t, np.convolve(r_imu, np.ones(10) / 10, "same"))
    assert np.corrcoef(rb, cal["rate"])[0, 1] > 0.75
    # implied gyro z bias vs the reference's yaw rate
    yaw = np.unwrap(ref.rpy[:, 2])
    r_ref = np.gradient(yaw, ref.t)
    sel = (imu.t > ref.t[0] + 1) & (imu.t < ref.t[-1] - 1)
    bias_ref = r_imu[sel].mean() - np.interp(imu.t[sel], ref.t, r_ref).mean()
    assert cal["imu_minus_can_mean"] == pytest.approx(bias_ref, abs=1.5e-4)
