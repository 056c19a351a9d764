"""A report's figures rendered by forked processes at once (issue #16: the warm demo's time
is mostly the report's figures) are the bytes of a rendering in one process, in order; with
other threads running the figures are rendered in this process."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from terranav.analysis import plot


def _figs(n):
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        fig = Figure(figsize=(4, 3), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        ax.plot(np.cumsum(rng.standard_normal(500 + 100 * k)), label=f"walk {k}")
        ax.set_title(f"figure {k}")
        ax.legend()
        out.append(fig)
    return out


@pytest.mark.parametrize("procs", [1, 2, 3])
def test_forked_rendering_gives_the_bytes_of_one_process(monkeypatch, procs):
    figs = _figs(5)
    one = [plot.figure_png(f, 60) for f in figs]
    assert len(set(one)) == 5                                  # five different pictures
    monkeypatch.setattr(plot, "RENDER_PROCESSES", procs)
    assert plot.figures_png(figs, 60) == one
    assert plot._PENDING == []                                 # nothing kept


def test_with_other_threads_running_it_renders_here(monkeypatch):
    figs = _figs(3)
    monkeypatch.setattr(plot, "RENDER_PROCESSES", 2)
    forks = []
    import multiprocessing

    real = multiprocessing.get_context
    monkeypatch.setattr(multiprocessing, "get_context", lambda *a: forks.append(a) or real(*a))
    stop = threading.Event()
    th = threading.Thread(target=stop.wait)
    th.start()
    try:
        got = plot.figures_png(figs, 60)
    finally:
        stop.set()
        th.join()
    assert forks == []
    assert got == [plot.figure_png(f, 60) for f in figs]
    # alone again, it forks (threads other tests of this worker left running are not this
    # test's: the count is the one of a process with only its main thread)
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    assert plot.figures_png(figs, 60) == got and forks == [("fork",)]
