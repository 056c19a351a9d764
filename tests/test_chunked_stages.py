"""The chunked run's three stages at once (issue #16): reading block k+1 in one thread and
writing/scoring block k-1 in another while the filter runs block k gives the outputs and the
errors of one sequential loop: the first error in the order of the blocks, naming its file
line."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from terranav import pipeline
from terranav.config import load_config
from terranav.core.exceptions import InputError
from terranav.pipeline_chunked import _Prefetch, _Sink
from terranav.sim.drive import simulate_drive


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    d = tmp_path_factory.mktemp("stages") / "drive"
    simulate_drive(d, duration=120.0, imu_rate=100.0, seed=5)
    return d


def _config(drive, tmp_path, imu=None, ref=None):
    text = (drive / "config.toml").read_text()
    text = text.replace('init = "reference"\n', 'init = "reference"\nchunk_s = 5.0\n')
    text += '\n[output]\nformats = ["csv"]\nreport = false\n'
    for name, lines in (("imu.txt", imu), ("truth.nav", ref), ("gnss.txt", None)):
        where = drive
        if lines is not None:
            (tmp_path / name).write_text("\n".join(lines) + "\n")
            where = tmp_path
        text = text.replace(f'path = "{name}"', f'path = "{where / name}"')
    p = tmp_path / "config.toml"
    p.write_text(text)
    return load_config(p)


def _lines(drive, name):
    return (drive / name).read_text().splitlines()


def _break(lines, i, field):
    out = list(lines)
    tok = out[i].split()
    tok[field] = "x1"
    out[i] = " ".join(tok)
    return out


def test_the_copies_run_as_the_drive(drive, tmp_path):
    cfg = _config(drive, tmp_path, imu=_lines(drive, "imu.txt"), ref=_lines(drive, "truth.nav"))
    assert str(tmp_path) in str(cfg.path_of("imu")) and str(tmp_path) in str(cfg.path_of("reference"))
    pipeline.run_config(cfg, tmp_path / "copies")
    plain = tmp_path / "plain"
    plain.mkdir()
    pipeline.run_config(_config(drive, plain), tmp_path / "drive")
    for name in ("solution.csv", "solution_smoothed.csv"):
        assert (tmp_path / "copies" / name).read_bytes() == (tmp_path / "drive" / name).read_bytes()
    m = json.loads((tmp_path / "drive" / "metrics.json").read_text())
    assert m["chunked"]["blocks"] == 25                  # 120 s in 5 s blocks, the last one longer
    assert m["horizontal_rmse_m"] < 3.0


def test_an_imu_error_late_in_the_file_names_its_line(drive, tmp_path):
    imu = _break(_lines(drive, "imu.txt"), 9000, 2)          # file line 9001, block 19 of 500 lines
    with pytest.raises(InputError) as e:
        pipeline.run_config(_config(drive, tmp_path, imu=imu), tmp_path / "out")
    assert e.value.line == 9001 and str(tmp_path / "imu.txt") in str(e.value)


def test_a_reference_error_in_the_writer_thread_names_its_line(drive, tmp_path):
    ref = _break(_lines(drive, "truth.nav"), 6000, 4)
    with pytest.raises(InputError) as e:
        pipeline.run_config(_config(drive, tmp_path, ref=ref), tmp_path / "out")
    assert e.value.line == 6001 and str(tmp_path / "truth.nav") in str(e.value)


def test_the_earlier_of_two_errors_wins(drive, tmp_path):
    """A reference error met while scoring an early block comes before an IMU error in a
    later block, even though the reader thread may meet its error first."""
    ref = _break(_lines(drive, "truth.nav"), 3000, 4)
    imu = _break(_lines(drive, "imu.txt"), 4000, 2)
    with pytest.raises(InputError) as e:
        pipeline.run_config(_config(drive, tmp_path, imu=imu, ref=ref), tmp_path / "out")
    assert e.value.line == 3001 and "truth.nav" in str(e.value)


def test_prefetch_gives_the_items_then_the_error_in_order():
    def gen():
        yield 1
        yield 2
        raise ValueError("third")

    p = _Prefetch(gen(), lambda x: 10 * x)
    assert p.next() == 10 and p.next() == 20
    with pytest.raises(ValueError, match="third"):
        p.next()
    p.close()
    q = _Prefetch(iter(range(3)))
    assert [q.next(), q.next(), q.next(), q.next()] == [0, 1, 2, None]
    q.close()


def test_prefetch_stops_and_closes_the_iterator_when_abandoned():
    closed = threading.Event()

    def gen():
        try:
            for k in range(10 ** 9):
                yield k
        finally:
            closed.set()

    p = _Prefetch(gen())
    assert p.next() == 0
    p.close()
    assert closed.wait(5.0)


def test_sink_keeps_the_order_and_raises_its_first_error():
    seen = []

    def fn(x):
        if x == 3:
            raise RuntimeError("at 3")
        seen.append(x)

    s = _Sink(fn)
    with pytest.raises(RuntimeError, match="at 3"):
        for k in range(100):
            s.put(k)
        s.finish()
    assert seen == [0, 1, 2]
    s.finish()                                  # nothing more to raise
    ok = []
    s2 = _Sink(ok.append)
    for k in range(50):
        s2.put(np.full(3, k))
    s2.finish()
    assert [int(a[0]) for a in ok] == list(range(50))
