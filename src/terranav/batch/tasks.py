"""What a Dask worker executes: one run (:func:`execute`) and the per-worker warm-up
(:func:`warm_up`).

:func:`execute` never raises for a failing run: the exception is caught and returned in
the result row (``status="failed"``, ``error``, ``traceback``), so one bad run cannot stop a
batch. Only ``KeyboardInterrupt``/``SystemExit`` propagate; a worker process that dies
(segfault, out of memory) is reported by the scheduler and recorded by the runner.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
import os
import socket
import time
import traceback
from pathlib import Path

import numpy as np

from ..core.exceptions import ConfigError
from .spec import RunSpec, set_dotted

__all__ = ["execute", "run_group", "warm_up", "warm_up_info", "tune_malloc", "resolve_callable", "kitti_task", "config_task", "filter_config_with",
           "settings_overrides", "numba_cache_dir"]


def numba_cache_dir() -> str | None:
    """The ``NUMBA_CACHE_DIR`` in force here (``None``: numba's default, ``__pycache__``
    beside the sources, which every process on the machine shares)."""
    return os.environ.get("NUMBA_CACHE_DIR") or None


#: glibc's mallopt parameters (malloc.h) and the values :func:`tune_malloc` sets: the limits
#: that glibc's own dynamic threshold reaches on 64-bit (DEFAULT_MMAP_THRESHOLD_MAX, and a
#: trim threshold of twice it), so a worker allocates as a plain Python process does
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD_BYTES = 32 * 2**20
TRIM_THRESHOLD_BYTES = 64 * 2**20
_MALLOC_TUNED: list = []


def tune_malloc() -> bool:
    """Undo, in this process, what Dask's nanny does to glibc's allocator.

    The nanny starts every worker with ``MALLOC_TRIM_THRESHOLD_=65536``
    (``distributed.nanny.pre-spawn-environ``, to hand freed memory back to the system). Any
    explicit threshold switches off glibc's dynamic mmap threshold, so every allocation
    above 128 KiB is a fresh ``mmap`` released by ``munmap`` when freed: each numpy array
    of a run's length (a KITTI drive: 12,000 epochs) is page-faulted in again on first
    touch. Measured on KITTI Monte Carlo runs by ``benchmarks/bench_worker_run.py``
    (``resource.getrusage(RUSAGE_THREAD)``, 2026-12-21, load 7): 13,919 minor page faults,
    93 ms system and 189 ms user time per run in a worker against 1,611, 12 ms and 163 ms
    in a plain process. This sets the mmap threshold to 32 MiB and the trim threshold to
    64 MiB (the values glibc's dynamic threshold grows to), after which the same runs in
    the worker take 7 page faults, 4 ms system and 160 ms user time. Memory freed above 64 MiB at the top
    of the heap is still returned to the system.

    Idempotent; a no-op returning False where ``mallopt`` is not glibc's (macOS, Windows,
    musl).

    References
    ----------
    glibc manual, "Malloc Tunable Parameters"; mallopt(3) (M_MMAP_THRESHOLD: "setting
    this parameter disables the dynamic adjustment").
    """
    if _MALLOC_TUNED:
        return _MALLOC_TUNED[0]
    ok = False
    import sys

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL("libc.so.6")
            ok = bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and \
                bool(libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
        except (OSError, AttributeError):   # not glibc
            ok = False
    _MALLOC_TUNED.append(ok)
    return ok


def warm_up(cache_dir: str | None = None) -> dict:
    """Prepare a worker process: set ``NUMBA_CACHE_DIR`` (when given and numba is not yet
    configured otherwise), import terranav and run a 1-second stationary filter with GNSS,
    odometer and NHC so that the compiled kernels are loaded from numba's on-disk cache
    before the first real run; :func:`tune_malloc` first. Returns ``{"pid", "host",
    "numba_cache_dir", "malloc_tuned", "seconds"}``."""
    t0 = time.perf_counter()
    import sys

    tuned = tune_malloc()

    if cache_dir:
        if "numba" not in sys.modules:
            os.environ["NUMBA_CACHE_DIR"] = cache_dir
        elif os.environ.get("NUMBA_CACHE_DIR") != cache_dir:
            os.environ["NUMBA_CACHE_DIR"] = cache_dir
            from numba.core import config as _nb_config

            _nb_config.reload_config()
    from ..core.filter_config import FilterConfig
    from ..core.ins import nav_from
    from ..engine.navigator import Navigator
    from ..core.types import GnssData, ImuData, OdometerData

    n = 101
    t = np.arange(n) * 0.01
    imu = ImuData(t, np.zeros((n, 3)), np.tile([0.0, 0.0, -9.80], (n, 1)), kind="rate", source="warm-up")
    lla0 = np.array([0.8, 0.15, 100.0])
    nav0 = nav_from(lla0, np.zeros(3), rpy=[0.0, 0.0, 0.0])
    gnss = GnssData(np.array([0.5, 1.0]), np.tile(lla0, (2, 1)), np.full((2, 3), 1.0), source="warm-up")
    odo = OdometerData(np.arange(1, 10) * 0.1, np.zeros(9), np.full(9, 0.05), source="warm-up")
    cfg = FilterConfig(use_nhc=True, estimate_odometer_scale=True, estimate_mounting=True, smoother=True)
    Navigator(cfg).run(imu, nav0, gnss=gnss, odometer=odo)
    info = {"pid": os.getpid(), "host": socket.gethostname(), "numba_cache_dir": numba_cache_dir(),
            "malloc_tuned": tuned, "seconds": time.perf_counter() - t0}
    _WARM_INFO.clear()
    _WARM_INFO.update(info)
    return info


def resolve_callable(path: str, allow_code: bool = False):
    """``"package.module:function"`` -> the callable (imported here, on the worker).

    ``allow_code`` must be True (the run's :attr:`RunSpec.allow_code`): importing a module
    runs its code, so nothing is imported otherwise (ConfigError)."""
    if allow_code is not True:
        raise ConfigError(f"run kind {path[:200]!r} would import and run Python code: refused without --allow-code")
    mod_name, _, fn_name = path.partition(":")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ConfigError(f"run kind {path!r}: cannot import {mod_name!r} ({exc})") from None
    fn = getattr(mod, fn_name, None)
    if not callable(fn):
        raise ConfigError(f"run kind {path!r}: {mod_name} has no callable {fn_name!r}")
    return fn


def settings_overrides(sets: dict) -> dict:
    """Configuration keys with a unit (:data:`terranav.core.units.SETTINGS`, the names of the
    TOML run configuration, e.g. ``{"imu.arw_deg_sqrth": 0.3}`` or
    ``{"odometer": {"nhc_sigma_lateral_mps": 0.3}}``) -> FilterConfig field overrides in SI
    (``{"nhc_sigma_lateral": 0.3, "noise": {"gyro_arw": ...}}``), as
    :func:`filter_config_with` takes them. Unknown keys raise :class:`ConfigError`."""
    from ..core.units import SETTINGS, canonical_key, to_si

    out: dict = {}
    for key, value in _dotted_leaves(sets or {}).items():
        if key not in SETTINGS:
            known = ", ".join(k for k, st in SETTINGS.items() if st.replaced_by is None)
            raise ConfigError(f"set.{key}: not a configuration key that sets the filter (known: {known})")
        canonical_key(key, warn=True)
        si = to_si(key, value)
        for name in SETTINGS[key].fields:
            if name.startswith("noise."):
                out.setdefault("noise", {})[name[len("noise."):]] = si
            else:
                out[name] = si
    return out


def filter_config_with(cfg, overrides: dict):
    """A copy of a :class:`~terranav.core.filter_config.FilterConfig` with fields replaced.

    ``overrides`` maps field names to values; ``"noise"`` may be a table of
    :class:`~terranav.core.filter_config.ImuNoise` fields (SI units). Lists become arrays.
    Unknown names raise :class:`ConfigError`.
    """
    fields = {f.name for f in dataclasses.fields(cfg)}
    changes = {}
    for key, value in overrides.items():
        if key not in fields:
            raise ConfigError(f"filter.{key}: not a FilterConfig field (known: {', '.join(sorted(fields))})")
        if key == "noise" and isinstance(value, dict):
            nfields = {f.name for f in dataclasses.fields(cfg.noise)}
            bad = set(value) - nfields
            if bad:
                raise ConfigError(f"filter.noise.{sorted(bad)[0]}: not an ImuNoise field "
                                  f"(known: {', '.join(sorted(nfields))})")
            value = dataclasses.replace(cfg.noise, **{k: np.asarray(v, float) if isinstance(v, list) else v
                                                      for k, v in value.items()})
        elif isinstance(value, list):
            value = np.asarray(value, dtype=float)
        elif key == "cov_every":
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ConfigError(f"filter.cov_every: expected an integer, got {value!r}")
        changes[key] = value
    return dataclasses.replace(cfg, **changes)


def kitti_task(params: dict, out_dir: str | None) -> dict:
    """``kind="kitti"``: :func:`terranav.experiments.kitti.run_kitti` with ``params``.

    A ``filter`` table in ``params`` overrides fields of the experiment's filter
    configuration (:func:`~terranav.experiments.kitti.kitti_filter_config` for the run's mode,
    GNSS sigma and smoother flag), e.g. ``{"filter": {"gate_probability": 0.999,
    "nhc_sigma_lateral": 0.3, "cov_every": 2, "noise": {"gyro_arw": 1e-4}}}`` (SI field
    names); a ``set`` table sets the same fields by the run configuration's keys, in their
    units (:data:`terranav.core.units.SETTINGS`), as for ``config`` runs, e.g.
    ``{"set": {"imu.arw_deg_sqrth": 0.3, "odometer.nhc_sigma_lateral_mps": 0.3}}``. A field
    set both ways is an error.
    ``write_report`` defaults to ``False`` in batches (each run still writes
    ``metrics.json`` and ``solution.csv`` into its folder).
    """
    from ..experiments.kitti import kitti_filter_config, run_kitti

    kw = dict(params)
    if "drive_dir" not in kw:
        raise ConfigError("kitti run: parameter 'drive_dir' (the KITTI drive folder) is required")
    filt = kw.pop("filter", None)
    sets = kw.pop("set", None)
    kw.setdefault("write_report", False)
    sig = inspect.signature(run_kitti)
    bad = [k for k in kw if k not in sig.parameters or k in ("config", "prepared", "out_dir")]
    if bad:
        raise ConfigError(f"kitti run: unknown parameter(s) {', '.join(sorted(bad))}")
    from ..config import MAX_SIM_GNSS_RATE_HZ, MAX_SIM_ODOMETER_RATE_HZ, check_range

    # the simulated rates size the run's arrays: the limits of the run configuration
    for name, hi, unit in (("gnss_rate", MAX_SIM_GNSS_RATE_HZ, "Hz"), ("odometer_rate", MAX_SIM_ODOMETER_RATE_HZ, "Hz"),
                           ("gnss_sigma", 1e6, "m"), ("odometer_noise", 100.0, "m/s")):
        if name in kw:
            check_range(f"kitti run: {name}", kw[name], 0.0, hi, lo_open=name != "odometer_noise", unit=unit)
    if filt is not None and not isinstance(filt, dict):
        raise ConfigError("kitti run: 'filter' must be a table of FilterConfig fields")
    if sets is not None and not isinstance(sets, dict):
        raise ConfigError("kitti run: 'set' must be a table of configuration keys")
    if sets:
        filt = _merge_overrides(dict(filt or {}), settings_overrides(sets))
    if filt:
        mode = kw.get("mode", sig.parameters["mode"].default)
        sigma = kw.get("gnss_sigma", sig.parameters["gnss_sigma"].default)
        base = kitti_filter_config(mode, sigma, smoother=bool(kw.get("smoother", False)))
        kw["config"] = filter_config_with(base, filt)
    return run_kitti(out_dir=out_dir, **kw)


def _merge_overrides(filt: dict, extra: dict) -> dict:
    """``filt`` (FilterConfig field overrides) with ``extra`` added; a field in both is an error."""
    for key, value in extra.items():
        if key == "noise" and isinstance(filt.get("noise"), dict):
            both = set(filt["noise"]) & set(value)
            if both:
                raise ConfigError(f"kitti run: filter.noise.{sorted(both)[0]} is set both by 'filter' and by 'set'")
            filt["noise"] = {**filt["noise"], **value}
        elif key in filt:
            raise ConfigError(f"kitti run: filter.{key} is set both by 'filter' and by 'set'")
        else:
            filt[key] = value
    return filt


def _dotted_leaves(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            out.update(_dotted_leaves(v, key))
        else:
            out[key] = v
    return out


def _apply_sets(data: dict, sets: dict) -> dict:
    """``data`` with the overrides ``sets`` applied; ``sets`` may be dotted keys
    (``{"filter.gate_probability": 0.99}``) or nested tables (merged, not replaced)."""
    import copy

    data = copy.deepcopy(data)
    for key, value in _dotted_leaves(sets or {}).items():
        set_dotted(data, key, value)
    return data


def config_task(params: dict, out_dir: str | None) -> dict:
    """``kind="config"``: :func:`terranav.pipeline.run_config` on the TOML run configuration
    ``params["config"]`` with the dotted overrides ``params["set"]`` (configuration keys,
    e.g. ``{"filter": {"gate_probability": 0.999}}`` or ``{"filter.gate_probability": 0.999}``);
    returns the run's metrics (``RunResult.metrics``; its ``summary`` when the run has no
    reference). Without ``out_dir`` the run writes into a temporary folder."""
    try:
        from .. import config as tn_config
        from .. import pipeline
    except ImportError as exc:
        raise ConfigError(f"config runs need terranav.config and terranav.pipeline ({exc})") from None

    path = params.get("config")
    if not isinstance(path, str):
        raise ConfigError("config run: parameter 'config' (a TOML run configuration) is required")
    extra = set(params) - {"config", "set"}
    if extra:
        raise ConfigError(f"config run: unknown parameter(s) {', '.join(sorted(extra))} (use 'set' for overrides)")
    with open(path, "rb") as f:
        text = f.read().decode("utf-8", "replace")
    data = tn_config.toml_loads(text, path)
    data = _apply_sets(data, params.get("set") or {})
    cfg = tn_config.parse_config(data, base_dir=Path(path).resolve().parent, source=path)
    if out_dir is None:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="terranav-run-") as tmp:
            res = pipeline.run_config(cfg, tmp)
    else:
        res = pipeline.run_config(cfg, out_dir)
    # without a reference there are no accuracy metrics: the run's summary is its result
    mets = res.metrics if res.metrics is not None else res.summary
    if not isinstance(mets, dict):
        raise TypeError(f"pipeline.run_config returned {type(res).__name__} without a metrics dict")
    return mets


def _call_user(kind: str, params: dict, out_dir: str | None, allow_code: bool) -> dict:
    fn = resolve_callable(kind, allow_code)
    kw = dict(params)
    try:
        sig = inspect.signature(fn)
        takes_out = "out_dir" in sig.parameters or any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    except (TypeError, ValueError):
        takes_out = False
    if takes_out and "out_dir" not in kw:
        kw["out_dir"] = out_dir
    return fn(**kw)


def _clean_metrics(m) -> dict:
    if not isinstance(m, dict):
        raise TypeError(f"a run must return a dict of metrics, got {type(m).__name__}")
    from ..analysis.evaluate import to_jsonable

    return to_jsonable(m)


def execute(spec: dict | RunSpec, run_id: str, out_dir: str | None = None) -> dict:
    """Run one spec and return its result row (never raises for a failing run).

    Returns
    -------
    dict
        ``run_id``, ``name``, ``kind``, ``params``, ``status`` (``"ok"``/``"failed"``),
        ``error`` (``"ExceptionType: message"`` or ``""``), ``traceback``, ``wall_time_s``,
        ``cpu_time_s`` (CPU time of the worker process during the run),
        ``worker`` (host:pid), ``started_unix_s``, ``metrics`` (JSON-ready dict; ``{}`` on
        failure).
    """
    spec = spec if isinstance(spec, RunSpec) else RunSpec.from_dict(spec)
    row = {"run_id": run_id, "name": spec.name, "kind": spec.kind, "params": spec.params, "status": "ok",
           "error": "", "traceback": "", "worker": f"{socket.gethostname()}:{os.getpid()}",
           "started_unix_s": time.time(), "metrics": {}}
    t0 = time.perf_counter()
    c0 = time.process_time()
    try:
        if out_dir is not None:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
        if spec.kind == "kitti":
            m = kitti_task(spec.params, out_dir)
        elif spec.kind == "config":
            m = config_task(spec.params, out_dir)
        else:
            m = _call_user(spec.kind, spec.params, out_dir, spec.allow_code)
        row["metrics"] = _clean_metrics(m)
    except Exception as exc:  # noqa: BLE001 - a failing run is data, never the batch's end
        row["status"] = "failed"
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc(limit=20)
        row["metrics"] = {}
    row["wall_time_s"] = time.perf_counter() - t0
    row["cpu_time_s"] = time.process_time() - c0
    if not math.isfinite(row["wall_time_s"]):  # pragma: no cover - defensive
        row["wall_time_s"] = float("nan")
    return row


#: what :func:`warm_up` returned in this process (read back by :func:`warm_up_info`)
_WARM_INFO: dict = {}


def warm_up_info() -> dict:
    """The result of the last :func:`warm_up` in this process (``{}`` if none)."""
    return dict(_WARM_INFO)


#: the status fields a group task sends back (the full rows are in the dataset)
STATUS_KEYS = ("run_id", "status", "error", "worker", "wall_time_s", "cpu_time_s")


def run_group(specs: list, run_ids: list, out_dir: str, run_outputs: bool = False) -> list:
    """Run a group of runs one after the other in this (worker) process and store them.

    The rows go into one part of the batch's metrics dataset,
    ``out_dir/metrics/part-<key>.parquet`` (:func:`terranav.batch.store.write_part`, atomic,
    named by the group's run ids: a re-executed group overwrites its own part). Each run's
    own output folder ``out_dir/runs/<run_id>/`` (solution, metrics.json) is written only
    with ``run_outputs``.

    Returns
    -------
    list of dict
        Per run only :data:`STATUS_KEYS`: the compact result that travels back through the
        scheduler.
    """
    from .store import METRICS_DIR, write_part

    tune_malloc()          # also on workers that never ran the warm-up plugin
    rows = []
    for spec, rid in zip(specs, run_ids):
        run_dir = os.path.join(out_dir, "runs", rid) if run_outputs else None
        rows.append(execute(spec, rid, run_dir))
    write_part(os.path.join(out_dir, METRICS_DIR), rows)
    return [{k: r[k] for k in STATUS_KEYS} for r in rows]
