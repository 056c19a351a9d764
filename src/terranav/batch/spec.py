"""What one batch run is, and its identity.

A :class:`RunSpec` names a kind of run and its parameters:

``"kitti"``
    :func:`terranav.experiments.kitti.run_kitti` with ``params`` as keyword arguments
    (``drive_dir``, ``mode``, ``gnss_rate``, ``gnss_sigma``, ``odometer_scale_error``,
    ``outages``, ``init``, ``seed``, ...).
``"config"``
    :func:`terranav.pipeline.run_config` on the TOML run configuration ``params["config"]``
    with the dotted-key overrides ``params["set"]`` (e.g. ``{"filter.gate_probability": 0.999}``).
``"package.module:function"``
    Any importable Python callable, called as ``function(**params)`` (plus ``out_dir=`` when
    it takes one); it returns a ``dict`` of metrics. Such a kind imports and runs code, so a
    batch file naming one could run anything (``kind = "os:system"``): it is refused unless
    allowed explicitly, by ``RunSpec(..., allow_code=True)`` in Python or, on the command
    line, ``terranav batch|montecarlo|sweep --allow-code`` (which creates the runs inside
    :func:`allow_code`).

The run id (:func:`run_id`) is a SHA-256 over the kind, the parameters (canonical JSON),
the terranav version and the *content* fingerprints of the input files and folders
(:func:`fingerprint_path`), so re-running a batch skips exactly the runs whose
configuration and data are unchanged.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import json
import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..core.exceptions import ConfigError
from ..core.units import SETTINGS

__all__ = ["RunSpec", "run_id", "fingerprint_path", "input_paths", "canonical_json", "to_plain",
           "BUILTIN_KINDS", "SMALL_FILE_BYTES", "allow_code", "is_code_kind", "flatten"]

#: kinds implemented by terranav itself (any other kind is a "module:function" path)
BUILTIN_KINDS = ("kitti", "config")
#: files up to this size are hashed whole; larger ones by size, mtime and their first/last MiB
SMALL_FILE_BYTES = 4 * 1024 * 1024
_EDGE_BYTES = 1024 * 1024
#: parameter names whose string value is an input path for the built-in kinds
_PATH_PARAMS = {"kitti": ("drive_dir",), "config": ("config",)}
#: default of ``RunSpec.allow_code`` when not given (set by :func:`allow_code`)
_ALLOW_CODE: contextvars.ContextVar = contextvars.ContextVar("terranav_batch_allow_code", default=False)


@contextlib.contextmanager
def allow_code(allowed: bool = True):
    """Within the block, :class:`RunSpec` objects created without an explicit ``allow_code``
    (e.g. from batch files by :func:`terranav.batch.expand_items`) may name
    ``"package.module:function"`` kinds. This is what ``--allow-code`` does on the command
    line; only use it for batch files you trust, since such a kind runs arbitrary code."""
    token = _ALLOW_CODE.set(bool(allowed))
    try:
        yield
    finally:
        _ALLOW_CODE.reset(token)


def is_code_kind(kind: str) -> bool:
    """True for a ``"package.module:function"`` kind (imports and calls Python code)."""
    return kind not in BUILTIN_KINDS


def to_plain(obj):
    """Convert parameters to plain JSON-able Python values (numpy scalars/arrays, tuples,
    Paths); raises :class:`ConfigError` on anything else."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise ConfigError(f"parameter names must be strings, got {k!r}")
            out[k] = to_plain(v)
        return out
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_plain(obj.tolist())
    if obj is None or isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise ConfigError(f"run parameter of type {type(obj).__name__} is not representable: {obj!r} "
                      "(use numbers, strings, booleans, lists and tables)")


def flatten(d, prefix: str = "") -> dict:
    """Nested dicts -> ``{"a.b": v}``; lists of dicts -> ``"a.0.b"``; other lists stay lists."""
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, dict):
                out.update(flatten(v, key))
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for i, x in enumerate(v):
                    out.update(flatten(x, f"{key}.{i}"))
            else:
                out[key] = v
    return out


def canonical_json(obj) -> str:
    """Deterministic JSON (sorted keys, no spaces, exact float repr; NaN/inf as strings)."""
    def enc(v):
        if isinstance(v, float) and not math.isfinite(v):
            return {"__float__": repr(v)}
        if isinstance(v, dict):
            return {k: enc(x) for k, x in v.items()}
        if isinstance(v, list):
            return [enc(x) for x in v]
        return v
    return json.dumps(enc(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch.

    Parameters
    ----------
    kind : str
        ``"kitti"``, ``"config"`` or ``"package.module:function"`` (module docstring).
    params : dict
        Keyword arguments (plain values: numbers, strings, booleans, lists, tables).
    inputs : tuple of str
        Extra input files/folders whose content goes into the run id (the built-in kinds'
        ``drive_dir``/``config``, and every string parameter naming an existing path, are
        added automatically).
    name : str
        Label shown in reports (not part of the run id).
    allow_code : bool, optional
        Must be True for a ``"package.module:function"`` kind, which imports and runs that
        code (ConfigError otherwise). None (the default) takes the setting of the enclosing
        :func:`allow_code` block, False outside one. Not part of the run id.
    """

    kind: str
    params: dict = field(default_factory=dict)
    inputs: tuple = ()
    name: str = ""
    allow_code: bool | None = field(default=None, compare=False)

    def __post_init__(self):
        if not isinstance(self.kind, str) or not self.kind:
            raise ConfigError("run kind must be a non-empty string")
        allowed = _ALLOW_CODE.get() if self.allow_code is None else self.allow_code is True
        object.__setattr__(self, "allow_code", bool(allowed))
        if is_code_kind(self.kind):
            mod, sep, fn = self.kind.partition(":")
            if not sep or not mod or not fn.isidentifier() or not all(p.isidentifier() for p in mod.split(".")):
                raise ConfigError(f"unknown run kind {self.kind[:200]!r}: expected one of {', '.join(BUILTIN_KINDS)} "
                                  "or a callable path 'package.module:function'")
            if not allowed:
                raise ConfigError(f"run kind {self.kind[:200]!r} would import and run Python code: refused; only "
                                  f"{' and '.join(BUILTIN_KINDS)} run by default (pass --allow-code to terranav "
                                  "batch/montecarlo/sweep, or allow_code=True to RunSpec, for code you trust)")
        object.__setattr__(self, "params", to_plain(dict(self.params)))
        object.__setattr__(self, "inputs", tuple(os.fspath(p) for p in self.inputs))

    def to_dict(self) -> dict:
        d = {"kind": self.kind, "params": self.params, "inputs": list(self.inputs), "name": self.name}
        if self.allow_code and is_code_kind(self.kind):
            d["allow_code"] = True          # carried to the worker, which checks again
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "RunSpec":
        return cls(d["kind"], d.get("params", {}), tuple(d.get("inputs", ())), d.get("name", ""),
                   allow_code=d.get("allow_code") is True)

    def param_key(self, key: str) -> str:
        """Where a (dotted) parameter name goes in ``params``: for ``config`` runs every
        name except ``config`` is a run-configuration key under ``set``
        (``filter.gate_probability`` -> ``set.filter.gate_probability``). ``kitti`` runs
        take the same names for the settings of :data:`terranav.core.units.SETTINGS`
        (``imu.arw_deg_sqrth`` -> ``set.imu.arw_deg_sqrth``, converted to the filter's SI
        field by the task); a key that is also the SI field's own name
        (``filter.gate_probability``) stays in the ``filter`` table."""
        if key.startswith("set."):
            return key
        if self.kind == "config" and key != "config":
            return "set." + key
        if self.kind == "kitti" and key in SETTINGS and key != "filter." + SETTINGS[key].fields[0]:
            return "set." + key
        return key

    def with_params(self, name: str | None = None, **updates) -> "RunSpec":
        """A copy with some parameters replaced (dotted names set nested tables; see
        :meth:`param_key` for ``config`` runs)."""
        params = json.loads(json.dumps(self.params))
        for key, value in updates.items():
            set_dotted(params, self.param_key(key), value)
        return RunSpec(self.kind, params, self.inputs, self.name if name is None else name,
                       allow_code=self.allow_code)


def set_dotted(d: dict, key: str, value) -> None:
    """``set_dotted(p, "filter.noise.gyro_arw", v)`` sets ``p["filter"]["noise"]["gyro_arw"]``,
    creating tables on the way; raises :class:`ConfigError` if a non-table is in the way."""
    parts = key.split(".")
    cur = d
    for p in parts[:-1]:
        nxt = cur.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"cannot set {key!r}: {p!r} is a value, not a table")
        cur = nxt
    cur[parts[-1]] = to_plain(value)


def _walk_strings(obj):
    if isinstance(obj, str):
        yield obj
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _walk_strings(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _walk_strings(v)


def input_paths(spec: RunSpec) -> list[str]:
    """Input files/folders of a run: the built-in kind's path parameter, ``spec.inputs`` and
    every string parameter that names an existing file or folder (absolute, de-duplicated,
    sorted). For ``"config"`` runs the files named inside the TOML are added by
    :func:`run_id` (they are only known after reading it)."""
    found = set()
    for key in _PATH_PARAMS.get(spec.kind, ()):
        v = spec.params.get(key)
        if isinstance(v, str):
            found.add(os.path.abspath(v))
    for p in spec.inputs:
        found.add(os.path.abspath(p))
    for s in _walk_strings(spec.params):
        if len(s) < 4096 and ("/" in s or os.sep in s or "." in s):
            try:
                if os.path.exists(s):
                    found.add(os.path.abspath(s))
            except (OSError, ValueError):
                pass
    return sorted(found)


_FP_CACHE: dict = {}


def _file_fingerprint(path: str, st: os.stat_result) -> str:
    key = (path, st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino)
    hit = _FP_CACHE.get(key)
    if hit is not None:
        return hit
    h = hashlib.sha256()
    with open(path, "rb") as f:
        if st.st_size <= SMALL_FILE_BYTES:
            h.update(b"full:")
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        else:
            h.update(f"edges:{st.st_size}:{st.st_mtime_ns}:".encode())
            h.update(f.read(_EDGE_BYTES))
            f.seek(st.st_size - _EDGE_BYTES)
            h.update(f.read(_EDGE_BYTES))
    fp = h.hexdigest()
    _FP_CACHE[key] = fp
    return fp


def fingerprint_path(path) -> str:
    """Content fingerprint of a file or folder (hex SHA-256).

    Files up to :data:`SMALL_FILE_BYTES` are hashed whole (their name and time stamps do not
    matter); larger files by size, modification time and their first and last MiB. A folder
    is the hash of the sorted relative paths of all its files with their fingerprints
    (symbolic links followed; names starting with ``.`` and ``__pycache__`` folders skipped).
    A missing path raises :class:`ConfigError`.
    """
    p = os.path.abspath(os.fspath(path))
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise ConfigError(f"input not found: {p}") from None
    if not os.path.isdir(p):
        return _file_fingerprint(p, st)
    entries = _tree_files(p)
    # the folder's stat signature (every file's relative name, size, times, inode): when it
    # is unchanged so is every file's cached fingerprint, so the folder's is too
    sig = [(rel, s.st_size, s.st_mtime_ns, s.st_ctime_ns, s.st_ino) for rel, _, s in entries]
    hit = _DIR_CACHE.get(p)
    if hit is not None and hit[0] == sig:
        return hit[1]
    h = hashlib.sha256(b"dir:")
    for rel, full, fst in entries:
        h.update(rel.encode("utf-8", "surrogateescape") + b"\0")
        h.update(_file_fingerprint(full, fst).encode() + b"\n")
    fp = h.hexdigest()
    _DIR_CACHE[p] = (sig, fp)
    return fp


#: folder -> (stat signature, fingerprint) of the last fingerprint taken in this process
_DIR_CACHE: dict = {}


def _tree_files(root: str) -> list:
    """``(relative path, full path, stat)`` of every file under ``root``, sorted by relative
    path (symbolic links followed; names starting with ``.`` and ``__pycache__`` skipped)."""
    out = []
    stack = [("", root)]
    while stack:
        rel_dir, d = stack.pop()
        with os.scandir(d) as it:
            for e in it:
                name = e.name
                if name.startswith("."):
                    continue
                rel = f"{rel_dir}{os.sep}{name}" if rel_dir else name
                if e.is_dir(follow_symlinks=True):
                    if name != "__pycache__":
                        stack.append((rel, e.path))
                else:
                    out.append((rel, e.path, e.stat(follow_symlinks=True)))
    out.sort(key=lambda t: t[0])
    return out


def _config_inputs(spec: RunSpec) -> list[str]:
    """Files named inside a ``config`` run's TOML (strings resolving to existing paths,
    relative to the TOML's folder)."""
    cfg = spec.params.get("config")
    if not isinstance(cfg, str) or not os.path.isfile(cfg):
        return []
    from ..config import toml_loads

    try:
        with open(cfg, "rb") as f:
            text = f.read().decode("utf-8", "replace")
    except OSError as exc:
        raise ConfigError(f"{cfg}: cannot read run configuration: {exc}") from None
    data = toml_loads(text, cfg)
    base = os.path.dirname(os.path.abspath(cfg))
    out = []
    for s in _walk_strings(data):
        if 0 < len(s) < 4096:
            cand = s if os.path.isabs(s) else os.path.join(base, s)
            try:
                if ("/" in s or "." in s) and os.path.exists(cand):
                    out.append(os.path.abspath(cand))
            except (OSError, ValueError):
                pass
    return out


def _fingerprint_or_missing(p: str) -> str:
    # a missing input makes the run fail when it executes (reported with the batch), not the batch
    return fingerprint_path(p) if os.path.exists(p) else "missing"


def run_id(spec: RunSpec, *, length: int = 20, cache: dict | None = None) -> str:
    """The run's key: hex SHA-256 (first ``length`` digits) of kind, parameters, terranav
    version and the content fingerprints of its inputs (:func:`input_paths`).

    ``cache`` (path -> fingerprint) lets the runs of one batch share the fingerprint of a
    common input (a Monte Carlo study hashes its drive once, not once per seed); it must
    not outlive the batch, since inputs may change between batches.
    """
    from .. import __version__

    paths = sorted(set(input_paths(spec)) | set(_config_inputs(spec) if spec.kind == "config" else []))
    fps = {}
    for p in paths:
        if cache is not None and p in cache:
            fps[p] = cache[p]
        else:
            fps[p] = _fingerprint_or_missing(p)
            if cache is not None:
                cache[p] = fps[p]
    doc = {"kind": spec.kind, "params": spec.params, "terranav": __version__, "inputs": fps}
    return hashlib.sha256(canonical_json(doc).encode()).hexdigest()[:length]
