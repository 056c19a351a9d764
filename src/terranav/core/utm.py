"""Universal Transverse Mercator (UTM) coordinates on the WGS-84 ellipsoid.

Robot and survey logs often give positions as UTM easting/northing (ROS
``utm_odometry_node``, planetary-rover ground truth, survey rovers). terranav navigates in
geodetic coordinates, so :mod:`terranav.io.table` converts such columns with
:func:`utm_to_geodetic`.

The projection is the ellipsoidal Transverse Mercator in Krueger's series form, with
the coefficients to sixth order in the third flattening ``n = f / (2 - f)`` [1]_:

* forward: conformal latitude ``tau' = sinh(asinh(tan phi) - e atanh(e sin phi))``, then
  ``xi' = atan2(tau', cos lam)``, ``eta' = asinh(sin lam / sqrt(tau'^2 + cos^2 lam))`` and
  ``xi = xi' + sum_j alpha_j sin(2 j xi') cosh(2 j eta')``,
  ``eta = eta' + sum_j alpha_j cos(2 j xi') sinh(2 j eta')``;
  ``E = 500 km + k0 A eta``, ``N = k0 A xi`` (+ 10 000 km south of the equator), with
  ``k0 = 0.9996`` and the rectifying radius
  ``A = a / (1 + n) (1 + n^2/4 + n^4/64 + n^6/256)``;
* meridian convergence (grid north relative to true north):
  ``gamma = atan(tau' tan lam / sqrt(1 + tau'^2)) + atan2(q', p')`` with
  ``p' = 1 + sum_j 2 j alpha_j cos(2 j xi') cosh(2 j eta')`` and
  ``q' = sum_j 2 j alpha_j sin(2 j xi') sinh(2 j eta')`` (Karney's eqs. 10-13); the
  spherical ``atan(tan lam sin phi)`` differs from it by about ``e^2`` relative;
* inverse: the same with the ``beta_j`` series, then ``phi`` from ``tau'`` by Newton's
  method on ``tau'(tau)`` (Karney's eqs. 19-21; three iterations reach 1e-15).

Within a UTM zone (3 deg either side of the central meridian) the series are accurate to
well below a millimetre [1]_; far outside a zone (over about 35 deg of longitude from the
central meridian) the series degrade, and the functions refuse such input.

Zones: ``zone = floor((lon + 180) / 6) + 1``, central meridian ``6 zone - 183`` deg. The
Norway and Svalbard exceptions are not applied by :func:`zone_of`; pass the zone a
dataset declares.

References
----------
.. [1] C. F. F. Karney, "Transverse Mercator with an accuracy of a few nanometers",
       *Journal of Geodesy* 85(8), 475-485, 2011, eqs. (7)-(11), (19)-(21), (35)-(36).
.. [2] NGA, *The Universal Grids and the Transverse Mercator and Polar Stereographic Map
       Projections*, NGA.SIG.0012_2.0.0_UTMUPS, 2014 (UTM parameters).
"""

from __future__ import annotations

import numpy as np

from . import earth
from .exceptions import InputError

__all__ = ["K0", "FALSE_EASTING", "FALSE_NORTHING_SOUTH", "zone_of", "central_meridian",
           "geodetic_to_utm", "utm_to_geodetic", "meridian_convergence"]

K0 = 0.9996                         #: UTM central scale factor
FALSE_EASTING = 500_000.0           #: [m]
FALSE_NORTHING_SOUTH = 10_000_000.0  #: [m], southern hemisphere

_F = earth.F
_E2 = earth.E2
_E = np.sqrt(_E2)
_N = _F / (2.0 - _F)
_A_RECT = earth.A / (1.0 + _N) * (1.0 + _N**2 / 4.0 + _N**4 / 64.0 + _N**6 / 256.0)


def _series(c):
    """Coefficients of n, n^2, ... n^6 -> their value at WGS-84's n."""
    return sum(ci * _N ** (i + 1) for i, ci in enumerate(c))


# Karney (2011) eq. (35): alpha_j (forward) and eq. (36): beta_j (inverse), in powers of n
_ALPHA = np.array([
    _series([1 / 2, -2 / 3, 5 / 16, 41 / 180, -127 / 288, 7891 / 37800]),
    _series([0, 13 / 48, -3 / 5, 557 / 1440, 281 / 630, -1983433 / 1935360]),
    _series([0, 0, 61 / 240, -103 / 140, 15061 / 26880, 167603 / 181440]),
    _series([0, 0, 0, 49561 / 161280, -179 / 168, 6601661 / 7257600]),
    _series([0, 0, 0, 0, 34729 / 80640, -3418889 / 1995840]),
    _series([0, 0, 0, 0, 0, 212378941 / 319334400]),
])
_BETA = np.array([
    _series([1 / 2, -2 / 3, 37 / 96, -1 / 360, -81 / 512, 96199 / 604800]),
    _series([0, 1 / 48, 1 / 15, -437 / 1440, 46 / 105, -1118711 / 3870720]),
    _series([0, 0, 17 / 480, -37 / 840, -209 / 4480, 5569 / 90720]),
    _series([0, 0, 0, 4397 / 161280, -11 / 504, -830251 / 7257600]),
    _series([0, 0, 0, 0, 4583 / 161280, -108847 / 3991680]),
    _series([0, 0, 0, 0, 0, 20648693 / 638668800]),
])
_J2 = 2.0 * np.arange(1, 7)

#: largest longitude difference from the central meridian accepted [rad]
MAX_DLON = np.radians(35.0)


def zone_of(lon) -> np.ndarray:
    """Standard UTM zone (1-60) of a longitude [rad] (no Norway/Svalbard exceptions)."""
    lon_deg = np.degrees(np.asarray(lon, dtype=float))
    lon_deg = (lon_deg + 180.0) % 360.0 - 180.0
    return np.clip(np.floor((lon_deg + 180.0) / 6.0).astype(int) + 1, 1, 60)


def central_meridian(zone) -> np.ndarray:
    """Central meridian of a UTM zone [rad]."""
    z = np.asarray(zone)
    if np.any((z < 1) | (z > 60)) or np.any(z != np.round(z)):
        raise InputError(f"UTM zone must be an integer 1-60, got {zone!r}", field="utm_zone")
    return np.radians(6.0 * z - 183.0)


def _tau_prime(tau):
    """Conformal latitude tangent tau' of the geodetic tau = tan(phi) (Karney eq. 7-9)."""
    sigma = np.sinh(_E * np.arctanh(_E * tau / np.hypot(1.0, tau)))
    return tau * np.hypot(1.0, sigma) - sigma * np.hypot(1.0, tau)


def _tau_from_prime(taup):
    """Invert :func:`_tau_prime` by Newton's method (Karney eqs. 19-21)."""
    tau = taup / (1.0 - _E2)            # good start: exact at the poles to first order
    for _ in range(5):
        tp = _tau_prime(tau)
        dtau = ((taup - tp) * (1.0 + (1.0 - _E2) * tau**2)
                / ((1.0 - _E2) * np.hypot(1.0, tau) * np.hypot(1.0, tp)))
        tau = tau + dtau
    return tau


def geodetic_to_utm(lat, lon, zone=None, south=None):
    """Geodetic latitude/longitude [rad] -> UTM easting, northing [m].

    Parameters
    ----------
    lat, lon : array_like [rad]
    zone : int or array_like, optional
        UTM zone; default :func:`zone_of` of each longitude.
    south : bool or array_like, optional
        Southern-hemisphere false northing; default ``lat < 0``.

    Returns
    -------
    easting, northing : ndarray [m]
    zone : ndarray of int
    south : ndarray of bool
    """
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    zone = zone_of(lon) if zone is None else np.broadcast_to(np.asarray(zone), lon.shape)
    south = (lat < 0) if south is None else np.broadcast_to(np.asarray(south, dtype=bool), lat.shape)
    dlon = (lon - central_meridian(zone) + np.pi) % (2.0 * np.pi) - np.pi
    if np.any(np.abs(dlon) > MAX_DLON) or np.any(np.abs(lat) > np.radians(84.5)):
        raise InputError("UTM: a position lies more than 35 deg of longitude from its zone's central "
                         "meridian, or beyond 84.5 deg of latitude (UTM's limit)", field="lon")
    taup = _tau_prime(np.tan(lat))
    xip = np.arctan2(taup, np.cos(dlon))
    etap = np.arcsinh(np.sin(dlon) / np.hypot(taup, np.cos(dlon)))
    a = _J2[:, None] * xip.reshape(1, -1)
    b = _J2[:, None] * etap.reshape(1, -1)
    xi = xip.ravel() + np.sum(_ALPHA[:, None] * np.sin(a) * np.cosh(b), axis=0)
    eta = etap.ravel() + np.sum(_ALPHA[:, None] * np.cos(a) * np.sinh(b), axis=0)
    e = FALSE_EASTING + K0 * _A_RECT * eta.reshape(lat.shape)
    n = K0 * _A_RECT * xi.reshape(lat.shape) + np.where(south, FALSE_NORTHING_SOUTH, 0.0)
    return e, n, np.asarray(zone, dtype=int), np.asarray(south, dtype=bool)


def utm_to_geodetic(easting, northing, zone, south=False):
    """UTM easting, northing [m] of a zone and hemisphere -> latitude, longitude [rad].

    Parameters
    ----------
    easting, northing : array_like [m]
    zone : int or array_like (1-60)
    south : bool or array_like
        True for the southern hemisphere (false northing 10 000 km).

    Returns
    -------
    lat, lon : ndarray [rad] (longitude wrapped to +-pi)
    """
    e = np.asarray(easting, dtype=float)
    n = np.asarray(northing, dtype=float)
    lon0 = central_meridian(np.broadcast_to(np.asarray(zone), e.shape))
    south = np.broadcast_to(np.asarray(south, dtype=bool), e.shape)
    xi = ((n - np.where(south, FALSE_NORTHING_SOUTH, 0.0)) / (K0 * _A_RECT)).ravel()
    eta = ((e - FALSE_EASTING) / (K0 * _A_RECT)).ravel()
    if np.any(np.abs(eta) > 0.62) or np.any(np.abs(xi) > np.pi / 2 + 0.01):
        raise InputError("UTM: easting/northing far outside any zone (more than ~3900 km from the central "
                         "meridian, or beyond the pole); wrong unit or columns?", field="utm_e")
    a = _J2[:, None] * xi.reshape(1, -1)
    b = _J2[:, None] * eta.reshape(1, -1)
    xip = xi - np.sum(_BETA[:, None] * np.sin(a) * np.cosh(b), axis=0)
    etap = eta - np.sum(_BETA[:, None] * np.cos(a) * np.sinh(b), axis=0)
    taup = np.sin(xip) / np.hypot(np.sinh(etap), np.cos(xip))
    dlon = np.arctan2(np.sinh(etap), np.cos(xip))
    lat = np.arctan(_tau_from_prime(taup))
    lon = (lon0.ravel() + dlon + np.pi) % (2.0 * np.pi) - np.pi
    return lat.reshape(e.shape), lon.reshape(e.shape)


def meridian_convergence(lat, lon, zone):
    """Angle [rad] from true north to UTM grid north (positive: grid north lies east of
    true north, as east of the central meridian in the northern hemisphere).

    Subtract it from a heading measured from grid north to get the heading from true
    north. ``lat``, ``lon`` [rad]; ``zone`` 1-60.
    """
    lat = np.asarray(lat, dtype=float)
    dlon = (np.asarray(lon, dtype=float) - central_meridian(np.broadcast_to(np.asarray(zone), lat.shape))
            + np.pi) % (2.0 * np.pi) - np.pi
    if np.any(np.abs(dlon) > MAX_DLON):
        raise InputError("UTM convergence: a position lies more than 35 deg of longitude from the zone's "
                         "central meridian", field="lon")
    taup = _tau_prime(np.tan(lat))
    xip = np.arctan2(taup, np.cos(dlon)).ravel()
    etap = np.arcsinh(np.sin(dlon) / np.hypot(taup, np.cos(dlon))).ravel()
    a = _J2[:, None] * xip.reshape(1, -1)
    b = _J2[:, None] * etap.reshape(1, -1)
    p = 1.0 + np.sum((_J2 * _ALPHA)[:, None] * np.cos(a) * np.cosh(b), axis=0)
    q = np.sum((_J2 * _ALPHA)[:, None] * np.sin(a) * np.sinh(b), axis=0)
    gamma1 = np.arctan2(taup.ravel() * np.tan(dlon.ravel()), np.hypot(1.0, taup.ravel()))
    return (gamma1 + np.arctan2(q, p)).reshape(lat.shape)
