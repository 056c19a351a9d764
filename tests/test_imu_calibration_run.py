"""`terranav calibrate` -> `[imu] calibration_file` -> `terranav run` (issue #17 point 5): a
simulated IMU with known accelerometer biases, scale factors and misalignment and a gyro
bias, calibrated from simulated six-position recordings by the command, then a run that
references the result navigates as well as a run given the true values."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from terranav.cli import app
from terranav.core import earth
from terranav.core.types import ImuData
from terranav.estimation.calibration import Calibration
from terranav.io.kfgins import read_imu
from terranav.io.writers import write_kfgins_imu
from terranav.sim.calibration import sensor_matrix, simulate_static

runner = CliRunner()

LAT_DEG, H_M = 43.25, 800.0              # terranav simulate's drive starts here
ACCEL_BIAS = np.array([0.08, -0.12, 0.15])                     # m/s^2 (8-15 mg)
ACCEL_K = sensor_matrix([1.01, 0.992, 1.012], np.zeros((3, 3)))   # scale factors (the six-position model)
GYRO_BIAS = np.radians([0.3, -0.2, 0.25])                     # rad/s (700-1100 deg/h)


def _six_positions(tmp_path) -> list:
    rng = np.random.default_rng(3)
    g = float(earth.gravity(math.radians(LAT_DEG), H_M))
    files = []
    for k, up in enumerate(np.vstack([np.eye(3), -np.eye(3)])):
        a, w = simulate_static(up, 20.0, 100.0, g=g, accel_bias=ACCEL_BIAS, accel_K=ACCEL_K, accel_noise=2e-4,
                               gyro_bias=GYRO_BIAS, gyro_noise=5e-4,
                               omega_b=earth.OMEGA_IE * math.sin(math.radians(LAT_DEG)) * up, rng=rng)
        t = np.arange(len(a)) / 100.0
        p = tmp_path / f"pos{k}.csv"
        np.savetxt(p, np.column_stack([t, a, w]), delimiter=",", header="time_s,ax,ay,az,gx,gy,gz", comments="",
                   fmt="%.9g")
        files.append(str(p))
    return files


def _config(tmp_path, name, calibration):
    text = (tmp_path / "sim" / "config.toml").read_text()
    text = text.replace('path = "imu.txt"', 'path = "raw_imu.txt"')
    text = text.replace('[imu]\npreset = "mems"', '[imu]\npreset = "mems"'
                        + (f'\ncalibration_file = "{calibration}"' if calibration else ""))
    text = text.replace('name = "simulated"', f'name = "{name}"')
    p = tmp_path / "sim" / f"{name}.toml"
    p.write_text(text)
    return p


def test_calibrate_then_run_navigates_as_with_the_true_values(tmp_path):
    res = runner.invoke(app, ["simulate", "--out", str(tmp_path / "sim"), "--duration", "300", "--imu", "mems", "-q"])
    assert res.exit_code == 0, res.output
    clean, _ = read_imu(tmp_path / "sim" / "imu.txt")
    dt = np.diff(clean.t, prepend=clean.t[0] - 0.01)[:, None]
    raw = ImuData(clean.t, clean.gyro + GYRO_BIAS * dt, clean.accel @ ACCEL_K.T + ACCEL_BIAS * dt,
                  kind="increment", source="raw", time_base=clean.time_base)
    write_kfgins_imu(tmp_path / "sim" / "raw_imu.txt", raw)

    res = runner.invoke(app, ["calibrate", "six-position", *_six_positions(tmp_path), "--out", str(tmp_path / "cal"),
                              "--lat-deg", str(LAT_DEG), "--height-m", str(H_M), "--json"])
    assert res.exit_code == 0, res.output
    cal = json.loads(res.output)
    assert np.abs(np.array(cal["accel_bias_mps2"]) - ACCEL_BIAS).max() < 2e-3
    truth = Calibration(accel_bias=ACCEL_BIAS, accel_matrix=np.linalg.inv(ACCEL_K), gyro_bias=GYRO_BIAS,
                        gyro_matrix=np.eye(3), method="true values")
    truth.write(tmp_path / "true_calibration.toml")

    rmse = {}
    for name, calib in (("calibrated", str(tmp_path / "cal" / "calibration.toml")),
                        ("true", str(tmp_path / "true_calibration.toml")), ("raw", None)):
        res = runner.invoke(app, ["run", str(_config(tmp_path, name, calib)), "--out", str(tmp_path / name), "--json"])
        assert res.exit_code == 0, res.output
        rmse[name] = json.loads(res.output)["horizontal_rmse_m"]
        if calib:
            html = (tmp_path / name / "report.html").read_text()
            assert "IMU calibrated with" in html and "calibration.toml" in html
    print(rmse)
    # the calibration from the command is as good as the truth; without it the run is worse
    assert rmse["calibrated"] == pytest.approx(rmse["true"], rel=0.05, abs=0.02)
    assert rmse["raw"] > 1.2 * rmse["true"]
