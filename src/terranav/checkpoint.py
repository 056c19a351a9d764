"""Checkpoint and resume of the navigation filter (issue 7).

A checkpoint is one NumPy ``.npz`` archive (uncompressed), written atomically
(:func:`terranav.io._common.atomic_path`: a temporary file in the target folder,
``fsync``-ed, then renamed over the target), holding:

* ``format`` (str) = ``"terranav-checkpoint"``, ``version`` (int) = 1, ``kind`` (str):
  ``"filter-state"`` (a bare :class:`~terranav.filter_kernel.FilterState`) or
  ``"stream"`` (a whole :class:`~terranav.streaming.StreamNavigator`);
* ``config_digest`` (str): SHA-256 of the filter and health configuration the state
  belongs to; resuming with a different configuration raises ConfigError;
* ``meta`` (str): JSON with the scalar state (stream front end: clock offset, last
  sample, counters, health log, ...);
* the arrays: ``sv``, ``sm``, ``si`` (filter state, see ``filter_kernel.SV_*``,
  ``SM_*``, ``SI_*``), and for a stream the stored states ``snap_*``, the pending and
  in-window events ``pending_*``/``window_*`` (t, kind, seq, data), the IMU ring
  ``ring_*``, and the history ``h_*`` (outputs, update rows, health rows).

Resuming a stream from its checkpoint and pushing the rest of the data gives
bit-identical results to the uninterrupted run (tests/test_streaming.py).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from .exceptions import ConfigError, InputError
from .filter_config import FilterConfig
from .filter_kernel import FilterState
from .health import HealthConfig
from .io._common import atomic_path

FORMAT = "terranav-checkpoint"
VERSION = 1

__all__ = ["save_state", "load_state", "save_stream", "load_stream", "config_digest", "FORMAT", "VERSION"]


def config_digest(config: FilterConfig, health: HealthConfig | None = None) -> str:
    """SHA-256 of the configuration (its repr, arrays included)."""
    np_opts = np.get_printoptions()
    try:
        np.set_printoptions(precision=17, threshold=10**6)
        text = repr(config) + "|" + repr(health or HealthConfig())
    finally:
        np.set_printoptions(**np_opts)
    return hashlib.sha256(text.encode()).hexdigest()


def _write(path, kind: str, digest: str, arrays: dict, meta: dict) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, format=np.array(FORMAT), version=np.array(VERSION), kind=np.array(kind),
                     config_digest=np.array(digest), meta=np.array(json.dumps(meta)), **arrays)
            f.flush()
            import os
            os.fsync(f.fileno())
    return path


def _read(path, kind: str, digest: str | None):
    path = Path(path)
    if not path.is_file():
        raise InputError("checkpoint file not found", str(path))
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise InputError(f"not a readable checkpoint: {e}", str(path)) from None
    if str(data.get("format", "")) != FORMAT:
        raise InputError(f"not a terranav checkpoint (format {data.get('format')!r})", str(path), field="format")
    if int(data["version"]) != VERSION:
        raise InputError(f"checkpoint version {int(data['version'])}, this terranav reads {VERSION}", str(path),
                         field="version")
    if str(data["kind"]) != kind:
        raise InputError(f"checkpoint holds a {str(data['kind'])!r}, expected {kind!r}", str(path), field="kind")
    if digest is not None and str(data["config_digest"]) != digest:
        raise ConfigError(f"{path}: the checkpoint was written with a different filter configuration")
    meta = json.loads(str(data.pop("meta")))
    for k in ("format", "version", "kind", "config_digest"):
        data.pop(k)
    return data, meta


def save_state(path, state: FilterState, config: FilterConfig, health: HealthConfig | None = None) -> Path:
    """Write a bare filter state (atomic)."""
    return _write(path, "filter-state", config_digest(config, health),
                  {"sv": state.sv, "sm": state.sm, "si": state.si}, {})


def load_state(path, config: FilterConfig, health: HealthConfig | None = None) -> FilterState:
    """Read a filter state written by :func:`save_state` for the same configuration."""
    data, _ = _read(path, "filter-state", config_digest(config, health))
    return FilterState(data["sv"].copy(), data["sm"].copy(), data["si"].copy())


def save_stream(path, sn) -> Path:
    """Write the complete state of a :class:`~terranav.streaming.StreamNavigator` (atomic)."""
    from .streaming import stream_state

    arrays, meta = stream_state(sn)
    meta["nav0"] = sn.kin.nav0.tolist()
    meta["est0"] = sn.kin.est0.tolist()
    return _write(path, "stream", config_digest(sn.config, sn.health), arrays, meta)


def load_stream(path, config: FilterConfig, health: HealthConfig | None = None):
    """Re-create a :class:`~terranav.streaming.StreamNavigator` from :func:`save_stream`;
    pushing the remaining data continues the run exactly."""
    from .streaming import StreamNavigator, restore_stream

    data, meta = _read(path, "stream", config_digest(config, health))
    sn = StreamNavigator(config, np.array(meta["nav0"]), imu_kind=meta["imu_kind"], health=health,
                         est0=np.array(meta["est0"]), keep_history=meta["keep_history"],
                         nhc_pseudo=meta["nhc_pseudo"])
    restore_stream(sn, data, meta)
    return sn
