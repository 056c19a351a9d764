"""Long logs in bounded memory (issue #16 point 2): the chunked run gives the in-memory
run's outputs. A simulated drive with known truth (``terranav simulate``: KF-GINS files)
is run both ways from the same configuration; positions agree to 1e-6 m, forward and
smoothed, and the metrics agree. The pieces are tested on their own: the block reader's
errors name the file line, the exact percentiles of a spill, the block-wise RTS pass."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from terranav import pipeline, pipeline_chunked
from terranav.analysis.stream_metrics import spill_percentile
from terranav.config import load_config
from terranav.core.earth import lla_to_local_ne
from terranav.core.exceptions import ConfigError, InputError
from terranav.core.kalman import rts_error_state
from terranav.io import kfgins
from terranav.io.blocks import kfgins_imu_blocks
from terranav.io.writers import read_csv
from terranav.sim.drive import simulate_drive


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    d = tmp_path_factory.mktemp("chunked") / "drive"
    simulate_drive(d, duration=400.0, imu_rate=100.0, seed=3)
    return d


def _config(drive, chunk_s, extra=""):
    text = (drive / "config.toml").read_text()
    text = text.replace('init = "reference"\n', f'init = "reference"\nchunk_s = {chunk_s}\n')
    text += '\n[output]\nformats = ["csv"]\nreport = false\n' + extra
    p = drive / f"config_{str(chunk_s).replace('.', '_')}.toml"
    p.write_text(text)
    return load_config(p)


def _numbers(a, b, path=""):
    """Every number of two metrics dicts, pairwise (the wall times and the chunk entry left out)."""
    if isinstance(a, dict):
        keys = set(a) - {"wall_time_s", "filter_wall_time_s", "chunked"}
        assert keys == set(b) - {"wall_time_s", "filter_wall_time_s", "chunked"}, path
        for k in sorted(keys):
            yield from _numbers(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            yield from _numbers(x, y, f"{path}[{i}]")
    elif isinstance(a, (int, float)) and not isinstance(a, bool):
        yield path, a, b
    else:
        assert a == b, path


@pytest.fixture(scope="module")
def both_ways(drive, tmp_path_factory):
    out = tmp_path_factory.mktemp("outs")
    res = {}
    # 7.3 s blocks: the boundaries fall between fixes and at arbitrary samples
    for c in (0, 7.3):
        cfg = _config(drive, c)
        res[c] = pipeline.run_config(cfg, out / f"c{c}")
    return out, res


def test_the_chunked_run_is_taken_and_says_so(both_ways):
    out, res = both_ways
    m0 = json.loads((out / "c0" / "metrics.json").read_text())
    m1 = json.loads((out / "c7.3" / "metrics.json").read_text())
    assert "chunked" not in m0
    assert m1["chunked"]["chunk_s"] == 7.3 and m1["chunked"]["blocks"] >= 400 / 7.3
    assert m1["imu_samples"] == m0["imu_samples"] == 40001


@pytest.mark.parametrize("name", ["solution.csv", "solution_smoothed.csv"])
def test_positions_equal_to_1e6_m(both_ways, name):
    out, _ = both_ways
    a = read_csv(out / "c0" / name)
    b = read_csv(out / "c7.3" / name)
    assert len(a) == len(b) == 40001
    np.testing.assert_array_equal(a.t, b.t)
    d = lla_to_local_ne(b.lla, a.lla[0]) - lla_to_local_ne(a.lla, a.lla[0])
    assert np.max(np.abs(d)) < 1e-6
    np.testing.assert_allclose(b.rpy, a.rpy, atol=1e-9)
    for k in a.std:
        np.testing.assert_allclose(b.std[k], a.std[k], rtol=1e-9)
    # the same text, in fact: both written by the same formatter from the same numbers
    assert (out / "c0" / name).read_bytes() == (out / "c7.3" / name).read_bytes()


def test_metrics_equal(both_ways):
    out, _ = both_ways
    m0 = json.loads((out / "c0" / "metrics.json").read_text())
    m1 = json.loads((out / "c7.3" / "metrics.json").read_text())
    n = 0
    for path, x, y in _numbers(m0, m1):
        n += 1
        if isinstance(x, float) and math.isnan(x):
            assert math.isnan(y), path
        else:
            assert y == pytest.approx(x, rel=1e-10, abs=1e-12), path
    assert n > 100
    # a real GNSS/INS result against the truth: sub-metre with 1 m GNSS, the smoother better
    assert m1["horizontal_rmse_m"] < 1.0
    assert m1["smoothed"]["horizontal_rmse_m"] < m1["horizontal_rmse_m"]
    assert m1["relative_segments"] > 0 and m1["gnss_fixes"] > 300


def test_unsupported_configuration_is_refused(drive):
    cfg = _config(drive, 5, extra="")
    cfg = cfg.model_copy(update={"output": cfg.output.model_copy(update={"report": True})})
    with pytest.raises(ConfigError, match="run.chunk_s.*output.report"):
        pipeline_chunked.wanted(cfg)


def test_automatic_above_the_size(drive, monkeypatch):
    cfg = _config(drive, 0)
    auto = cfg.model_copy(update={"run": cfg.run.model_copy(update={"chunk_s": None})})
    assert not pipeline_chunked.wanted(auto)            # a 400 s log stays in memory
    monkeypatch.setattr(pipeline_chunked, "AUTO_BYTES", 1000)
    assert pipeline_chunked.wanted(auto)
    assert not pipeline_chunked.wanted(cfg)              # chunk_s = 0: never


def test_block_reader_names_the_file_line(drive, tmp_path):
    lines = (drive / "imu.txt").read_text().splitlines()
    bad = list(lines)
    bad[2502] = bad[2502].replace(bad[2502].split()[3], "1.0.0", 1)      # file line 2503, field dtheta_z
    p = tmp_path / "imu.txt"
    p.write_text("\n".join(bad) + "\n")
    with pytest.raises(InputError) as whole:
        kfgins.read_imu(p)
    with pytest.raises(InputError) as blocks:
        for _ in kfgins_imu_blocks(p, 1000):
            pass
    assert whole.value.line == blocks.value.line == 2503
    assert whole.value.field == blocks.value.field == "dtheta_z"
    assert str(blocks.value) == str(whole.value)
    # a time stamp that goes backwards across a block boundary (file line 2001)
    back = list(lines)
    back[2000], back[1999] = lines[1999], lines[2000]
    p.write_text("\n".join(back) + "\n")
    with pytest.raises(InputError) as e:
        for _ in kfgins_imu_blocks(p, 2000):
            pass
    assert e.value.line == 2001 and "backwards" in e.value.message


def test_block_reader_reads_the_whole_file(drive):
    whole, rep = kfgins.read_imu(drive / "imu.txt")
    reader = kfgins_imu_blocks(drive / "imu.txt", 999)
    parts = list(reader)
    assert [f for _, f in parts][:3] == [1, 1000, 1999]
    np.testing.assert_array_equal(np.concatenate([d.t for d, _ in parts]), whole.t)
    np.testing.assert_array_equal(np.vstack([d.gyro for d, _ in parts]), whole.gyro)
    assert reader.report.n_read == rep.n_read == len(whole.t)


def test_spill_percentile_is_numpy_percentile(tmp_path):
    rng = np.random.default_rng(1)
    for n in (1, 2, 7, 1000, 123457):
        x = np.abs(rng.standard_normal(n)) * 3.0
        x[: n // 3] = np.round(x[: n // 3], 1)          # ties
        p = tmp_path / f"x{n}.f64"
        x.tofile(p)
        got = spill_percentile(p, n, (50.0, 95.0, 0.0, 100.0, 33.3), bins=64)
        assert got == [float(np.percentile(x, q)) for q in (50.0, 95.0, 0.0, 100.0, 33.3)]


def test_rts_in_blocks_equals_one_pass():
    rng = np.random.default_rng(2)
    K, n = 23, 4
    A = rng.standard_normal((K, n, n))
    Pp = np.einsum("kij,klj->kil", A, A) + np.eye(n)
    Pm = Pp + 0.5 * np.eye(n)
    dx = rng.standard_normal((K, n))
    Phi = np.eye(n) + 0.05 * rng.standard_normal((K, n, n))
    em, ep, Ps = rts_error_state(Pm, Pp, dx, Phi)
    out_m, out_p, out_s = np.zeros_like(em), np.zeros_like(ep), np.zeros_like(Ps)
    nxt, b = None, K
    while b > 0:
        a = max(0, b - 5)
        m_, p_, s_ = rts_error_state(Pm[a:b], Pp[a:b], dx[a:b], Phi[a:b], carry=nxt)
        out_m[a:b], out_p[a:b], out_s[a:b] = m_, p_, s_
        nxt = (Pm[a], Phi[a], m_[0], s_[0])
        b = a
    np.testing.assert_array_equal(out_m, em)
    np.testing.assert_array_equal(out_p, ep)
    np.testing.assert_array_equal(out_s, Ps)


@pytest.mark.parametrize("kind", ["rate", "increment"])
def test_engine_blocks_equal_the_batch_run(kind, tmp_path):
    """ChunkedNavigator block by block against Navigator.run, rates and increments,
    forward and smoothed, on a simulated drive with GNSS (block lengths that vary)."""
    from terranav.core.filter_config import FilterConfig, ImuNoise
    from terranav.core.imu import get_preset
    from terranav.core.ins import nav_from_reference
    from terranav.engine.chunked import ChunkedNavigator
    from terranav.engine.events import build_events
    from terranav.engine.navigator import Navigator
    from terranav.sim.gnss import simulate_gnss
    from terranav.sim.imu import corrupt_imu, ideal_imu
    from terranav.sim.trajectory import demo_drive

    traj = demo_drive(200.0)
    imu, truth = ideal_imu(traj, 100.0, kind=kind)
    imu, _ = corrupt_imu(imu, get_preset("mems"), seed=5)
    gnss = simulate_gnss(traj, 1.0, sigma_ned=(1.0, 1.0, 2.0), seed=6).data
    nav0 = nav_from_reference(truth, float(imu.t[0]))
    cfg = FilterConfig(noise=ImuNoise.from_datasheet(0.3, 0.1, 10.0, accel_bias_mg=1.0), smoother=True)
    ref = Navigator(cfg).run(imu, nav0, gnss=gnss)
    nav = ChunkedNavigator(cfg, nav0, build_events(imu, cfg, gnss), imu.kind, spill_dir=tmp_path)
    rows, a, k = [], 0, 0
    sizes = (2, 37, 1000, 513, 4096)
    while a < len(imu.t):
        b = min(len(imu.t), a + sizes[k % len(sizes)])
        rows.append(nav.push(imu.t[a:b], imu.gyro[a:b], imu.accel[a:b]))
        a, k = b, k + 1
    fwd = np.vstack([r.nav for r in rows])
    np.testing.assert_allclose(fwd, ref.nav, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.concatenate([r.flags for r in rows]), ref.flags)
    sol = nav.solution()
    assert sol.updates.counts() == ref.updates.counts()
    assert sol.info["health"]["counters"] == ref.info["health"]["counters"]
    sm = list(nav.smoothed_blocks(777))
    nav_s = np.vstack([r.nav for r in sm])
    d = lla_to_local_ne(nav_s[:, :3], ref.nav[0, :3]) - lla_to_local_ne(ref.smoothed_nav[:, :3], ref.nav[0, :3])
    assert np.max(np.abs(d)) < 1e-6
    np.testing.assert_allclose(np.vstack([r.std for r in sm]), ref.smoothed_std, rtol=1e-12)
    nav.close()
    assert not list(tmp_path.iterdir())                  # the spill is removed


def test_block_reader_checks_of_the_format(drive, tmp_path):
    """A plausibility failure found after fast parsing (increments in degrees) names the
    same line and field as the whole-file reader."""
    lines = (drive / "imu.txt").read_text().splitlines()
    tok = lines[3456].split()
    tok[2] = "35.0"                                  # dtheta_y of 35 rad in 10 ms
    bad = list(lines)
    bad[3456] = " ".join(tok)
    p = tmp_path / "imu.txt"
    p.write_text("\n".join(bad) + "\n")
    with pytest.raises(InputError) as whole:
        kfgins.read_imu(p)
    with pytest.raises(InputError) as blocks:
        for _ in kfgins_imu_blocks(p, 1000):
            pass
    assert (blocks.value.line, blocks.value.field) == (whole.value.line, whole.value.field) == (3457, "dtheta_y")
    assert blocks.value.message == whole.value.message
