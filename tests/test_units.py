"""terranav.core.units: every constant against an independent value (scipy.constants or the
published definition), and every datasheet key of the one table round-tripping
run configuration -> FilterConfig -> tuning names -> configuration value."""

from __future__ import annotations

import copy
import math
import warnings

import numpy as np
import pytest
from scipy import constants as sc

from terranav.core import units
from terranav.config import parse_config
from terranav.core.exceptions import ConfigError
from terranav.core.filter_config import FilterConfig, ImuNoise


@pytest.mark.parametrize("name, expected", [
    ("DEG", sc.degree),                                   # pi / 180
    ("D2R", sc.degree),
    ("RAD2DEG", 1.0 / sc.degree),
    ("ARCMIN", sc.arcminute),
    ("ARCSEC", sc.arcsecond),
    ("MINUTE", sc.minute),
    ("HOUR", sc.hour),
    ("DEG_PER_S", sc.degree),
    ("DEG_PER_H", sc.degree / sc.hour),
    ("DEG_PER_SQRT_H", sc.degree / math.sqrt(sc.hour)),    # deg/sqrt(h) -> rad/sqrt(s)
    ("DEG_PER_H_SQRT_H", sc.degree / sc.hour / math.sqrt(sc.hour)),
    ("MPS_PER_SQRT_H", 1.0 / math.sqrt(sc.hour)),
    ("MPS_PER_H_SQRT_H", 1.0 / sc.hour / math.sqrt(sc.hour)),
    ("G0", sc.g),                                          # 9.80665 m/s^2 (CGPM 1901)
    ("MG", sc.milli * sc.g),
    ("UG", sc.micro * sc.g),
    ("GAL", sc.centi),                                     # 1 Gal = 1 cm/s^2
    ("MGAL", sc.milli * sc.centi),
    ("PPM", sc.micro),
    ("KMH", sc.kmh),
    ("KNOT", sc.knot),
    ("MPH", sc.mph),
    ("RPM", 2.0 * sc.pi / sc.minute),
    ("TESLA", 1.0),
    ("MICROTESLA", sc.micro),
    ("NANOTESLA", sc.nano),
    ("GAUSS", 1e-4),                                       # CGS: 1 G = 1e-4 T
])
def test_constant_matches_independent_value(name, expected):
    assert getattr(units, name) == pytest.approx(expected, rel=1e-15, abs=0.0)


def test_published_literals():
    # values as printed in datasheets / standards, not derived from the module
    assert units.G0 == 9.80665
    assert 1.0 * units.DEG_PER_H == pytest.approx(4.84813681109536e-06, rel=1e-14)     # 1 deg/h in rad/s
    assert 1.0 * units.DEG_PER_SQRT_H == pytest.approx(2.908882086657216e-04, rel=1e-14)
    assert units.KNOT == pytest.approx(0.514444444444, rel=1e-12)
    assert units.MPH == pytest.approx(0.44704, rel=1e-15)


def test_old_module_names_still_importable():
    from terranav.estimation import align, calibration
    from terranav.analysis import evaluate
    from terranav.engine import health
    from terranav.core import imu
    from terranav.core.filter_config import D2R
    from terranav.io import kfgins, nmea, table
    from terranav.engine.navigator import D2R as nav_d2r

    assert D2R == nav_d2r == align.D2R == health.D2R == kfgins.D2R == table.D2R == units.DEG
    assert calibration.DPH == imu.DEG_PER_H == kfgins.DEG_PER_H == units.DEG_PER_H
    assert calibration.G0 == imu.G0 == table.G0 == units.G0 and calibration.MG == imu.MG == units.MG
    assert nmea.KNOT == units.KNOT and nmea.KMH == units.KMH and evaluate.RAD2DEG == units.RAD2DEG
    assert table.UNITS["rate"]["deg/h"] == units.DEG_PER_H and table.UNITS["speed"]["kn"] == units.KNOT


def test_table_keys_are_consistent():
    fields = set(FilterConfig.__dataclass_fields__)
    nfields = set(ImuNoise.__dataclass_fields__)
    for key, st in units.SETTINGS.items():
        assert st.key == key and st.factor > 0 and st.unit and st.si_unit
        for f in st.fields:
            assert (f[len("noise."):] in nfields) if f.startswith("noise.") else (f in fields), (key, f)
        if st.replaced_by is not None:
            cur = units.SETTINGS[st.replaced_by]
            assert cur.replaced_by is None and cur.fields == st.fields
            assert units.same_setting(key) == units.same_setting(st.replaced_by)
    assert units.same_setting("imu.corr_time_h") == ("imu.corr_time_s", "imu.corr_time_h")
    with pytest.raises(KeyError, match="not a configuration key"):
        units.setting("imu.no_such_key")


def test_to_si_from_si():
    assert units.to_si("imu.gyro_bias_dph", 36.0) == pytest.approx(36.0 * sc.degree / sc.hour)
    assert units.to_si("filter.init_att_std_deg", [1, 2, 3]) == pytest.approx(np.radians([1, 2, 3]))
    assert isinstance(units.to_si("filter.init_att_std_deg", (1, 2, 3)), list)
    assert units.from_si("imu.corr_time_h", 7200.0) == pytest.approx(2.0)
    a = np.array([0.1, 0.2, 0.3])
    assert np.allclose(units.from_si("imu.accel_bias_mg", units.to_si("imu.accel_bias_mg", a)), a)


# ---------------------------------------------------------------------------------------- round trip
BASE = {
    "run": {"mode": "gnss-ins-odo"},
    "inputs": {"imu": {"format": "kfgins", "path": "imu.txt"}, "gnss": {"format": "kfgins", "path": "gnss.txt"},
               "odometer": {"format": "table", "path": "odo.csv", "table": {"columns": {"t": "time", "speed": "speed"}}},
               "reference": {"format": "kfgins", "path": "truth.nav"}},
    "imu": {"arw_deg_sqrth": 0.3, "vrw_mps_sqrth": 0.06, "gyro_bias_dph": 6.0, "accel_bias_mg": 0.5},
}
#: a value for each key, different from its default (vectors as their TOML arrays)
VALUES = {
    "imu.arw_deg_sqrth": 0.37, "imu.vrw_mps_sqrth": 0.071, "imu.gyro_bias_dph": 7.3, "imu.accel_bias_mg": 1.9,
    "imu.corr_time_s": 1234.5, "imu.corr_time_h": 0.75, "imu.accel_corr_time_s": 17.5, "imu.gyro_scale_ppm": 321.0, "imu.accel_scale_ppm": 123.0,
    "imu.init_gyro_bias_dph": [3.6, -7.2, 1.0], "imu.init_accel_bias_mg": [0.5, -0.25, 2.0],
    "gnss.lever_arm_m": [0.1, -0.2, -0.3], "gnss.vel_sigma_mps": 0.23,
    "odometer.lever_arm_m": [-1.0, 0.5, 0.3], "odometer.sigma_mps": 0.07,
    "odometer.nhc_sigma_lateral_mps": 0.41, "odometer.nhc_sigma_vertical_mps": 0.17, "odometer.nhc_rate_hz": 7.0,
    "odometer.max_rate_hz": 12.5, "gnss.max_rate_hz": 2.5, "gnss.time_offset_s": -0.35, "odometer.scale_sigma": 0.013, "odometer.mounting_sigma_deg": 3.3,
    "odometer.mounting_pitch_yaw_deg": [1.5, -2.5], "filter.gate_probability": 0.999,
    "filter.init_pos_std_m": [0.3, 0.4, 0.9], "filter.init_vel_std_mps": [0.02, 0.03, 0.04],
    "filter.init_att_std_deg": [0.2, 0.3, 1.7], "filter.time_offset_sigma_s": 0.05, "filter.zupt_sigma_mps": 0.03,
    "filter.zaru_sigma_dps": 0.7, "filter.standstill_speed_mps": 0.08,
}


#: SI per unit of each key, written out independently of the table (scipy.constants)
_D, _H = sc.degree, sc.hour
FACTORS = {
    "imu.arw_deg_sqrth": _D / math.sqrt(_H), "imu.vrw_mps_sqrth": 1.0 / math.sqrt(_H), "imu.gyro_bias_dph": _D / _H,
    "imu.accel_bias_mg": sc.g / 1000.0, "imu.corr_time_s": 1.0, "imu.corr_time_h": _H, "imu.gyro_scale_ppm": 1e-6,
    "imu.accel_scale_ppm": 1e-6, "imu.init_gyro_bias_dph": _D / _H, "imu.init_accel_bias_mg": sc.g / 1000.0,
    "odometer.mounting_sigma_deg": _D, "odometer.mounting_pitch_yaw_deg": _D, "filter.init_att_std_deg": _D,
    "filter.zaru_sigma_dps": _D,
}


def test_every_table_key_has_a_round_trip_value():
    assert set(VALUES) == set(units.SETTINGS)
    for key, st in units.SETTINGS.items():
        assert st.factor == pytest.approx(FACTORS.get(key, 1.0), rel=1e-15), key


def _cfg_with(key, value):
    d = copy.deepcopy(BASE)
    sec, name = key.split(".", 1)
    d.setdefault(sec, {})[name] = value
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return parse_config(d, base_dir="/nonexistent")


def _field(cfg, name):
    return getattr(cfg.noise, name[len("noise."):]) if name.startswith("noise.") else getattr(cfg, name)


@pytest.mark.parametrize("key", sorted(units.SETTINGS))
def test_key_round_trips_config_filterconfig_tuning(key):
    from terranav.estimation.tuning import CONFIG_PARAMS, TUNABLE, _explicit_imu

    st = units.SETTINGS[key]
    value = VALUES[key]
    cfg = _cfg_with(key, value)
    fc = cfg.filter_config()
    expected = np.asarray(value, float) * FACTORS.get(key, 1.0)
    for name in st.fields:
        # config -> FilterConfig: the field holds value * factor (an independent conversion)
        assert np.allclose(np.asarray(_field(fc, name), float), expected, rtol=1e-12, atol=0), (key, name)
        # ... which the configuration without the key does not hold: the key really set it
        base = _field(parse_config(BASE, base_dir="/nonexistent").filter_config(), name)
        assert base is None or not np.allclose(np.asarray(base, float), expected), (key, name)
    # the configuration reads back the value in the key's unit
    assert np.allclose(np.asarray(cfg.value_of(key), float), np.asarray(value, float), rtol=1e-12)
    # FilterConfig -> datasheet unit through the table
    back = units.from_si(key, np.asarray(_field(fc, st.fields[0]), float))
    assert np.allclose(back, np.asarray(value, float), rtol=1e-12)
    # tuning: the same key names the same fields
    if st.tunable:
        assert CONFIG_PARAMS[key] == st.fields and all(f in TUNABLE for f in st.fields)
    else:
        assert key not in CONFIG_PARAMS
    # an explicit [imu] written back by the tuner reproduces the noise fields
    if key.startswith("imu.") and st.fields[0].startswith("noise."):
        ds = _explicit_imu(fc.noise)
        cur = units.canonical_key(key)
        assert np.allclose(np.asarray(ds[cur.split(".", 1)[1]], float),
                           units.from_si(cur, np.asarray(_field(fc, st.fields[0]), float)), rtol=1e-12)


def test_batch_set_overrides_use_the_table():
    from terranav.batch import RunSpec
    from terranav.batch.tasks import filter_config_with, settings_overrides

    spec = RunSpec("kitti", {"drive_dir": "d"}).with_params(**{"imu.arw_deg_sqrth": 0.37,
                                                               "filter.init_att_std_deg": [0.2, 0.3, 1.7],
                                                               "filter.gate_probability": 0.999})
    assert spec.params["set"] == {"imu": {"arw_deg_sqrth": 0.37}, "filter": {"init_att_std_deg": [0.2, 0.3, 1.7]}}
    assert spec.params["filter"] == {"gate_probability": 0.999}     # the SI field's own name: unchanged
    fc = filter_config_with(FilterConfig(), settings_overrides(spec.params["set"]))
    assert fc.noise.gyro_arw == pytest.approx(0.37 * sc.degree / 60.0)
    assert fc.init_att_std == pytest.approx(np.radians([0.2, 0.3, 1.7]))
    # the same names as the run configuration give the same FilterConfig fields
    ref = _cfg_with("imu.arw_deg_sqrth", 0.37).filter_config()
    assert fc.noise.gyro_arw == pytest.approx(ref.noise.gyro_arw, rel=1e-15)
    with pytest.raises(ConfigError, match="set.run.mode"):
        settings_overrides({"run.mode": "ins"})


def test_corr_time_h_is_accepted_with_a_deprecation():
    with pytest.warns(FutureWarning, match="imu.corr_time_h is deprecated: use imu.corr_time_s"):
        cfg = parse_config({**BASE, "imu": {**BASE["imu"], "corr_time_h": 2.0}}, base_dir="/x")
    assert cfg.filter_config().noise.gyro_bias_tau == pytest.approx(7200.0)
    with pytest.raises(ConfigError, match="not both"), warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        parse_config({**BASE, "imu": {**BASE["imu"], "corr_time_h": 2.0, "corr_time_s": 7200.0}}, base_dir="/x")
    assert parse_config(BASE, base_dir="/x").filter_config().noise.accel_bias_tau == 3600.0   # default


def test_one_from_datasheet_time_convention():
    from terranav.core.imu import ImuErrorModel

    n = ImuNoise.from_datasheet(0.2, 0.1, 2.0, accel_bias_mg=2.5, corr_time_s=300.0)
    m = ImuErrorModel.from_datasheet(arw_deg_sqrth=0.2, vrw_mps_sqrth=0.1, gyro_bias_dph=2.0, accel_bias_mg=2.5,
                                     corr_time_s=300.0)
    assert n.gyro_bias_tau == n.accel_scale_tau == m.gyro_bias_corr_time == m.accel_bias_corr_time == 300.0
    assert n.gyro_arw == pytest.approx(m.gyro_arw, rel=1e-15) and n.accel_vrw == pytest.approx(m.accel_vrw, rel=1e-15)
    assert n.accel_bias_sigma == pytest.approx(m.accel_bias_sigma, rel=1e-15)
    with pytest.deprecated_call(match="corr_time_s"):
        old = ImuNoise.from_datasheet(0.2, 0.1, 2.0, accel_bias_mg=2.5, corr_time_h=300.0 / 3600.0)
    assert old.gyro_bias_tau == pytest.approx(300.0, rel=1e-15)
    with pytest.raises(Exception, match="not both"):
        ImuNoise.from_datasheet(0.2, 0.1, 2.0, accel_bias_mg=2.5, corr_time_h=1.0, corr_time_s=3600.0)


@pytest.mark.parametrize("kw, field", [
    ({"use_nhc": "yes"}, "filter.use_nhc"), ({"nhc_form": "ned"}, "filter.nhc_form"),
    ({"zupt_source": "wheel"}, "filter.zupt_source"), ({"noise": None}, "filter.noise"),
    ({"init_att_std": [0.1, 0.1]}, "filter.init_att_std"), ({"gate_probability": 1.5}, "filter.gate_probability"),
    ({"mounting_pitch_yaw": [0.0, 0.0, 0.0]}, "filter.mounting_pitch_yaw"),
])
def test_filterconfig_validated_at_construction(kw, field):
    with pytest.raises(ConfigError, match=f"^{field}: expected"):
        FilterConfig(**kw)


@pytest.mark.parametrize("kw, field", [
    ({"gyro_arw": -1.0}, "noise.gyro_arw"), ({"accel_vrw": [1e-3, 1e-3]}, "noise.accel_vrw"),
    ({"gyro_bias_tau": 0.0}, "noise.gyro_bias_tau"), ({"accel_scale_tau": float("nan")}, "noise.accel_scale_tau"),
])
def test_imunoise_validated_at_construction(kw, field):
    with pytest.raises(ConfigError, match=f"^{field}: expected"):
        ImuNoise(**kw)
    assert ImuNoise(gyro_bias_tau=np.inf).gyro_bias_tau == np.inf        # a random walk is allowed
