"""Studies built from many runs: Monte Carlo error budgets and parameter sweeps.

Monte Carlo
    :func:`montecarlo_specs` repeats one run with seeds ``seed0 .. seed0 + n - 1`` (the
    run's own simulated GNSS and odometer noise) and, optionally, per-run random parameters
    drawn from :class:`Distribution` s (e.g. an odometer scale error ``normal(0, 0.005)`` or
    a randomly placed GNSS outage ``outage(length=30, start=10:80)``). Each parameter is
    drawn from its own stream ``numpy.random.default_rng([seed, 0x7E77A, crc32(name)])``, so
    the spec list -- and therefore every run id -- is the same each time, and two studies
    that vary different sets of parameters share the draws of the common ones. :func:`distribution_summary` gives median, 95th
    percentile, mean, std, min and max of every metric over the successful runs.
Sweeps
    :func:`grid_specs` (Cartesian product) or :func:`random_specs` (independent draws) over
    dotted parameter names (``filter.gate_probability``, ``filter.noise.gyro_arw`` ...);
    :func:`rank` orders the runs by one metric and :func:`write_best_config` writes the
    winning parameters as TOML.

Percentiles are numpy's default (linear interpolation between order statistics).
"""

from __future__ import annotations

import itertools
import json
import math
import re
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.exceptions import ConfigError
from .spec import RunSpec, flatten, to_plain
from .tasks import _apply_sets

__all__ = ["Distribution", "parse_distribution", "montecarlo_specs", "grid_specs", "random_specs",
           "distribution_summary", "rank", "write_best_config", "toml_dumps",
           "MC_DEFAULT_METRICS"]

#: metrics summarised first in Monte Carlo reports (when the runs have them)
MC_DEFAULT_METRICS = ("outage_horizontal_error_max_rms_m", "outage_horizontal_error_end_rms_m",
                      "outage_percent_max", "horizontal_rmse_m", "cep95_m", "horizontal_max_m", "yaw_rmse_deg")
_MC_STREAM = 0x7E77A


@dataclass(frozen=True)
class Distribution:
    """A random parameter: ``kind`` in ``normal, uniform, loguniform, randint, choice, outage``.

    ``normal(mu, sigma)``, ``uniform(lo, hi)``, ``loguniform(lo, hi)`` (log-uniform, lo > 0),
    ``randint(lo, hi)`` (integers lo..hi inclusive), ``choice(a, b, ...)`` and
    ``outage(length=L, start=a:b, count=n)``: ``n`` non-overlapping GNSS outages of ``L`` s
    whose starts (seconds after the start of the data) are uniform in ``[a, b]``, returned as
    ``[[start, length], ...]`` sorted (what ``run_kitti(outages=...)`` takes).
    """

    kind: str
    args: tuple

    def sample(self, rng: np.random.Generator):
        a = self.args
        if self.kind == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.kind == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.kind == "randint":
            return int(rng.integers(int(a[0]), int(a[1]) + 1))
        if self.kind == "choice":
            return a[int(rng.integers(len(a)))]
        if self.kind == "outage":
            length, lo, hi, count = a
            for _ in range(1000):
                starts = np.sort(rng.uniform(lo, hi, int(count)))
                if count == 1 or np.all(np.diff(starts) > length):
                    return [[round(float(s), 6), float(length)] for s in starts]
            raise ConfigError(f"outage(): cannot place {count} non-overlapping {length} s outages in [{lo}, {hi}]")
        raise ConfigError(f"unknown distribution {self.kind!r}")  # pragma: no cover - checked at parse


_DIST_RE = re.compile(r"^\s*([a-z]+)\s*\((.*)\)\s*$", re.S)


def _number(tok: str, text: str):
    try:
        v = float(tok)
    except ValueError:
        raise ConfigError(f"distribution {text!r}: {tok!r} is not a number") from None
    return int(v) if re.fullmatch(r"[+-]?\d+", tok.strip()) else v


def parse_distribution(text) -> Distribution:
    """``"normal(0, 0.005)"``, ``"uniform(1e-4, 1e-3)"``, ``"choice(1, 2, 4)"``,
    ``"outage(length=30, start=10:80, count=1)"`` ... -> :class:`Distribution`. A
    :class:`Distribution` passes through."""
    if isinstance(text, Distribution):
        return text
    m = _DIST_RE.match(str(text))
    if not m:
        raise ConfigError(f"distribution {text!r}: expected name(args), e.g. normal(0, 0.005)")
    kind, body = m.group(1), m.group(2)
    parts = [p.strip() for p in body.split(",") if p.strip()]
    if kind == "outage":
        kw = {}
        for p in parts:
            k, sep, v = p.partition("=")
            if not sep:
                raise ConfigError(f"distribution {text!r}: outage() takes length=, start=a:b, count=")
            kw[k.strip()] = v.strip()
        unknown = set(kw) - {"length", "start", "count"}
        if unknown or "length" not in kw or "start" not in kw:
            raise ConfigError(f"distribution {text!r}: outage() needs length= and start=a:b (count= optional)")
        lo, sep, hi = kw["start"].partition(":")
        if not sep:
            raise ConfigError(f"distribution {text!r}: start must be a:b (seconds after the start of the data)")
        length, lo, hi = _number(kw["length"], text), _number(lo, text), _number(hi, text)
        count = int(_number(kw.get("count", "1"), text))
        if not (length > 0 and hi >= lo >= 0 and count >= 1):
            raise ConfigError(f"distribution {text!r}: need length > 0, 0 <= a <= b, count >= 1")
        return Distribution("outage", (float(length), float(lo), float(hi), count))
    if kind == "choice":
        if not parts:
            raise ConfigError(f"distribution {text!r}: choice() needs values")
        vals = []
        for p in parts:
            try:
                vals.append(_number(p, text))
            except ConfigError:
                vals.append(p.strip("'\""))
        return Distribution("choice", tuple(vals))
    if kind not in ("normal", "uniform", "loguniform", "randint"):
        raise ConfigError(f"distribution {text!r}: unknown {kind!r} (normal, uniform, loguniform, randint, "
                          "choice, outage)")
    if len(parts) != 2:
        raise ConfigError(f"distribution {text!r}: {kind}() takes 2 numbers")
    a, b = (_number(p, text) for p in parts)
    if kind == "normal" and not b >= 0:
        raise ConfigError(f"distribution {text!r}: sigma must be >= 0")
    if kind in ("uniform", "randint") and not b >= a:
        raise ConfigError(f"distribution {text!r}: need lo <= hi")
    if kind == "loguniform" and not (b >= a > 0):
        raise ConfigError(f"distribution {text!r}: need 0 < lo <= hi")
    return Distribution(kind, (a, b))


def _stream_of(name: str) -> int:
    """A stable 32-bit stream number per parameter name (CRC-32), so that every varied
    parameter has its own random stream: adding or removing one leaves the others' draws
    unchanged (common random numbers across studies)."""
    return zlib.crc32(name.encode("utf-8"))


def montecarlo_specs(base: RunSpec, runs: int, *, seed0: int = 0, seed_param: str | None = None,
                     vary: dict | None = None) -> list[RunSpec]:
    """``runs`` copies of ``base`` with ``seed_param = seed0 + i`` and the ``vary``
    parameters (dotted name -> :class:`Distribution` or its text) drawn for each seed.
    ``seed_param`` default: ``seed`` (``run.seed`` for ``config`` runs)."""
    if seed_param is None:
        seed_param = "run.seed" if base.kind == "config" else "seed"
    if not (isinstance(runs, int) and runs >= 1):
        raise ConfigError(f"Monte Carlo runs must be a positive integer, got {runs!r}")
    dists = {k: parse_distribution(v) for k, v in (vary or {}).items()}
    out = []
    label = base.name or base.kind
    for i in range(runs):
        seed = int(seed0) + i
        upd = {seed_param: seed}
        for k in sorted(dists):
            upd[k] = dists[k].sample(np.random.default_rng([seed, _MC_STREAM, _stream_of(k)]))
        out.append(base.with_params(name=f"{label} seed {seed}", **upd))
    return out


def grid_specs(base: RunSpec, grid: dict) -> list[RunSpec]:
    """Cartesian product of ``grid`` (dotted name -> list of values) applied to ``base``."""
    if not grid:
        raise ConfigError("sweep grid is empty")
    keys = list(grid)
    for k in keys:
        if not isinstance(grid[k], (list, tuple)) or not grid[k]:
            raise ConfigError(f"sweep grid {k!r}: expected a non-empty list of values")
    out = []
    label = base.name or base.kind
    for combo in itertools.product(*(grid[k] for k in keys)):
        upd = dict(zip(keys, combo))
        out.append(base.with_params(name=f"{label} " + " ".join(f"{k}={_short(v)}" for k, v in upd.items()), **upd))
    return out


def random_specs(base: RunSpec, space: dict, samples: int, *, seed: int = 0) -> list[RunSpec]:
    """``samples`` random points of ``space`` (dotted name -> :class:`Distribution` or text),
    each parameter from its own stream ``numpy.random.default_rng([seed, crc32(name)])``."""
    if not (isinstance(samples, int) and samples >= 1):
        raise ConfigError(f"random search samples must be a positive integer, got {samples!r}")
    dists = {k: parse_distribution(v) for k, v in space.items()}
    if not dists:
        raise ConfigError("random search space is empty")
    rngs = {k: np.random.default_rng([int(seed), _stream_of(k)]) for k in dists}
    out = []
    label = base.name or base.kind
    for j in range(samples):
        upd = {k: dists[k].sample(rngs[k]) for k in sorted(dists)}
        out.append(base.with_params(name=f"{label} sample {j}", **upd))
    return out


def _short(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _flat_metric(row: dict, key: str) -> float:
    v = flatten(row.get("metrics", {})).get(key)
    if v is None or isinstance(v, bool):
        return float("nan")
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def distribution_summary(rows, metrics=None) -> dict:
    """Distribution over the successful runs of each metric (flattened name).

    Parameters
    ----------
    rows : result rows
    metrics : names, optional
        Default: every numeric metric (flattened) that some run has.

    Returns
    -------
    dict
        ``{metric: {"n", "median", "p95", "mean", "std", "min", "max"}}``; ``n`` counts runs
        with a finite value (the statistics are over those; NaN when none). ``std`` is the
        sample standard deviation (ddof=1; NaN for one run).
    """
    ok = [r for r in rows if r.get("status") == "ok"]
    if metrics is None:
        names = []
        seen = set()
        for r in ok:
            for k, v in flatten(r.get("metrics", {})).items():
                if k not in seen and isinstance(v, (int, float)) and not isinstance(v, bool):
                    seen.add(k)
                    names.append(k)
        metrics = names
    out = {}
    for k in metrics:
        x = np.array([_flat_metric(r, k) for r in ok], float)
        x = x[np.isfinite(x)]
        if len(x):
            out[k] = {"n": int(len(x)), "median": float(np.median(x)), "p95": float(np.percentile(x, 95.0)),
                      "mean": float(np.mean(x)), "std": float(np.std(x, ddof=1)) if len(x) > 1 else float("nan"),
                      "min": float(np.min(x)), "max": float(np.max(x))}
        else:
            out[k] = {"n": 0, **{s: float("nan") for s in ("median", "p95", "mean", "std", "min", "max")}}
    return out


def rank(rows, metric: str, *, minimize: bool = True) -> list:
    """Rows ordered by ``metric`` (best first); failed runs and runs without a finite value
    last, in their original order."""
    keyed = []
    for i, r in enumerate(rows):
        v = _flat_metric(r, metric) if r.get("status") == "ok" else float("nan")
        keyed.append((0 if math.isfinite(v) else 1, (v if minimize else -v) if math.isfinite(v) else 0.0, i, r))
    keyed.sort(key=lambda t: t[:3])
    return [t[3] for t in keyed]


# --------------------------------------------------------------------------------------
# TOML output (tables of numbers, strings, booleans and lists)
# --------------------------------------------------------------------------------------
def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if v is None:
        raise ConfigError("TOML has no null value")
    raise ConfigError(f"cannot write {type(v).__name__} as TOML")


def toml_dumps(data: dict, header: str = "") -> str:
    """A dict of plain values as TOML text (tables as ``[a.b]`` sections; ``None`` values
    are left out, as TOML has no null). ``header`` lines are written as comments."""
    data = to_plain(data)
    lines = [f"# {h}" if h else "#" for h in header.splitlines()] if header else []

    def emit(table: dict, path: list):
        scalars = [(k, v) for k, v in table.items() if not isinstance(v, dict) and v is not None]
        subs = [(k, v) for k, v in table.items() if isinstance(v, dict)]
        if path and (scalars or not subs):
            if lines:
                lines.append("")
            lines.append("[" + ".".join(_toml_key(p) for p in path) + "]")
        for k, v in scalars:
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in subs:
            emit(v, path + [k])

    emit(data, [])
    return "\n".join(lines) + "\n"


def _absolute_paths(d: dict, base: Path) -> dict:
    """Relative file paths (keys ``path``, ``*_path``, ``*_dir``) that exist relative to
    ``base`` made absolute, so the configuration works from any folder."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out[k] = _absolute_paths(v, base)
        elif (isinstance(v, str) and (k == "path" or k.endswith("_path") or k.endswith("_dir"))
              and v and not Path(v).is_absolute() and (base / v).exists()):
            out[k] = str((base / v).resolve())
        else:
            out[k] = v
    return out


def write_best_config(path, best: dict, metric: str, *, minimize: bool = True) -> Path:
    """Write the best run of a sweep as TOML (atomically).

    For a ``config`` run it is the run configuration file with the winning overrides
    applied and its relative input paths made absolute (a complete configuration to use as
    is, from any folder); for other kinds a batch file whose
    ``[batch]`` table holds the kind and ``[batch.params]`` the winning parameters (usable with
    ``terranav batch``, :func:`terranav.batch.items.expand_items`). The header comments state the metric and its value.
    """
    import tomllib

    from ..analysis.evaluate import atomic_write

    value = _flat_metric(best, metric)
    header = (f"best of a terranav sweep: {metric} = {value!r} ({'minimized' if minimize else 'maximized'})\n"
              f"run {best.get('run_id')} {best.get('name', '')}")
    params = best.get("params", {})
    if best.get("kind") == "config":
        with open(params["config"], "rb") as f:
            data = tomllib.load(f)
        data = _absolute_paths(_apply_sets(data, params.get("set") or {}), Path(params["config"]).resolve().parent)
        header += f"\nfrom {params['config']} (relative input paths made absolute)"
        text = toml_dumps(data, header)
    else:
        text = toml_dumps({"batch": {"kind": best.get("kind"), "name": best.get("name", ""), "params": params}},
                          header)
    return atomic_write(path, text)
