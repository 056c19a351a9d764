"""The TOML run configuration: the example validates, datasheet units become SI, and
every kind of mistake ends in one ConfigError line naming the key."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from terranav.config import EXAMPLE, load_config, parse_config
from terranav.core.exceptions import ConfigError

BASE = {
    "run": {"mode": "gnss-ins"},
    "inputs": {"imu": {"format": "kfgins", "path": "imu.txt"}, "gnss": {"format": "kfgins", "path": "gnss.txt"},
               "reference": {"format": "kfgins", "path": "truth.nav"}},
    "imu": {"arw_deg_sqrth": 0.3, "vrw_mps_sqrth": 0.06, "gyro_bias_dph": 6.0, "accel_bias_mg": 0.5,
            "corr_time_s": 7200.0},
}


def _with(**patch):
    import copy
    d = copy.deepcopy(BASE)
    for dotted, v in patch.items():
        keys = dotted.split("__")
        cur = d
        for k in keys[:-1]:
            cur = cur.setdefault(k, {})
        cur[keys[-1]] = v
    return d


def test_example_is_complete_and_valid():
    cfg = parse_config(tomllib.loads(EXAMPLE), base_dir="/work/main/examples")
    assert cfg.run.mode == "gnss-ins-odo"
    # every section of the schema appears in the example
    for section in ("[run]", "[inputs.imu]", "[inputs.gnss]", "[inputs.odometer]", "[inputs.reference]", "[imu]",
                    "[gnss]", "[odometer]", "[filter]", "[outages]", "[output]"):
        assert section in EXAMPLE
    fc = cfg.filter_config()
    assert fc.use_nhc and fc.estimate_odometer_scale and fc.estimate_mounting


def test_datasheet_units_converted_to_si():
    cfg = parse_config(_with(filter__init_att_std_deg=[1.0, 2.0, 3.0], gnss__lever_arm_m=[0.1, -0.2, -0.3],
                             odometer__mounting_sigma_deg=4.0, imu__init_gyro_bias_dph=[3.6, 0, 0]))
    fc = cfg.filter_config()
    n = fc.noise
    assert n.gyro_arw == pytest.approx(0.3 * np.pi / 180 / 60)        # deg/sqrt(h) -> rad/sqrt(s)
    assert n.accel_vrw == pytest.approx(0.06 / 60)                     # m/s/sqrt(h) -> m/s/sqrt(s)
    assert n.gyro_bias_sigma == pytest.approx(6.0 * np.pi / 180 / 3600)
    assert n.accel_bias_sigma == pytest.approx(0.5e-3 * 9.80665)
    assert n.gyro_bias_tau == pytest.approx(7200.0)
    assert fc.init_att_std == pytest.approx(np.radians([1.0, 2.0, 3.0]))
    assert fc.lever_arm_gnss_b == pytest.approx([0.1, -0.2, -0.3])
    assert fc.mounting_sigma == pytest.approx(np.radians(4.0))
    assert fc.init_gyro_bias[0] == pytest.approx(np.radians(3.6) / 3600)
    assert not fc.use_nhc          # gnss-ins: no odometer, no constraints unless asked


def test_preset_gives_the_preset_noise():
    from terranav.core.imu import IMU_PRESETS, filter_noise
    d = _with()
    d["imu"] = {"preset": "tactical"}
    fc = parse_config(d).filter_config()
    assert fc.noise.gyro_arw == pytest.approx(filter_noise(IMU_PRESETS["tactical"], scale_factors=False).gyro_arw)


@pytest.mark.parametrize("patch, key, words", [
    ({"filter__gate_probabilty": 0.99}, "filter.gate_probabilty", "unknown key"),
    ({"run__mode": "gps-ins"}, "run.mode", "expected"),
    ({"filter__gate_probability": 2.0}, "filter.gate_probability", "in (0.5, 1], got 2.0"),
    ({"filter__init_pos_std_m": [1.0, 2.0]}, "filter.init_pos_std_m", ""),
    ({"imu__arw_deg_sqrth": "lots"}, "imu.arw_deg_sqrth", ""),
    ({"inputs__imu__format": "csvv"}, "inputs.imu.format", "expected one of"),
    ({"run__time_offset": "guess"}, "run.time_offset", ""),
    ({"outages__every_s": 180.0}, "outages", "length_s is required"),
    ({"inputs__gnss__velocity_clock": "imu"}, "inputs.gnss.velocity_clock", "only [inputs.reference]"),
    ({"inputs__reference__velocity_clock": "gps"}, "inputs.reference.velocity_clock", ""),
])
def test_bad_keys_name_the_key(patch, key, words):
    with pytest.raises(ConfigError) as ei:
        parse_config(_with(**patch), source="cfg.toml")
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith("cfg.toml:")
    assert key.split(".")[0] in msg and (key in msg or key == "outages")
    assert words in msg


def test_missing_requirements_are_explained():
    d = _with()
    del d["inputs"]["gnss"]
    with pytest.raises(ConfigError, match="mode 'gnss-ins' needs \\[inputs.gnss\\]"):
        parse_config(d)
    d = _with()
    del d["imu"]
    with pytest.raises(ConfigError, match="needs the \\[imu\\] sensor model"):
        parse_config(d)
    d = _with()
    d["imu"] = {"arw_deg_sqrth": 0.3}
    with pytest.raises(ConfigError, match="missing: vrw_mps_sqrth, gyro_bias_dph, accel_bias_mg"):
        parse_config(d)


def test_load_config_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
    p = tmp_path / "empty.toml"
    p.write_text("")
    with pytest.raises(ConfigError, match="empty configuration file"):
        load_config(p)
    p.write_text("[run\nmode = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(p)
    p.write_text('[run]\nmode = "gnss"\n[inputs.gnss]\nformat = "kfgins"\npath = "g.txt"\n')
    cfg = load_config(p)
    assert cfg.path_of("gnss") == tmp_path.resolve() / "g.txt"   # relative to the config file


def test_outage_spec():
    assert parse_config(_with(outages__intervals=[[30.0, 60.0]])).outages.spec() == [(30.0, 60.0)]
    assert parse_config(_with(outages__every_s=180.0, outages__length_s=60.0)).outages.spec() == \
        {"length": 60.0, "every": 180.0}
