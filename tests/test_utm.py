"""UTM (terranav.core.utm) against independent facts: the CPET rover's own lat/lon <-> UTM 18T
pairs (7344 real fixes), the meridian arc of pymap3d on the central meridian,
conformality (equal scale north and east, right angles kept), and forward/inverse round
trips in both hemispheres."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import pymap3d.lox

from terranav.core import earth, utm
from terranav.core.exceptions import InputError

D2R = np.pi / 180.0


def test_cpet_gps_pairs_agree_to_a_millimetre(shared_data):
    d = pd.read_csv(shared_data("cpet_planetary_rover_run3") / "gps.csv")
    lat, lon = utm.utm_to_geodetic(d.utm18t_easting_m.values, d.utm18t_northing_m.values, 18, south=False)
    # the file's lat/lon have 1e-10 deg (11 um) resolution, its UTM 0.1 mm
    n, e = earth.radii(lat)[0] * (lat - d.lat_deg.values * D2R), \
        earth.radii(lat)[1] * np.cos(lat) * (lon - d.lon_deg.values * D2R)
    assert np.max(np.hypot(n, e)) < 1e-3
    east, north, zone, south = utm.geodetic_to_utm(d.lat_deg.values * D2R, d.lon_deg.values * D2R)
    assert set(zone) == {18} and not south.any()
    assert np.max(np.abs(east - d.utm18t_easting_m.values)) < 1e-3
    assert np.max(np.abs(north - d.utm18t_northing_m.values)) < 1e-3


def test_central_meridian_northing_is_the_scaled_meridian_arc():
    lat = np.radians(np.linspace(-80.0, 84.0, 83))
    zone = 33
    lon0 = utm.central_meridian(zone)
    e, n, _, _ = utm.geodetic_to_utm(lat, np.full_like(lat, lon0), zone=zone, south=False)
    arc = np.array([pymap3d.lox.meridian_dist(float(x), deg=False) for x in lat])
    np.testing.assert_allclose(e, utm.FALSE_EASTING, atol=1e-9)
    # pymap3d gives the unsigned distance from the equator
    assert np.max(np.abs(n - utm.K0 * arc * np.sign(lat))) < 1e-5


@pytest.mark.parametrize("lat_deg", [-62.0, -5.0, 0.5, 33.0, 71.0])
@pytest.mark.parametrize("dlon_deg", [0.7, -2.9, 8.0])
def test_projection_is_conformal(lat_deg, dlon_deg):
    """Steps of 1 m north and 1 m east map to image vectors of equal length at a right angle."""
    zone = 31
    lat = lat_deg * D2R
    lon = utm.central_meridian(zone) + dlon_deg * D2R
    m, n_pv = earth.radii(np.array([lat]))
    d_lat, d_lon = 1.0 / float(m[0]), 1.0 / (float(n_pv[0]) * np.cos(lat))
    p0 = np.array(utm.geodetic_to_utm(lat, lon, zone, False)[:2])
    pn = (np.array(utm.geodetic_to_utm(lat + d_lat, lon, zone, False)[:2])
          - np.array(utm.geodetic_to_utm(lat - d_lat, lon, zone, False)[:2])) / 2
    pe = (np.array(utm.geodetic_to_utm(lat, lon + d_lon, zone, False)[:2])
          - np.array(utm.geodetic_to_utm(lat, lon - d_lon, zone, False)[:2])) / 2
    assert np.isfinite(p0).all()
    assert abs(np.linalg.norm(pn) - np.linalg.norm(pe)) < 1e-8
    assert abs(np.dot(pn, pe)) < 1e-8
    assert np.linalg.norm(pn) >= utm.K0 - 1e-9          # k >= k0 away from the central meridian


@pytest.mark.parametrize("south", [False, True])
def test_round_trip_over_a_zone_and_beyond(south):
    lat = np.radians(np.linspace(-79.5, -0.01, 40) if south else np.linspace(0.01, 84.0, 40))
    dlon = np.radians(np.linspace(-9.0, 9.0, 19))
    la, dl = np.meshgrid(lat, dlon)
    zone = 12
    lon = utm.central_meridian(zone) + dl
    e, n, z, s = utm.geodetic_to_utm(la, lon, zone=zone, south=south)
    assert (z == zone).all() and (s == south).all()
    lat2, lon2 = utm.utm_to_geodetic(e, n, zone, south)
    m, n_pv = earth.radii(la.ravel())
    err_n = m * (lat2.ravel() - la.ravel())
    err_e = n_pv * np.cos(la.ravel()) * (lon2.ravel() - lon.ravel())
    assert np.max(np.hypot(err_n, err_e)) < 1e-6


def test_zone_helpers_and_bad_input():
    assert utm.zone_of(np.radians([-180.0, -177.01, 0.0, 5.99, 179.99])).tolist() == [1, 1, 31, 31, 60]
    assert np.degrees(utm.central_meridian(31)) == pytest.approx(3.0)
    with pytest.raises(InputError, match="zone"):
        utm.central_meridian(61)
    with pytest.raises(InputError, match="far outside"):
        utm.utm_to_geodetic(4.5e6, 5e6, 18)           # easting in the wrong unit / column
    with pytest.raises(InputError, match="35 deg"):
        utm.geodetic_to_utm(0.5, np.radians(60.0), zone=1)
    # the southern false northing: the equator is 0 north and 10 000 km south
    assert utm.geodetic_to_utm(0.0, utm.central_meridian(5), 5, False)[1] == pytest.approx(0.0, abs=1e-9)
    assert utm.geodetic_to_utm(0.0, utm.central_meridian(5), 5, True)[1] == pytest.approx(1e7, abs=1e-9)


@pytest.mark.parametrize("lat_deg, dlon_deg", [(45.5, 1.6), (-33.0, -2.5), (70.0, 2.9), (10.0, 8.0), (0.3, -1.0)])
def test_meridian_convergence_is_the_grid_angle_of_the_meridian(lat_deg, dlon_deg):
    """The image of a short step north makes the angle gamma with grid north."""
    zone = 20
    lat, lon = lat_deg * D2R, utm.central_meridian(zone) + dlon_deg * D2R
    d = 1e-7
    e1, n1, _, _ = utm.geodetic_to_utm(lat - d, lon, zone, lat < 0)
    e2, n2, _, _ = utm.geodetic_to_utm(lat + d, lon, zone, lat < 0)
    grid_angle = np.arctan2(e2 - e1, n2 - n1)        # true north seen on the grid, from grid north
    gamma = utm.meridian_convergence(lat, lon, zone)
    assert abs(gamma + grid_angle) < 1e-9
    # the spherical approximation is within e^2 relative
    sph = np.arctan(np.tan(dlon_deg * D2R) * np.sin(lat))
    assert abs(gamma - sph) <= 0.01 * abs(sph) + 1e-12
