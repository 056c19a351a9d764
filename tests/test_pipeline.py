"""Every shared dataset runs end to end from its configuration in examples/ and produces
a report (and metrics where a reference exists); measured values are in the comments."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from terranav.config import load_config
from terranav.pipeline import run_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(name, shared_data, dataset, tmp_path):
    shared_data(dataset)                       # skip (locally) / fail (CI) without the data
    cfg = load_config(EXAMPLES / f"{name}.toml")
    res = run_config(cfg, tmp_path / name)
    out = tmp_path / name
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html
    assert (out / "trajectory_map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(out / "solution.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:10] == ["time_s", "lat_deg", "lon_deg", "height_m", "vn_mps", "ve_mps", "vd_mps", "roll_deg",
                            "pitch_deg", "yaw_deg"]
    assert len(rows) - 1 == len(res.solution)
    m = json.loads((out / "metrics.json").read_text()) if (out / "metrics.json").exists() else None
    return res, m, out


def _required_keys(m):
    for k in ("horizontal_rmse_m", "vertical_rmse_m", "horizontal_max_m", "cep50_m", "cep95_m",
              "gnss_horizontal_rmse_m", "outages", "imu_samples", "wall_time_s"):
        assert k in m, k


@pytest.mark.slow
def test_kitti_0042_highway(shared_data, tmp_path):
    res, m, out = _run("kitti_0042_highway", shared_data, "kitti_raw_2011_10_03_drive_0042_extract", tmp_path)
    _required_keys(m)
    # measured: 2.70 m forward, 1.38 m smoothed, GNSS input 4.44 m, outage max 6.3 m, yaw 0.49 deg
    # (velocity_clock = "imu"; without it 2.75 / 1.36 / 6.5 m, 0.46 deg; before the odometer-model
    # change of 80b346a: 1.64 m forward, outage max 3.6 m)
    assert m["horizontal_rmse_m"] < 0.7 * m["gnss_horizontal_rmse_m"]
    assert m["smoothed"]["horizontal_rmse_m"] < m["horizontal_rmse_m"]
    assert len(m["outages"]) == 1 and m["outages"][0]["length_s"] == pytest.approx(60.0)
    assert m["outages"][0]["horizontal_error_max_m"] < 10.0
    assert m["yaw_rmse_deg"] < 0.8
    # the odometer is simulated from the OXTS velocity, which shares the IMU's clock, the GNSS
    # from the OXTS position, which leads it by ~55 ms: with 1200 odometer updates the
    # all-channel offset lands at 12 ms (50 ms with GNSS only)
    assert 0.0 < m["time_offset"]["offset_s"] < 0.08
    # velocity_clock = "imu": the initial velocity is re-timed with the IMU
    assert m["init_velocity_offset_s"] == pytest.approx(m["time_offset"]["offset_s"], abs=1e-12)
    assert m["imu_samples"] == 12193 and res.solution.t[0] > 1.3e9   # UNIX seconds of timestamps.txt
    assert (out / "solution.kml").is_file()


@pytest.mark.slow
def test_kitti_0001_city(shared_data, tmp_path):
    _, m, _ = _run("kitti_0001_city", shared_data, "kitti_raw_2011_09_26_drive_0001_extract", tmp_path)
    _required_keys(m)
    assert m["horizontal_rmse_m"] < 1.0                          # measured 0.31 m (GNSS input 3.7 m)


def test_kitti_0013_sync(shared_data, tmp_path):
    _, m, _ = _run("kitti_0013_sync", shared_data, "kitti_raw_2011_09_26_drive_0013_sync", tmp_path)
    _required_keys(m)
    assert m["imu_samples"] == 144
    assert m["horizontal_rmse_m"] < 0.6 * m["gnss_horizontal_rmse_m"]   # measured 1.20 vs 3.79 m


@pytest.mark.slow
def test_comma2k19(shared_data, tmp_path):
    _, m, _ = _run("comma2k19_highway", shared_data, "comma2k19_example_segment", tmp_path)
    _required_keys(m)
    # camera reference ~1.4 m from the antenna; u-blox latency and error states, 10 Hz CAN
    # blocks: measured 0.675 m forward, 0.535 m smoothed, outage max 0.684 m, NEES pos 1.44 (white: 0.747 /
    # 0.665 m, outage max 1.230 m, NEES 5.7) (issue #15:
    # at least as good as the demo, forward <= 0.9 m, smoothed below the u-blox 1.551 m,
    # outage <= 2 m, position NEES <= 9)
    assert m["horizontal_rmse_m"] <= 0.9
    assert m["smoothed"]["horizontal_rmse_m"] < m["gnss_horizontal_rmse_m"]
    assert m["outages"][0]["horizontal_error_max_m"] <= 2.0
    assert m["nees_pos_mean"] <= 9.0
    assert 500 < m["updates"]["odometer"]["accepted"] < 700          # 10 Hz block means over 60 s
    assert m["consistency"]["verdict"] in ("consistent", "inconsistent")


@pytest.mark.slow
def test_comma2k19_gnss_ins(shared_data, tmp_path):
    _, m, _ = _run("comma2k19_gnss_ins", shared_data, "comma2k19_example_segment", tmp_path)
    _required_keys(m)
    # GNSS/INS with the u-blox latency state, no outage (benchmarks/accuracy.py's comma2k19 row):
    # measured 0.897 m forward, 0.662 m smoothed against 1.474 m of the fixes, latency 53 ms
    assert m["horizontal_rmse_m"] <= m["gnss_horizontal_rmse_m"]
    assert m["smoothed"]["horizontal_rmse_m"] < m["gnss_horizontal_rmse_m"]
    assert m["outages"] == [] and "odometer" not in m["updates"]


@pytest.mark.slow
def test_comma2k19_gnss_nis_within_the_band(shared_data, tmp_path):
    # issue #15: the u-blox errors are correlated over minutes; with them a Gauss-Markov
    # state (gnss.bias_*) the GNSS position NIS is 1.51 (was 0.049 as white updates) and the
    # position NEES 1.44 forward, 1.48 smoothed (was 5.7 / 22.5)
    _, m, _ = _run("comma2k19_highway", shared_data, "comma2k19_example_segment", tmp_path)
    assert 1.0 <= m["innovations"]["by_type"]["gnss_pos"]["nis_mean"] <= 6.0
    assert m["nees_pos_mean"] <= 9.0 and m["smoothed"]["nees_pos_mean"] <= 9.0


@pytest.mark.slow
def test_cpet(shared_data, tmp_path):
    _, m, _ = _run("cpet_rover", shared_data, "cpet_planetary_rover_run3", tmp_path)
    _required_keys(m)
    # measured 0.884 m against 0.950 m of the GPS input (0.859 m before the IMU mounting fix of
    # issue #15; 1.05 m with the NaveGo lever arm and the generic MEMS preset): the fused
    # solution beats the GPS it is built from
    assert m["horizontal_rmse_m"] < m["gnss_horizontal_rmse_m"]


@pytest.mark.slow
def test_husky_without_reference(shared_data, tmp_path):
    res, m, out = _run("husky_outdoor", shared_data, "robot_localization_husky_test1", tmp_path)
    # no reference: no accuracy figures, only the filter's self-assessment from its innovations
    assert "horizontal_rmse_m" not in m and m == res.metrics
    inn = m["innovations"]
    g = inn["by_type"]["gnss_pos"]
    assert inn["updates"] == sum(c["processed"] for c in m["updates"].values())
    assert np.isfinite(inn["neg2ll"]) and g["updates"] == m["updates"]["gnss_pos"]["processed"]
    assert res.summary["innovation_neg2ll"] == inn["neg2ll"]
    assert (out / "uncertainty.png").is_file()
    html = (out / "report.html").read_text()
    assert "no reference was given" in html
    g = res.filter_solution.updates.counts()["gnss_pos"]
    assert g["accepted"] > 0.8 * g["processed"]
    # the loop ends where the GPS ends (measured: 0.1 m height, < 1 m horizontally)
    last_fix = res.inputs.gnss.lla[-1]
    assert abs(res.solution.lla[-1, 2] - last_fix[2]) < 3.0
    # issue #15 point 4: no routine re-initialization from GNSS (there were 4, each a 4-5.5 m
    # jump in one 33 ms epoch); the over-confident drift is answered by covariance inflation
    # (measured: 6 inflations, largest horizontal step 2.6 m against a GNSS error of about
    # 2 m; 193 of 11707 epochs untrusted)
    fh = m["filter_health"]
    assert res.summary["reinit_gnss"] == 0 and fh["reinit_gnss"] == 0 and fh["cov_inflated"] >= 1
    assert res.summary["untrusted_epochs"] == fh["untrusted_epochs"] > 0
    from terranav.core import earth
    ne = earth.lla_to_local_ne(res.solution.lla, res.solution.lla[0])
    assert np.hypot(*np.diff(ne[:, :2], axis=0).T).max() < 3.0
    with open(out / "solution.csv") as f:
        header = f.readline().strip().split(",")
    assert "untrusted" in header and "flags" in header


@pytest.mark.slow
def test_katwijk(shared_data, tmp_path):
    _, m, _ = _run("katwijk_beach_rover", shared_data, "katwijk_beach_rover_navego", tmp_path)
    assert len(m["outages"]) == 2 and all(np.isfinite(o["horizontal_error_max_m"]) for o in m["outages"])


def test_navego_gnss_only(shared_data, tmp_path):
    res, m, _ = _run("navego_turin_gnss_only", shared_data, "navego_ekinox_turin_gnss_ref_only", tmp_path)
    # PROVENANCE: GNSS vs reference median 1.12 m, 95 % 2.90 m; measured RMSE 1.51 m, CEP95 2.88 m
    assert 1.0 < m["gnss_horizontal_rmse_m"] < 2.5
    assert m["cep95_m"] == pytest.approx(2.9, abs=0.3)
    assert m["imu_samples"] == 0


@pytest.mark.slow
def test_husky_with_nmea_gnss_equals_the_table_run(shared_data, tmp_path):
    """The same run with the GPS read from an NMEA log (GGA+GST+ZDA written from the bag's
    /fix) instead of the CSV table: same fixes in, same trajectory out."""
    import re
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _nmea_writer as w

    husky = shared_data("robot_localization_husky_test1")
    text, rows = w.husky_nmea(husky / "gps_fix.csv")
    nmea_path = tmp_path / "fix.nmea"
    nmea_path.write_text(text)
    toml = (EXAMPLES / "husky_outdoor.toml").read_text().replace("../../shared/data", str(husky.parent))
    toml = re.sub(r"\[inputs\.gnss\]\nformat = \"table\"\npath = [^\n]*\n\[inputs\.gnss\.table\]\n[^\n]*\n[^\n]*\n",
                  f'[inputs.gnss]\nformat = "nmea"\npath = "{nmea_path}"\n', toml)
    assert 'format = "nmea"' in toml
    cfg_path = tmp_path / "husky_nmea.toml"
    cfg_path.write_text(toml)
    res_nmea = run_config(load_config(cfg_path), tmp_path / "nmea")
    cfg_table = tmp_path / "husky_table.toml"
    cfg_table.write_text((EXAMPLES / "husky_outdoor.toml").read_text().replace("../../shared/data", str(husky.parent)))
    res_table = run_config(load_config(cfg_table), tmp_path / "table")
    assert len(res_nmea.inputs.gnss) == len(res_table.inputs.gnss) == len(rows)
    # NMEA carries 1e-8 deg (1 mm) positions and 1 us times: the trajectories agree to centimetres
    d = np.abs(res_nmea.solution.lla - res_table.solution.lla)
    assert d[:, 0].max() * 6.4e6 < 0.05 and d[:, 1].max() * 6.4e6 < 0.05 and d[:, 2].max() < 0.05


@pytest.mark.slow
def test_husky_straight_from_the_rosbag(shared_data, tmp_path):
    """examples/husky_rosbag.toml reads the ROS1 bag itself (io.rosbag): the same IMU (after
    the declared rotation into FRD), GPS and odometer streams as the CSV conversions, and a
    full run with a report."""
    from terranav.pipeline import load_inputs

    shared_data("robot_localization_husky_test1")
    bag = load_inputs(load_config(EXAMPLES / "husky_rosbag.toml"))
    csv_in = load_inputs(load_config(EXAMPLES / "husky_outdoor.toml"))
    np.testing.assert_array_equal(bag.imu.t, csv_in.imu.t)
    np.testing.assert_allclose(bag.imu.gyro, csv_in.imu.gyro, atol=1e-9)
    np.testing.assert_allclose(bag.imu.accel, csv_in.imu.accel, atol=1e-9)
    np.testing.assert_allclose(bag.gnss.lla, csv_in.gnss.lla, atol=1e-10)
    np.testing.assert_allclose(bag.odometer.speed, csv_in.odometer.speed, atol=1e-9)
    # the bag's twist covariance gives the odometer sigma (0.032 m/s); the CSV run configures 0.05
    assert np.allclose(bag.odometer.std, np.sqrt(0.001))
    res, m, out = _run("husky_rosbag", shared_data, "robot_localization_husky_test1", tmp_path)
    assert "horizontal_rmse_m" not in m and "innovations" in m and (out / "report.html").is_file()
    g = res.filter_solution.updates.counts()["gnss_pos"]
    assert g["accepted"] > 0.8 * g["processed"]


@pytest.mark.slow
def test_kitti_baselines_side_by_side_in_one_report(shared_data, tmp_path):
    """run.baselines: the thesis' baselines, decentralized fusion included, run on the same
    inputs as the main filter (same outage) and compared in one report."""
    shared_data("kitti_raw_2011_10_03_drive_0042_extract")
    text = (EXAMPLES / "kitti_0042_highway.toml").read_text()
    text = text.replace("[run]\n", "[run]\nbaselines = true\n", 1)
    text = text.replace("../../shared/data", str(Path(shared_data("kitti_raw_2011_10_03_drive_0042_extract")).parent))
    p = tmp_path / "kitti_baselines.toml"
    p.write_text(text)
    res = run_config(load_config(p), tmp_path / "out")
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    names = set(res.metrics)
    for name in ("GNSS only", "GNSS only (smoothed)", "INS only", "odometry only", "INS/odometry", "INS/GNSS",
                 "INS/GNSS/odometry (centralized)", "INS/GNSS/odometry (decentralized)"):
        assert name in names, (name, sorted(names))
    html = (tmp_path / "out" / "report.html").read_text()
    assert "INS/GNSS/odometry (decentralized)" in html and "odometry only" in html
    # metrics.json keeps the primary solution at the top level, each other solution under its name
    assert m["horizontal_rmse_m"] == pytest.approx(res.metrics["horizontal_rmse_m"])
    assert m["INS/GNSS"]["horizontal_rmse_m"] > 0
    c = res.metrics["INS/GNSS/odometry (centralized)"]["outages"][0]["horizontal_error_max_m"]
    i = res.metrics["INS only"]["outages"][0]["horizontal_error_max_m"]
    assert c < i


def test_reference_init_errors_say_what_to_do():
    from terranav.core.exceptions import InputError
    from terranav.pipeline import _init_from_reference
    from terranav.core.types import ImuData, Trajectory

    t = np.arange(100.0, 110.0, 0.1)
    ref = Trajectory(t, np.c_[np.full_like(t, 0.8), np.full_like(t, 0.1), np.zeros_like(t)],
                     np.zeros((len(t), 3)), np.zeros((len(t), 3)), source="ref.csv")
    imu = ImuData(np.arange(0.0, 1.0, 0.01), np.zeros((100, 3)), np.tile([0.0, 0.0, -9.8], (100, 1)))
    with pytest.raises(InputError) as e:
        _init_from_reference(imu, ref)
    msg = str(e.value)
    assert msg.startswith("ref.csv") and "outside" in msg and "run.start_s or init = 'gnss'" in msg
    nav0, info = _init_from_reference(ImuData(t[5:20], np.zeros((15, 3)), np.tile([0.0, 0.0, -9.8], (15, 1))), ref,
                                      0.05)
    assert info["init_velocity_offset_s"] == 0.05 and np.allclose(nav0[0:3], [0.8, 0.1, 0.0])


def test_first_run_compile_is_a_stage_of_its_own(shared_data, tmp_path, monkeypatch):
    """With an empty kernel cache the progress shows the compile stage, then the filter
    stage with the compile time; the warm-up on the first samples changes no result."""
    from terranav.engine import compile_stage

    shared_data("kitti_raw_2011_09_26_drive_0013_sync")
    cfg = load_config(EXAMPLES / "kitti_0013_sync.toml")
    cfg.output.report = False
    plain = run_config(cfg, tmp_path / "plain")
    assert compile_stage.needs_compiling() is False          # compiled (or loaded) by now
    monkeypatch.setattr(compile_stage, "needs_compiling", lambda: True)
    stages = []
    staged = run_config(cfg, tmp_path / "staged", progress=lambda s, f: stages.append((s, f)))
    names = [s for s, _ in stages]
    k = names.index(compile_stage.STAGE)
    assert names[k + 1].startswith("running the filter (kernels compiled in ") and names[k + 1].endswith(" s)")
    assert [f for _, f in stages] == sorted(f for _, f in stages)
    assert np.array_equal(staged.solution.lla, plain.solution.lla) and staged.metrics["horizontal_rmse_m"] == \
        plain.metrics["horizontal_rmse_m"]
