"""core.earth's geodesy against pymap3d, an independent implementation (issue #17 point 9:
pymap3d is declared; it checks terranav here instead of lying unused)."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from terranav.core import earth

RNG = np.random.default_rng(7)
# latitudes to +-89.9 deg, every longitude, heights from a mine to an airliner
LLA_DEG = np.column_stack([RNG.uniform(-89.9, 89.9, 200), RNG.uniform(-180.0, 180.0, 200),
                           RNG.uniform(-500.0, 12000.0, 200)])


def _rad(lla_deg):
    return np.column_stack([np.radians(lla_deg[:, 0]), np.radians(lla_deg[:, 1]), lla_deg[:, 2]])


def test_lla_to_ecef_and_back_agree_with_pymap3d():
    ell = pymap3d.Ellipsoid.from_name("wgs84")
    r = earth.lla_to_ecef(_rad(LLA_DEG))
    x, y, z = pymap3d.geodetic2ecef(LLA_DEG[:, 0], LLA_DEG[:, 1], LLA_DEG[:, 2], ell=ell)
    assert np.abs(r - np.column_stack([x, y, z])).max() < 1e-6           # metres
    back = earth.ecef_to_lla(r)
    lat, lon, h = pymap3d.ecef2geodetic(x, y, z, ell=ell)
    assert np.abs(np.degrees(back[:, 0]) - lat).max() < 1e-9
    assert np.abs(np.degrees(back[:, 1]) - lon).max() < 1e-9
    assert np.abs(back[:, 2] - h).max() < 1e-4


def test_lla_to_ned_agrees_with_pymap3d_within_tens_of_km():
    ell = pymap3d.Ellipsoid.from_name("wgs84")
    lla0 = np.array([49.0, 8.4, 115.0])
    pts = np.column_stack([lla0[0] + RNG.uniform(-0.2, 0.2, 100), lla0[1] + RNG.uniform(-0.3, 0.3, 100),
                           lla0[2] + RNG.uniform(-100.0, 500.0, 100)])
    ned = earth.lla_to_ned(_rad(pts), _rad(lla0[None])[0])
    n, e, d = pymap3d.geodetic2ned(pts[:, 0], pts[:, 1], pts[:, 2], *lla0, ell=ell)
    assert np.abs(ned - np.column_stack([n, e, d])).max() < 1e-6
    back = earth.ned_to_lla(ned, _rad(lla0[None])[0])
    assert np.abs(np.degrees(back[:, :2]) - pts[:, :2]).max() < 1e-10


def test_the_navigation_frame_rotation_is_pymap3d_s():
    """C_en maps ECEF vectors to NED (terranav's C_ab maps a to b, as C_bn): its rows are the
    north, east and down unit vectors, in ECEF, that pymap3d gives for the same point."""
    ell = pymap3d.Ellipsoid.from_name("wgs84")
    for lat, lon in ((49.0, 8.4), (-33.9, 151.2), (0.0, -179.0)):
        C = np.asarray(earth.C_en(np.radians(lat), np.radians(lon)))
        for k, ned in enumerate(np.eye(3)):
            u, v, w = pymap3d.ned2ecef(*ned, lat, lon, 0.0, ell=ell)
            x0, y0, z0 = pymap3d.geodetic2ecef(lat, lon, 0.0, ell=ell)
            assert np.allclose(C[k, :], [u - x0, v - y0, w - z0], atol=1e-6), (lat, lon, k)
