"""NMEA 0183 reader: logs written from real fixes (comma2k19 u-blox, Husky SBAS) with correct
checksums (tests/_nmea_writer.py), epochs/dates/sigmas/velocity, and malformed input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import _nmea_writer as w
from terranav.core.exceptions import InputError
from terranav.io import nmea

COMMA = "comma2k19_example_segment"
HUSKY = "robot_localization_husky_test1"


@pytest.fixture
def comma(shared_data):
    return w.comma2k19_nmea(shared_data(COMMA) / "gnss_ublox_fix.csv")


def _err(text, **kw) -> InputError:
    with pytest.raises(InputError) as e:
        nmea.read_nmea("log.nmea", text=text, **kw)
    return e.value


def _lines(*sentences):
    return "\n".join(sentences) + "\n"


T0 = 1533226488.299     # 2018-08-02 16:14:48.299 UTC


def _epoch(t, lat=37.721, lon=-122.4723, alt=33.4, spd=8.0, crs=2.0, talker="GN"):
    return [w.rmc(t, lat, lon, spd, crs, talker=talker), w.vtg(spd, crs, talker=talker),
            w.gga(t, lat, lon, alt - w.GEOID_SEP_SF, w.GEOID_SEP_SF, talker=talker), w.gsa(talker=talker)]


def test_checksum_and_sentence():
    # published example sentence (NMEA reference manuals): checksum 47
    body = "GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"
    assert nmea.checksum(body) == 0x47
    assert nmea.make_sentence(body) == "$" + body + "*47"


def test_comma2k19_fixes_round_trip(comma, tmp_path):
    text, rows = comma
    p = tmp_path / "ublox.nmea"
    p.write_bytes(text.encode())
    r = nmea.read_nmea(p)
    g = r.gnss
    assert len(g) == len(rows) == 579
    assert r.report.n_read == 579 and r.report.n_returned == 579
    assert set(r.report.counts) == {"gap"} and r.report.counts["gap"] == 19   # real missing u-blox fixes
    # position: 6 decimals of minutes = 1.7e-8 deg
    assert np.max(np.abs(np.degrees(g.lla[:, 0]) - rows[:, 1])) < 1e-8
    assert np.max(np.abs(np.degrees(g.lla[:, 1]) - rows[:, 2])) < 1e-8
    assert np.max(np.abs(g.lla[:, 2] - rows[:, 3])) < 1.5e-3          # MSL + separation = CSV height
    # time: UNIX seconds from the RMC date and the GGA time of day
    assert np.max(np.abs(g.t - rows[:, 0])) < 1e-6
    assert "UNIX" in g.time_base
    # velocity from speed and course
    c = np.radians(rows[:, 5])
    assert np.allclose(g.vel_n[:, 0], rows[:, 4] * np.cos(c), atol=2e-4)
    assert np.allclose(g.vel_n[:, 1], rows[:, 4] * np.sin(c), atol=2e-4)
    assert np.all(g.vel_n[:, 2] == 0.0) and np.allclose(g.vel_std, [0.2, 0.2, 0.5])
    # sigmas from HDOP 0.8 and VDOP 1.3 with UERE 3 m
    assert np.allclose(g.std_ned, [3 * 0.8 / math.sqrt(2), 3 * 0.8 / math.sqrt(2), 3 * 1.3])
    assert set(r.std_source) == {"dop"}
    assert np.all(r.fix_quality == 1) and np.all(r.num_sats == 12) and np.allclose(r.hdop, 0.8)
    assert np.allclose(r.pdop, 1.5) and np.allclose(r.vdop, 1.3) and np.all(r.fix_type == 3)
    assert set(r.talker) == {"GN"}
    assert r.line[0] == 3 and r.line[1] == 7
    # UERE configurable
    r2 = nmea.read_nmea(p, uere_m=5.0)
    assert np.allclose(r2.gnss.std_ned[:, 2], 6.5)


def test_husky_gst_and_zda(shared_data):
    text, rows = w.husky_nmea(shared_data(HUSKY) / "gps_fix.csv")
    r = nmea.read_nmea("husky.nmea", text=text)
    g = r.gnss
    assert len(g) == 989 and r.report.clean
    assert np.allclose(g.std_ned, rows[:, 4:7], atol=1e-3)        # GST sigmas win over HDOP
    assert set(r.std_source) == {"gst"}
    assert np.max(np.abs(g.t - rows[:, 0])) < 6e-4                # written with ms resolution
    assert np.all(r.fix_quality == 2) and np.all(r.num_sats == 9) and set(r.talker) == {"GP"}
    assert g.vel_n is None and not r.vel_valid.any()
    assert np.max(np.abs(np.degrees(g.lla[:, :2]) - rows[:, 1:3])) < 1e-8


def test_midnight_rollover_and_dates():
    t_mid = 1533254400.0         # 2018-08-03 00:00:00 UTC
    ts = [t_mid - 1.0, t_mid - 0.5, t_mid, t_mid + 0.5]
    sents = []
    for k, t in enumerate(ts):
        e = _epoch(t)
        if k > 0:
            e = e[1:]            # the RMC (the only date) only in the first epoch
        sents += e
    r = nmea.read_nmea("x", text=_lines(*sents))
    assert np.allclose(r.gnss.t, ts, atol=1e-6)
    # without any date: seconds since 00:00 of the first day, continuing past 86400
    nodate = [s for s in sents if "RMC" not in s]
    r = nmea.read_nmea("x", text=_lines(*nodate))
    assert np.allclose(r.gnss.t, [86399.0, 86399.5, 86400.0, 86400.5])
    assert "no date" in r.gnss.time_base
    r = nmea.read_nmea("x", text=_lines(*nodate), date="2018-08-02")
    assert np.allclose(r.gnss.t, ts)
    e = _err(_lines(*sents), date="2018-08-05")
    assert e.field == "date"
    # an RMC after midnight that repeats the old date is inconsistent
    bad = sents + [w.rmc(t_mid + 1.0, 37.7, -122.4, 8.0, 2.0).replace("030818", "020818")]
    bad[-1] = w.cs(bad[-1][1:-3])
    e = _err(_lines(*bad))
    assert e.field == "date" and e.line == len(bad)


def test_dropped_epochs_are_counted():
    sents = [w.vtg(8.0, 2.0)]                                                  # orphan
    sents += _epoch(T0)
    sents += [w.cs("GPGSV,3,1,11,03,03,111,00,04,15,270,00,06,01,010,00,13,06,292,00"), w.cs("GPTXT,01,01,02,hello")]
    sents += _epoch(T0 + 0.1)
    sents.append(sents[-1])                                                    # exact repeat
    e2 = _epoch(T0 + 0.2)
    e2[2] = e2[2].replace(",1,12,", ",0,12,")                                 # fix quality 0
    e2[2] = w.cs(e2[2][1:-3])
    sents += e2
    e3 = _epoch(T0 + 0.3)
    e3[0] = w.cs(e3[0][1:-3].replace(",A,", ",V,", 1))                        # RMC void
    sents += e3
    sents += [w.rmc(T0 + 0.4, 37.7, -122.4, 8.0, 2.0)]                        # no GGA
    sents += _epoch(T0 + 0.5)
    r = nmea.read_nmea("x", text=_lines(*sents))
    c = r.report.counts
    assert c["orphan"] == 1 and c["duplicate_sentence"] == 1 and c["no_fix"] == 1 and c["rmc_void"] == 1
    assert c["no_gga"] == 1 and c["ignored_GSV"] == 1 and c["ignored_TXT"] == 1
    assert r.report.n_read == 6 and r.report.n_returned == 3
    assert np.allclose(r.gnss.t - T0, [0.0, 0.1, 0.5])
    assert any("line 1" in s for s in r.report.issues)
    assert any("line 12" in s and "repeat" in s for s in r.report.issues)


def test_partial_velocity_and_quality_mapping():
    a = _epoch(T0)
    b = [s for s in _epoch(T0 + 1.0) if "RMC" not in s and "VTG" not in s]
    r = nmea.read_nmea("x", text=_lines(*a, *b))
    assert r.gnss.vel_n is None and r.vel_valid.tolist() == [True, False]
    assert r.report.counts["velocity_missing"] == 1
    assert np.isfinite(r.vel_n[0]).all()
    # RTK fixes: one UERE for all is flagged; a per-quality mapping is used as given
    rtk = [s if "GGA" not in s else w.cs(s[1:-3].replace(",1,12,", ",4,12,")) for s in a]
    r = nmea.read_nmea("x", text=_lines(*rtk))
    assert r.report.counts["rtk_dop_sigma"] == 1
    r = nmea.read_nmea("x", text=_lines(*rtk), uere_m={1: 3.0, 4: 0.02})
    assert np.allclose(r.gnss.std_ned[0], [0.02 * 0.8 / math.sqrt(2)] * 2 + [0.02 * 1.3])
    e = _err(_lines(*rtk), uere_m={1: 3.0})
    assert e.field == "GGA.gps_qual"
    # standstill: speed 0 with an empty course is a zero velocity
    z = [w.rmc(T0, 37.7, -122.4, 0.0, None), w.gga(T0, 37.7, -122.4, 10.0, -30.0)]
    r = nmea.read_nmea("x", text=_lines(*z))
    assert np.array_equal(r.gnss.vel_n[0], [0.0, 0.0, 0.0])


def test_no_geoid_separation_noted():
    s = w.cs(f"GPGGA,{w.hms(T0)},3743.25,N,12228.33,W,1,08,0.9,30.0,M,,M,,")
    r = nmea.read_nmea("x", text=_lines(s), date="2018-08-02")
    assert r.gnss.lla[0, 2] == 30.0 and any("MSL" in n for n in r.report.notes)


# --- malformed input: file, line and field named -----------------------------------------
def _good(n=3):
    out = []
    for k in range(n):
        out += _epoch(T0 + 0.1 * k)
    return out


def _replace_field(sentence, index, value, fix_checksum=True):
    body = sentence[1:sentence.rindex("*")]
    parts = body.split(",")
    parts[index] = value
    body = ",".join(parts)
    return w.cs(body) if fix_checksum else "$" + body + sentence[sentence.rindex("*"):]


def test_bad_checksum():
    s = _good()
    s[6] = s[6].replace("3743", "3744")                 # GGA of epoch 2 corrupted, checksum kept
    e = _err(_lines(*s))
    assert e.line == 7 and e.field == "checksum" and "mismatch" in e.message
    assert "log.nmea" in str(e) and "line 7" in str(e)
    r = nmea.read_nmea("log.nmea", text=_lines(*s), on_error="skip")
    assert r.report.counts["bad_sentence"] == 1 and any("line 7" in x for x in r.report.issues)
    assert len(r.gnss) == 2 and r.report.counts["no_gga"] == 1


def test_missing_and_malformed_checksum():
    s = _good()
    s[2] = s[2][: s[2].rindex("*")]
    e = _err(_lines(*s))
    assert e.line == 3 and e.field == "checksum" and "missing" in e.message
    assert len(nmea.read_nmea("x", text=_lines(*s), require_checksum=False).gnss) == 3
    s = _good()
    s[2] = s[2][:-2] + "G1"
    assert _err(_lines(*s)).field == "checksum"


def test_truncated_sentence():
    s = _good()
    s[2] = s[2][:30]                                      # cut mid-sentence: checksum gone
    e = _err(_lines(*s))
    assert e.line == 3 and e.field == "checksum"
    # truncated but re-checksummed (a writer that dropped fields): wrong field count
    s = _good()
    body = s[2][1:].split(",")[:7]
    s[2] = w.cs(",".join(body))
    e = _err(_lines(*s))
    assert e.line == 3 and e.field == "GGA.altitude" and "empty" in e.message


@pytest.mark.parametrize("index, value, field", [
    (9, "abc", "GGA.altitude"),           # text in a numeric field
    (9, "nan", "GGA.altitude"),           # NaN
    (7, "1x", "GGA.num_sats"),
    (6, "x", "GGA.gps_qual"),
    (2, "3760.5", "GGA.lat"),             # 60 minutes
    (2, "37a3.25", "GGA.lat"),
    (3, "Q", "GGA.lat_dir"),
    (10, "F", "GGA.altitude_units"),      # wrong unit
    (1, "256161.0", "GGA.timestamp"),
])
def test_bad_gga_field(index, value, field):
    s = _good()
    s[6] = _replace_field(s[6], index, value)
    e = _err(_lines(*s))
    assert e.line == 7 and e.field == field, str(e)


@pytest.mark.parametrize("sentence_index, index, value, field", [
    (4, 7, "-3", "RMC.spd_over_grnd"),
    (4, 8, "400", "RMC.true_course"),
    (4, 9, "320818", "RMC.datestamp"),
    (4, 2, "X", "RMC.status"),
    (5, 8, "M", "VTG.spd_over_grnd_kmph_sym"),
    (7, 17, "inf", "GSA.vdop"),
])
def test_bad_other_fields(sentence_index, index, value, field):
    s = _good()
    s[sentence_index] = _replace_field(s[sentence_index], index, value)
    e = _err(_lines(*s))
    assert e.line == sentence_index + 1 and e.field == field, str(e)


def test_time_backwards_and_conflicting_gga():
    s = _good(2) + _epoch(T0 + 0.05)
    e = _err(_lines(*s))
    assert e.line == 9 and "backwards" in e.message and e.field == "RMC.timestamp"
    s = _good(1)
    s.append(w.gga(T0, 37.8, -122.4, 10.0, -30.0))
    e = _err(_lines(*s))
    assert e.line == 5 and "second" in e.message


def test_empty_and_non_nmea_files(tmp_path):
    assert _err("").line == 1
    assert "empty" in _err("\n\n").message
    e = _err("t,lat,lon\n1,2,3\n")
    assert e.line == 1 and "NMEA" in e.message
    e = _err(_lines(w.vtg(8.0, 2.0), w.gsa()))
    assert "time-stamped" in e.message
    p = tmp_path / "bin.nmea"
    p.write_bytes(b"$GPGGA,\xff\xfe\n")
    e = _err_path(p)
    assert e.line == 1 and "UTF-8" in e.message
    with pytest.raises(InputError):
        nmea.read_nmea(tmp_path / "missing.nmea")


def _err_path(p) -> InputError:
    with pytest.raises(InputError) as e:
        nmea.read_nmea(p)
    return e.value


def test_no_usable_fix():
    s = [_replace_field(x, 6, "0") if "GGA" in x else x for x in _good(2)]
    e = _err(_lines(*s))
    assert "no usable fix" in e.message


def test_bad_options():
    s = _lines(*_good(1))
    assert _err(s, on_error="ignore").field == "on_error"
    assert _err(s, uere_m=-1).field == "uere_m"
    assert _err(s, date="02/08/2018").field == "date"


# --- GNS (multi-constellation fix) --------------------------------------------------------
def test_gns_gives_the_same_fixes_as_gga():
    """A receiver that writes GNS instead of GGA: same positions, heights, times and DOP sigmas."""
    ts = [T0 + 0.1 * k for k in range(5)]
    with_gga = [s for k, t in enumerate(ts) for s in _epoch(t, lat=37.721 + 1e-5 * k)]
    with_gns = []
    for k, t in enumerate(ts):
        for s in _epoch(t, lat=37.721 + 1e-5 * k):
            with_gns.append(w.gns(t, 37.721 + 1e-5 * k, -122.4723, 33.4 - w.GEOID_SEP_SF, w.GEOID_SEP_SF)
                            if "GGA" in s else s)
    a = nmea.read_nmea("x", text=_lines(*with_gga))
    b = nmea.read_nmea("x", text=_lines(*with_gns))
    np.testing.assert_array_equal(b.gnss.t, a.gnss.t)
    np.testing.assert_allclose(b.gnss.lla, a.gnss.lla, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.gnss.std_ned, a.gnss.std_ned, rtol=0, atol=1e-12)
    assert b.report.counts["position_from_gns"] == 5 and "ignored_GNS" not in b.report.counts
    assert b.fix_quality.tolist() == [1] * 5
    # with both, the GGA is used
    both = [s for t in ts[:2] for s in _epoch(t)] + [w.gns(ts[0], 10.0, 10.0, 0.0, 0.0)]
    both = both[:4] + [both[-1]] + both[4:-1]
    r = nmea.read_nmea("x", text=_lines(*both))
    assert np.allclose(np.degrees(r.gnss.lla[:, 0]), 37.721) and "position_from_gns" not in r.report.counts


@pytest.mark.parametrize("mode, quality", [("RA", 4), ("AF", 5), ("DN", 2), ("NA", 1), ("EE", 6), ("NN", 0)])
def test_gns_mode_indicator_gives_the_best_constellation_quality(mode, quality):
    s = w.gns(T0, 37.7, -122.4, 10.0, -30.0, mode=mode)
    if quality in nmea.DEFAULT_ACCEPT_QUALITY:
        r = nmea.read_nmea("x", text=_lines(s), date="2018-08-02")
        assert r.fix_quality.tolist() == [quality]
    else:
        r = nmea.read_nmea("x", text=_lines(s, w.gns(T0 + 1, 37.7, -122.4, 10.0, -30.0)), date="2018-08-02")
        assert r.report.counts["no_fix"] == 1 and len(r.gnss) == 1
        assert any("GNS fix quality" in i for i in r.report.issues)


def test_bad_gns_fields_name_the_field():
    e = _err(_lines(w.gns(T0, 37.7, -122.4, 10.0, -30.0, mode="AX")), date="2018-08-02")
    assert e.field == "GNS.mode_indicator" and e.line == 1
    bad = w.cs(w.gns(T0, 37.7, -122.4, 10.0, -30.0)[1:-3].replace(",10.000,", ",1e9,"))
    e = _err(_lines(w.gns(T0 - 1, 37.7, -122.4, 10.0, -30.0), bad), date="2018-08-02")
    assert e.field == "GNS.altitude" and e.line == 2
