"""Test helper: NMEA 0183 sentences written from real GNSS fixes (the shared datasets have no
NMEA log). Formatting is done here independently of terranav.io.nmea (only the checksum
rule -- XOR of the characters between '$' and '*' -- is the same by definition).

``comma2k19_nmea(csv)``: the comma2k19 u-blox fixes (10 Hz, utc_ms, lat/lon deg, alt m,
speed m/s, bearing deg) as a u-blox-like burst per fix: RMC, VTG, GGA, GSA. The altitude
in the CSV is close to the WGS-84 ellipsoidal height (PROVENANCE), so GGA carries
``alt - N`` as MSL altitude and ``N = GEOID_SEP_SF`` as the geoidal separation: the reader's
``altitude + separation`` gives back the CSV value. HDOP/VDOP/satellite counts are not in
the CSV; the writer uses fixed plausible values (documented in docs/formats.md).

``husky_nmea(csv)``: the Husky /fix (2.5 Hz, SBAS, ENU covariance) as GGA (NavSatFix
status 1 = SBAS fix, written as quality 2, "differential"), GST with the sigmas from the
covariance diagonal, and ZDA with the date (no RMC: the bag's fix has no velocity).
"""

from __future__ import annotations

import datetime as dt

import numpy as np

GEOID_SEP_SF = -32.3          # m, rough EGM96 geoid height near San Francisco (only has to be consistent)
GEOID_SEP_BOSTON = -28.6      # m, rough value near Cambridge MA


def cs(body: str) -> str:
    c = 0
    for ch in body:
        c ^= ord(ch)
    return f"${body}*{c:02X}"


def hms(t_unix: float, decimals: int = 3) -> str:
    t = dt.datetime.fromtimestamp(round(t_unix, decimals), dt.timezone.utc)
    frac = f"{t.microsecond / 1e6:.{decimals}f}"[1:]
    return t.strftime("%H%M%S") + frac


def ddmmyy(t_unix: float) -> str:
    return dt.datetime.fromtimestamp(t_unix, dt.timezone.utc).strftime("%d%m%y")


def lat_field(lat_deg: float) -> tuple[str, str]:
    a = abs(lat_deg)
    d = int(a)
    m = (a - d) * 60.0
    if round(m, 6) >= 60.0:
        d, m = d + 1, 0.0
    return f"{d:02d}{m:09.6f}", ("N" if lat_deg >= 0 else "S")


def lon_field(lon_deg: float) -> tuple[str, str]:
    a = abs(lon_deg)
    d = int(a)
    m = (a - d) * 60.0
    if round(m, 6) >= 60.0:
        d, m = d + 1, 0.0
    return f"{d:03d}{m:09.6f}", ("E" if lon_deg >= 0 else "W")


def gga(t, lat, lon, alt_msl, sep, quality=1, nsat=12, hdop=0.8, talker="GN"):
    la, ns = lat_field(lat)
    lo, ew = lon_field(lon)
    return cs(f"{talker}GGA,{hms(t)},{la},{ns},{lo},{ew},{quality},{nsat:02d},{hdop:.2f},{alt_msl:.3f},M,"
              f"{sep:.1f},M,,")


def gns(t, lat, lon, alt_msl, sep, mode="AA", nsat=12, hdop=0.8, talker="GN"):
    """GNS (multi-constellation fix): mode one letter per constellation; altitude MSL [m]."""
    la, ns = lat_field(lat)
    lo, ew = lon_field(lon)
    return cs(f"{talker}GNS,{hms(t)},{la},{ns},{lo},{ew},{mode},{nsat:02d},{hdop:.1f},{alt_msl:.3f},{sep:.3f},,")


def rmc(t, lat, lon, speed_mps, course_deg, status="A", talker="GN"):
    la, ns = lat_field(lat)
    lo, ew = lon_field(lon)
    kn = speed_mps / (1852.0 / 3600.0)
    crs = "" if course_deg is None else f"{course_deg % 360.0:.3f}"
    return cs(f"{talker}RMC,{hms(t)},{status},{la},{ns},{lo},{ew},{kn:.4f},{crs},{ddmmyy(t)},,,A")


def vtg(speed_mps, course_deg, talker="GN"):
    kn = speed_mps / (1852.0 / 3600.0)
    kmh = speed_mps * 3.6
    return cs(f"{talker}VTG,{course_deg % 360.0:.3f},T,,M,{kn:.4f},N,{kmh:.4f},K,A")


def gsa(pdop=1.5, hdop=0.8, vdop=1.3, talker="GN"):
    return cs(f"{talker}GSA,A,3,02,05,06,09,12,17,19,25,,,,,{pdop:.2f},{hdop:.2f},{vdop:.2f}")


def gst(t, std_lat, std_lon, std_alt, talker="GN"):
    rms = float(np.sqrt((std_lat**2 + std_lon**2) / 2))
    return cs(f"{talker}GST,{hms(t)},{rms:.3f},{max(std_lat, std_lon):.3f},{min(std_lat, std_lon):.3f},0.0,"
              f"{std_lat:.3f},{std_lon:.3f},{std_alt:.3f}")


def zda(t, talker="GP"):
    d = dt.datetime.fromtimestamp(t, dt.timezone.utc)
    return cs(f"{talker}ZDA,{hms(t)},{d.day:02d},{d.month:02d},{d.year:04d},00,00")


def comma2k19_nmea(csv_path) -> tuple[str, np.ndarray]:
    """Return (NMEA text, the CSV rows used: utc_s, lat, lon, alt, speed, bearing)."""
    v = np.genfromtxt(csv_path, delimiter=",", names=True)
    rows = np.column_stack([v["utc_ms"] / 1000.0, v["lat_deg"], v["lon_deg"], v["alt_m"], v["speed_mps"],
                            v["bearing_deg"]])
    out = []
    for t, la, lo, alt, spd, brg in rows:
        out += [rmc(t, la, lo, spd, brg), vtg(spd, brg), gga(t, la, lo, alt - GEOID_SEP_SF, GEOID_SEP_SF),
                gsa()]
    return "\r\n".join(out) + "\r\n", rows


def husky_nmea(csv_path, n: int | None = None) -> tuple[str, np.ndarray]:
    """Return (NMEA text, rows: t_header_s, lat, lon, alt, std_n, std_e, std_u)."""
    v = np.genfromtxt(csv_path, delimiter=",", names=True)
    rows = np.column_stack([v["t_header_s"], v["lat_deg"], v["lon_deg"], v["alt_m"], np.sqrt(v["cov_n_m2"]),
                            np.sqrt(v["cov_e_m2"]), np.sqrt(v["cov_u_m2"])])
    if n is not None:
        rows = rows[:n]
    out = []
    for t, la, lo, alt, sn, se, su in rows:
        out += [gga(t, la, lo, alt - GEOID_SEP_BOSTON, GEOID_SEP_BOSTON, quality=2, nsat=9, hdop=1.1, talker="GP"),
                gst(t, sn, se, su, talker="GP"), zda(t, talker="GP")]
    return "\n".join(out) + "\n", rows
