"""Magnetometer heading (terranav.sensors.magnetometer): the measurement against an
analytic case, the calibration against a simulated drive with a known hard iron and
declination, the readers, the configuration errors, and the real comma2k19 segment.
(The Jacobian against finite differences is tests/test_sensors.py's registry-wide test
on ``example_row()``.)"""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import ins, rotation
from terranav.core.errors import StateLayout
from terranav.engine.kernel_layout import FOPTS_SIZE
from terranav.sensors import EVENT_DATA_COLS, magnetometer as mag
from terranav.sensors.dispatch import build_measurement_s
from terranav.sensors.inputs import validate_sections

LAY = StateLayout()
DATASET = "comma2k19_example_segment"


def _measure(data, rpy_deg):
    nav = ins.nav_from([0.66, -2.14, 30.0], [20.0, 0.0, 0.0], np.radians(rpy_deg))
    C = rotation.quat_to_dcm(nav[6:10])
    y, H, R = np.zeros(3), np.zeros((3, LAY.n)), np.zeros((3, 3))
    m = build_measurement_s(mag.KIND, data, nav, np.zeros(LAY.n), LAY.to_array(), C, np.zeros(3), np.zeros(3),
                            np.zeros(FOPTS_SIZE), y, H, R)
    return m, y[0], H[0], R[0, 0]


def _row(m_b, offset_deg, sigma_deg=2.0, centre_deg=0.0, half_deg=180.0):
    d = np.zeros(EVENT_DATA_COLS)
    d[:7] = [*m_b, np.radians(offset_deg), np.radians(sigma_deg), np.radians(centre_deg), np.radians(half_deg)]
    return d


def _body_field(m_n, rpy_deg):
    C = rotation.quat_to_dcm(ins.nav_from([0.0, 0.0, 0.0], [0, 0, 0], np.radians(rpy_deg))[6:10])
    return C.T @ np.asarray(m_n, float)


def test_analytic_heading_level_and_tilted():
    # level, heading 30 deg; field 20 uT horizontal at declination 10 deg E, 40 uT down.
    m_n = [20 * np.cos(np.radians(10)), 20 * np.sin(np.radians(10)), 40.0]
    m_b = _body_field(m_n, [0, 0, 30])
    # INS heading 32 deg (yaw error +2 deg, i.e. phi_D = -2 deg): seen through the INS
    # attitude the field points 2 deg further east, y = +2 deg = H phi with H_D = -1
    m, y, H, R = _measure(_row(m_b, 10.0), [0, 0, 32])
    assert m == 1 and np.degrees(y) == pytest.approx(2.0, abs=1e-9)
    assert R == pytest.approx(np.radians(2.0) ** 2)
    # level: H = [m_N m_D / h^2, m_E m_D / h^2, -1] (at the true attitude: the true m_n)
    _, y, H, _ = _measure(_row(m_b, 10.0), [0, 0, 30])
    A = LAY.PHI_ID
    assert abs(y) < 1e-12 and H[A + 2] == -1.0
    assert H[A] == pytest.approx(m_n[0] * 40 / 400) and H[A + 1] == pytest.approx(m_n[1] * 40 / 400)
    # the right attitude and declination give no residual, also tilted
    m_b2 = _body_field(m_n, [4, -3, 200])
    assert abs(_measure(_row(m_b2, 10.0), [4, -3, 200])[1]) < 1e-12
    # a roll error with the dip: the residual the Jacobian predicts (first order)
    m, y, H, _ = _measure(_row(m_b2, 10.0), [4.5, -3, 200])
    assert m == 1 and abs(y) > np.radians(0.1)


def test_validity_window_and_degenerate_field():
    m_n = [20.0, 0.0, 40.0]
    m_b = _body_field(m_n, [0, 0, 5])
    assert _measure(_row(m_b, 0.0, centre_deg=0.0, half_deg=20.0), [0, 0, 5])[0] == 1
    assert _measure(_row(m_b, 0.0, centre_deg=0.0, half_deg=20.0), [0, 0, 90])[0] == 0   # outside
    assert _measure(_row([0.0, 0.0, 45.0], 0.0), [0, 0, 0])[0] == 0                      # no horizontal field


#: a soft iron with the body-x/y columns free (the part a car's yawing reveals, see
#: magnetometer.fit_iron) and det W[:2, :2] != 1
SOFT = np.array([[1.12, 0.06, 0.0], [0.05, 0.91, 0.0], [0.02, -0.03, 1.0]])
HARD = np.array([12.0, -7.0, 20.0])
M_N = 48.0 * np.array([np.cos(np.radians(61)) * np.cos(np.radians(13)),
                       np.cos(np.radians(61)) * np.sin(np.radians(13)), np.sin(np.radians(61))])


def _simulated_drive(seed=0, W=SOFT, b=HARD, noise=0.3, turning=True):
    """A car turning through full circles (heading diversity) with small roll/pitch (or,
    without ``turning``, holding one attitude), in a
    48 uT field of 61 deg dip and 13 deg E declination: ``m_b = W C_nb m_n + b + noise``."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 120.0, 0.1)
    yaw = np.radians(3.0 * t)
    roll = np.radians(1.5 * np.sin(0.3 * t))
    pitch = np.radians(-2.0 + 2.5 * np.sin(0.11 * t))
    if not turning:                               # one attitude throughout
        yaw, roll, pitch = np.full(len(t), 0.04), np.full(len(t), 0.01), np.full(len(t), -0.03)
    C = mag._c_nb(roll, pitch, yaw)
    m_b = np.einsum("ij,kj->ki", W, np.einsum("kji,j->ki", C, M_N)) + b + rng.normal(0, noise, (len(t), 3))
    return t, m_b, roll, pitch, yaw


def _heading_errors_deg(t, m_b, roll, pitch, yaw, W, b, offset):
    mn = np.einsum("kij,kj->ki", mag._c_nb(roll, pitch, yaw), mag.correct(m_b, W, b))
    return np.degrees(mag._wrap(np.arctan2(mn[:, 1], mn[:, 0]) - offset))


def test_calibration_recovers_hard_and_soft_iron_with_a_world_model_field():
    t, m_b, roll, pitch, yaw = _simulated_drive()
    ok = np.ones(len(t), bool)
    cal, W, b, offset, sigma, interval = mag.calibrate(t, m_b, roll, pitch, yaw, ok, prior_uT=100.0,
                                                       prior_soft=0.3, earth_field=M_N)
    assert cal["status"] == "ok" and all(cal["hard_iron_observed"]) and cal["soft_iron_observed"]
    assert np.allclose(W, SOFT, atol=0.005) and np.allclose(b, HARD, atol=0.3)
    assert np.degrees(offset) == pytest.approx(13.0, abs=0.1)
    assert cal["inclination_deg"] == pytest.approx(61.0, abs=0.3)
    # white 0.3 uT noise on a 23 uT horizontal field: ~0.75 deg per sample, uncorrelated
    assert cal["correlation_time_s"] <= 0.2 and 0.5 < cal["residual_std_deg"] < 1.0
    assert 0.5 < cal["sigma_deg"] < 1.1


def test_calibration_recovers_hard_and_soft_iron_without_a_world_model():
    t, m_b, roll, pitch, yaw = _simulated_drive(seed=3)
    ok = np.ones(len(t), bool)
    cal, W, b, offset, *_ = mag.calibrate(t, m_b, roll, pitch, yaw, ok, prior_uT=100.0, prior_soft=0.3)
    # the horizontal scale of W is not observable (held at det W[:2, :2] = 1): compare so
    W_true = SOFT.copy()
    W_true[:, :2] /= np.sqrt(np.linalg.det(SOFT[:2, :2]))
    assert np.allclose(W, W_true, atol=0.01) and np.allclose(b, HARD, atol=0.7)
    assert np.degrees(offset) == pytest.approx(13.0, abs=0.3)
    err = _heading_errors_deg(t, m_b, roll, pitch, yaw, W, b, offset)
    assert np.sqrt(np.mean(err ** 2)) < 0.9
    # the stream's field taken as it is (no calibration) is wrong by many degrees,
    # depending on the heading; hard iron alone (W = I) still leaves degrees
    err0 = _heading_errors_deg(t, m_b, roll, pitch, yaw, np.eye(3), np.zeros(3), offset)
    err_hard = _heading_errors_deg(t, m_b, roll, pitch, yaw, np.eye(3), b, offset)
    assert np.max(np.abs(err0)) > 20.0 and np.max(np.abs(err_hard)) > 3.0


def test_calibration_without_heading_diversity_keeps_the_prior_and_says_so():
    t, m_b, roll, pitch, yaw = _simulated_drive(turning=False)
    cal, W, b, offset, *_ = mag.calibrate(t, m_b, roll, pitch, yaw, np.ones(len(t), bool), prior_uT=30.0)
    # one attitude: neither the hard nor the soft iron is revealed; they stay near the
    # prior (identity, 0) and the calibration says so
    assert not cal["soft_iron_observed"] and not any(cal["hard_iron_observed"])
    assert np.allclose(W[:, :2], np.eye(3)[:, :2], atol=0.05)
    # the heading offset absorbs them: valid at this heading, residuals near the noise
    assert cal["residual_std_deg"] < 1.5
    assert abs(np.degrees(offset) - 13.0) > 5.0          # but it is not the declination


def test_attitude_from_gnss_uses_only_the_given_fixes():
    t = np.arange(0.0, 20.0, 0.1)
    imu_t = np.arange(0.0, 20.0, 0.01)
    gyro = np.zeros((len(imu_t), 3))
    accel = np.tile([0.0, 0.0, -9.81], (len(imu_t), 1))
    gt = np.arange(0.0, 20.0, 0.1)
    keep = (gt < 5.0) | (gt > 15.0)               # an outage from 5 to 15 s
    vel = np.tile([10.0, 1.0, 0.0], (len(gt), 1))
    roll, pitch, yaw, ok = mag.attitude_from_gnss(t, imu_t, gyro, accel, gt[keep], vel[keep])
    assert not ok[(t > 5.05) & (t < 14.95)].any() and ok[(t > 1) & (t < 4.9)].all()
    assert np.allclose(np.degrees(yaw[ok]), np.degrees(np.arctan2(1, 10)))
    assert np.allclose(roll[ok], 0, atol=1e-9) and np.allclose(pitch[ok], 0, atol=1e-9)


def test_read_table_with_named_columns_and_units(tmp_path):
    p = tmp_path / "mag.csv"
    p.write_text("time,bx,by,bz\n0.0,2e-5,1e-6,4e-5\n0.1,2.1e-5,1e-6,4e-5\n")
    st = validate_sections({"magnetometer": {"format": "table", "path": str(p), "time_column": "time",
                                             "field_columns": ["bx", "by", "bz"], "field_unit": "T"}})["magnetometer"]
    s, rep = mag.read(st, p)
    assert np.allclose(s.values["field_uT"][0], [20.0, 1.0, 40.0]) and rep["samples"] == 2
    from terranav.core.exceptions import InputError

    st2 = validate_sections({"magnetometer": {"format": "table", "path": str(p)}})["magnetometer"]
    with pytest.raises(InputError, match="mag_f"):
        mag.read(st2, p)


@pytest.mark.parametrize("section, msg", [
    ({"format": "comma2k19", "path": "m.csv", "sigma_dge": 2.0}, r"\[sensors.magnetometer\]: key 'sigma_dge'"),
    ({"format": "comma2k19", "path": "m.csv", "sigma_deg": -1.0}, r"\[sensors.magnetometer\]: key 'sigma_deg'"),
    ({"format": "csv", "path": "m.csv"}, r"\[sensors.magnetometer\]: key 'format'"),
    ({"format": "comma2k19", "path": "m.csv", "field": "raw"}, r"\[sensors.magnetometer\]: key 'field'"),
])
def test_config_errors_name_section_and_key(section, msg):
    with pytest.raises(ValueError, match=msg):
        validate_sections({"magnetometer": section})


def test_misspelt_key_in_a_run_configuration(tmp_path):
    from terranav.config import load_config
    from terranav.core.exceptions import ConfigError

    p = tmp_path / "run.toml"
    p.write_text('[run]\nname = "x"\nmode = "gnss-ins"\n[inputs.imu]\nformat = "comma2k19"\npath = "imu.csv"\n'
                 '[sensors.magnetometer]\nformat = "comma2k19"\npath = "m.csv"\nheading_ofset_deg = 3.0\n')
    with pytest.raises((ConfigError, ValueError), match=r"sensors.magnetometer.*heading_ofset_deg"):
        load_config(p)


# --- real data -------------------------------------------------------------------------------
@pytest.fixture
def comma(shared_data):
    return shared_data(DATASET)


def test_comma2k19_calibration_from_allowed_fixes(comma):
    """Calibrate as examples/comma2k19_magnetometer.toml does (fixes of the 25+30 s outage
    removed, calibration on the first 25 s, IGRF field as a candidate), without the filter.
    Measured 2026-12-17 (docs/sensors/magnetometer.md): the phone's calibrated field as it is
    wins (1.95 deg scatter); the raw one is 170 uT, mostly the phone's and car's own field;
    against the IGRF field the hard iron takes the whole offset (heading offset = the
    13.5 deg declination). During the outage the calibrated heading is about 4.8 deg off the
    GNSS course: the calibration does not carry over 30 s on this segment."""
    from terranav.core.filter_config import FilterConfig
    from terranav.core.ins import increments
    from terranav.io import comma2k19
    from terranav.sensors._common import EventContext

    imu = comma2k19.read_imu(comma / "imu.csv")
    imu = imu[0] if isinstance(imu, tuple) else imu
    g = comma2k19.read_gnss_fix(comma / "gnss_ublox_fix.csv")
    g = g[0] if isinstance(g, tuple) else g
    st = validate_sections({"magnetometer": {"format": "comma2k19", "path": str(comma / "magnetometer.csv"),
                                             "calibration_span_s": [0.0, 25.0],
                                             "earth_field_ned_uT": [22.59, 5.42, 42.15]}})
    s, _ = mag.read(st["magnetometer"], comma / "magnetometer.csv")
    t0 = imu.t[0]
    mask = (g.t < t0 + 25.0) | (g.t > t0 + 55.0)
    ctx = EventContext(imu, FilterConfig(), {"gnss": g, "magnetometer": s}, mask, {"magnetometer": st["magnetometer"]})
    ev = mag.events(ctx)
    cal = dict(mag.LAST_CALIBRATION)
    cands = cal["candidates"]
    assert cal["status"] == "ok" and (cal["field"], cal["hard_iron_mode"]) == ("field_uT", "none")
    assert cands["field_uncal_uT + none"]["field_norm_uT"] > 100.0          # not an Earth field: refused
    model = cands["field_uT + model"]
    assert model["heading_offset_deg"] == pytest.approx(13.5, abs=0.5)
    assert model["inclination_deg"] == pytest.approx(61.0, abs=1.0)
    assert not model["soft_iron_observed"]                                   # one heading: no soft iron
    # the calibrated heading scatter against the GNSS course, and the sigma from it
    assert 1.5 < cal["residual_std_deg"] < 2.5 and 1.5 < cal["sigma_deg"] < 2.5
    assert cal["residual_std_deg"] < model["residual_std_deg"] < cands["field_uT + fit"]["residual_std_deg"]
    # calibration samples only where allowed fixes bracket them, and only in the span
    dth, dv = increments(imu)
    dt = np.diff(imu.t, prepend=imu.t[0] - imu.dt_median)
    gyro, accel = dth / dt[:, None], dv / dt[:, None]
    *_, ok = mag.attitude_from_gnss(s.t, imu.t, gyro, accel, g.t[mask], g.vel_n[mask])
    assert ok[s.t <= t0 + 25.0].sum() == cal["samples_used"] > 200
    # the updates: one per block, through the outage; their heading against the course of
    # ALL fixes (an evaluation, not something the filter sees)
    tb, d = ev[0]
    assert len(tb) == cal["updates"] > 60
    roll, pitch, *_ = mag.attitude_from_gnss(tb, imu.t, gyro, accel, g.t, g.vel_n)
    mn = np.einsum("kij,kj->ki", mag._c_nb(roll, pitch, np.zeros(len(tb))), d[:, :3])
    heading = np.degrees(mag._wrap(d[:, 3] - np.arctan2(mn[:, 1], mn[:, 0])))
    course = np.degrees(np.interp(tb, g.t, np.unwrap(np.arctan2(g.vel_n[:, 1], g.vel_n[:, 0]))))
    e = heading - course
    before, outage = tb <= t0 + 25.0, (tb > t0 + 25.0) & (tb < t0 + 55.0)
    assert abs(e[before].mean()) < 0.5 and e[before].std() < 2.5
    assert 3.0 < e[outage].mean() < 7.0 and e[outage].std() < 3.0
