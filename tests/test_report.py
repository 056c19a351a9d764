"""The HTML report is self-contained and complete; the figures are PNGs and leak no global state."""

from __future__ import annotations

import base64
import math
import re

import numpy as np
import pytest
from matplotlib.figure import Figure

from terranav.analysis import evaluate as ev
from terranav.analysis import plot
from terranav.core.earth import local_ne_to_lla
from terranav.analysis.report import RunInfo, write_report
from terranav.core.types import GnssData, Trajectory

LLA0 = np.array([math.radians(48.98), math.radians(8.39), 112.0])
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def scenario():
    t = 1317646000.0 + np.arange(0, 1201) * 0.1  # UNIX-like time base, 120 s at 10 Hz
    tau = t - t[0]
    yaw = 0.004 * tau  # gentle left... right turn in NED
    speed = 15.0
    ned = np.stack([np.cumsum(speed * np.cos(yaw)) * 0.1, np.cumsum(speed * np.sin(yaw)) * 0.1,
                    0.01 * tau], axis=1)
    v = np.stack([speed * np.cos(yaw), speed * np.sin(yaw), np.full_like(tau, 0.01)], axis=1)
    rpy = np.stack([0.01 * np.sin(0.3 * tau), 0.005 * np.cos(0.2 * tau), yaw], axis=1)
    ref = Trajectory(t, local_ne_to_lla(ned, LLA0), v, rpy, source="OXTS reference")
    n = len(t)
    drift = np.where((tau >= 30) & (tau <= 90), 0.002 * (tau - 30) ** 2, 0.3)
    err = np.stack([0.2 * np.sin(0.1 * tau), drift, 0.1 * np.cos(0.05 * tau)], axis=1)
    sp = np.stack([0.3 + 0.02 * drift, 0.3 + 0.5 * drift, 0.5 + 0 * tau], axis=1)
    fused = Trajectory(t, local_ne_to_lla(ned + err, LLA0), v + 0.01, rpy + [0.001, -0.001, 0.003],
                       source="fused", std={"pos": sp, "vel": np.full((n, 3), 0.05),
                                            "rpy": np.full((n, 3), 0.002)})
    ins = Trajectory(t[::2], local_ne_to_lla(ned[::2] + 3 * err[::2], LLA0), v[::2], rpy[::2] + [0, 0, 0.01],
                     source="ins")
    rng = np.random.default_rng(0)
    keep = (tau[::10] < 30) | (tau[::10] > 90)
    tg = t[::10][keep]
    g = GnssData(tg, local_ne_to_lla(ned[::10][keep] + rng.normal(size=(len(tg), 3)) * [3, 3, 5], LLA0),
                 std_ned=np.tile([3.0, 3.0, 5.0], (len(tg), 1)), simulated=True)
    b = ev.FilterLogBuilder("fused")
    for k, tk in enumerate(tg):
        nu = rng.normal(size=3) * 3
        b.add_innovation(tk, "gnss_pos", nu, [9.0, 9.0, 25.0], nis=float(np.sum(nu**2 / [9, 9, 25])),
                         accepted=(k != 5))
    for tk in t[::5]:
        b.add_innovation(tk, "odometer", [rng.normal() * 0.05], [0.0025])
    bg = np.outer(np.exp(-tau / 40), [1e-4, -2e-4, 5e-5])
    states = {"gyro_bias": ev.StateHistory(t, bg, np.full_like(bg, 2e-5), "rad/s"),
              "odometer_scale": ev.StateHistory(t, 0.005 * (1 - np.exp(-tau / 20)), 0.001 + 0 * tau, "1",
                                                labels=["k"])}
    log = b.build(states=states, labels={"gnss_pos": ["N", "E", "D"], "odometer": ["v"]})
    outages = ev.outage_intervals([(30.0, 60.0)], t_start=t[0])
    return ref, {"fused": fused, "ins": ins}, g, {"fused": log}, outages


def test_plot_functions_return_figures_and_save_png(tmp_path):
    ref, sols, g, logs, outages = scenario()
    e = ev.compare(sols["fused"], ref)
    figs = {
        "map": plot.plot_trajectory(ref, sols, g, outages, path=tmp_path / "map.png"),
        "pos": plot.plot_position_error(e, outages, {"ins": ev.compare(sols["ins"], ref)}, path=tmp_path / "p.png"),
        "vel": plot.plot_velocity_error(e, outages),
        "att": plot.plot_attitude(e, outages),
        "states": plot.plot_states(logs["fused"], outages),
        "innov": plot.plot_innovations(logs["fused"]),
        "cdf": plot.plot_error_cdf({"fused": e, "GNSS": ev.compare_fixes(g, ref)}),
    }
    for f in figs.values():
        assert isinstance(f, Figure)
    assert (tmp_path / "map.png").read_bytes()[:8] == PNG_MAGIC
    assert plot.figure_png(figs["cdf"])[:8] == PNG_MAGIC
    # the object API does not register figures with pyplot
    import matplotlib.pyplot as plt
    assert plt.get_fignums() == []


def test_report_is_self_contained_with_figures_and_tables(tmp_path):
    ref, sols, g, logs, outages = scenario()
    info = RunInfo(title="Synthetic drive: GNSS/INS/odometry",
                   reference="OXTS RT3003 RTK solution of the IMU itself (about 0.02 m, yaw 0.1 deg).",
                   simulated="GNSS fixes simulated from the reference at 1 Hz with 3 m noise; odometer real.",
                   description="First paragraph.\n\nSecond <paragraph> & more.",
                   details={"IMU samples": 12000, "mode": "gnss-ins-odo"})
    res = write_report(tmp_path / "out" / "report.html", info, ref, sols, gnss=g, logs=logs, outages=outages,
                       offset_window=(ref.t[0] + 5, ref.t[0] + 25),
                       extra_metrics={"fused": {"imu_samples": 12000, "wall_time_s": 1.5}})
    text = res.html.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    # self-contained: no external reference apart from the map's Leaflet (CDN) and the tiles' attribution link
    allowed = r"https://unpkg\.com/leaflet@[0-9.]+/dist/leaflet\.(?:js|css)|https://www\.openstreetmap\.org/copyright"
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:|""" + allowed + ")", text)
    # the only scripts and style links: the map's data, Leaflet and the drawing script (tests/test_maps.py)
    assert re.findall(r"<script[^>]*>", text) == ['<script type="application/json" id="tn-map-data">',
                                                 '<script src="https://unpkg.com/leaflet@1.9.4/dist/leaflet.js" '
                                                 'crossorigin="">', "<script>"]
    assert re.findall(r"<link[^>]*>", text) == ['<link rel="stylesheet" href="https://unpkg.com/leaflet@1.9.4/dist/'
                                               'leaflet.css" crossorigin="">']
    assert "@import" not in text and "url(" not in text
    imgs = re.findall(r'<img alt="([^"]*)" src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    names = {"trajectory_map", "position_error", "velocity_error", "attitude", "error_cdf", "states_fused",
             "innovations_fused"}
    assert set(res.figures) == names and len(imgs) == len(names)
    embedded = {base64.b64decode(b) for _, b in imgs}
    for stem, p in res.figures.items():
        assert p.parent == res.html.parent and p.name == f"{stem}.png"
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC
        assert data in embedded  # the PNG beside the report is the embedded one
    # what the reference is and what was simulated
    assert "OXTS RT3003 RTK solution of the IMU itself" in text and "Simulated measurements" in text
    assert "Second &lt;paragraph&gt; &amp; more." in text  # text is escaped
    # metrics, per-outage and comparison tables
    m = res.metrics["fused"]
    assert res.primary == "fused" and set(res.metrics) == {"fused", "ins"}
    assert m["imu_samples"] == 12000 and len(m["outages"]) == 1
    assert m["outages"][0]["distance_m"] == pytest.approx(900.0, rel=0.01)
    assert "Per GNSS outage" in text and "Comparison of solutions" in text and "GNSS input" in text
    assert f"{m['horizontal_rmse_m']:.3f}" in text
    assert f"{res.metrics['ins']['horizontal_rmse_m']:.3f}" in text
    assert "After removing the constant reference offset" in text
    assert "Measurement updates: fused" in text and "gnss_pos" in text
    # no temporary files left behind
    assert not [p for p in res.html.parent.iterdir() if p.name.endswith(".tmp")]
    # metrics.json from the same dict
    out = ev.write_metrics_json(res.html.parent / "metrics.json", m)
    assert out.exists()


def test_report_states_failures_and_requires_reference_statement(tmp_path):
    ref, sols, *_ = scenario()
    late = Trajectory(ref.t + 1e4, ref.lla, ref.v_n, ref.rpy, source="late")
    res = write_report(tmp_path / "r.html", RunInfo("t", "ref", "none"), ref, {"ok": sols["fused"], "late": late})
    assert "late" in res.failures and "could not be evaluated" in res.html.read_text()
    with pytest.raises(ValueError):
        RunInfo("t", "", "none")
    with pytest.raises(ValueError):
        RunInfo("t", "reference", "  ")


def test_report_with_a_position_only_baseline(tmp_path):
    ref, sols, g, _, outages = scenario()
    gnss_traj = Trajectory(g.t, g.lla, np.full((len(g.t), 3), np.nan), np.full((len(g.t), 3), np.nan),
                           source="GNSS only")
    res = write_report(tmp_path / "r.html", RunInfo("t", "ref", "GNSS simulated"), ref,
                       {"GNSS only": gnss_traj, "fused": sols["fused"]}, gnss=g, outages=outages)
    assert res.primary == "GNSS only" and not res.failures
    assert "attitude" not in res.figures and "velocity_error" not in res.figures
    assert "yaw_rmse_deg" in res.metrics["fused"] and "yaw_rmse_deg" not in res.metrics["GNSS only"]
