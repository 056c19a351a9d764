"""`terranav allan` and `terranav calibrate` read the IMU through a run configuration's
[inputs.imu] (issue #17 point 5): the same simulated recording as the tools' own CSV and as
a table in deg/s and g with other column names and a header comment gives the same results."""

from __future__ import annotations

import json
import math

import numpy as np
import tomllib
from typer.testing import CliRunner

from terranav.cli import app
from terranav.sim.calibration import sensor_matrix, simulate_static

runner = CliRunner()

G = 9.80665
BIAS = np.array([0.05, -0.03, 0.08])
K = sensor_matrix([1.004, 0.997, 1.006], np.zeros((3, 3)))
GYRO_BIAS = np.radians([0.1, -0.05, 0.2])


def _recording(tmp_path):
    """Six 20 s static positions at 100 Hz in one continuous recording (1 s gaps of motion
    left out: the detector splits on the orientation change)."""
    rng = np.random.default_rng(11)
    parts = []
    for up in np.vstack([np.eye(3), -np.eye(3)]):
        a, w = simulate_static(up, 20.0, 100.0, g=G, accel_bias=BIAS, accel_K=K, accel_noise=3e-4,
                               gyro_bias=GYRO_BIAS, gyro_noise=5e-4, rng=rng)
        parts.append((a, w))
    a = np.vstack([p[0] for p in parts])
    w = np.vstack([p[1] for p in parts])
    t = np.arange(len(a)) / 100.0
    plain = tmp_path / "plain.csv"
    np.savetxt(plain, np.column_stack([t, a, w]), delimiter=",", header="time_s,ax,ay,az,gx,gy,gz", comments="",
               fmt="%.10g")
    table = tmp_path / "logger.csv"
    with open(table, "w") as f:
        f.write("# logger export, rates in deg/s, accelerations in g\n")
        f.write("stamp_ms;ACC_X_g;ACC_Y_g;ACC_Z_g;GYR_X_dps;GYR_Y_dps;GYR_Z_dps\n")
        np.savetxt(f, np.column_stack([1e3 * t, a / G, np.degrees(w)]), delimiter=";", fmt="%.12g")
    cfg = tmp_path / "run.toml"
    cfg.write_text('''[run]
mode = "ins"
init = "given"
init_lat_deg = 49.0
init_lon_deg = 8.4
[inputs.imu]
format = "table"
path = "logger.csv"
[inputs.imu.table]
delimiter = ";"
columns = { t = "stamp_ms", accel_x = "ACC_X_g", accel_y = "ACC_Y_g", accel_z = "ACC_Z_g", gyro_x = "GYR_X_dps", gyro_y = "GYR_Y_dps", gyro_z = "GYR_Z_dps" }
units = { t = "ms", accel_x = "g", accel_y = "g", accel_z = "g", gyro_x = "deg/s", gyro_y = "deg/s", gyro_z = "deg/s" }
[imu]
preset = "mems"
''')
    return plain, cfg


def test_calibrate_and_allan_read_the_run_configuration_mapping(tmp_path):
    plain, cfg = _recording(tmp_path)
    out = {}
    for name, src in (("csv", [str(plain)]), ("config", ["--config", str(cfg)])):
        res = runner.invoke(app, ["calibrate", "six-position", *src, "--out", str(tmp_path / f"cal_{name}"),
                                  "--gravity", str(G), "--json"])
        assert res.exit_code == 0, res.output
        out[name] = json.loads(res.output)
    a, b = out["csv"], out["config"]
    assert np.allclose(a["accel_bias_mps2"], b["accel_bias_mps2"], atol=1e-6)
    assert np.allclose(a["accel_matrix"], b["accel_matrix"], atol=1e-8)
    assert np.abs(np.array(b["accel_bias_mps2"]) - BIAS).max() < 2e-3          # and right
    assert np.abs(np.diag(b["accel_matrix"]) - 1.0 / np.diag(K)).max() < 5e-4
    # allan on the first static position: the same noise file either way
    noise = {}
    for name, src in (("csv", [str(plain)]), ("config", ["--config", str(cfg)])):
        res = runner.invoke(app, ["allan", *src, "--out", str(tmp_path / f"allan_{name}"), "--t0", "0", "--t1", "19.9",
                                  "-q"])
        assert res.exit_code == 0 and res.output == "", res.output
        noise[name] = tomllib.loads((tmp_path / f"allan_{name}" / "imu_noise.toml").read_text())["noise"]
    for key in ("gyro_arw", "accel_vrw"):
        # the two files hold the samples to 10 and 12 significant digits (measured: 4e-5 apart)
        assert np.allclose(noise["csv"][key], noise["config"][key], rtol=1e-3), key
    # the simulated white noise (3e-4 m/s^2/sqrt(Hz), 5e-4 rad/s/sqrt(Hz)) comes back
    assert np.allclose(noise["config"]["accel_vrw"], 3e-4, rtol=0.25)
    assert np.allclose(noise["config"]["gyro_arw"], 5e-4, rtol=0.25)


def test_csv_and_config_together_or_neither_is_one_line(tmp_path):
    plain, cfg = _recording(tmp_path)
    for args in ([str(plain), "--config", str(cfg)], []):
        res = runner.invoke(app, ["allan", *args, "--out", str(tmp_path / "o")])
        assert res.exit_code == 2 and res.output.startswith("terranav: error:"), res.output


def test_the_allan_noise_file_sets_the_run_s_random_walks(tmp_path):
    """`terranav allan` -> `[imu] noise_file`: the run's filter takes the file's per-axis ARW
    and VRW (the bias model stays [imu]'s); --check reads the file; a run notes it."""
    from terranav.config import load_config
    from terranav.core.filter_config import ImuNoise
    from terranav.core.imu import filter_noise, get_preset

    plain, cfg = _recording(tmp_path)
    res = runner.invoke(app, ["allan", "--config", str(cfg), "--out", str(tmp_path / "allan"), "--t0", "0",
                              "--t1", "19.9", "-q"])
    assert res.exit_code == 0, res.output
    noise = tomllib.loads((tmp_path / "allan" / "imu_noise.toml").read_text())["noise"]
    text = cfg.read_text().replace('[imu]\npreset = "mems"', '[imu]\npreset = "mems"\nnoise_file = "allan/imu_noise.toml"')
    cfg2 = tmp_path / "with_noise.toml"
    cfg2.write_text(text)
    fc = load_config(cfg2).filter_config()
    assert np.allclose(fc.noise.gyro_arw, noise["gyro_arw"]) and np.allclose(fc.noise.accel_vrw, noise["accel_vrw"])
    mems = filter_noise(get_preset("mems"))
    assert isinstance(mems, ImuNoise) and np.allclose(fc.noise.gyro_bias_sigma, mems.gyro_bias_sigma)
    res = runner.invoke(app, ["run", "--check", str(cfg2)])
    assert res.exit_code == 0 and "imu.noise_file" in res.output, res.output
    from terranav.pipeline import load_inputs

    assert any(n.startswith("IMU noise from") and "deg/sqrt(h)" in n for n in load_inputs(load_config(cfg2)).notes)
    (tmp_path / "allan" / "imu_noise.toml").write_text("[meta]\nformat = 'something else'\n")
    res = runner.invoke(app, ["run", "--check", str(cfg2)])
    assert res.exit_code == 2 and "imu_noise.toml" in res.output, res.output
