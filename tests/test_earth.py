"""Tests of terranav.core.earth against pymap3d, textbook formulas and published values.

Tolerances (issue 2): positions to 1 mm, angles to 1e-9 rad; what is actually measured
is far tighter (see the comments at each assertion).
"""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest
from pymap3d import rcurve

from terranav.core import earth

WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
POS_TOL = 1e-3      # m   (issue 2)
ANG_TOL = 1e-9      # rad (issue 2)


def random_lla(rng, n, lat_max_deg=90.0):
    """Random geodetic points: uniform lat/lon, heights -500 m .. 10 km, plus the
    hard cases: poles, near-poles, equator, the antimeridian."""
    lat = rng.uniform(-np.radians(lat_max_deg), np.radians(lat_max_deg), n)
    lon = rng.uniform(-np.pi, np.pi, n)
    h = rng.uniform(-500.0, 10_000.0, n)
    if lat_max_deg < 90.0:
        return np.column_stack([lat, lon, h])
    special_lat = np.radians([90.0, -90.0, 89.9999, -89.9999, 89.0, 85.0, 0.0, 0.0, 70.0, -70.0])
    special_lon = np.radians([0.0, 45.0, 10.0, -170.0, 179.9999, -179.9999, 180.0, 0.0, 90.0, -90.0])
    special_h = np.array([0.0, 10_000.0, -500.0, 3000.0, 0.0, 10_000.0, -500.0, 0.0, 1.0, 9999.0])
    return np.column_stack([np.r_[lat, special_lat], np.r_[lon, special_lon], np.r_[h, special_h]])


def ang_diff(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


# --- constants ------------------------------------------------------------------------
def test_wgs84_constants_match_spec_and_pymap3d():
    assert earth.A == 6378137.0
    assert earth.B == pytest.approx(6356752.3142, abs=1e-4)               # SEED-SPEC 2
    assert earth.B == pytest.approx(WGS84.semiminor_axis, abs=1e-9)
    assert earth.E2 == pytest.approx((earth.A**2 - earth.B**2) / earth.A**2, rel=1e-14)
    assert earth.E2 == pytest.approx(WGS84.eccentricity**2, rel=1e-14)
    assert earth.E2 == pytest.approx(0.00669437999014, abs=1e-14)          # TR8350.2 Table 3.3
    assert earth.OMEGA_IE == 7.292115e-5


# --- LLA <-> ECEF -----------------------------------------------------------------------
def test_lla_to_ecef_matches_pymap3d():
    rng = np.random.default_rng(1)
    lla = random_lla(rng, 2000)
    ours = earth.lla_to_ecef(lla)
    ref = np.column_stack(pymap3d.geodetic2ecef(lla[:, 0], lla[:, 1], lla[:, 2], deg=False))
    err = np.linalg.norm(ours - ref, axis=1).max()
    assert err < POS_TOL
    assert err < 1e-8  # measured ~2e-9 m (double rounding at 6.4e6 m)


def test_ecef_to_lla_matches_pymap3d():
    rng = np.random.default_rng(2)
    lla = random_lla(rng, 2000)
    xyz = np.column_stack(pymap3d.geodetic2ecef(lla[:, 0], lla[:, 1], lla[:, 2], deg=False))
    ours = earth.ecef_to_lla(xyz)
    lat_r, lon_r, h_r = pymap3d.ecef2geodetic(xyz[:, 0], xyz[:, 1], xyz[:, 2], deg=False)
    lat_r, lon_r, h_r = map(np.asarray, (lat_r, lon_r, h_r))
    assert np.abs(ours[:, 0] - lat_r).max() < ANG_TOL
    assert np.abs(ours[:, 2] - h_r).max() < POS_TOL
    # longitude is undefined at the poles; compare it elsewhere, modulo 2 pi
    off_pole = np.abs(lla[:, 0]) < np.radians(89.99)
    assert ang_diff(ours[off_pole, 1], lon_r[off_pole]).max() < ANG_TOL
    # and against the generating values (independent of pymap3d's inverse)
    assert np.abs(ours[:, 0] - lla[:, 0]).max() < 1e-12
    assert np.abs(ours[:, 2] - lla[:, 2]).max() < 1e-6
    assert ang_diff(ours[off_pole, 1], lla[off_pole, 1]).max() < 1e-12


def test_ecef_to_lla_exact_points():
    # equator / Greenwich, north and south pole, below the surface at the pole
    xyz = np.array([[earth.A + 100.0, 0.0, 0.0],
                    [0.0, 0.0, earth.B + 10.0],
                    [0.0, 0.0, -(earth.B - 500.0)],
                    [0.0, -(earth.A + 1.0), 0.0]])
    lla = earth.ecef_to_lla(xyz)
    np.testing.assert_allclose(lla[:, 0], [0.0, np.pi / 2, -np.pi / 2, 0.0], atol=1e-15)
    np.testing.assert_allclose(lla[:, 2], [100.0, 10.0, -500.0, 1.0], atol=1e-8)
    assert lla[3, 1] == pytest.approx(-np.pi / 2, abs=1e-15)


def test_ecef_round_trip_single_point_shapes():
    lla = np.array([np.radians(30.4447858054), np.radians(114.4718661162), 21.095])
    r = earth.lla_to_ecef(lla)
    assert r.shape == (3,)
    back = earth.ecef_to_lla(r)
    np.testing.assert_allclose(back[:2], lla[:2], rtol=0, atol=1e-14)
    assert abs(back[2] - lla[2]) < 1e-8  # measured 2.6e-10 m (ECEF rounding at 6.4e6 m)


# --- local NED / ENU --------------------------------------------------------------------
def _local_cases(rng, n):
    lla0 = random_lla(rng, n, lat_max_deg=89.9)
    # targets up to ~50 km away horizontally and -500 .. 10 km in height
    lla = lla0.copy()
    lla[:, 0] += rng.uniform(-4e-3, 4e-3, n)
    lla[:, 1] += rng.uniform(-4e-3, 4e-3, n)
    lla[:, 2] = rng.uniform(-500.0, 10_000.0, n)
    lla[:, 0] = np.clip(lla[:, 0], -np.pi / 2, np.pi / 2)
    return lla, lla0


def test_lla_to_ned_matches_pymap3d():
    rng = np.random.default_rng(3)
    lla, lla0 = _local_cases(rng, 500)
    for p, o in zip(lla, lla0):
        ours = earth.lla_to_ned(p, o)
        ref = np.array(pymap3d.geodetic2ned(*p, *o, deg=False))
        assert np.abs(ours - ref).max() < 1e-6  # measured ~1e-8 m; the issue asks 1 mm
        ref_enu = np.array(pymap3d.geodetic2enu(*p, *o, deg=False))
        assert np.abs(earth.ned_to_enu(ours) - ref_enu).max() < 1e-6


def test_ned_to_lla_matches_pymap3d():
    rng = np.random.default_rng(4)
    lla0 = random_lla(rng, 300, lat_max_deg=89.9)
    ned = rng.uniform(-20_000.0, 20_000.0, (300, 3))
    ned[:, 2] = rng.uniform(-10_000.0, 500.0, 300)
    for d, o in zip(ned, lla0):
        ours = earth.ned_to_lla(d, o)
        lat_r, lon_r, h_r = pymap3d.ned2geodetic(*d, *o, deg=False)
        assert abs(ours[0] - lat_r) < ANG_TOL
        assert ang_diff(ours[1], lon_r) < ANG_TOL
        assert abs(ours[2] - h_r) < POS_TOL
        # and the round trip through our own forward conversion
        np.testing.assert_allclose(earth.lla_to_ned(ours, o), d, rtol=0, atol=1e-7)
        enu_ours = earth.ned_to_lla(earth.enu_to_ned(earth.ned_to_enu(d)), o)
        lat_e, lon_e, h_e = pymap3d.enu2geodetic(d[1], d[0], -d[2], *o, deg=False)
        assert abs(enu_ours[0] - lat_e) < ANG_TOL and abs(enu_ours[2] - h_e) < POS_TOL


def test_lla_to_ned_vectorised_matches_loop():
    rng = np.random.default_rng(5)
    lla, lla0 = _local_cases(rng, 50)
    o = lla0[0]
    vec = earth.lla_to_ned(lla, o)
    loop = np.array([earth.lla_to_ned(p, o) for p in lla])
    np.testing.assert_allclose(vec, loop, rtol=0, atol=1e-9)
    assert vec.shape == (50, 3)


def test_C_en_matches_pymap3d_vector_rotation():
    rng = np.random.default_rng(6)
    lla = random_lla(rng, 200)
    v = rng.normal(size=(len(lla), 3)) * 100.0
    C = earth.C_en(lla[:, 0], lla[:, 1])
    ours = np.einsum("nij,nj->ni", C, v)
    ref = np.column_stack(pymap3d.ecef2nedv(v[:, 0], v[:, 1], v[:, 2], lla[:, 0], lla[:, 1], deg=False))
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)
    # orthonormal, proper
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", C, C), np.broadcast_to(np.eye(3), C.shape), atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(C), 1.0, atol=1e-15)


def test_ned_enu_swap():
    x = np.array([[1.0, 2.0, 3.0], [-4.0, 5.0, -6.0]])
    np.testing.assert_array_equal(earth.ned_to_enu(x), [[2.0, 1.0, -3.0], [5.0, -4.0, 6.0]])
    np.testing.assert_array_equal(earth.enu_to_ned(earth.ned_to_enu(x)), x)


# --- local tangent-plane approximation (METRICS horizontal error) ----------------------
def test_lla_to_local_ne_round_trip():
    rng = np.random.default_rng(7)
    lla, lla0 = _local_cases(rng, 1000)
    for p, o in zip(lla[:200], lla0[:200]):
        ne = earth.lla_to_local_ne(p, o)
        back = earth.local_ne_to_lla(ne, o)
        assert np.abs(back[:2] - p[:2]).max() < 1e-15
        assert abs(back[2] - p[2]) < 1e-9
    # vectorised over many points about one origin
    o = np.array([np.radians(30.44), np.radians(114.47), 21.0])
    pts = o + np.column_stack([rng.uniform(-1e-3, 1e-3, 1000), rng.uniform(-1e-3, 1e-3, 1000),
                               rng.uniform(-500, 500, 1000)])
    np.testing.assert_allclose(earth.local_ne_to_lla(earth.lla_to_local_ne(pts, o), o), pts, rtol=0, atol=1e-9)


def test_lla_to_local_ne_scales():
    # one radian of latitude is R_M + h metres north, one of longitude (R_N + h) cos(lat) east
    o = np.array([np.radians(45.0), np.radians(10.0), 100.0])
    r_m, r_n = earth.radii(o[0])
    ne = earth.lla_to_local_ne(o + [1e-6, 2e-6, 5.0], o)
    np.testing.assert_allclose(ne, [1e-6 * (r_m + 100.0), 2e-6 * (r_n + 100.0) * np.cos(o[0]), -5.0],
                               rtol=1e-9)  # lat/lon differences of 1e-6 rad keep ~10 digits


def test_lla_to_local_ne_close_to_exact_ned_nearby():
    """The tangent-plane mapping differs from the exact NED rotation by second-order
    terms ~ d^2 tan(lat) / (2 R) (meridian convergence) and d^2 / (2 R) (curvature, down).
    Within 100 m that is below 2 mm horizontally for |lat| <= 60 deg (measured max ~1.2 mm)."""
    rng = np.random.default_rng(8)
    worst = 0.0
    for _ in range(300):
        o = np.array([rng.uniform(-np.radians(60), np.radians(60)), rng.uniform(-np.pi, np.pi),
                      rng.uniform(-500, 10_000)])
        d = rng.uniform(-70.0, 70.0, 3)
        d[2] = rng.uniform(-10.0, 10.0)
        p = earth.ned_to_lla(d, o)
        ne = earth.lla_to_local_ne(p, o)
        worst = max(worst, np.hypot(*(ne[:2] - d[:2])))
        assert abs(ne[2] - d[2]) < 2e-3
    assert worst < 2e-3


# --- radii of curvature ----------------------------------------------------------------
def test_radii_textbook_values():
    r_m, r_n = earth.radii(np.array([0.0, np.pi / 2, -np.pi / 2]))
    a, b = earth.A, earth.B
    np.testing.assert_allclose(r_n, [a, a * a / b, a * a / b], rtol=1e-15)
    np.testing.assert_allclose(r_m, [b * b / a, a * a / b, a * a / b], rtol=1e-15)
    assert r_m[0] == pytest.approx(6335439.327, abs=1e-3)   # a(1 - e^2)
    assert r_n[1] == pytest.approx(6399593.626, abs=1e-3)   # polar radius of curvature a^2/b


def test_radii_against_pymap3d_and_alternative_form():
    lat = np.linspace(-np.pi / 2, np.pi / 2, 721)
    r_m, r_n = earth.radii(lat)
    np.testing.assert_allclose(r_m, rcurve.meridian(lat, WGS84, deg=False), rtol=1e-13)
    np.testing.assert_allclose(r_n, rcurve.transverse(lat, WGS84, deg=False), rtol=1e-13)
    # R_M = (ab)^2 / ((a cos)^2 + (b sin)^2)^(3/2), R_N = a^2 / sqrt((a cos)^2 + (b sin)^2)
    a, b = earth.A, earth.B
    q = (a * np.cos(lat)) ** 2 + (b * np.sin(lat)) ** 2
    np.testing.assert_allclose(r_m, (a * b) ** 2 / q**1.5, rtol=1e-13)
    np.testing.assert_allclose(r_n, a * a / np.sqrt(q), rtol=1e-13)


def test_radii_are_ecef_derivatives():
    """R_M = |dr/dlat| and R_N cos(lat) = |dr/dlon| on the ellipsoid, by central
    differences of pymap3d's geodetic2ecef (independent of our formulas)."""
    d = 1e-6
    for lat in np.radians([-80.0, -33.0, 0.0, 12.5, 45.0, 71.0, 89.0]):
        p = np.array(pymap3d.geodetic2ecef(lat + d, 0.3, 0.0, deg=False))
        m = np.array(pymap3d.geodetic2ecef(lat - d, 0.3, 0.0, deg=False))
        r_m, r_n = earth.radii_s(lat)
        assert np.linalg.norm(p - m) / (2 * d) == pytest.approx(r_m, rel=1e-8)
        p = np.array(pymap3d.geodetic2ecef(lat, 0.3 + d, 0.0, deg=False))
        m = np.array(pymap3d.geodetic2ecef(lat, 0.3 - d, 0.0, deg=False))
        assert np.linalg.norm(p - m) / (2 * d) == pytest.approx(r_n * np.cos(lat), rel=1e-8)


def test_radii_scalar_kernel_matches_vectorised():
    lat = np.random.default_rng(9).uniform(-np.pi / 2, np.pi / 2, 200)
    r_m, r_n = earth.radii(lat)
    for i, la in enumerate(lat):
        assert earth.radii_s(la) == pytest.approx((r_m[i], r_n[i]), rel=1e-15)


# --- normal gravity --------------------------------------------------------------------
# WGS-84 (NIMA TR8350.2, Table 3.4): gamma_e, gamma_p, Somigliana's constant k
WGS84_GAMMA_E = 9.7803253359
WGS84_GAMMA_P = 9.8321849378
WGS84_K = 0.00193185265241
WGS84_E2 = 0.00669437999013
# GRS80 (H. Moritz, "Geodetic Reference System 1980", Bull. Geod. 54, 1980)
GRS80_GAMMA_E = 9.7803267715
GRS80_GAMMA_P = 9.8321863685
GRS80_GAMMA_45 = 9.806199203
GRS80_B = 6356752.3141


def test_gravity_wgs84_published_values():
    g = earth.gravity(np.radians([0.0, 90.0, -90.0]), 0.0, "somigliana")
    np.testing.assert_allclose(g, [WGS84_GAMMA_E, WGS84_GAMMA_P, WGS84_GAMMA_P], rtol=0, atol=1e-10)
    lat = np.radians(np.linspace(-90, 90, 361))
    s2 = np.sin(lat) ** 2
    somigliana = WGS84_GAMMA_E * (1 + WGS84_K * s2) / np.sqrt(1 - WGS84_E2 * s2)
    np.testing.assert_allclose(earth.gravity(lat, 0.0, "somigliana"), somigliana, rtol=0, atol=1e-10)
    # 45 deg: 9.8061977693 with the WGS-84 constants (the familiar 9.8061992 is GRS80, below)
    assert earth.gravity(np.radians(45.0), 0.0, "somigliana") == pytest.approx(9.8061977693, abs=1e-9)


def test_gravity_grs80_series_published_values():
    g = earth.gravity(np.radians([0.0, 45.0, 90.0]), 0.0, "grs80_series")
    np.testing.assert_allclose(g, [GRS80_GAMMA_E, GRS80_GAMMA_45, GRS80_GAMMA_P], rtol=0, atol=1e-9)
    # the series against the closed-form Somigliana formula with GRS80 constants:
    # truncation error measured below 1.4e-10 m/s^2 at all latitudes
    lat = np.radians(np.linspace(-90, 90, 361))
    c2, s2 = np.cos(lat) ** 2, np.sin(lat) ** 2
    a = earth.A
    closed = (a * GRS80_GAMMA_E * c2 + GRS80_B * GRS80_GAMMA_P * s2) / np.sqrt(a * a * c2 + GRS80_B**2 * s2)
    np.testing.assert_allclose(earth.gravity(lat, 0.0, "grs80_series"), closed, rtol=0, atol=3e-10)
    # International Gravity Formula 1980 (3-term truncation, good to ~1e-6 m/s^2)
    igf = 9.780327 * (1 + 0.0053024 * s2 - 0.0000058 * np.sin(2 * lat) ** 2)
    np.testing.assert_allclose(earth.gravity(lat, 0.0, "grs80_series"), igf, rtol=0, atol=1e-6)


def test_gravity_models_agree_within_spec():
    # FORMAT.md: the two models differ by ~1e-6 m/s^2 at most. At sea level the difference
    # is GRS80 minus WGS-84 gamma_e, 1.4356e-6, nearly constant with latitude; with height the
    # second-order terms (0.72e-12 h^2 vs 3 gamma/a^2 h^2) pull it down to 0.81e-6 at 10 km.
    lat = np.radians(np.linspace(-90, 90, 181))
    d0 = earth.gravity(lat, 0.0, "grs80_series") - earth.gravity(lat, 0.0, "somigliana")
    assert np.all(d0 > 1.430e-6) and np.all(d0 < 1.436e-6)
    for h in (-500.0, 5000.0, 10_000.0):
        d = earth.gravity(lat, h, "grs80_series") - earth.gravity(lat, h, "somigliana")
        assert np.all(d > 0.8e-6) and np.all(d < 1.45e-6)


@pytest.mark.parametrize("model", ["somigliana", "grs80_series"])
def test_gravity_free_air_gradient(model):
    # dg/dh at h = 0: -2 gamma / a (1 + f + m - 2 f sin^2 lat); at 45 deg the textbook
    # normal free-air gradient -0.3086 mGal/m = -3.086e-6 s^-2
    def grad(lat_deg, h=0.0, step=1.0):
        lat = np.radians(lat_deg)
        return (earth.gravity(lat, h + step, model) - earth.gravity(lat, h - step, model)) / (2 * step)

    assert grad(45.0) == pytest.approx(-3.086e-6, abs=1e-9)          # measured -3.08555e-6
    assert grad(0.0) == pytest.approx(-3.0877e-6, abs=2e-10)
    assert grad(90.0) == pytest.approx(-3.0834e-6, abs=2e-10)
    # second-order term: +3 gamma / a^2 h^2 ~ 0.72e-12 h^2 -> the gradient shrinks with height
    assert grad(45.0, 5000.0) - grad(45.0, 0.0) == pytest.approx(2 * 0.72e-12 * 5000.0, rel=0.02)
    # gravity at 10 km is 0.0308 m/s^2 lower than at sea level
    lat = np.radians(45.0)
    assert earth.gravity(lat, 10_000.0, model) - earth.gravity(lat, 0.0, model) == pytest.approx(
        -3.0783e-2, abs=5e-6)


@pytest.mark.parametrize("model", ["somigliana", "grs80_series"])
def test_gravity_scalar_kernel_and_shapes(model):
    code = earth.GRAVITY_MODELS[model]
    rng = np.random.default_rng(10)
    lat = rng.uniform(-np.pi / 2, np.pi / 2, 100)
    h = rng.uniform(-500, 10_000, 100)
    vec = earth.gravity(lat, h, model)
    assert vec.shape == (100,)
    for i in range(100):
        assert earth.gravity_s(lat[i], h[i], code) == vec[i]
    assert isinstance(earth.gravity(0.1, 0.0, model), float)
    assert earth.gravity(lat[:, None], h[None, :3], model).shape == (100, 3)


def test_gravity_unknown_model():
    with pytest.raises(KeyError):
        earth.gravity(0.0, 0.0, "egm2008")


# --- Earth rate and transport rate -----------------------------------------------------
def test_earth_rate_in_ned():
    rng = np.random.default_rng(11)
    lla = random_lla(rng, 200)
    w = earth.omega_ie_n(lla[:, 0])
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), earth.OMEGA_IE, rtol=1e-15)
    # the ECEF Earth rate [0, 0, w] rotated into NED by pymap3d
    ref = np.column_stack(pymap3d.ecef2nedv(0.0, 0.0, earth.OMEGA_IE, lla[:, 0], lla[:, 1], deg=False))
    np.testing.assert_allclose(w, ref, rtol=0, atol=1e-20)
    out = np.empty(3)
    for la, wi in zip(lla[:, 0], w):
        earth.omega_ie_n_s(la, out)
        np.testing.assert_array_equal(out, wi)
    np.testing.assert_allclose(earth.omega_ie_n(np.radians(45.0)),
                               [7.292115e-5 / np.sqrt(2), 0.0, -7.292115e-5 / np.sqrt(2)], rtol=1e-15)


def test_transport_rate_formula_and_kernel():
    rng = np.random.default_rng(12)
    lla = random_lla(rng, 200, lat_max_deg=89.0)
    v = rng.uniform(-60, 60, (200, 3))
    w = earth.omega_en_n(lla[:, 0], lla[:, 2], v)
    r_m, r_n = earth.radii(lla[:, 0])
    # w_en = [lon_dot cos(lat), -lat_dot, -lon_dot sin(lat)] with the position rates of SEED-SPEC 2
    lat_dot = v[:, 0] / (r_m + lla[:, 2])
    lon_dot = v[:, 1] / ((r_n + lla[:, 2]) * np.cos(lla[:, 0]))
    ref = np.column_stack([lon_dot * np.cos(lla[:, 0]), -lat_dot, -lon_dot * np.sin(lla[:, 0])])
    np.testing.assert_allclose(w, ref, rtol=1e-12, atol=1e-22)
    out = np.empty(3)
    for i in range(200):
        earth.omega_en_n_s(lla[i, 0], lla[i, 2], v[i], out)
        np.testing.assert_allclose(out, w[i], rtol=1e-15, atol=1e-25)


def test_transport_rate_is_rotation_rate_of_ned_frame():
    """Move the point by v dt (exact geodesy by pymap3d) and measure how the NED frame
    (built by pymap3d's ecef2nedv) turns: C_n1^e^T ... ~ I - [w_en dt x]."""

    def C_en_pymap3d(lat, lon):
        cols = [pymap3d.ecef2nedv(*e, lat, lon, deg=False) for e in np.eye(3)]
        return np.array(cols).T

    dt = 0.01
    for lat_deg, v in [(0.0, [30.0, 0.0, 0.0]), (45.0, [20.0, -25.0, 1.0]), (70.0, [-5.0, 40.0, -2.0]),
                       (-33.0, [12.0, 12.0, 0.0])]:
        lla0 = np.array([np.radians(lat_deg), 0.4, 500.0])
        v = np.array(v)
        p1 = np.array(pymap3d.ned2geodetic(*(v * dt), *lla0, deg=False))
        m1 = np.array(pymap3d.ned2geodetic(*(-v * dt), *lla0, deg=False))
        # rotation from the n frame at m1 to the n frame at p1, expressed in n (first order)
        R = C_en_pymap3d(p1[0], p1[1]) @ C_en_pymap3d(m1[0], m1[1]).T
        # v_n1 = R v_n0 with R = I - [w dt x]  ->  w = -vee(R - R^T)/2 / (2 dt)
        S = 0.5 * (R - R.T)
        w_meas = -np.array([S[2, 1], S[0, 2], S[1, 0]]) / (2 * dt)
        w = earth.omega_en_n(lla0[0], lla0[2], v)
        np.testing.assert_allclose(w_meas, w, rtol=0, atol=1e-5 * np.abs(w).max() + 1e-14)


def test_D_inv():
    lat, h = np.radians(30.0), 100.0
    r_m, r_n = earth.radii(lat)
    np.testing.assert_allclose(earth.D_inv(lat, h), [1 / (r_m + h), 1 / ((r_n + h) * np.cos(lat)), -1.0],
                               rtol=1e-15)
    # consistent with lla_to_local_ne for a small step
    o = np.array([lat, 0.2, h])
    d = np.array([1.0, -2.0, 0.5])
    # (adding 1e-7 rad to 0.52 rad keeps ~9 significant digits of the step)
    np.testing.assert_allclose(earth.lla_to_local_ne(o + earth.D_inv(lat, h) * d, o), d, rtol=1e-8)
