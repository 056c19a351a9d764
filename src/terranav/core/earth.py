"""WGS-84 Earth model: radii of curvature, normal gravity, Earth and transport rates,
and conversions between geodetic (LLA), ECEF and local NED/ENU coordinates.

Conventions
-----------
* Angles in radians, lengths in metres, time in seconds (SI everywhere inside).
* Geodetic position ``lla = [lat, lon, h]`` (rad, rad, m, ellipsoidal height).
* The navigation frame n is local North-East-Down.
* ``C_en`` maps ECEF vectors into n: ``v_n = C_en @ v_e``.

Scalar kernels (``*_s``) are numba-compiled and used by the mechanization; the
vectorised functions accept arrays of shape (N,) or (N, 3) and are plain numpy.

References
----------
.. [1] NIMA TR8350.2, *Department of Defense World Geodetic System 1984*, 3rd ed., 2000.
.. [2] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
       Navigation Systems*, 2nd ed., Artech House, 2013, ch. 2.
.. [3] W. Torge, J. Mueller, *Geodesy*, 4th ed., 2012, eqs. 4.78a, 4.79 (GRS80 series).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# --- WGS-84 defining and derived constants [1] -----------------------------------
A = 6378137.0                      #: semi-major axis [m]
F = 1.0 / 298.257223563            #: flattening
B = A * (1.0 - F)                  #: semi-minor axis [m] (6356752.3142)
E2 = F * (2.0 - F)                 #: first eccentricity squared
OMEGA_IE = 7.292115e-5             #: Earth rotation rate [rad/s] (SEED-SPEC value)
GM = 3.986004418e14                #: geocentric gravitational constant [m^3/s^2]
GAMMA_E = 9.7803253359             #: normal gravity at the equator [m/s^2]
GAMMA_P = 9.8321849378             #: normal gravity at the poles [m/s^2]
K_SOMIGLIANA = (B * GAMMA_P) / (A * GAMMA_E) - 1.0
M_GRAV = OMEGA_IE**2 * A**2 * B / GM

#: gravity model identifiers (numba kernels take the integer)
GRAVITY_SOMIGLIANA = 0
GRAVITY_GRS80_SERIES = 1
GRAVITY_MODELS = {"somigliana": GRAVITY_SOMIGLIANA, "grs80_series": GRAVITY_GRS80_SERIES}


# --- scalar numba kernels ---------------------------------------------------------
@njit(cache=True)
def radii_s(lat):
    """Meridian (R_M) and transverse (R_N) radii of curvature at latitude ``lat`` [rad]."""
    s = np.sin(lat)
    w = 1.0 - E2 * s * s
    sw = np.sqrt(w)
    r_n = A / sw
    r_m = A * (1.0 - E2) / (w * sw)
    return r_m, r_n


@njit(cache=True)
def gravity_s(lat, h, model):
    """Normal gravity magnitude [m/s^2] at geodetic latitude ``lat`` and height ``h``.

    ``model`` 0: Somigliana closed form with the WGS-84 free-air height correction [1]
    (eq. 4-1 and 4-3); ``model`` 1: the GRS80 series with its height terms [3] (the
    model of the C++ reference tool used in ``shared/bench``).
    Includes the centrifugal effect (gravity, not gravitation).
    """
    s2 = np.sin(lat) ** 2
    if model == 1:
        s4 = s2 * s2
        g0 = 9.7803267715 * (1.0 + 0.0052790414 * s2 + 0.0000232718 * s4
                             + 0.0000001262 * s2 * s4 + 0.0000000007 * s4 * s4)
        return g0 - (3.0877e-6 - 4.3e-9 * s2) * h + 0.72e-12 * h * h
    g0 = GAMMA_E * (1.0 + K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + M_GRAV - 2.0 * F * s2) * h + 3.0 * h * h / (A * A))


@njit(cache=True)
def omega_ie_n_s(lat, out):
    """Earth rate in NED, ``[w cos(lat), 0, -w sin(lat)]``, written into ``out``."""
    out[0] = OMEGA_IE * np.cos(lat)
    out[1] = 0.0
    out[2] = -OMEGA_IE * np.sin(lat)


@njit(cache=True)
def omega_en_n_s(lat, h, v_n, out):
    """Transport rate in NED, ``[vE/(RN+h), -vN/(RM+h), -vE tan(lat)/(RN+h)]``."""
    r_m, r_n = radii_s(lat)
    out[0] = v_n[1] / (r_n + h)
    out[1] = -v_n[0] / (r_m + h)
    out[2] = -v_n[1] * np.tan(lat) / (r_n + h)


# --- vectorised helpers -------------------------------------------------------------
def radii(lat):
    """Meridian and transverse radii of curvature, arrays like ``lat``.

    Returns
    -------
    r_m, r_n : ndarray
        R_M = a(1-e^2)/(1-e^2 sin^2 lat)^(3/2), R_N = a/(1-e^2 sin^2 lat)^(1/2).
    """
    lat = np.asarray(lat, dtype=float)
    w = 1.0 - E2 * np.sin(lat) ** 2
    return A * (1.0 - E2) / w**1.5, A / np.sqrt(w)


def gravity(lat, h, model: str = "somigliana"):
    """Normal gravity magnitude [m/s^2] (positive, along n-frame down)."""
    code = GRAVITY_MODELS[model]
    lat = np.asarray(lat, dtype=float)
    h = np.asarray(h, dtype=float)
    lat_b, h_b = np.broadcast_arrays(lat, h)
    out = np.empty(lat_b.shape)
    flat_out = out.reshape(-1)
    for i, (la, hh) in enumerate(zip(lat_b.reshape(-1), h_b.reshape(-1))):
        flat_out[i] = gravity_s(la, hh, code)
    return out if out.ndim else float(out)


def omega_ie_n(lat):
    """Earth rotation rate expressed in NED, shape (..., 3)."""
    lat = np.asarray(lat, dtype=float)
    return np.stack([OMEGA_IE * np.cos(lat), np.zeros_like(lat), -OMEGA_IE * np.sin(lat)], axis=-1)


def omega_en_n(lat, h, v_n):
    """Transport rate expressed in NED, shape (..., 3)."""
    lat = np.asarray(lat, dtype=float)
    h = np.asarray(h, dtype=float)
    v_n = np.asarray(v_n, dtype=float)
    r_m, r_n = radii(lat)
    return np.stack([v_n[..., 1] / (r_n + h),
                     -v_n[..., 0] / (r_m + h),
                     -v_n[..., 1] * np.tan(lat) / (r_n + h)], axis=-1)


def lla_to_ecef(lla):
    """Geodetic [lat, lon, h] (rad, rad, m) to ECEF [x, y, z] (m); shape (..., 3)."""
    lla = np.asarray(lla, dtype=float)
    lat, lon, h = lla[..., 0], lla[..., 1], lla[..., 2]
    _, r_n = radii(lat)
    cl = np.cos(lat)
    return np.stack([(r_n + h) * cl * np.cos(lon),
                     (r_n + h) * cl * np.sin(lon),
                     (r_n * (1.0 - E2) + h) * np.sin(lat)], axis=-1)


def ecef_to_lla(r_e):
    """ECEF (m) to geodetic [lat, lon, h]; closed-form start + Newton iterations.

    Accurate to well below 1e-9 m for terrestrial heights (Bowring start, then three
    fixed-point iterations on latitude).
    """
    r_e = np.asarray(r_e, dtype=float)
    x, y, z = r_e[..., 0], r_e[..., 1], r_e[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    ep2 = (A**2 - B**2) / B**2
    theta = np.arctan2(z * A, p * B)
    lat = np.arctan2(z + ep2 * B * np.sin(theta) ** 3, p - E2 * A * np.cos(theta) ** 3)
    for _ in range(3):
        _, r_n = radii(lat)
        h = np.where(np.abs(np.cos(lat)) > 1e-10, p / np.cos(lat) - r_n, np.abs(z) - B)
        lat = np.arctan2(z, p * (1.0 - E2 * r_n / (r_n + h)))
    _, r_n = radii(lat)
    cl = np.cos(lat)
    sl = np.sin(lat)
    # height formula well conditioned at every latitude
    h = p * cl + z * sl - A * np.sqrt(1.0 - E2 * sl * sl)
    return np.stack([lat, lon, h], axis=-1)


def C_en(lat, lon):
    """Rotation matrix ECEF -> NED at (lat, lon); shape (..., 3, 3)."""
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    sl, cl = np.sin(lat), np.cos(lat)
    so, co = np.sin(lon), np.cos(lon)
    m = np.empty(lat.shape + (3, 3))
    m[..., 0, 0] = -sl * co
    m[..., 0, 1] = -sl * so
    m[..., 0, 2] = cl
    m[..., 1, 0] = -so
    m[..., 1, 1] = co
    m[..., 1, 2] = 0.0
    m[..., 2, 0] = -cl * co
    m[..., 2, 1] = -cl * so
    m[..., 2, 2] = -sl
    return m


def lla_to_ned(lla, lla0):
    """Geodetic positions to NED coordinates (m) about the origin ``lla0`` (exact, via ECEF)."""
    lla0 = np.asarray(lla0, dtype=float)
    d_e = lla_to_ecef(lla) - lla_to_ecef(lla0)
    return d_e @ C_en(lla0[0], lla0[1]).T


def ned_to_lla(r_n, lla0):
    """NED coordinates (m) about ``lla0`` back to geodetic (exact, via ECEF)."""
    lla0 = np.asarray(lla0, dtype=float)
    r_e = np.asarray(r_n, dtype=float) @ C_en(lla0[0], lla0[1]) + lla_to_ecef(lla0)
    return ecef_to_lla(r_e)


def ned_to_enu(x_ned):
    """Swap a NED vector (..., 3) to ENU (and back: the map is its own inverse)."""
    x_ned = np.asarray(x_ned, dtype=float)
    return np.stack([x_ned[..., 1], x_ned[..., 0], -x_ned[..., 2]], axis=-1)


enu_to_ned = ned_to_enu


def lla_to_local_ne(lla, lla0):
    """Local tangent-plane (north, east, down) metres from ``lla0`` using the radii of
    curvature at ``lla0`` -- the METRICS.md definition of horizontal error, not the
    exact ECEF rotation: the two agree to < 2 mm within 100 m, but differ by the Earth's
    curvature further out (about 0.7 m over 3 km), so use it for error vectors between
    nearby points, and :func:`lla_to_ned` for exact coordinates."""
    lla = np.asarray(lla, dtype=float)
    lla0 = np.asarray(lla0, dtype=float)
    r_m, r_n = radii(lla0[0])
    dn = (lla[..., 0] - lla0[0]) * (r_m + lla0[2])
    de = (lla[..., 1] - lla0[1]) * (r_n + lla0[2]) * np.cos(lla0[0])
    dd = -(lla[..., 2] - lla0[2])
    return np.stack([dn, de, dd], axis=-1)


def local_ne_to_lla(ned, lla0):
    """Inverse of :func:`lla_to_local_ne`."""
    ned = np.asarray(ned, dtype=float)
    lla0 = np.asarray(lla0, dtype=float)
    r_m, r_n = radii(lla0[0])
    return np.stack([lla0[0] + ned[..., 0] / (r_m + lla0[2]),
                     lla0[1] + ned[..., 1] / ((r_n + lla0[2]) * np.cos(lla0[0])),
                     lla0[2] - ned[..., 2]], axis=-1)


def D_inv(lat, h):
    """Diagonal of D^-1 = d(lla)/d(ned): [1/(RM+h), 1/((RN+h) cos lat), -1] (SEED-SPEC 2.18)."""
    r_m, r_n = radii(lat)
    return np.array([1.0 / (r_m + h), 1.0 / ((r_n + h) * np.cos(lat)), -1.0])
