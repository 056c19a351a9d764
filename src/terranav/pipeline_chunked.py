"""``terranav run`` on a long log in bounded memory (issue #16): the chunked path of
:func:`terranav.pipeline.run_config`.

Used when ``[run] chunk_s`` is set (seconds of IMU data per block), or automatically, in
blocks of :data:`AUTO_CHUNK_S`, when the IMU file is larger than :data:`AUTO_BYTES` and the
configuration allows it (:func:`unsupported` says what does not); ``chunk_s = 0`` keeps every
run in memory. Per block of IMU samples: read it (:mod:`terranav.io.blocks`, the KF-GINS
reader's checks and messages), run the resumable filter on it with the aiding up to its end
(:class:`terranav.engine.chunked.ChunkedNavigator`), append its rows to ``solution.csv`` in
the staging folder, compare them with the reference rows read so far
(:class:`terranav.analysis.stream_metrics.StreamingMetrics`) and drop them. The smoother runs
from a spill of the forward pass in the staging folder (removed before the folder is
published). The GNSS fixes and odometer speeds (one row per measurement) are read whole.

The outputs (``solution.csv``, ``solution_smoothed.csv``, ``metrics.json``) are those of the
in-memory run (``tests/test_chunked.py`` compares them), apart from the wall times and
``metrics.json``'s ``chunked`` entry (block length and count).
"""

from __future__ import annotations

import os
import queue
import shutil
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from .core.exceptions import ConfigError, InputError

__all__ = ["AUTO_BYTES", "AUTO_CHUNK_S", "unsupported", "wanted", "run_into"]

#: IMU files larger than this run in blocks unless ``run.chunk_s = 0`` [bytes]
AUTO_BYTES = 32 << 20
#: block length of the automatic chunked run [s]
AUTO_CHUNK_S = 10.0


def unsupported(cfg, filter_config=None) -> str | None:
    """Why ``cfg`` cannot run in blocks (the first reason), or None."""
    r = cfg.run
    inp = cfg.inputs
    if r.mode in ("gnss", "odo"):
        return f"mode {r.mode!r} (a baseline; only the filter modes run in blocks)"
    if inp.imu is None or inp.imu.format != "kfgins":
        return "inputs.imu.format must be 'kfgins' (the formats with a block reader)"
    if inp.reference is not None and inp.reference.format != "kfgins":
        return "inputs.reference.format must be 'kfgins' or the reference left out"
    for s in ("gnss", "odometer"):
        spec = getattr(inp, s)
        if spec is not None and spec.format == "simulate":
            return f"inputs.{s}.format = 'simulate' (drawn from the whole reference)"
    if r.init != "reference" or inp.reference is None:
        return "run.init must be 'reference' (with [inputs.reference])"
    if r.time_offset != 0.0:
        return "run.time_offset must be 0"
    if r.start_s is not None or r.end_s is not None:
        return "run.start_s / run.end_s (cropping)"
    if cfg.outages.spec():
        return "[outages] (the outage figures need the errors around each outage)"
    if cfg.output.report:
        return "output.report = true (the report plots the whole solution)"
    if any(f != "csv" for f in cfg.output.formats):
        return "output.formats other than 'csv'"
    if r.baselines:
        return "run.baselines"
    if cfg.sensors:
        return "[sensors.*] streams"
    cal = getattr(cfg, "imu_calibration_path", None)          # [imu] calibration_file (0.2 on main)
    if callable(cal) and cal() is not None:
        return "[imu] calibration_file (applied by the whole-record reader)"
    f = cfg.filter_config() if filter_config is None else filter_config
    if f.output_cov_blocks:
        return "filter output_cov_blocks"
    if f.use_nhc:
        return "non-holonomic constraints (their epochs come from the whole IMU record)"
    uses_odo = r.mode in ("ins-odo", "gnss-ins-odo")
    if f.zupt and (f.zupt_source != "odometer" or uses_odo):
        return "zero-velocity updates (standstills detected in the whole record); set filter.zupt = false"
    return None


def wanted(cfg, filter_config=None) -> bool:
    """Whether :func:`terranav.pipeline.run_config` takes the chunked path for ``cfg``.

    Raises
    ------
    ConfigError
        ``run.chunk_s`` is set (> 0) for a configuration that cannot run in blocks.
    """
    c = cfg.run.chunk_s
    if c is not None and c == 0.0:
        return False
    why = unsupported(cfg, filter_config)
    if c is None:
        if why is not None:
            return False
        try:
            return os.stat(cfg.path_of("imu")).st_size > AUTO_BYTES
        except OSError:
            return False              # the reader says what is wrong
    if why is not None:
        raise ConfigError(f"run.chunk_s: this configuration cannot run in blocks: {why}")
    return True


def _rows_for(path, seconds: float) -> int:
    """Lines per block for ``seconds`` of data (the step of the file's first lines)."""
    from .io._common import open_regular

    f, _ = open_regular(path)
    try:
        head = f.read(1 << 16)
    finally:
        f.close()
    t = []
    for ln in head.split(b"\n")[:200]:
        try:
            t.append(float(ln.split()[0]))
        except (ValueError, IndexError):
            continue
    dt = float(np.median(np.diff(t))) if len(t) > 2 else 0.0
    if not dt > 0:
        return 10_000
    return int(min(max(seconds / dt, 100), 5_000_000))


class _Untrusted:
    """Runs of untrusted epochs across blocks (:func:`terranav.pipeline.untrusted_spans`)."""

    def __init__(self, max_spans: int = 200):
        self.max_spans = max_spans
        self.spans = []
        self.open_t0 = None
        self.last_t = None
        self.count = 0
        self.n = 0

    def add(self, t, untrusted) -> None:
        u = np.asarray(untrusted, bool)
        n = len(u)
        self.n += n
        self.count += int(u.sum())
        if n == 0:
            return
        d = np.diff(np.r_[np.int8(0), u.astype(np.int8), np.int8(0)])
        i0 = np.nonzero(d == 1)[0]
        i1 = np.nonzero(d == -1)[0] - 1
        if self.open_t0 is not None and not u[0]:
            self._close(self.open_t0, self.last_t)        # the span ended with the previous block
            self.open_t0 = None
        for a, b in zip(i0, i1):
            ta = self.open_t0 if (a == 0 and self.open_t0 is not None) else float(t[a])
            self.open_t0 = None
            if b == n - 1:
                self.open_t0 = ta                          # continues into the next block
            else:
                self._close(ta, float(t[b]))
        self.last_t = float(t[-1])

    def _close(self, a, b):
        self.spans.append([a, b])

    def result(self) -> tuple[int, float, list]:
        if self.open_t0 is not None:
            self._close(self.open_t0, self.last_t)
            self.open_t0 = None
        return self.count, (self.count / self.n if self.n else 0.0), self.spans[:self.max_spans]


class _Prefetch:
    """The items of an iterator produced ahead, in a thread (at most ``depth`` waiting):
    the next IMU block is read and parsed (:mod:`terranav.io._numparse`, compiled, without
    the GIL) while the filter runs the current one. An exception of the iterator is raised
    by :meth:`next` at its place in the sequence, as a plain loop raises it."""

    _END = object()

    def __init__(self, it, fn=None, depth: int = 1):
        self._q = queue.Queue(depth)
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, args=(it, fn), name="terranav-read", daemon=True)
        self._th.start()

    def _put(self, item) -> bool:
        while not self._stop.is_set():
            try:
                self._q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _run(self, it, fn) -> None:
        try:
            for x in it:
                if not self._put((True, x if fn is None else fn(x))):
                    return
            self._put((True, self._END))
        except BaseException as e:  # noqa: BLE001 - handed to the consumer
            self._put((False, e))
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()

    def next(self):
        """The next item, or None after the last."""
        ok, x = self._q.get()
        if not ok:
            raise x
        return None if x is self._END else x

    def close(self) -> None:
        self._stop.set()
        while self._th.is_alive():
            try:
                self._q.get(timeout=0.05)
            except queue.Empty:
                pass
        self._th.join()


class _Sink:
    """``fn`` applied to the filter's output blocks in order, in one thread (the solution
    file, the metrics), while the filter runs the next block (its compiled loop releases
    the GIL). The first exception is kept; :meth:`finish` raises it."""

    _END = object()

    def __init__(self, fn, depth: int = 1):
        self._fn = fn
        self._q = queue.Queue(depth)
        self.error = None
        self._th = threading.Thread(target=self._run, name="terranav-write", daemon=True)
        self._th.start()

    def _run(self) -> None:
        while True:
            x = self._q.get()
            if x is self._END:
                return
            if self.error is None:
                try:
                    self._fn(x)
                except BaseException as e:  # noqa: BLE001 - raised by finish()
                    self.error = e

    def put(self, x) -> None:
        if self.error is not None:
            self.finish()
        self._q.put(x)

    def finish(self) -> None:
        """Wait for the blocks given so far; raise the first exception of ``fn``."""
        if self._th.is_alive():
            self._q.put(self._END)
            self._th.join()
        if self.error is not None:
            e, self.error = self.error, None
            raise e


def _block_trajectory(blk, lay, time_base):
    from .engine.navigator import Solution

    return Solution(blk.t, blk.nav, blk.std, None, lay, time_base=time_base, flags=blk.flags).trajectory()


class _Reference:
    """The reference read a block at a time, fed to the metrics up to a time."""

    def __init__(self, path, rows):
        from .io.blocks import kfgins_nav_blocks

        self.reader = kfgins_nav_blocks(path, rows)
        self.it = iter(self.reader)
        self.pending = []           # blocks read for the initialization, not yet fed
        self.t_last = -np.inf
        self.done = False

    def read(self):
        try:
            data, _ = next(self.it)
        except StopIteration:
            self.done = True
            return None
        self.t_last = float(data.t[-1])
        return data

    def feed_until(self, metrics_list, t_end: float) -> None:
        for d in self.pending:
            for m in metrics_list:
                m.add_reference(d)
        self.pending = []
        while not self.done and self.t_last < t_end:
            d = self.read()
            if d is not None:
                for m in metrics_list:
                    m.add_reference(d)


def _innovations(updates):
    """The innovation columns of an update log (no state history): all that the run's
    innovation summary reads, without the copies of the estimates that
    ``FilterLog.from_update_log`` makes for the states (the FilterLog is not returned)."""
    from types import SimpleNamespace

    return SimpleNamespace(t=updates.t, kind=updates.kind, innovation=updates.innovation,
                           innovation_var=updates.innovation_var, nis=updates.nis, accepted=updates.accepted)


def run_into(cfg, out_dir, progress=None, filter_config=None):
    """:func:`terranav.pipeline._run_into` for the chunked path (``out_dir``: the staging
    folder, or None: nothing written, the metrics still computed)."""
    from . import pipeline as P
    from .analysis.evaluate import FilterLog
    from .analysis.stream_metrics import StreamingMetrics
    from .core.types import GnssData
    from .engine.chunked import ChunkedNavigator
    from .engine.events import build_events
    from .engine.filter_kernel import FL_UNTRUSTED
    from .io.blocks import CsvBlockWriter, kfgins_imu_blocks, peek_last_time

    def step(name, frac):
        if progress is not None:
            progress(name, frac)

    wall0 = time.perf_counter()
    r = cfg.run
    mode = r.mode
    chunk_s = float(r.chunk_s) if r.chunk_s else AUTO_CHUNK_S
    out = Path(out_dir) if out_dir is not None else None
    tmp = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        spill = out / ".chunk-spill"
    else:
        tmp = tempfile.mkdtemp(prefix="terranav-chunks-")
        spill = Path(tmp)
    spill.mkdir(parents=True, exist_ok=True)
    writers_open = []
    metrics_open = []
    nav = None
    try:
        step("reading inputs", 0.0)
        gspec = cfg.inputs.gnss
        kf_gnss = gspec is not None and gspec.format == "kfgins"
        drop = {"imu": None, "reference": None} | ({"gnss": None} if kf_gnss else {})
        small = cfg.model_copy(update={"inputs": cfg.inputs.model_copy(update=drop)})
        inp = P.load_inputs(small)
        if kf_gnss:
            # read by blocks, parsed with numpy (no pandas import: 75 MB resident)
            from .io.blocks import read_kfgins_gnss

            g_rep = inp.reports
            inp.gnss, rep = read_kfgins_gnss(cfg.path_of("gnss"))
            inp.reports = {"gnss": rep, **g_rep}
        imu_path = cfg.path_of("imu")
        ref_path = cfg.path_of("reference")
        imu_reader = kfgins_imu_blocks(imu_path, _rows_for(imu_path, chunk_s))
        ref = _Reference(ref_path, _rows_for(ref_path, chunk_s))
        imu_it = iter(imu_reader)
        imu0 = P.rotate_imu(next(imu_it)[0], cfg.inputs.imu.rotation_deg)
        t_first = float(imu0.t[0])
        t_end = peek_last_time(imu_path)
        if t_end is None or not t_end >= float(imu0.t[-1]):
            t_end = np.inf            # the block reader will name the bad line
        # the reference up to the first epoch for the initial state
        first_ref = []
        while not ref.done and ref.t_last < t_first:
            d = ref.read()
            if d is not None:
                first_ref.append(d)
        if not first_ref:
            raise InputError("empty reference", str(ref_path))
        ref.pending = first_ref
        from .analysis.stream_metrics import concat_rows

        ref_init = first_ref[0]
        for d in first_ref[1:]:
            ref_init = concat_rows(ref_init, d)
        step("simulating / cropping", 0.1)
        # aiding inside the IMU span, as prepare_run crops it
        inp.gnss = P._crop_stream(inp.gnss, t_first - 1e-9, t_end + 1e-9)
        inp.odometer = P._crop_stream(inp.odometer, t_first - 1e-9, t_end + 1e-9)
        if inp.gnss is not None and len(inp.gnss) == 0:
            raise InputError("no GNSS fix inside the run's time span (different time bases?)", inp.gnss.source,
                             field="time")
        fcfg = cfg.filter_config() if filter_config is None else filter_config
        uses_gnss = mode.startswith("gnss")
        uses_odo = mode in ("ins-odo", "gnss-ins-odo")
        gnss = inp.gnss if uses_gnss else None
        odo = inp.odometer if uses_odo else None
        gnss_used = inp.gnss
        step("initializing", 0.2)
        nav0, info = P._init_from_reference(imu0, ref_init)
        info = dict(info)
        del ref_init
        gnss_mask = None
        if odo is not None and odo.t[0] <= t_first:
            odo = P._crop_stream(odo, np.nextafter(t_first, np.inf), np.inf)
        if gnss is not None and gnss.t[0] <= t_first:
            gnss_mask = gnss.t > t_first
        compiled = ""
        if progress is not None:
            from .engine.compile_stage import STAGE, compile_kernels, needs_compiling

            if needs_compiling():
                step(STAGE, 0.35)
                compiled = f" (kernels compiled in {compile_kernels(fcfg, imu0, nav0, gnss, odo):.0f} s)"
        step("running the filter" + compiled, 0.4)
        events = build_events(imu0, fcfg, gnss, odo, gnss_mask if uses_gnss else None, None, None)
        nav = ChunkedNavigator(fcfg, nav0, events, imu0.kind, spill_dir=spill, time_base=imu0.time_base)
        lay = nav.kin.lay
        label = {"ins": "INS only", "ins-odo": "INS/odometry", "gnss-ins": "GNSS/INS",
                 "gnss-ins-odo": "GNSS/INS/odometry"}[mode]
        primary = f"{label} forward"
        sm_name = f"{label} smoothed"
        gnss_for_metrics = gnss_used if uses_gnss else None
        lever_gnss = P._gnss_lever_arm(cfg)
        met = StreamingMetrics(primary, spill, gnss=gnss_for_metrics, gnss_lever_arm_b=lever_gnss)
        metrics_open.append(met)
        csv = CsvBlockWriter(out / "solution.csv") if out is not None and "csv" in cfg.output.formats else None
        if csv is not None:
            writers_open.append(csv)
        unt = _Untrusted()
        run_time = 0.0
        n_blocks = 0
        time_base = imu0.time_base
        rotation = cfg.inputs.imu.rotation_deg

        def sink(blk):
            tr = _block_trajectory(blk, lay, time_base)
            if csv is not None:
                csv.write(tr)
            unt.add(blk.t, (blk.flags & FL_UNTRUSTED) != 0)
            ref.feed_until([met], float(blk.t[-1]))
            met.add_solution(tr)

        # three stages at once, in order: reading block k+1, the filter on block k, writing
        # and scoring block k-1 (the same calls on the same blocks as one loop)
        reader = _Prefetch(imu_it, lambda item: P.rotate_imu(item[0], rotation))
        writer = _Sink(sink)
        try:
            data = imu0
            while data is not None:
                t_run = time.perf_counter()
                blk = nav.push(data.t, data.gyro, data.accel)
                run_time += time.perf_counter() - t_run
                n_blocks += 1
                writer.put(blk)
                del blk
                data = reader.next()
        except BaseException:
            writer.finish()            # an error of an earlier block first, as in one loop
            raise
        finally:
            reader.close()
        writer.finish()
        if np.isfinite(t_end) and nav._t_last != t_end:
            raise InputError("the IMU file changed while it was read", str(imu_path))
        ref.feed_until([met], np.inf)
        sol = nav.solution()
        step("evaluating", 0.7)
        mets = {primary: met.result()}
        met.close()

        files = {}
        if csv is not None:
            csv.close()
            files["solution_csv"] = out / "solution.csv"
        n_upd = len(sol.updates.t)
        if fcfg.smoother and n_upd > 1:
            step("smoothing", 0.75)
            met2 = StreamingMetrics(sm_name, spill, gnss=gnss_for_metrics, gnss_lever_arm_b=lever_gnss)
            metrics_open.append(met2)
            ref2 = _Reference(ref_path, _rows_for(ref_path, chunk_s))
            csv2 = None
            if out is not None and cfg.output.smoothed and "csv" in cfg.output.formats:
                csv2 = CsvBlockWriter(out / "solution_smoothed.csv")
                writers_open.append(csv2)
            rows = _rows_for(imu_path, chunk_s)
            for blk in nav.smoothed_blocks(rows):
                tr = _block_trajectory(blk, lay, time_base)
                tr.source = "terranav-smoothed"
                if csv2 is not None:
                    csv2.write(tr)
                ref2.feed_until([met2], float(blk.t[-1]))
                met2.add_solution(tr)
            ref2.feed_until([met2], np.inf)
            mets[sm_name] = met2.result()
            met2.close()
            if csv2 is not None:
                csv2.close()
                files["solution_smoothed_csv"] = out / "solution_smoothed.csv"
        nav.close()
        step("writing outputs", 0.9)
        inp.reports = {"imu": imu_reader.report, "reference": ref.reader.report, **inp.reports}
        health = P._health(inp, sol)
        repairs = P.input_repairs(inp)
        c = (sol.info or {}).get("health", {}).get("counters", {})
        fhealth = {k: int(c.get(k, 0)) for k in ("reinit_gnss", "gnss_jump", "reinit_refused", "cov_inflated",
                                                 "imu_gap", "state_restored")}
        fhealth["untrusted_epochs"], fhealth["untrusted_fraction"], fhealth["untrusted_spans_s"] = unt.result()
        logs = {primary: FilterLog.from_update_log(_innovations(sol.updates), name=primary)}
        info["chunked"] = {"chunk_s": chunk_s, "blocks": n_blocks}
        empty = P.Trajectory(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), source="terranav",
                             time_base=time_base)
        inp.reference = None
        res = P._finish_run(cfg, out, wall0, mets=mets, primary=primary, n_imu=nav.n_samples, run_time=run_time,
                            time_base=time_base, outages=[], gnss_used=gnss_used if isinstance(gnss_used, GnssData)
                            else None, uses_gnss=uses_gnss, health=health, repairs=repairs, info=info, sol=sol,
                            fhealth=fhealth, logs=logs, files=files, traj=empty, smoothed=None, inp=inp,
                            progress=progress, has_reference=True)
        return res
    finally:
        for w in writers_open:
            w.close()
        for m in metrics_open:
            m.close()
        if nav is not None:
            nav.close()
        shutil.rmtree(spill, ignore_errors=True)
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
