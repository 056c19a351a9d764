"""IMU calibration: six-position, multi-position and rate-table methods, static-interval
detection, a calibration file (TOML) and its application to raw IMU data.

Error model and conventions
---------------------------
The raw output ``V`` of a sensor triad (accelerometer: m/s^2, gyro: rad/s) is modelled as ::

    V = K A + B + noise,        K = S T,

with ``A`` the true specific force (or angular rate) in the body frame b, ``B`` the biases,
``S = diag(s)`` the scale factors (sensor gains, 1 for an ideal sensor; the scale-factor
*error* of SEED-SPEC section 4 is ``s - 1``) and ``T`` a matrix whose rows are the unit
sensitive axes of the three sensors expressed in b (misalignment and non-orthogonality).
Compensation inverts it::

    A = M (V - B),              M = K^-1                                    (1)

which is the model ``A = M(V - B)`` of SEED-SPEC section 9. Misalignment angles are reported
as ``alpha[i, j] = asin(T[i, j])``: the angle by which sensor axis ``i`` leans towards body
axis ``j`` (small-angle non-orthogonality / misalignment angles).

* **Six-position method** [1]_ (SPM): each axis up and down on a level surface,
  ``b = (f_up + f_down)/2``, ``s = (f_up - f_down)/(2 g)``; ``M = diag(1/s)``.
* **Multi-position method** [2]_ [3]_ (MPM): nine or more static orientations, none of which
  needs to be known. The norm of the compensated static specific force equals local gravity,
  ``|M (V_i - B)| = g``. A rotation of ``A`` leaves every norm unchanged, so only 6 of the 9
  elements of ``M`` are identifiable. terranav fixes the rotation by making ``M``
  **lower triangular** (6 parameters) -- the body frame is *defined* by the accelerometer
  triad: body x along the sensor x axis, body y in the plane of sensor x and y, body z
  completing the right-handed frame. With the 3 biases there are 9 unknowns, identified by
  nonlinear least squares (:func:`scipy.optimize.least_squares`, analytic Jacobian) with
  ``g`` from :func:`terranav.core.earth.gravity`. Parameter covariance:
  ``(J^T J)^-1 * max(1, chi^2/dof)`` with ``J`` the Jacobian of the noise-weighted residuals
  (the a-priori noise of each static mean, inflated by the residual variance when the fit is
  worse than the noise).
* **Rate table** [1]_: per sensor axis, the table turns at a constant rate ``+Omega``
  (counter-clockwise seen from above) and ``-Omega`` with that axis vertical; the
  difference gives the whole column ``K[:, k]`` (scale factor and cross-coupling), the sum the
  bias once the vertical Earth rate ``omega_ie sin(lat)`` is removed.

Static intervals in a continuous recording are found with a centred moving variance of the
accelerometer (and gyro) norm components compared with a threshold, and a minimum duration
(the detector of [3]_).

References
----------
.. [1] D. H. Titterton, J. L. Weston, *Strapdown Inertial Navigation Technology*, 2nd ed.,
       IET, 2004, sections 8.3-8.5 (six-position and rate-table tests).
.. [2] I. Skog, P. Haendel, "Calibration of a MEMS inertial measurement unit",
       XVII IMEKO World Congress, Rio de Janeiro, 2006 (multi-position, norm of g).
.. [3] D. Tedaldi, A. Pretto, E. Menegatti, "A robust and easy to implement method for IMU
       calibration without external equipments", IEEE ICRA 2014, pp. 3042-3049
       (triangular misalignment model, static detector with a variance threshold).
.. [4] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated Navigation
       Systems*, 2nd ed., Artech House, 2013, section 4.4 (error model).
"""

from __future__ import annotations

import datetime as _dt
import math
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares

from ..core import earth
from ..core.exceptions import InputError
from ..core.standstill import _runs, detect_static_intervals, moving_variance  # noqa: F401
from ..core.types import ImuData
from ..sim.calibration import random_orientations, sensor_matrix, simulate_static  # noqa: F401 (re-exported)
from ..core.units import DEG, G0, MG  # noqa: F401  (G0: standard gravity, only for mg conversions)
from ..core.units import DEG_PER_H as DPH  # 1 deg/h in rad/s


#: lower-triangular index pairs of the multi-position M (parameter order)
LT_INDEX = ((0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2))
PARAM_NAMES = ("M_xx", "M_yx", "M_yy", "M_zx", "M_zy", "M_zz", "b_x", "b_y", "b_z")
AXES = "xyz"


class CalibrationWarning(UserWarning):
    """A calibration result is weak: unobservable parameters, large residuals, bad positions."""


# static-interval detection: terranav.core.standstill (re-exported here)
#: looser absolute caps for calibration recordings: no vehicle vibration there, the motion between
#: positions turns gravity (huge variance), and the noise of a sensor at 100-200 Hz may exceed the
#: vehicle-oriented defaults (IMU440CA: 17 mg rms at 100 Hz)
_CAL_DETECTOR = {"accel_std_max": 0.5, "gyro_std_max": 0.2}


def mean_and_se(x, n_batches: int = 10):
    """Mean of each column and its standard error.

    The standard error is the larger of the white-noise value ``std/sqrt(N)`` and the
    batch-means value (std of ``n_batches`` batch means over ``sqrt(n_batches)``), which also
    covers correlated noise (bias instability) within the segment [5]_.

    References
    ----------
    .. [5] W. H. Press et al., *Numerical Recipes*, 3rd ed., 2007, section 15.6 / the
           batch-means method for correlated samples.
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    mean = x.mean(axis=0)
    se = x.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.full(x.shape[1:], np.inf)
    if n >= 10 * n_batches:
        m = n // n_batches
        bm = x[: m * n_batches].reshape(n_batches, m, *x.shape[1:]).mean(axis=1)
        se = np.maximum(se, bm.std(axis=0, ddof=1) / np.sqrt(n_batches))
    return mean, se


def _as_arrays(rec, what="accel"):
    """(accel, gyro or None, source) from ImuData or an (N, 3) accel array."""
    if isinstance(rec, ImuData):
        if rec.kind != "rate":
            raise InputError("calibration needs rate-type IMU data (m/s^2, rad/s), got increments",
                             rec.source, field="kind")
        return rec.accel, rec.gyro, rec.source
    a = np.asarray(rec, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) < 2:
        raise InputError(f"expected an (N, 3) array of {what} samples, got shape {a.shape}", field=what)
    if not np.all(np.isfinite(a)):
        row = int(np.argwhere(~np.isfinite(a))[0][0])
        raise InputError("non-finite sample", line=row + 1, field=what)
    return a, None, what


def local_gravity(gravity=None, lat=None, h=0.0) -> float:
    """Local gravity [m/s^2]: ``gravity`` if given, else :func:`terranav.core.earth.gravity` at
    ``lat`` [rad], ``h`` [m]. One of the two is required (45 deg latitude instead of the true
    one is a 0.26 % scale error, far above a calibration's accuracy)."""
    if gravity is not None:
        g = float(gravity)
        if not 9.7 < g < 9.9:
            raise InputError(f"gravity {g} m/s^2 is not a terrestrial value (9.78..9.84)", field="gravity")
        return g
    if lat is None:
        raise InputError("local gravity unknown: give the latitude (rad) and height (m) of the "
                         "calibration site, or gravity in m/s^2", field="lat")
    if abs(lat) > math.pi / 2:
        raise InputError(f"latitude {lat} outside +-pi/2: radians expected", field="lat")
    return float(earth.gravity(lat, h))


def _check_static_segment(a, source, g_approx=9.8, std_max=0.5, drift_max=0.05):
    """InputError when an accelerometer segment is not static or not in m/s^2.

    Not static: the rms sample std exceeds ``std_max`` (vibration, handling) or the means of
    ten consecutive blocks scatter by more than ``drift_max`` rms (the orientation changed;
    white noise averages out in the blocks, motion does not).
    """
    norm = float(np.linalg.norm(a.mean(axis=0)))
    if not 0.5 * g_approx < norm < 1.5 * g_approx:
        raise InputError(f"mean |accel| = {norm:.4g}: a static recording in m/s^2 reads about 9.8 "
                         "(is it in g, or moving?)", source, field="accel")
    sd = float(np.sqrt(np.mean(a.var(axis=0))))
    if sd > std_max:
        raise InputError(f"accelerometer rms std {sd:.3g} m/s^2 > {std_max} m/s^2: the recording is "
                         "not static", source, field="accel")
    if len(a) >= 100:
        m = len(a) // 10
        bm = a[: 10 * m].reshape(10, m, 3).mean(axis=1)
        drift = float(np.sqrt(np.mean(bm.var(axis=0))))
        if drift > drift_max:
            raise InputError(f"block means of the accelerometer scatter by {drift:.3g} m/s^2 rms "
                             f"(> {drift_max}): the orientation changed, the recording is not static",
                             source, field="accel")


# ----------------------------------------------------------------------------------------
# the calibration result
# ----------------------------------------------------------------------------------------
def _scale_and_angles(K):
    """Scale factors (row norms of K) and misalignment angles asin(T_ij) [rad] (3x3, zero diag)."""
    K = np.asarray(K, dtype=float)
    s = np.linalg.norm(K, axis=1)
    T = K / s[:, None]
    ang = np.arcsin(np.clip(T, -1.0, 1.0))
    np.fill_diagonal(ang, 0.0)
    return s, ang


@dataclass
class Calibration:
    """Compensation of one IMU: ``a = M_a (a_raw - b_a)``, ``w = M_g (w_raw - b_g)`` (eq. 1).

    Attributes
    ----------
    accel_bias, gyro_bias : (3,) ndarray
        Biases [m/s^2, rad/s].
    accel_matrix, gyro_matrix : (3, 3) ndarray
        Compensation matrices ``M`` (inverse of the sensor matrix ``K = S T``).
    method : str
        ``"six-position"``, ``"multi-position"``, ``"rate-table"`` or a combination.
    gravity : float or None
        Local gravity used [m/s^2].
    accel_bias_std, gyro_bias_std : (3,) ndarray or None
        1-sigma uncertainties of the biases.
    accel_scale_std, gyro_scale_std : (3,) ndarray or None
        1-sigma uncertainties of the scale factors.
    accel_misalignment_std, gyro_misalignment_std : (3, 3) ndarray or None
        1-sigma uncertainties of the misalignment angles [rad].
    residuals : ndarray or None
        Per-position residuals ``|A_i| - g`` [m/s^2] (multi-position) or ``f - model``.
    info : dict
        Further numbers (condition number, chi^2, interval times, notes).
    """

    accel_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_matrix: np.ndarray = field(default_factory=lambda: np.eye(3))
    gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_matrix: np.ndarray = field(default_factory=lambda: np.eye(3))
    method: str = ""
    gravity: float | None = None
    accel_bias_std: np.ndarray | None = None
    gyro_bias_std: np.ndarray | None = None
    accel_scale_std: np.ndarray | None = None
    gyro_scale_std: np.ndarray | None = None
    accel_misalignment_std: np.ndarray | None = None
    gyro_misalignment_std: np.ndarray | None = None
    residuals: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        for name, shape in (("accel_bias", (3,)), ("gyro_bias", (3,)), ("accel_matrix", (3, 3)),
                            ("gyro_matrix", (3, 3))):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != shape or not np.all(np.isfinite(v)):
                raise InputError(f"calibration {name} must be finite with shape {shape}, got {v.shape}",
                                 field=name)
            setattr(self, name, v)
        for name in ("accel_matrix", "gyro_matrix"):
            if abs(np.linalg.det(getattr(self, name))) < 1e-6:
                raise InputError(f"calibration {name} is singular", field=name)

    # derived sensor-model quantities
    @property
    def accel_scale(self) -> np.ndarray:
        """Accelerometer scale factors ``s`` (gain; 1 = ideal)."""
        return _scale_and_angles(np.linalg.inv(self.accel_matrix))[0]

    @property
    def gyro_scale(self) -> np.ndarray:
        """Gyro scale factors ``s`` (gain; 1 = ideal)."""
        return _scale_and_angles(np.linalg.inv(self.gyro_matrix))[0]

    @property
    def accel_misalignment(self) -> np.ndarray:
        """Accelerometer misalignment angles ``alpha[i, j]`` [rad] (3x3, zero diagonal)."""
        return _scale_and_angles(np.linalg.inv(self.accel_matrix))[1]

    @property
    def gyro_misalignment(self) -> np.ndarray:
        """Gyro misalignment angles ``alpha[i, j]`` [rad] (3x3, zero diagonal)."""
        return _scale_and_angles(np.linalg.inv(self.gyro_matrix))[1]

    def mechanize_kwargs(self) -> dict:
        """Biases and scale-factor errors for :func:`terranav.core.ins.mechanize` (its diagonal
        model ``(x - b)/(1 + s)``). Misalignment cannot be expressed there: use
        :func:`apply_calibration` on the data instead when it matters (a warning says so)."""
        out = {}
        for sens, M in (("gyro", self.gyro_matrix), ("accel", self.accel_matrix)):
            off = np.abs(M - np.diag(np.diag(M))).max()
            if off > 1e-4:
                warnings.warn(f"{sens} calibration has misalignment terms up to {off:.2e} that the "
                              "diagonal mechanization model drops; use apply_calibration()",
                              CalibrationWarning, stacklevel=2)
            out[f"{sens}_bias"] = getattr(self, f"{sens}_bias").copy()
            out[f"{sens}_scale"] = 1.0 / np.diag(M) - 1.0
        return out

    # ---- TOML ---------------------------------------------------------------------------
    def to_toml(self) -> str:
        """The calibration as TOML text (SI values plus datasheet units; read by
        :func:`load_calibration`)."""
        now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        lines = ["# terranav IMU calibration",
                 "# model: a = M_a (a_raw - b_a), w = M_g (w_raw - b_g); raw = K x + b with K = inv(M) = S T;",
                 "# scale_factor = s (gain, 1 = ideal); misalignment_deg[i][j] = asin(T[i][j]).",
                 "[meta]", 'format = "terranav-imu-calibration"', "version = 1",
                 f"method = {_toml_str(self.method)}", f"created = {_toml_str(now)}"]
        if self.gravity is not None:
            lines.append(f"gravity_mps2 = {_toml_val(self.gravity)}")
        for k, v in self.info.items():
            if isinstance(v, (str, bool, int, float, list, tuple, np.ndarray, np.floating, np.integer)):
                lines.append(f"{k} = {_toml_val(v)}")
        for sens, unit, b_unit_name, b_fac in (("accel", "mps2", "mg", 1.0 / MG), ("gyro", "radps", "dph", 1.0 / DPH)):
            M = getattr(self, f"{sens}_matrix")
            b = getattr(self, f"{sens}_bias")
            s, ang = _scale_and_angles(np.linalg.inv(M))
            lines += ["", f"[{sens}]", f"bias_{unit} = {_toml_val(b)}", f"bias_{b_unit_name} = {_toml_val(b * b_fac)}",
                      f"matrix = {_toml_val(M)}", f"scale_factor = {_toml_val(s)}",
                      f"scale_factor_error_ppm = {_toml_val((s - 1.0) * 1e6)}",
                      f"misalignment_deg = {_toml_val(ang / DEG)}"]
            for attr, key, fac in ((f"{sens}_bias_std", f"bias_std_{unit}", 1.0),
                                   (f"{sens}_scale_std", "scale_factor_std", 1.0),
                                   (f"{sens}_misalignment_std", "misalignment_std_deg", 1.0 / DEG)):
                v = getattr(self, attr)
                if v is not None:
                    lines.append(f"{key} = {_toml_val(np.asarray(v) * fac)}")
        if self.residuals is not None:
            lines += ["", "[residuals]", f"values_mps2 = {_toml_val(np.asarray(self.residuals))}",
                      f"rms_mps2 = {_toml_val(float(np.sqrt(np.mean(np.square(self.residuals)))))}"]
        return "\n".join(lines) + "\n"

    def write(self, path) -> Path:
        """Write :meth:`to_toml` to ``path`` (atomically: the old file or the new one, never a
        truncated one)."""
        from ..io._common import atomic_open

        path = Path(path)
        text = self.to_toml()
        with atomic_open(path) as f:
            f.write(text)
        return path


def _toml_str(s) -> str:
    return '"' + str(s).replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _toml_val(v) -> str:
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_val(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)) + "]"
    raise TypeError(f"cannot write {type(v)} to TOML")


def load_calibration(path) -> Calibration:
    """Read a calibration TOML file written by :meth:`Calibration.write`.

    Raises
    ------
    InputError
        When the file is missing, not TOML, or lacks the bias / matrix keys.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("calibration file not found", str(path)) from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"not valid TOML: {e}", str(path)) from None
    if doc.get("meta", {}).get("format") != "terranav-imu-calibration":
        raise InputError("not a terranav IMU calibration file (meta.format missing)", str(path), field="meta.format")
    kw = {"method": doc["meta"].get("method", ""), "gravity": doc["meta"].get("gravity_mps2")}
    for sens, unit in (("accel", "mps2"), ("gyro", "radps")):
        sec = doc.get(sens)
        if sec is None:
            raise InputError(f"section [{sens}] missing", str(path), field=sens)
        try:
            kw[f"{sens}_bias"] = np.array(sec[f"bias_{unit}"], dtype=float)
            kw[f"{sens}_matrix"] = np.array(sec["matrix"], dtype=float)
        except KeyError as e:
            raise InputError(f"key {e.args[0]} missing", str(path), field=f"{sens}.{e.args[0]}") from None
        except (TypeError, ValueError) as e:
            raise InputError(f"bad number: {e}", str(path), field=sens) from None
        if f"bias_std_{unit}" in sec:
            kw[f"{sens}_bias_std"] = np.array(sec[f"bias_std_{unit}"], dtype=float)
        if "scale_factor_std" in sec:
            kw[f"{sens}_scale_std"] = np.array(sec["scale_factor_std"], dtype=float)
        if "misalignment_std_deg" in sec:
            kw[f"{sens}_misalignment_std"] = np.array(sec["misalignment_std_deg"], dtype=float) * DEG
    if "residuals" in doc:
        kw["residuals"] = np.array(doc["residuals"].get("values_mps2", []), dtype=float)
    kw["info"] = {k: v for k, v in doc["meta"].items() if k not in ("format", "version", "method", "gravity_mps2")}
    try:
        return Calibration(**kw)
    except InputError as e:
        raise InputError(e.message, str(path), field=e.field) from None


def apply_calibration(imu: ImuData, cal) -> ImuData:
    """Compensate raw IMU data with a calibration (eq. 1), before mechanization.

    Parameters
    ----------
    imu : ImuData
        Raw data, ``kind`` ``"rate"`` (m/s^2, rad/s) or ``"increment"`` (the bias is then
        scaled by each sample's interval ``t[k] - t[k-1]``; the first by the median interval).
    cal : Calibration or path-like
        The calibration, or a TOML file for :func:`load_calibration`.

    Returns
    -------
    ImuData
        Compensated copy (``source`` gets the suffix ``" (calibrated)"``).
    """
    if not isinstance(cal, Calibration):
        cal = load_calibration(cal)
    if imu.kind == "rate":
        g = (imu.gyro - cal.gyro_bias) @ cal.gyro_matrix.T
        a = (imu.accel - cal.accel_bias) @ cal.accel_matrix.T
    else:
        dt = np.diff(imu.t, prepend=imu.t[0] - imu.dt_median)[:, None]
        g = (imu.gyro - cal.gyro_bias * dt) @ cal.gyro_matrix.T
        a = (imu.accel - cal.accel_bias * dt) @ cal.accel_matrix.T
    return ImuData(imu.t.copy(), g, a, imu.kind, imu.source + " (calibrated)", imu.time_base)


# ----------------------------------------------------------------------------------------
# six-position method
# ----------------------------------------------------------------------------------------
def _classify_orientation(mean, g):
    """(axis, sign, off_axis_ratio) of a static specific-force mean: the axis pointing up."""
    k = int(np.argmax(np.abs(mean)))
    sign = 1 if mean[k] > 0 else -1
    off = float(np.linalg.norm(np.delete(mean, k)) / g)
    return k, sign, off


def _static_gyro_bias(gyro_means, gyro_se, up_dirs, lat):
    """Gyro bias from static means; the vertical Earth rate is removed when ``lat`` is known,
    the unknown heading-dependent part enters the uncertainty (omega_ie/sqrt(3) per axis,
    or omega_ie cos(lat)/sqrt(3))."""
    gm = np.asarray(gyro_means)
    if lat is not None:
        gm = gm - earth.OMEGA_IE * math.sin(lat) * np.asarray(up_dirs)
        earth_unc = earth.OMEGA_IE * math.cos(lat) / math.sqrt(3.0)
    else:
        earth_unc = earth.OMEGA_IE / math.sqrt(3.0)
    b = gm.mean(axis=0)
    se = np.sqrt(np.sum(np.square(gyro_se), axis=0)) / len(gm)
    return b, np.sqrt(se**2 + earth_unc**2)


def six_position(recordings: Sequence, *, gravity=None, lat=None, h=0.0, off_axis_max_g: float = 0.1) -> Calibration:
    """Six-position accelerometer calibration (bias and scale per axis) from static recordings.

    Parameters
    ----------
    recordings : sequence of ImuData or (N, 3) arrays
        Static recordings with each accelerometer axis pointing up and down once (any order;
        the orientation is recognised from the sign of the dominant axis). Several recordings
        of the same orientation are pooled.
    gravity : float, optional
        Local gravity [m/s^2]; otherwise from ``lat`` [rad] and ``h`` [m].
    off_axis_max_g : float
        A position whose off-axis components exceed this (in g) is not axis-aligned within
        about 6 deg: a warning says that the six-position method then has a cosine error.

    Returns
    -------
    Calibration
        ``accel_matrix = diag(1/s)``; gyro bias from the static gyro means when the recordings
        are ImuData (Earth rate treated as in :func:`multi_position`).

    Raises
    ------
    InputError
        Fewer than six distinct orientations, a non-static recording, bad units.
    """
    g = local_gravity(gravity, lat, h)
    groups: dict[tuple[int, int], list] = {}
    gyro_groups: dict[tuple[int, int], list] = {}
    for rec in recordings:
        a, gy, src = _as_arrays(rec)
        _check_static_segment(a, src, g)
        m = a.mean(axis=0)
        k, sign, off = _classify_orientation(m, g)
        if off > off_axis_max_g:
            warnings.warn(f"{src}: off-axis specific force {off:.3f} g: the position is not aligned with "
                          f"axis {AXES[k]} (six-position assumes a level surface; the scale factor has a "
                          "cosine error -- use multi-position)", CalibrationWarning, stacklevel=2)
        groups.setdefault((k, sign), []).append(a)
        if gy is not None:
            gyro_groups.setdefault((k, sign), []).append(gy)
    return _six_from_groups(groups, gyro_groups, g, lat, {})


def _six_from_groups(groups, gyro_groups, g, lat, info):
    missing = [f"{'+' if s > 0 else '-'}{AXES[k]} up" for k in range(3) for s in (1, -1) if (k, s) not in groups]
    if missing:
        found = [f"{'+' if s > 0 else '-'}{AXES[k]}" for (k, s) in sorted(groups)]
        raise InputError(f"six-position calibration needs each axis up and down; missing: {', '.join(missing)}"
                         f" (found: {', '.join(found) or 'none'})", field="accel")
    bias = np.zeros(3)
    scale = np.zeros(3)
    bias_std = np.zeros(3)
    scale_std = np.zeros(3)
    resid = []
    for k in range(3):
        up, se_up = mean_and_se(np.vstack(groups[(k, 1)]))
        dn, se_dn = mean_and_se(np.vstack(groups[(k, -1)]))
        bias[k] = 0.5 * (up[k] + dn[k])
        scale[k] = (up[k] - dn[k]) / (2.0 * g)
        bias_std[k] = 0.5 * math.hypot(se_up[k], se_dn[k])
        scale_std[k] = math.hypot(se_up[k], se_dn[k]) / (2.0 * g)
        resid += [up[k] - (bias[k] + scale[k] * g), dn[k] - (bias[k] - scale[k] * g)]
    cal = Calibration(accel_bias=bias, accel_matrix=np.diag(1.0 / scale), method="six-position", gravity=g,
                      accel_bias_std=bias_std, accel_scale_std=scale_std, info=dict(info))
    if gyro_groups:
        gmeans, gses, ups = [], [], []
        for key, lst in gyro_groups.items():
            gm, gs = mean_and_se(np.vstack(lst))
            up = np.zeros(3)
            up[key[0]] = key[1]
            gmeans.append(gm)
            gses.append(gs)
            ups.append(up)
        cal.gyro_bias, cal.gyro_bias_std = _static_gyro_bias(gmeans, gses, ups, lat)
        cal.info["gyro_note"] = ("gyro bias from the static means (Earth rate: vertical part removed if the "
                                 "latitude is known; the heading-dependent part is in gyro bias_std)")
    return cal


def six_position_from_recording(imu: ImuData, *, gravity=None, lat=None, h=0.0, window_s: float = 1.0,
                                min_duration_s: float = 5.0, off_axis_max_g: float = 0.1,
                                **detector_kw) -> Calibration:
    """Six-position calibration from one continuous recording: the static intervals are found
    with :func:`detect_static_intervals` and grouped by the axis that points up.

    Other parameters as in :func:`six_position`; ``detector_kw`` go to the detector.
    """
    a, gy, src = _as_arrays(imu)
    g = local_gravity(gravity, lat, h)
    detector_kw = {**_CAL_DETECTOR, **detector_kw}
    iv = detect_static_intervals(imu.t, a, gy, window_s=window_s, min_duration_s=min_duration_s, **detector_kw)
    if len(iv) == 0:
        raise InputError(f"no static interval of at least {min_duration_s} s found", src, field="accel")
    groups, ggroups = {}, {}
    skipped = []
    for i0, i1 in iv:
        m = a[i0:i1].mean(axis=0)
        k, sign, off = _classify_orientation(m, g)
        if abs(np.linalg.norm(m) - g) > 0.2 * g:
            skipped.append(f"{imu.t[i0]:.1f}-{imu.t[i1 - 1]:.1f} s (|f| = {np.linalg.norm(m):.2f})")
            continue
        if off > off_axis_max_g:
            warnings.warn(f"{src}: interval {imu.t[i0]:.1f}-{imu.t[i1 - 1]:.1f} s has off-axis specific force "
                          f"{off:.3f} g (not axis-aligned; six-position assumes a level surface)",
                          CalibrationWarning, stacklevel=2)
        groups.setdefault((k, sign), []).append(a[i0:i1])
        if gy is not None:
            ggroups.setdefault((k, sign), []).append(gy[i0:i1])
    if skipped:
        warnings.warn(f"{src}: static intervals with |f| far from g ignored: {'; '.join(skipped)}",
                      CalibrationWarning, stacklevel=2)
    try:
        return _six_from_groups(groups, ggroups, g, lat,
                                {"source": src, "static_intervals_s": [[float(imu.t[i0]), float(imu.t[i1 - 1])]
                                                                       for i0, i1 in iv]})
    except InputError as e:
        raise InputError(e.message + f" in {len(iv)} static intervals", src, field=e.field) from None


# ----------------------------------------------------------------------------------------
# multi-position method
# ----------------------------------------------------------------------------------------
def _unpack(p):
    M = np.zeros((3, 3))
    for v, (i, j) in zip(p[:6], LT_INDEX):
        M[i, j] = v
    return M, p[6:9]


def _mp_residuals(p, V, sig, g):
    M, B = _unpack(p)
    A = (V - B) @ M.T
    return (np.linalg.norm(A, axis=1) - g) / sig


def _mp_jacobian(p, V, sig, g):
    M, B = _unpack(p)
    D = V - B
    A = D @ M.T
    nA = np.linalg.norm(A, axis=1)
    u = A / nA[:, None]
    J = np.empty((len(V), 9))
    for c, (i, j) in enumerate(LT_INDEX):
        J[:, c] = u[:, i] * D[:, j]
    J[:, 6:9] = -(u @ M)
    return J / sig[:, None]


def multi_position_from_means(means, se=None, *, gravity=None, lat=None, h=0.0, gyro_means=None,
                              gyro_se=None, cond_max: float = 1e3, info: dict | None = None) -> Calibration:
    """Multi-position accelerometer calibration from the mean specific force of K >= 9 static
    orientations (orientations need not be known).

    Solves ``min sum_i ((|M (V_i - B)| - g) / sigma_i)^2`` with ``M`` lower triangular (see the
    module docstring for why this parameterisation is identifiable).

    Parameters
    ----------
    means : (K, 3) array_like
        Static specific-force means ``V_i`` [m/s^2].
    se : (K, 3) array_like, optional
        Their standard errors; ``sigma_i`` is the error of ``|V_i|``. Default: equal weights
        (then the uncertainty rests on the residual variance alone).
    gravity, lat, h
        Local gravity, or the site latitude [rad] and height [m] for :func:`terranav.core.earth.gravity`.
    gyro_means, gyro_se : (K, 3) array_like, optional
        Static gyro means: the gyro bias is their average after removing the vertical Earth
        rate ``omega_ie sin(lat) * up_i`` (``up_i`` = direction of the calibrated specific force).
    cond_max : float
        Condition-number limit of the parameter-scaled Jacobian above which a
        :class:`CalibrationWarning` names the poorly observable parameters.

    Returns
    -------
    Calibration
        With bias, scale and misalignment uncertainties (delta method), the residuals
        ``|A_i| - g`` and ``info`` keys ``condition_number``, ``chi2``, ``dof``,
        ``residual_rms_mps2``, ``n_positions``.

    Raises
    ------
    InputError
        Fewer than 9 orientations, non-finite values, or means far from g.
    """
    g = local_gravity(gravity, lat, h)
    V = np.asarray(means, dtype=float)
    if V.ndim != 2 or V.shape[1] != 3:
        raise InputError(f"means must be (K, 3), got {V.shape}", field="accel")
    if not np.all(np.isfinite(V)):
        raise InputError("non-finite static mean", field="accel")
    n = len(V)
    if n < 9:
        raise InputError(f"multi-position calibration needs at least 9 static orientations (9 unknowns), "
                         f"got {n}", field="accel")
    nv = np.linalg.norm(V, axis=1)
    bad = np.flatnonzero(np.abs(nv - g) > 0.25 * g)
    if len(bad):
        raise InputError(f"static means {bad.tolist()} have |f| = {np.round(nv[bad], 3).tolist()} m/s^2, far from "
                         f"g = {g:.4f}: not static, or not in m/s^2", field="accel")
    if se is None:
        sig = np.ones(n)
        weighted = False
    else:
        se = np.asarray(se, dtype=float)
        u = V / nv[:, None]
        sig = np.sqrt(np.sum((u * se) ** 2, axis=1))
        sig = np.maximum(sig, 1e-9 * g)
        weighted = True
    # start: identity scaled to the mean norm, zero bias
    p0 = np.zeros(9)
    s0 = g / float(np.mean(nv))
    p0[[0, 2, 5]] = s0
    res = least_squares(_mp_residuals, p0, jac=_mp_jacobian, args=(V, sig, g), method="lm",
                        xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    p = res.x
    J = _mp_jacobian(p, V, sig, g)
    r = _mp_residuals(p, V, sig, g)
    dof = n - 9
    chi2 = float(r @ r)
    # observability: Jacobian with parameters scaled so that a unit step is a relative change of
    # about 1 in the measured norm for M entries and biases alike (biases in units of g)
    Js = J * np.r_[np.ones(6), np.full(3, g)]
    U, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if not cond < cond_max:
        weak = Vt[sv < sv[0] / cond_max] if np.isfinite(cond) else Vt[-1:]
        share = np.sqrt(np.sum(weak**2, axis=0))          # weight of each parameter in the weak subspace
        idx = [int(i) for i in np.flatnonzero(share > 0.3)] or [int(np.argmax(share))]
        warnings.warn(f"multi-position: the {n} orientations leave parameters unobservable "
                      f"(condition number {cond:.3g} > {cond_max:g}); poorly determined: "
                      f"{', '.join(PARAM_NAMES[i] for i in idx)}. Add orientations with every axis "
                      "up, down and tilted.", CalibrationWarning, stacklevel=2)
    JtJ_inv = np.linalg.pinv(J.T @ J, rcond=1e-15)
    factor = 1.0
    if dof > 0:
        s2 = chi2 / dof
        factor = max(1.0, s2) if weighted else s2
        if weighted and s2 > 100.0:
            warnings.warn(f"multi-position: residuals are {math.sqrt(s2):.3g} times the noise of the static "
                          "means: positions not static, temperature drift, or a nonlinear sensor",
                          CalibrationWarning, stacklevel=2)
    elif not weighted:
        warnings.warn("multi-position: exactly 9 positions and no noise given: no uncertainty can be "
                      "estimated", CalibrationWarning, stacklevel=2)
        factor = math.nan
    cov = JtJ_inv * factor
    M, B = _unpack(p)

    def derived(pp):
        Mi, _ = _unpack(pp)
        s, ang = _scale_and_angles(np.linalg.inv(Mi))
        return np.r_[s, ang[1, 0], ang[2, 0], ang[2, 1]]

    Jd = np.zeros((6, 9))
    for c in range(6):
        dp = np.zeros(9)
        dp[c] = 1e-7
        Jd[:, c] = (derived(p + dp) - derived(p - dp)) / 2e-7
    cov_d = Jd @ cov @ Jd.T
    sd = np.sqrt(np.maximum(np.diag(cov_d), 0.0))
    mis_std = np.zeros((3, 3))
    mis_std[1, 0], mis_std[2, 0], mis_std[2, 1] = sd[3:6]
    resid = np.linalg.norm((V - B) @ M.T, axis=1) - g
    inf = {"n_positions": n, "condition_number": cond, "chi2": chi2, "dof": dof,
           "residual_rms_mps2": float(np.sqrt(np.mean(resid**2))),
           "parameterisation": "M lower triangular: body x = accel x, body y in the accel x-y plane"}
    if info:
        inf.update(info)
    cal = Calibration(accel_bias=B, accel_matrix=M, method="multi-position", gravity=g,
                      accel_bias_std=np.sqrt(np.maximum(np.diag(cov)[6:9], 0.0)),
                      accel_scale_std=sd[:3], accel_misalignment_std=mis_std, residuals=resid, info=inf)
    if gyro_means is not None:
        A = (V - B) @ M.T
        up = A / np.linalg.norm(A, axis=1)[:, None]
        gse = np.zeros_like(np.asarray(gyro_means)) if gyro_se is None else gyro_se
        cal.gyro_bias, cal.gyro_bias_std = _static_gyro_bias(gyro_means, gse, up, lat)
        cal.info["gyro_note"] = ("gyro bias from the static means (vertical Earth rate removed if the latitude "
                                 "is known; the heading-dependent part is in gyro bias_std); gyro scale needs a "
                                 "rate table")
    return cal


def multi_position(data, *, gravity=None, lat=None, h=0.0, window_s: float = 1.0, min_duration_s: float = 3.0,
                   cond_max: float = 1e3, **detector_kw) -> Calibration:
    """Multi-position calibration from a continuous recording (static intervals detected) or
    from a sequence of static recordings.

    Parameters
    ----------
    data : ImuData or sequence of ImuData / (N, 3) accel arrays
        One continuous recording, or one static recording per orientation.
    window_s, min_duration_s, detector_kw
        Static detection (continuous recording only), see :func:`detect_static_intervals`.
    gravity, lat, h, cond_max
        See :func:`multi_position_from_means`.

    Returns
    -------
    Calibration
        ``info["static_intervals_s"]`` lists the intervals used (continuous input).
    """
    info = {}
    means, ses, gmeans, gses = [], [], [], []
    if isinstance(data, ImuData):
        a, gy, src = _as_arrays(data)
        detector_kw = {**_CAL_DETECTOR, **detector_kw}
        iv = detect_static_intervals(data.t, a, gy, window_s=window_s, min_duration_s=min_duration_s,
                                     **detector_kw)
        if len(iv) < 9:
            raise InputError(f"found {len(iv)} static intervals of at least {min_duration_s} s, multi-position "
                             "calibration needs at least 9", src, field="accel")
        segs = [(a[i0:i1], None if gy is None else gy[i0:i1]) for i0, i1 in iv]
        info["source"] = src
        info["static_intervals_s"] = [[float(data.t[i0]), float(data.t[i1 - 1])] for i0, i1 in iv]
    else:
        segs = []
        for rec in data:
            a, gy, src = _as_arrays(rec)
            _check_static_segment(a, src)
            segs.append((a, gy))
    for a, gy in segs:
        m, s = mean_and_se(a)
        means.append(m)
        ses.append(s)
        if gy is not None:
            gm, gs = mean_and_se(gy)
            gmeans.append(gm)
            gses.append(gs)
    have_gyro = len(gmeans) == len(means) and len(means) > 0
    return multi_position_from_means(np.array(means), np.array(ses), gravity=gravity, lat=lat, h=h,
                                     gyro_means=np.array(gmeans) if have_gyro else None,
                                     gyro_se=np.array(gses) if have_gyro else None, cond_max=cond_max, info=info)


# ----------------------------------------------------------------------------------------
# rate table
# ----------------------------------------------------------------------------------------
def rate_table(ccw: Sequence, cw: Sequence, rate: float, *, lat=None, up_sign=(1, 1, 1),
               base: Calibration | None = None) -> Calibration:
    """Gyro bias, scale factor and cross-coupling from a rate table.

    For each sensor axis ``k`` the axis is mounted vertical (``up_sign[k] = +1`` pointing up,
    ``-1`` down) and the table turns at a constant ``rate`` counter-clockwise seen from above
    (``ccw[k]``) and clockwise (``cw[k]``); record whole turns so that the horizontal Earth rate
    averages out. The true rate about the axis is then ``up_sign[k] (+-rate + omega_ie sin lat)``,
    so ::

        K[:, k] = (mean(ccw_k) - mean(cw_k)) / (2 rate up_sign[k])
        b      = mean_k[(mean(ccw_k) + mean(cw_k))/2 - K[:, k] up_sign[k] omega_ie sin(lat)]

    Parameters
    ----------
    ccw, cw : sequence of three ImuData or (N, 3) gyro arrays
        Recordings per axis x, y, z.
    rate : float
        Table rate magnitude [rad/s] (> 0).
    lat : float, optional
        Latitude [rad]; without it the vertical Earth rate (up to 15 deg/h) is not removed and
        enters the bias uncertainty.
    up_sign : three of +-1
    base : Calibration, optional
        An accelerometer calibration to which the gyro part is added (``method`` combined).

    Returns
    -------
    Calibration
        ``gyro_matrix = inv(K)``, ``gyro_bias``, their uncertainties. The matrix refers to the
        axes of the rate-table fixture.
    """
    if not (rate > 0 and math.isfinite(rate)):
        raise InputError(f"table rate must be a positive number of rad/s, got {rate}", field="rate")
    if len(ccw) != 3 or len(cw) != 3:
        raise InputError("rate table needs three counter-clockwise and three clockwise recordings (x, y, z)")
    K = np.zeros((3, 3))
    K_se = np.zeros((3, 3))
    sums, sum_se = [], []
    for k in range(3):
        recs = []
        for rec in (ccw[k], cw[k]):
            if isinstance(rec, ImuData):
                recs.append((rec.gyro, rec.source))
            else:
                arr, _, src = _as_arrays(rec, "gyro")
                recs.append((arr, src))
        (gp, sp), (gn, sn) = recs
        mp, sep = mean_and_se(gp)
        mn, sen = mean_and_se(gn)
        d = 0.5 * (mp - mn)
        kk = int(np.argmax(np.abs(d)))
        if kk != k or abs(d[k]) < 0.5 * rate:
            raise InputError(f"rate-table recordings for axis {AXES[k]} show a rate difference of "
                             f"{np.round(d, 4).tolist()} rad/s: the rotation is not about {AXES[k]} "
                             f"at {rate} rad/s", f"{sp} / {sn}", field="gyro")
        for src, gdat, m in ((sp, gp, mp), (sn, gn, mn)):
            spread = float(np.std(gdat[:, k]))
            if spread > 0.05 * rate + 0.05:
                raise InputError(f"gyro {AXES[k]} varies by {spread:.3g} rad/s (std): the table rate is not "
                                 "constant", src, field="gyro")
        K[:, k] = d / (rate * up_sign[k])
        K_se[:, k] = 0.5 * np.hypot(sep, sen) / rate
        c = 0.5 * (mp + mn)
        if lat is not None:
            c = c - K[:, k] * up_sign[k] * earth.OMEGA_IE * math.sin(lat)
        sums.append(c)
        sum_se.append(0.5 * np.hypot(sep, sen))
    b = np.mean(sums, axis=0)
    b_se = np.sqrt(np.sum(np.square(sum_se), axis=0)) / 3.0
    if lat is None:
        b_se = np.sqrt(b_se**2 + earth.OMEGA_IE**2)
    s, _ = _scale_and_angles(K)
    cal = base if base is not None else Calibration(method="")
    cal.gyro_matrix = np.linalg.inv(K)
    cal.gyro_bias = b
    cal.gyro_bias_std = b_se
    cal.gyro_scale_std = np.sqrt(np.sum((K_se * K / s[:, None]) ** 2, axis=1))
    cal.method = (cal.method + "+rate-table") if cal.method else "rate-table"
    cal.info["gyro_rate_table_rate_radps"] = float(rate)
    return cal
