"""The first-run compile of the navigation kernels as a stage of its own.

numba compiles :func:`terranav.engine.filter_kernel.run_filter` (with everything it calls:
mechanization, measurement models, Kalman update, health checks) on its first call and
keeps the machine code in its on-disk cache (``terranav/__init__``): about a minute once,
a fraction of a second afterwards. Without a stage of its own that minute is spent
silently inside "running the filter". :func:`needs_compiling` tells whether it is due,
:func:`compile_kernels` does it on the first IMU samples of the run itself (so with the
very argument types of the run, and nothing is compiled twice).
"""

from __future__ import annotations

import time

__all__ = ["needs_compiling", "compile_kernels", "compiled_entry", "STAGE"]

#: the progress-bar label of the compile stage
STAGE = "compiling the navigation kernels (first run only)"


def needs_compiling() -> bool:
    """True when the filter kernel is neither compiled in this process nor in numba's
    on-disk cache (False whenever that cannot be told)."""
    from .filter_kernel import run_filter

    try:
        if run_filter.signatures:
            return False
        return not run_filter._cache._cache_file._load_index()   # numba's index of cached overloads
    except (AttributeError, OSError, EOFError, ValueError):      # numba internals changed: no stage
        return False


def compile_kernels(config, imu, nav0, gnss=None, odometer=None, samples: int = 20) -> float:
    """Compile (or load) the filter kernel by running the filter over the first
    ``samples`` IMU samples with ``config``; returns the seconds it took. The run's own
    results are not affected (the kernel keeps no state between calls)."""
    from .navigator import Navigator

    t0 = time.perf_counter()
    k = min(len(imu), max(int(samples), 3))
    head = imu.slice_time(imu.t[0], imu.t[k - 1])
    Navigator(config).run(head, nav0, gnss=gnss, odometer=odometer)   # aiding past the head: dropped
    return time.perf_counter() - t0


def compiled_entry(dispatcher, args: tuple):
    """The machine-code entry point of ``dispatcher``'s overload for the types of ``args``
    (already compiled or loaded, e.g. by a first call with ``args``), or the dispatcher
    itself when that overload is not found.

    A call through the entry point skips numba's per-call typing of the arguments (for
    :func:`~terranav.engine.filter_kernel.run_filter`, with its dozen tuples of arrays,
    about half the cost of a one-sample call). The entry point does not check the types:
    the caller must pass arguments of exactly the types of ``args`` to it.
    """
    try:
        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        return dispatcher.overloads[sig].entry_point
    except (AttributeError, KeyError, TypeError, ValueError):   # numba internals changed: the plain call
        return dispatcher
