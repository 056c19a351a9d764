"""From what a user names on the command line to :class:`~terranav.batch.spec.RunSpec` s.

:func:`expand_items` takes paths and glob patterns:

* a KITTI raw drive folder (with ``oxts/``) or a drive ``.zip`` -> a ``kitti`` run;
* a TOML file with a top-level ``[batch]`` table (a *batch file*) -> its runs::

      [batch]
      kind = "kitti"                 # or "config" or "package.module:function"
      name = "drive 42"
      [batch.params]                 # parameters of every run
      drive_dir = "../shared/data/kitti_raw_2011_10_03_drive_0042_extract"
      [[batch.runs]]                 # optional: one entry per run, merged over batch.params
      name = "1 Hz"
      params = { gnss_rate = 1.0 }

  (``best_config.toml`` of a sweep is such a file). The path parameters ``drive_dir`` and
  ``config`` are relative to the batch file's folder;
* any other TOML file -> a ``config`` run of that run configuration
  (:mod:`terranav.config`).
"""

from __future__ import annotations

import glob
import os
import tomllib
import zipfile
from pathlib import Path

from ..core.exceptions import ConfigError
from .spec import BUILTIN_KINDS, RunSpec

__all__ = ["expand_items", "specs_from_batch_file", "parse_assignment"]

_PATH_KEYS = ("drive_dir", "config")


def parse_assignment(text: str) -> tuple[str, object]:
    """``"key=value"`` -> ``(key, value)``; the value is read as a TOML value (numbers,
    booleans, strings in quotes, ``[lists]``, ``{tables}``) and otherwise kept as text."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"expected key=value, got {text!r}")
    raw = raw.strip()
    from ..config import check_toml_depth

    check_toml_depth(raw, f"{key}=")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _resolve_paths(params: dict, base: Path) -> dict:
    out = dict(params)
    for k in _PATH_KEYS:
        v = out.get(k)
        if isinstance(v, str) and not os.path.isabs(v):
            cand = base / v
            if cand.exists():
                out[k] = str(cand.resolve())
    return out


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _read_toml(p: Path) -> dict:
    """A TOML file's content; unreadable or invalid files raise ConfigError naming the file."""
    from ..config import toml_loads

    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read: {exc}") from None
    return toml_loads(text, str(p))       # nesting checked before tomllib recurses


def specs_from_batch_file(path, data: dict | None = None) -> list[RunSpec]:
    """The runs of a batch file (module docstring)."""
    p = Path(path)
    if data is None:
        data = _read_toml(p)
    b = data.get("batch")
    if not isinstance(b, dict):
        raise ConfigError(f"{p}: a batch file needs a [batch] table")
    unknown = set(b) - {"kind", "name", "params", "runs", "inputs"}
    if unknown:
        raise ConfigError(f"{p}: batch.{sorted(unknown)[0]}: unknown key (kind, name, params, runs, inputs)")
    kind = b.get("kind")
    if not isinstance(kind, str):
        raise ConfigError(f"{p}: batch.kind is required ({', '.join(BUILTIN_KINDS)} or 'package.module:function')")
    base_params = b.get("params", {})
    if not isinstance(base_params, dict):
        raise ConfigError(f"{p}: batch.params must be a table")
    inputs = tuple(str((p.parent / x).resolve()) for x in b.get("inputs", []))
    runs = b.get("runs")
    name = b.get("name", "") or p.stem
    if runs is None:
        return [RunSpec(kind, _resolve_paths(base_params, p.parent), inputs, name)]
    if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs):
        raise ConfigError(f"{p}: batch.runs must be an array of tables ([[batch.runs]])")
    out = []
    for i, r in enumerate(runs):
        bad = set(r) - {"kind", "name", "params"}
        if bad:
            raise ConfigError(f"{p}: batch.runs[{i}].{sorted(bad)[0]}: unknown key (kind, name, params)")
        params = _merge(base_params, r.get("params", {}))
        out.append(RunSpec(r.get("kind", kind), _resolve_paths(params, p.parent), inputs,
                           r.get("name", f"{name} #{i}")))
    return out


def _is_kitti_drive(p: Path) -> bool:
    if p.is_dir():
        return (p / "oxts" / "timestamps.txt").exists() or (p / "timestamps.txt").exists()
    return p.suffix.lower() == ".zip" and zipfile.is_zipfile(p)


def expand_items(items) -> list[RunSpec]:
    """Paths and glob patterns -> run specs (module docstring), in the given order (matches
    of one pattern sorted). A pattern that matches nothing, or a path of no known kind,
    raises :class:`ConfigError`."""
    specs = []
    for item in items:
        s = os.fspath(item)
        paths = sorted(glob.glob(s, recursive=True)) if glob.has_magic(s) else [s]
        if not paths:
            raise ConfigError(f"{s}: no file or folder matches")
        for ps in paths:
            p = Path(ps)
            if not p.exists():
                raise ConfigError(f"{p}: file or folder not found")
            if _is_kitti_drive(p):
                specs.append(RunSpec("kitti", {"drive_dir": str(p.resolve())}, name=p.name))
            elif p.suffix.lower() == ".toml" and p.is_file():
                data = _read_toml(p)
                if "batch" in data:
                    specs.extend(specs_from_batch_file(p, data))
                else:
                    specs.append(RunSpec("config", {"config": str(p.resolve())}, name=p.stem))
            else:
                raise ConfigError(f"{p}: not a KITTI drive, a batch file or a TOML run configuration")
    return specs
