"""IMU calibration: six-position, multi-position, rate table, static detection, calibration file,
apply_calibration and the calibrate CLI, on simulated recordings with known parameters at the
datasheet levels of the thesis' sensors (SEED-SPEC section 10).

Sensor levels used (datasheet, or assumed where the spec gives none -- marked):
* L3G4200D gyro: noise 0.03 dps/sqrt(Hz); zero-rate level 0.2..0.5 dps (assumed within the
  datasheet's +-10 dps). LSM303DLM accel: zero-g offset up to +-60 mg; noise 220 ug/sqrt(Hz)
  and scale errors of 1-2 % (assumed).
* Crossbow IMU440CA: accel bias < 1 mg; VRW 1 m/s/sqrt(h) (assumed); gyro ARW 4.5 deg/sqrt(h),
  bias stability 10 deg/h.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

from terranav.estimation import calibration as C
from terranav.core import earth
from terranav.cli.calibrate import calibrate_app, read_imu_csv
from terranav.core.exceptions import InputError
from terranav.core.types import ImuData

LAT = math.radians(48.78)          # Stuttgart-like site
H = 300.0
G = float(earth.gravity(LAT, H))
MG = C.MG
DEG = math.pi / 180.0
DPS = DEG

# LSM303DLM-level accelerometer
LSM_BIAS = np.array([45.0, -60.0, 30.0]) * MG
LSM_SCALE = np.array([1.018, 0.987, 1.011])
LSM_MIS = np.deg2rad([[0, 0, 0], [0.45, 0, 0], [-0.3, 0.6, 0]])
LSM_NOISE = 220e-6 * 9.80665                     # m/s^2/sqrt(Hz)
L3G_NOISE = 0.03 * DPS                            # rad/s/sqrt(Hz)
L3G_BIAS = np.array([0.5, -0.3, 0.2]) * DPS
# IMU440CA-level accelerometer
XB_BIAS = np.array([0.8, -0.5, 0.9]) * MG
XB_SCALE = np.array([1.003, 0.9975, 1.002])
XB_MIS = np.deg2rad([[0, 0, 0], [0.1, 0, 0], [0.08, -0.12, 0]])
XB_NOISE = 1.0 / 60.0                             # 1 m/s/sqrt(h) in m/s^2/sqrt(Hz)


def _static_set(rng, ups, dur, fs, bias, K, noise, gyro_bias=np.zeros(3), gyro_noise=0.0):
    out = []
    for u in ups:
        a, g = C.simulate_static(u, dur, fs, g=G, accel_bias=bias, accel_K=K, accel_noise=noise,
                                 gyro_bias=gyro_bias, gyro_noise=gyro_noise, rng=rng)
        t = np.arange(len(a)) / fs
        out.append(ImuData(t, g, a, "rate", f"pos{len(out)}"))
    return out


def _check_accel(cal, bias, scale, mis, check_mis=True):
    db = cal.accel_bias - bias
    assert np.all(np.abs(db) < 3.0 * cal.accel_bias_std), (db / MG, cal.accel_bias_std / MG)
    assert np.all(np.abs(db) < 1.0 * MG), db / MG
    ds = cal.accel_scale - scale
    assert np.all(np.abs(ds) < 500e-6), ds * 1e6
    if check_mis:
        dm = cal.accel_misalignment - mis
        assert np.all(np.abs(dm) < 0.05 * DEG), np.rad2deg(dm)
        mstd = cal.accel_misalignment_std
        for i, j in ((1, 0), (2, 0), (2, 1)):
            assert abs(dm[i, j]) < 3.0 * mstd[i, j] + 1e-12
    return db, ds


def _continuous(rng, ups, fs, static_s, move_s, bias, K, noise, gyro_bias=np.zeros(3), gyro_noise=0.0):
    """One recording: static at each orientation, great-circle rotations between them."""
    acc, gyr = [], []
    sa, sg = noise * math.sqrt(fs), gyro_noise * math.sqrt(fs)
    for k, u in enumerate(ups):
        n = int(static_s * fs)
        acc.append(np.tile(K @ (G * u) + bias, (n, 1)))
        gyr.append(np.tile(gyro_bias, (n, 1)))
        if k + 1 < len(ups):
            v = ups[k + 1]
            ang = math.acos(np.clip(u @ v, -1, 1))
            ax = np.cross(u, v)
            ax = ax / np.linalg.norm(ax) if np.linalg.norm(ax) > 1e-9 else np.array([1.0, 0, 0])
            m = int(move_s * fs)
            th = ang * (1 - np.cos(np.linspace(0, math.pi, m))) / 2          # smooth start/stop
            w = np.gradient(th) * fs
            uu = (np.outer(np.cos(th), u) + np.outer(np.sin(th), np.cross(ax, u)) +
                  np.outer(1 - np.cos(th), ax * (ax @ u)))
            acc.append(G * uu @ K.T + bias)
            gyr.append(-np.outer(w, ax) + gyro_bias)
    a = np.vstack(acc)
    g = np.vstack(gyr)
    a = a + sa * rng.normal(size=a.shape)
    g = g + sg * rng.normal(size=g.shape)
    return ImuData(np.arange(len(a)) / fs, g, a, "rate", "continuous")


# ----------------------------------------------------------------------------------------
# multi-position
# ----------------------------------------------------------------------------------------
def test_multi_position_lsm303_level():
    rng = np.random.default_rng(11)
    K = C.sensor_matrix(LSM_SCALE, LSM_MIS)
    recs = _static_set(rng, C.random_orientations(18, rng), 10.0, 100.0, LSM_BIAS, K, LSM_NOISE,
                       L3G_BIAS, L3G_NOISE)
    cal = C.multi_position(recs, lat=LAT, h=H)
    _check_accel(cal, LSM_BIAS, LSM_SCALE, LSM_MIS)
    assert cal.info["n_positions"] == 18 and cal.info["condition_number"] < 50
    # residuals: |A| - g at the noise level of a 10 s mean (~0.7 mm/s^2)
    assert cal.info["residual_rms_mps2"] < 3 * LSM_NOISE / math.sqrt(10)
    # gyro bias from the static means, Earth rate accounted for in the uncertainty
    dg = cal.gyro_bias - L3G_BIAS
    assert np.all(np.abs(dg) < 3 * cal.gyro_bias_std)
    assert abs(cal.gravity - G) < 1e-12


def test_multi_position_imu440_level():
    rng = np.random.default_rng(12)
    K = C.sensor_matrix(XB_SCALE, XB_MIS)
    recs = _static_set(rng, C.random_orientations(24, rng), 30.0, 100.0, XB_BIAS, K, XB_NOISE)
    cal = C.multi_position(recs, gravity=G)
    _check_accel(cal, XB_BIAS, XB_SCALE, XB_MIS)


def test_multi_position_uncertainty_is_calibrated():
    """Monte Carlo: normalised errors (error / reported sigma) of biases, scales and angles have a
    spread of about 1, and 3-sigma covers them."""
    rng = np.random.default_rng(5)
    K = C.sensor_matrix(LSM_SCALE, LSM_MIS)
    Minv = K
    ups = C.random_orientations(14, rng)
    se_pos = LSM_NOISE / math.sqrt(10.0)              # 10 s means at 100 Hz... as 1 Hz-equivalent
    z = []
    for _ in range(150):
        V = (G * ups) @ Minv.T + LSM_BIAS + se_pos * rng.normal(size=ups.shape)
        cal = C.multi_position_from_means(V, np.full_like(V, se_pos), gravity=G)
        zb = (cal.accel_bias - LSM_BIAS) / cal.accel_bias_std
        zs = (cal.accel_scale - LSM_SCALE) / cal.accel_scale_std
        dm = cal.accel_misalignment - LSM_MIS
        zm = [dm[i, j] / cal.accel_misalignment_std[i, j] for i, j in ((1, 0), (2, 0), (2, 1))]
        z.append(np.r_[zb, zs, zm])
    z = np.array(z)
    spread = z.std(axis=0)
    assert np.all((spread > 0.75) & (spread < 1.3)), spread
    assert np.mean(np.abs(z) < 3.0) > 0.985
    assert np.all(np.abs(z.mean(axis=0)) < 0.3)


def test_multi_position_continuous_recording_with_detection():
    rng = np.random.default_rng(21)
    K = C.sensor_matrix(LSM_SCALE, LSM_MIS)
    ups = C.random_orientations(15, rng)
    imu = _continuous(rng, ups, 100.0, 8.0, 2.0, LSM_BIAS, K, LSM_NOISE, L3G_BIAS, L3G_NOISE)
    iv = C.detect_static_intervals(imu.t, imu.accel, imu.gyro, window_s=1.0, min_duration_s=3.0)
    assert len(iv) == 15
    # every detected interval lies inside a true static period (8 s static + 2 s move cycle)
    for i0, i1 in iv:
        k = int(imu.t[i0] // 10.0)
        assert imu.t[i0] >= 10.0 * k - 1e-9 and imu.t[i1 - 1] <= 10.0 * k + 8.0 + 1e-9
        assert imu.t[i1 - 1] - imu.t[i0] > 6.0
    cal = C.multi_position(imu, lat=LAT, h=H)
    _check_accel(cal, LSM_BIAS, LSM_SCALE, LSM_MIS)
    assert len(cal.info["static_intervals_s"]) == 15


def test_multi_position_warns_when_unobservable():
    rng = np.random.default_rng(3)
    K = C.sensor_matrix(LSM_SCALE, LSM_MIS)
    # all orientations from turning about the x axis: x scale and bias are not observable
    ups = np.array([[0, math.cos(a), math.sin(a)] for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)])
    recs = _static_set(rng, ups, 5.0, 100.0, LSM_BIAS, K, LSM_NOISE)
    with pytest.warns(C.CalibrationWarning, match="unobservable.*b_x"):
        C.multi_position(recs, gravity=G)
    # a good design gives no warning at all
    recs = _static_set(rng, C.random_orientations(12, rng), 5.0, 100.0, LSM_BIAS, K, LSM_NOISE)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        C.multi_position(recs, gravity=G)


def test_multi_position_bad_inputs():
    rng = np.random.default_rng(4)
    K = C.sensor_matrix(LSM_SCALE, LSM_MIS)
    recs = _static_set(rng, C.random_orientations(8, rng), 3.0, 100.0, LSM_BIAS, K, LSM_NOISE)
    with pytest.raises(InputError, match="at least 9"):
        C.multi_position(recs, gravity=G)
    recs = _static_set(rng, C.random_orientations(10, rng), 3.0, 100.0, LSM_BIAS, K, LSM_NOISE)
    with pytest.raises(InputError, match="latitude"):
        C.multi_position(recs)                                   # no gravity: never guess it
    # a recording in g instead of m/s^2
    with pytest.raises(InputError, match="9.8"):
        C.multi_position([r.accel / 9.81 for r in recs], gravity=G)
    # a moving "static" recording
    n = len(recs[0].accel)
    tilting = recs[0].accel + np.linspace(0.0, 1.0, n)[:, None] * np.array([1.0, -1.0, 0.0])
    with pytest.raises(InputError, match="not static"):
        C.multi_position([tilting] + [r.accel for r in recs[1:]], gravity=G)
    shaking = recs[0].accel + 1.0 * np.sin(np.arange(n) / 3.0)[:, None]
    with pytest.raises(InputError, match="not static"):
        C.multi_position([shaking] + [r.accel for r in recs[1:]], gravity=G)
    # a continuous recording that never rests
    imu = _continuous(rng, C.random_orientations(10, rng), 100.0, 0.5, 2.0, LSM_BIAS, K, LSM_NOISE)
    with pytest.raises(InputError, match="static intervals"):
        C.multi_position(imu, gravity=G)
    # residuals far above the noise (non-static segments with a tiny stated noise) warn
    V = (G * C.random_orientations(12, rng)) @ K.T + LSM_BIAS + 0.01 * rng.normal(size=(12, 3))
    with pytest.warns(C.CalibrationWarning, match="residuals"):
        C.multi_position_from_means(V, np.full_like(V, 1e-5), gravity=G)


# ----------------------------------------------------------------------------------------
# six-position
# ----------------------------------------------------------------------------------------
def test_six_position_static_recordings():
    rng = np.random.default_rng(31)
    K = C.sensor_matrix(LSM_SCALE, LSM_MIS)
    ups = np.vstack([np.eye(3), -np.eye(3)])[[3, 0, 4, 1, 5, 2]]      # any order
    recs = _static_set(rng, ups, 20.0, 100.0, LSM_BIAS, K, LSM_NOISE, L3G_BIAS, L3G_NOISE)
    cal = C.six_position(recs, lat=LAT, h=H)
    _check_accel(cal, LSM_BIAS, LSM_SCALE, LSM_MIS, check_mis=False)
    assert cal.method == "six-position"
    assert np.all(np.abs(cal.gyro_bias - L3G_BIAS) < 3 * cal.gyro_bias_std)
    # the six-position formula itself: b = (f_up + f_down)/2, s = (f_up - f_down)/(2g)
    up = recs[1].accel[:, 0].mean()
    dn = recs[0].accel[:, 0].mean()
    assert cal.accel_bias[0] == pytest.approx((up + dn) / 2, abs=1e-12)
    assert cal.accel_scale[0] == pytest.approx((up - dn) / (2 * G), rel=1e-12)


def test_six_position_from_continuous_recording():
    rng = np.random.default_rng(32)
    K = C.sensor_matrix(XB_SCALE, XB_MIS)
    ups = np.vstack([np.eye(3), -np.eye(3)])
    imu = _continuous(rng, ups, 100.0, 40.0, 3.0, XB_BIAS, K, XB_NOISE)
    cal = C.six_position_from_recording(imu, gravity=G, min_duration_s=10.0)
    _check_accel(cal, XB_BIAS, XB_SCALE, XB_MIS, check_mis=False)
    assert len(cal.info["static_intervals_s"]) == 6


def test_six_position_errors():
    rng = np.random.default_rng(33)
    K = C.sensor_matrix(LSM_SCALE, LSM_MIS)
    ups = np.vstack([np.eye(3), -np.eye(3)])
    recs = _static_set(rng, ups[:5], 5.0, 100.0, LSM_BIAS, K, LSM_NOISE)
    with pytest.raises(InputError, match=r"missing: -z up"):
        C.six_position(recs, gravity=G)
    tilted = ups.copy()
    tilted[0] = [math.cos(0.3), 0.0, math.sin(0.3)]           # 17 deg off a level surface
    recs = _static_set(rng, tilted, 5.0, 100.0, LSM_BIAS, K, LSM_NOISE)
    with pytest.warns(C.CalibrationWarning, match="not aligned"):
        C.six_position(recs, gravity=G)


# ----------------------------------------------------------------------------------------
# rate table
# ----------------------------------------------------------------------------------------
def _rate_table_run(rng, rate, lat, Kg, bias, noise, fs=200.0, turns=10, up_sign=(1, 1, 1)):
    ccw, cw = [], []
    T = turns * 2 * math.pi / rate
    t = np.arange(int(T * fs)) / fs
    for k in range(3):
        for sgn, lst in ((1, ccw), (-1, cw)):
            w = np.zeros((len(t), 3))
            w[:, k] = up_sign[k] * (sgn * rate + earth.OMEGA_IE * math.sin(lat))
            j, l = [i for i in range(3) if i != k]
            ph = sgn * rate * t
            w[:, j] = earth.OMEGA_IE * math.cos(lat) * np.cos(ph)
            w[:, l] = earth.OMEGA_IE * math.cos(lat) * np.sin(ph)
            lst.append(w @ Kg.T + bias + noise * math.sqrt(fs) * rng.normal(size=w.shape))
    return ccw, cw


def test_rate_table_gyro_l3g4200d():
    rng = np.random.default_rng(41)
    Kg = C.sensor_matrix([1.012, 0.991, 1.006], np.deg2rad([[0, 0.3, -0.2], [0.25, 0, 0.4], [-0.1, 0.35, 0]]))
    ccw, cw = _rate_table_run(rng, 100 * DPS, LAT, Kg, L3G_BIAS, L3G_NOISE, up_sign=(1, -1, 1))
    cal = C.rate_table(ccw, cw, 100 * DPS, lat=LAT, up_sign=(1, -1, 1))
    s_true, ang_true = C._scale_and_angles(Kg)
    assert np.all(np.abs(cal.gyro_scale - s_true) < 500e-6), (cal.gyro_scale - s_true) * 1e6
    assert np.all(np.abs(cal.gyro_scale - s_true) < 3 * cal.gyro_scale_std + 1e-9)
    assert np.all(np.abs(cal.gyro_misalignment - ang_true) < 0.05 * DEG)
    db = cal.gyro_bias - L3G_BIAS
    assert np.all(np.abs(db) < 3 * cal.gyro_bias_std), db / C.DPH
    # the vertical Earth rate matters at IMU440 level: ignoring it (lat=None) is caught by the
    # uncertainty, which then includes omega_ie
    cal2 = C.rate_table(ccw, cw, 100 * DPS, up_sign=(1, -1, 1))
    assert np.all(cal2.gyro_bias_std > earth.OMEGA_IE)


def test_rate_table_imu440_level():
    rng = np.random.default_rng(42)
    noise = 4.5 * DEG / 60.0                                   # ARW 4.5 deg/sqrt(h)
    bias = np.array([8.0, -6.0, 9.0]) * C.DPH
    Kg = C.sensor_matrix([1.002, 0.999, 1.001], np.zeros((3, 3)))
    ccw, cw = _rate_table_run(rng, 30 * DPS, LAT, Kg, bias, noise, fs=100.0, turns=30)
    cal = C.rate_table(ccw, cw, 30 * DPS, lat=LAT)
    assert np.all(np.abs(cal.gyro_bias - bias) < 3 * cal.gyro_bias_std)
    # the reported uncertainty is the ARW limit N / sqrt(6 T) of six recordings of T seconds
    t_rec = len(ccw[0]) / 100.0
    ratio = cal.gyro_bias_std / (noise / math.sqrt(6 * t_rec))
    assert np.all((ratio > 0.95) & (ratio < 1.5)), ratio
    assert np.all(np.abs(cal.gyro_scale - 1 - np.array([2e-3, -1e-3, 1e-3])) < 500e-6)


def test_rate_table_errors():
    rng = np.random.default_rng(43)
    ccw, cw = _rate_table_run(rng, 1.0, LAT, np.eye(3), np.zeros(3), L3G_NOISE, turns=2)
    with pytest.raises(InputError, match="not about y"):
        C.rate_table(ccw, [cw[0], cw[0], cw[2]], 1.0, lat=LAT)
    with pytest.raises(InputError, match="positive"):
        C.rate_table(ccw, cw, -1.0)


# ----------------------------------------------------------------------------------------
# calibration file and application
# ----------------------------------------------------------------------------------------
def test_calibration_file_roundtrip_and_apply(tmp_path):
    rng = np.random.default_rng(51)
    K = C.sensor_matrix(LSM_SCALE, LSM_MIS)
    recs = _static_set(rng, C.random_orientations(12, rng), 5.0, 100.0, LSM_BIAS, K, LSM_NOISE,
                       L3G_BIAS, L3G_NOISE)
    cal = C.multi_position(recs, lat=LAT, h=H)
    p = cal.write(tmp_path / "cal.toml")
    cal2 = C.load_calibration(p)
    for name in ("accel_bias", "accel_matrix", "gyro_bias", "gyro_matrix", "accel_bias_std", "accel_scale_std"):
        np.testing.assert_allclose(getattr(cal2, name), getattr(cal, name), rtol=0, atol=1e-15)
    np.testing.assert_allclose(cal2.accel_misalignment_std, cal.accel_misalignment_std, atol=1e-15)
    assert cal2.method == "multi-position" and cal2.gravity == cal.gravity
    # compensation: raw data of a new orientation comes back as g * up
    up = np.array([0.3, -0.5, 0.81])
    up /= np.linalg.norm(up)
    a, g = C.simulate_static(up, 20.0, 100.0, g=G, accel_bias=LSM_BIAS, accel_K=K, accel_noise=LSM_NOISE,
                             gyro_bias=L3G_BIAS, gyro_noise=L3G_NOISE, rng=rng)
    imu = ImuData(np.arange(len(a)) / 100.0, g, a, "rate", "raw")
    out = C.apply_calibration(imu, p)
    f = out.accel.mean(axis=0)
    assert np.linalg.norm(f - G * up) < 1.0 * MG
    assert np.linalg.norm(imu.accel.mean(axis=0) - G * up) > 50 * MG       # it was far off before
    assert np.all(np.abs(out.gyro.mean(axis=0)) < 3 * cal.gyro_bias_std + 4 * L3G_NOISE / math.sqrt(20))
    # increments: the same compensation on dv = f dt
    inc = ImuData(imu.t, imu.gyro * 0.01, imu.accel * 0.01, "increment", "raw-inc")
    out_i = C.apply_calibration(inc, cal)
    np.testing.assert_allclose(out_i.accel[1:] / 0.01, out.accel[1:], rtol=1e-9, atol=1e-9)
    # diagonal part for ins.mechanize (warns about the dropped misalignment)
    with pytest.warns(C.CalibrationWarning, match="misalignment"):
        kw = C.Calibration.mechanize_kwargs(cal)
    np.testing.assert_allclose(kw["accel_scale"], 1.0 / np.diag(cal.accel_matrix) - 1.0)


def test_load_calibration_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        C.load_calibration(tmp_path / "nope.toml")
    p = tmp_path / "bad.toml"
    p.write_text("[meta]\nformat = 'terranav-imu-calibration'\n[accel]\nbias_mps2 = [1, 2]\nmatrix = [[1,0,0],[0,1,0],[0,0,1]]\n"
                 "[gyro]\nbias_radps=[0,0,0]\nmatrix=[[1,0,0],[0,1,0],[0,0,1]]\n")
    with pytest.raises(InputError, match="accel_bias"):
        C.load_calibration(p)
    p.write_text("this is = not toml ][")
    with pytest.raises(InputError, match="TOML"):
        C.load_calibration(p)


# ----------------------------------------------------------------------------------------
# CLI and CSV input
# ----------------------------------------------------------------------------------------
def _write_csv(path, imu):
    with open(path, "w") as f:
        f.write("time_s,ax,ay,az,gx,gy,gz\n")
        for t, a, g in zip(imu.t, imu.accel, imu.gyro):
            f.write(f"{t:.4f},{a[0]:.7f},{a[1]:.7f},{a[2]:.7f},{g[0]:.8f},{g[1]:.8f},{g[2]:.8f}\n")
    return path


def _app():
    import typer

    app = typer.Typer()
    app.add_typer(calibrate_app, name="calibrate")

    @app.command()
    def noop():  # a second command keeps "calibrate" a sub-command
        pass

    return app


def test_cli_multi_and_six_position(tmp_path):
    rng = np.random.default_rng(61)
    K = C.sensor_matrix(LSM_SCALE, LSM_MIS)
    imu = _continuous(rng, C.random_orientations(12, rng), 50.0, 6.0, 2.0, LSM_BIAS, K, LSM_NOISE,
                      L3G_BIAS, L3G_NOISE)
    csv = _write_csv(tmp_path / "mp.csv", imu)
    out = tmp_path / "out_mp"
    r = CliRunner().invoke(_app(), ["calibrate", "multi-position", str(csv), "--out", str(out),
                                    "--lat-deg", str(math.degrees(LAT)), "--height-m", str(H)])
    assert r.exit_code == 0, r.output
    cal = C.load_calibration(out / "calibration.toml")
    assert np.all(np.abs(cal.accel_bias - LSM_BIAS) < 1 * MG)
    html = (out / "calibration.html").read_text()
    assert "data:image/png;base64," in html and "Accelerometer" in html
    assert (out / "calibration.png").stat().st_size > 5000
    imu6 = _continuous(rng, np.vstack([np.eye(3), -np.eye(3)]), 50.0, 8.0, 2.0, LSM_BIAS, K, LSM_NOISE)
    csv6 = _write_csv(tmp_path / "six.csv", imu6)
    r = CliRunner().invoke(_app(), ["calibrate", "six-position", str(csv6), "--out", str(tmp_path / "o6"),
                                    "--gravity", str(G)])
    assert r.exit_code == 0, r.output
    assert np.all(np.abs(C.load_calibration(tmp_path / "o6" / "calibration.toml").accel_scale - LSM_SCALE) < 500e-6)
    # no gravity information: a clear error, exit code 2
    r = CliRunner().invoke(_app(), ["calibrate", "six-position", str(csv6), "--out", str(tmp_path / "o7")])
    assert r.exit_code == 2 and "--lat-deg" in r.output


def test_read_imu_csv_errors(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("time_s,ax,ay,az,gx,gy\n0,0,0,9.8,0,0\n")
    with pytest.raises(InputError) as e:
        read_imu_csv(p)
    assert "a.csv" in str(e.value) and "line 1" in str(e.value) and "gz" in str(e.value)
    p.write_text("# comment\ntime_s,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0,0\n"
                 "0.02,0,0,9.8,x,0,0\n")
    with pytest.raises(InputError) as e:
        read_imu_csv(p)
    assert e.value.line == 5 and e.value.field == "gx" and e.value.source == str(p)
    p.write_text("time_s,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0,0\n")
    with pytest.raises(InputError) as e:
        read_imu_csv(p)
    assert e.value.line == 4 and e.value.field == "time_s"
    p.write_text("time_s,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,nan\n0.01,0,0,9.8,0,0,0\n")
    with pytest.raises(InputError, match="non-finite") as e:
        read_imu_csv(p)
    assert e.value.line == 2
    p.write_text("time_s,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,90\n0.01,0,0,9.8,0,0,0\n")
    with pytest.raises(InputError, match="deg"):
        read_imu_csv(p)
    with pytest.raises(InputError, match="not found"):
        read_imu_csv(tmp_path / "missing.csv")
