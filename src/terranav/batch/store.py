"""The result store of a batch: one Parquet dataset of metrics rows, written in parts.

Every task of a batch (a group of runs on one worker, or a stretch of runs in process)
writes its rows as one Parquet file ``OUT/metrics/part-<key>.parquet`` (atomically: a
temporary file renamed into place), where ``<key>`` is derived from the run ids of the
group, so a task that Dask re-executes after a worker died rewrites the same part instead
of adding a second copy. The folder is an ordinary multi-file Parquet dataset::

    pandas.read_parquet("OUT/metrics")          # or pyarrow.dataset.dataset("OUT/metrics")

At the end of a batch :func:`normalize_dataset` gives every part the same schema (columns
missing in a part added as nulls, a column that is an integer in one part and a float in
another made float64), so any Parquet reader takes the folder in one call.

A row holds the fixed columns (``run_id``, ``name``, ``kind``, ``status``, ``error``,
``traceback``, ``wall_time_s``, ``cpu_time_s``, ``worker``, ``started_unix_s``), the flattened
``param.<name>`` and ``metric.<name>`` columns for analysis, and ``params_json`` /
``metrics_json``, the exact nested values, from which :func:`rows_from_table` rebuilds the
result rows (resume, summaries).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from .spec import flatten

__all__ = ["METRICS_DIR", "SOLUTIONS_DIR", "part_name", "rows_to_table", "write_part", "read_dataset",
           "rows_from_table", "load_rows", "drop_runs", "normalize_dataset", "part_files"]

#: the metrics dataset's folder inside a batch's output folder
METRICS_DIR = "metrics"
#: the solutions dataset (hive-partitioned by run id) inside a batch's output folder
SOLUTIONS_DIR = "solutions"

_FIXED = ("run_id", "name", "kind", "status", "error", "traceback", "wall_time_s", "cpu_time_s", "worker",
          "started_unix_s")
_JSON_COLS = ("params_json", "metrics_json")
_TEXT_COLS = frozenset(("run_id", "name", "kind", "status", "error", "traceback", "worker") + _JSON_COLS)


def part_name(run_ids) -> str:
    """File name of the part holding the rows of ``run_ids`` (order does not matter)."""
    h = hashlib.sha256("\n".join(sorted(run_ids)).encode()).hexdigest()[:20]
    return f"part-{h}.parquet"


def rows_to_table(rows, *, exact: bool = True):
    """Result rows -> a :class:`pyarrow.Table` (module docstring for the columns).

    A ``param.``/``metric.`` column whose values are all numbers (or missing) is float64
    (int64 if all integers), all booleans is bool, anything else string (lists and tables
    as JSON); missing values are nulls. ``exact`` adds ``params_json`` and ``metrics_json``.
    """
    import pyarrow as pa

    flat = []
    for r in rows:
        f = {k: r.get(k) for k in _FIXED}
        if "skipped" in r:
            f["skipped"] = r["skipped"]
        if exact:
            f["params_json"] = json.dumps(r.get("params", {}), sort_keys=True, allow_nan=False)
            f["metrics_json"] = json.dumps(r.get("metrics", {}), sort_keys=True, allow_nan=False)
        f.update({f"param.{k}": v for k, v in flatten(r.get("params", {})).items()})
        f.update({f"metric.{k}": v for k, v in flatten(r.get("metrics", {})).items()})
        flat.append(f)
    cols = list(_FIXED) + (["skipped"] if any("skipped" in f for f in flat) else []) \
        + (list(_JSON_COLS) if exact else [])
    seen = set(cols)
    for f in flat:
        for k in f:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    arrays = {}
    for c in cols:
        vals = [f.get(c) for f in flat]
        if c in ("wall_time_s", "cpu_time_s", "started_unix_s"):
            vals = [None if v is None or v != v else v for v in vals]   # NaN (unknown) -> null
        present = [v for v in vals if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            arrays[c] = pa.array(vals, type=pa.bool_())
        elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present) \
                and all(abs(v) < 2**63 for v in present):
            arrays[c] = pa.array(vals, type=pa.int64())
        elif c not in _TEXT_COLS and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            arrays[c] = pa.array([None if v is None else float(v) for v in vals], type=pa.float64())
        else:
            arrays[c] = pa.array([None if v is None else (v if isinstance(v, str) else json.dumps(v, sort_keys=True))
                                  for v in vals], type=pa.string())
    return pa.table(arrays)


def write_part(dataset_dir, rows, name: str | None = None) -> Path:
    """Write ``rows`` as one part of the dataset at ``dataset_dir`` (atomically); the name
    defaults to :func:`part_name` of the rows' run ids. Returns the part's path."""
    import pyarrow.parquet as pq

    from ..io._common import atomic_path

    d = Path(dataset_dir)
    d.mkdir(parents=True, exist_ok=True)
    path = d / (name or part_name([r["run_id"] for r in rows]))
    with atomic_path(path) as tmp:
        pq.write_table(rows_to_table(rows), tmp, compression="none")
    return path


def part_files(dataset_dir) -> list[Path]:
    """The dataset's part files (sorted; temporary files, named ``.*``, are not parts)."""
    d = Path(dataset_dir)
    if not d.is_dir():
        return []
    return sorted(p for p in d.glob("*.parquet") if not p.name.startswith((".", "_")))


def _target_type(types):
    """One Arrow type for a column that has ``types`` in different parts."""
    import pyarrow as pa

    real = [t for t in types if not pa.types.is_null(t)]
    if not real:
        return pa.float64()
    if all(t == real[0] for t in real):
        return real[0]
    if all(pa.types.is_integer(t) or pa.types.is_floating(t) for t in real):
        return pa.float64()
    return pa.string()


def _unified_schema(schemas):
    import pyarrow as pa

    order, types = [], {}
    for s in schemas:
        for f in s:
            if f.name not in types:
                order.append(f.name)
                types[f.name] = []
            types[f.name].append(f.type)
    return pa.schema([(n, _target_type(types[n])) for n in order])


def _conform(table, schema):
    """``table`` with the columns of ``schema``, in its order and types (missing: nulls)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if table.schema.equals(schema, check_metadata=False):
        return table
    have = set(table.column_names)
    cols = []
    for f in schema:
        if f.name not in have:
            cols.append(pa.nulls(table.num_rows, f.type))
            continue
        col = table.column(f.name)
        if col.type == f.type:
            cols.append(col)
        elif col.null_count == len(col):
            cols.append(pa.nulls(table.num_rows, f.type))
        elif pa.types.is_string(f.type) and not pa.types.is_string(col.type):
            cols.append(pc.cast(col, pa.string()))
        else:
            cols.append(pc.cast(col, f.type))
    return pa.Table.from_arrays(cols, schema=schema)


def _read_parts(dataset_dir, columns=None):
    """``[(path, table)]`` of the readable parts (a damaged part is left out: its runs are
    run again); ``columns``: only those (the ones a part lacks are left out)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = []
    for p in part_files(dataset_dir):
        try:
            if columns is None:
                out.append((p, pq.read_table(p, use_threads=False)))
            else:
                names = set(pq.read_schema(p).names)
                out.append((p, pq.read_table(p, columns=[c for c in columns if c in names], use_threads=False)))
        except (OSError, pa.ArrowInvalid):
            continue
    return out


def _combine(parts):
    import pyarrow as pa

    if not parts:
        return pa.table({c: pa.array([], pa.string()) for c in ("run_id", "status")})
    schema = _unified_schema([t.schema for _, t in parts])
    return pa.concat_tables([_conform(t, schema) for _, t in parts])


#: the columns :func:`rows_from_table` needs
ROW_COLUMNS = _FIXED + _JSON_COLS


def read_dataset(dataset_dir, *, columns=None):
    """The dataset (or its ``columns``) as one :class:`pyarrow.Table`, the parts' schemas
    unified as :func:`normalize_dataset` does; an empty table when there is no part."""
    return _combine(_read_parts(dataset_dir, columns))


def normalize_dataset(dataset_dir) -> int:
    """Give every part of the dataset the same schema (rewriting, atomically, the parts that
    differ; the footers are read first, so parts that agree cost little). Returns the
    number of parts rewritten."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..io._common import atomic_path

    parts, schemas = [], []
    for p in part_files(dataset_dir):
        try:
            schemas.append(pq.read_schema(p).remove_metadata())
            parts.append(p)
        except (OSError, pa.ArrowInvalid):
            continue
    if not schemas:
        return 0
    target = _unified_schema(schemas)
    n = 0
    for p, sch in zip(parts, schemas):
        if not sch.equals(target):
            t = _conform(pq.read_table(p, use_threads=False), target)
            with atomic_path(p) as tmp:
                pq.write_table(t, tmp, compression="none")
            n += 1
    return n


def rows_from_table(table) -> list[dict]:
    """Result rows (as :func:`terranav.batch.tasks.execute` returns them) from a dataset
    table: the fixed columns plus ``params`` and ``metrics`` from their exact JSON."""
    cols = [c for c in _FIXED + _JSON_COLS if c in table.column_names]
    data = table.select(cols).to_pydict()
    rows = []
    for i in range(table.num_rows):
        r = {c: data[c][i] for c in cols if c not in _JSON_COLS}
        for c in ("wall_time_s", "cpu_time_s", "started_unix_s"):
            if r.get(c) is None:
                r[c] = float("nan")
        for c in ("error", "traceback", "worker", "name"):
            if r.get(c) is None:
                r[c] = ""
        r["params"] = json.loads(data["params_json"][i]) if data.get("params_json", [None])[i] else {}
        r["metrics"] = json.loads(data["metrics_json"][i]) if data.get("metrics_json", [None])[i] else {}
        rows.append(r)
    return rows


def load_rows(dataset_dir, table=None) -> dict:
    """Every stored row of a batch (or of ``table``, read from it) by run id. Should a run id
    be stored twice (it is not, by construction), a successful row wins over a failed one,
    then the later one."""
    out: dict = {}
    for r in rows_from_table(read_dataset(dataset_dir, columns=ROW_COLUMNS) if table is None else table):
        old = out.get(r["run_id"])
        if old is None or _rank(r) >= _rank(old):
            out[r["run_id"]] = r
    return out


def _rank(r):
    t = r.get("started_unix_s")
    return (r.get("status") == "ok", t if isinstance(t, float) and t == t else 0.0)


def drop_runs(dataset_dir, run_ids) -> int:
    """Remove the rows of ``run_ids`` from the dataset (each part holding one is rewritten
    atomically without it, or deleted when nothing is left); returns the rows removed.
    A batch calls this for stored failures before running them again, so that a run is
    never in the dataset twice."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from ..io._common import atomic_path

    drop = set(run_ids)
    if not drop:
        return 0
    n = 0
    for p in part_files(dataset_dir):
        ids = pq.read_table(p, columns=["run_id"]).column("run_id").to_pylist()
        hit = sum(i in drop for i in ids)
        if not hit:
            continue
        if hit == len(ids):
            os.unlink(p)
        else:
            t = pq.read_table(p)
            keep = pc.invert(pc.is_in(t.column("run_id"), value_set=pa.array(sorted(drop))))
            with atomic_path(p) as tmp:
                pq.write_table(t.filter(keep), tmp, compression="none")
        n += hit
    return n
