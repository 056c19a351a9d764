"""Batch runs, Monte Carlo and sweeps on dask.distributed (terranav.batch, issue 8).

The Dask tests start one LocalCluster of 2 worker *processes* on the loopback interface
(``LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None)``)
shared by the module. The KITTI tests use the 2011_10_03_drive_0042 extract in full
(its whole record is 122 s, shorter than the 200-300 s the issue allows).
"""

from __future__ import annotations

import collections
import json
import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest

from terranav.batch import (RunSpec, distribution_summary, execute, expand_items, fingerprint_path, flatten,
                            grid_specs, montecarlo_specs, parse_assignment, parse_distribution, random_specs, rank,
                            read_runs_parquet, run_batch, run_id, run_montecarlo, run_sequential, run_sweep,
                            specs_from_batch_file, toml_dumps, write_best_config)
from terranav.batch import spec as spec_mod
from terranav.core.exceptions import ConfigError

KITTI = "kitti_raw_2011_10_03_drive_0042_extract"
#: metrics that measure time, not navigation (differ between any two executions)
TIMING_KEYS = ("wall_time_s", "filter_wall_time_s")


# --------------------------------------------------------------------------------------
# user callables (imported by name on the workers: "test_batch:...")
# --------------------------------------------------------------------------------------
def noisy_estimate(seed: int, n: int = 2000, bias: float = 0.0, fail: bool = False, crash: bool = False,
                   out_dir=None, sleep_s: float = 0.0) -> dict:
    """Sample mean/percentile of N(bias, 1) draws: a deterministic function of the seed
    (``sleep_s``: the run lasts at least that long)."""
    if sleep_s:
        import time

        time.sleep(sleep_s)
    if crash:
        os._exit(3)  # the worker process dies (not an exception)
    if fail:
        raise ValueError(f"requested failure for seed {seed}")
    x = np.random.default_rng(seed).normal(bias, 1.0, n)
    if out_dir is not None:
        with open(os.path.join(out_dir, "marker.txt"), "w") as f:
            f.write(str(seed))
    return {"mean": float(x.mean()), "abs_p95": float(np.percentile(np.abs(x), 95)),
            "nested": {"max": float(x.max())}, "outages": [{"max": float(x[:10].max())}],
            "nan_metric": float("nan")}


def not_a_dict(seed: int = 0):
    return [seed]


def _strip_timing(m: dict) -> dict:
    return {k: v for k, v in flatten(m).items() if k.split(".")[-1] not in TIMING_KEYS}


@pytest.fixture(scope="module")
def client():
    import dask
    from distributed import Client, LocalCluster

    # a dying worker fails its run at once instead of being retried on the other worker
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                               processes=True, silence_logs=50)
        c = Client(cluster, set_as_default=False)
        try:
            yield c
        finally:
            c.close()
            cluster.close()


# --------------------------------------------------------------------------------------
# run identity
# --------------------------------------------------------------------------------------
def test_run_id_depends_on_params_and_input_content_not_name(tmp_path):
    f = tmp_path / "data.txt"
    f.write_text("abc\n")
    a = RunSpec("test_batch:noisy_estimate", {"seed": 1, "path": str(f)}, name="one", allow_code=True)
    b = RunSpec("test_batch:noisy_estimate", {"seed": 1, "path": str(f)}, name="other label", allow_code=True)
    assert run_id(a) == run_id(b)
    assert run_id(a) != run_id(a.with_params(seed=2))
    assert run_id(a) != run_id(a.with_params(n=2000))  # explicit default is a different configuration
    # numpy scalars and tuples are normalised: same id
    assert run_id(RunSpec(a.kind, {"seed": np.int64(1), "path": str(f)}, allow_code=True)) == run_id(a)
    before = run_id(a)
    os.utime(f, (1e9, 1e9))  # time stamp only: a small file is hashed whole
    spec_mod._FP_CACHE.clear()
    assert run_id(a) == before
    f.write_text("abd\n")  # same size, other content
    spec_mod._FP_CACHE.clear()
    assert run_id(a) != before


def test_fingerprint_of_large_files_and_folders(tmp_path, monkeypatch):
    monkeypatch.setattr(spec_mod, "SMALL_FILE_BYTES", 1000)
    monkeypatch.setattr(spec_mod, "_EDGE_BYTES", 100)
    big = tmp_path / "d" / "big.bin"
    big.parent.mkdir()
    payload = bytearray(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    big.write_bytes(payload)
    os.utime(big, ns=(10**18, 10**18))
    fp0 = fingerprint_path(big)
    dir0 = fingerprint_path(big.parent)
    payload[-1] ^= 1  # last MiB ("last 100 bytes" here) changes
    big.write_bytes(payload)
    os.utime(big, ns=(10**18, 10**18))
    assert fingerprint_path(big) != fp0
    assert fingerprint_path(big.parent) != dir0
    (tmp_path / "d" / "extra.txt").write_text("x")
    assert fingerprint_path(big.parent) != fingerprint_path(big)
    with pytest.raises(ConfigError):
        fingerprint_path(tmp_path / "missing")


def test_bad_kind_and_params_are_rejected():
    with pytest.raises(ConfigError):
        RunSpec("no_such_kind", {})
    with pytest.raises(ConfigError):
        RunSpec("kitti", {"x": object()})


# --------------------------------------------------------------------------------------
# study generators
# --------------------------------------------------------------------------------------
def test_montecarlo_specs_are_deterministic_and_draw_inside_bounds():
    base = RunSpec("test_batch:noisy_estimate", {"n": 100}, name="mc", allow_code=True)
    vary = {"bias": "normal(0, 0.5)", "outages": "outage(length=20, start=10:80, count=2)"}
    s1 = montecarlo_specs(base, 50, seed0=7, vary=vary)
    s2 = montecarlo_specs(base, 50, seed0=7, vary=vary)
    assert [run_id(s) for s in s1] == [run_id(s) for s in s2]
    assert [s.params["seed"] for s in s1] == list(range(7, 57))
    biases = np.array([s.params["bias"] for s in s1])
    assert len(set(biases)) == 50 and abs(biases.mean()) < 0.3 and 0.3 < biases.std() < 0.7
    for s in s1:
        (a0, l0), (a1, l1) = s.params["outages"]
        assert 10 <= a0 < a1 <= 80 and l0 == l1 == 20 and a1 - a0 > 20
    assert montecarlo_specs(RunSpec("config", {"config": "x.toml"}), 1)[0].params["set"]["run"]["seed"] == 0


def test_grid_random_and_distribution_parsing():
    base = RunSpec("kitti", {"drive_dir": "/nonexistent"})
    g = grid_specs(base, {"filter.gate_probability": [0.99, 0.9999], "filter.cov_every": [1, 2, 5]})
    assert len(g) == 6 and len({run_id(s) for s in g}) == 6
    assert g[-1].params["filter"] == {"gate_probability": 0.9999, "cov_every": 5}
    r = random_specs(base, {"filter.noise.gyro_arw": "loguniform(1e-5, 1e-3)", "filter.cov_every": "randint(1, 4)"},
                     20, seed=3)
    vals = [s.params["filter"]["noise"]["gyro_arw"] for s in r]
    assert all(1e-5 <= v <= 1e-3 for v in vals)
    assert {s.params["filter"]["cov_every"] for s in r} <= {1, 2, 3, 4}
    assert [s.params for s in r] == [s.params for s in random_specs(base, {
        "filter.noise.gyro_arw": "loguniform(1e-5, 1e-3)", "filter.cov_every": "randint(1, 4)"}, 20, seed=3)]
    assert parse_distribution("choice(1, 2.5, abc)").args == (1, 2.5, "abc")
    for bad in ("normal(0)", "uniform(2, 1)", "loguniform(0, 1)", "gauss(0, 1)", "outage(length=5)",
                "outage(length=30, start=10)", "nonsense"):
        with pytest.raises(ConfigError):
            parse_distribution(bad)
    # config runs: parameter names are configuration keys under "set"
    c = grid_specs(RunSpec("config", {"config": "a.toml"}), {"filter.gate_probability": [0.99]})
    assert c[0].params["set"] == {"filter": {"gate_probability": 0.99}}


def test_rank_summary_and_best_config_roundtrip(tmp_path):
    rows = [{"run_id": "a", "status": "ok", "kind": "kitti", "params": {"x": 1}, "metrics": {"m": {"v": 3.0}}},
            {"run_id": "b", "status": "failed", "kind": "kitti", "params": {"x": 2}, "metrics": {}},
            {"run_id": "c", "status": "ok", "kind": "kitti", "params": {"x": 3, "filter": {"cov_every": 2}},
             "metrics": {"m": {"v": 1.0}}},
            {"run_id": "d", "status": "ok", "kind": "kitti", "params": {"x": 4}, "metrics": {"m": {"v": None}}}]
    assert [r["run_id"] for r in rank(rows, "m.v")] == ["c", "a", "b", "d"]
    assert [r["run_id"] for r in rank(rows, "m.v", minimize=False)] == ["a", "c", "b", "d"]
    d = distribution_summary(rows, ["m.v"])["m.v"]
    assert d["n"] == 2 and d["median"] == 2.0 and d["p95"] == pytest.approx(2.9) and d["max"] == 3.0
    p = write_best_config(tmp_path / "best.toml", rank(rows, "m.v")[0], "m.v")
    data = tomllib.loads(p.read_text())
    assert data["batch"] == {"kind": "kitti", "name": "", "params": {"x": 3, "filter": {"cov_every": 2}}}
    assert specs_from_batch_file(p)[0].params == {"x": 3, "filter": {"cov_every": 2}}
    text = toml_dumps({"a": 1, "b": {"c": [1.5, 2.0], "d": {"e": "q\"x", "f": True}}, "g": None})
    assert tomllib.loads(text) == {"a": 1, "b": {"c": [1.5, 2.0], "d": {"e": "q\"x", "f": True}}}
    assert parse_assignment("filter.cov_every=2") == ("filter.cov_every", 2)
    assert parse_assignment("mode=gnss-ins") == ("mode", "gnss-ins")
    assert parse_assignment("outages=[[30, 20]]") == ("outages", [[30, 20]])


# --------------------------------------------------------------------------------------
# execution, storage, fault tolerance
# --------------------------------------------------------------------------------------
def _toy_specs():
    base = RunSpec("test_batch:noisy_estimate", {"n": 500}, allow_code=True)
    specs = montecarlo_specs(base, 4, seed0=10)
    specs.append(base.with_params(name="bad", seed=99, fail=True))
    specs.append(RunSpec("test_batch:not_a_dict", {"seed": 1}, name="wrong return", allow_code=True))
    specs.append(RunSpec("no_such_module_xyz:f", {}, name="missing module", allow_code=True))
    specs.append(specs[0])  # duplicate: run once
    return specs


def test_sequential_batch_reports_failures_and_resumes(tmp_path):
    specs = _toy_specs()
    res = run_sequential(specs, tmp_path, run_outputs=True)
    assert res.n_ok == 4 and res.n_failed == 3 and res.n_duplicates == 1 and res.n_skipped == 0
    errs = {r["name"]: r["error"] for r in res.failed}
    assert errs["bad"].startswith("ValueError: requested failure for seed 99")
    assert errs["wrong return"].startswith("TypeError: a run must return a dict")
    assert errs["missing module"].startswith("ConfigError:")
    ok = [r for r in res.rows if r["status"] == "ok"]
    assert ok[0]["metrics"]["mean"] == noisy_estimate(10, 500)["mean"]
    assert (tmp_path / "runs" / ok[0]["run_id"] / "marker.txt").read_text() == "10"
    # the table: one row per distinct run, typed columns, NaN metrics as nulls/NaN
    t = read_runs_parquet(res.table_path)
    assert t.num_rows == 7
    assert str(t.schema.field("metric.mean").type) == "double"
    assert str(t.schema.field("param.seed").type) == "int64"
    assert t.column("status").to_pylist().count("failed") == 3
    assert "metric.outages.0.max" in t.schema.names and "metric.nested.max" in t.schema.names
    html = res.summary_path.read_text()
    assert "requested failure for seed 99" in html and "Failed runs (3)" in html
    # re-run: finished runs are skipped, failures are run again
    res2 = run_sequential(specs, tmp_path, report=False)
    assert res2.n_skipped == 4 and res2.n_failed == 3
    assert all(r["skipped"] == (r["status"] == "ok") for r in res2.rows)
    assert [r["metrics"] for r in res2.rows] == [r["metrics"] for r in res.rows]
    res3 = run_sequential(specs, tmp_path, report=False, retry_failed=False)
    assert res3.n_skipped == 7


def test_dask_batch_matches_in_process_and_survives_a_dying_worker(client, tmp_path):
    specs = _toy_specs()
    specs.append(RunSpec("test_batch:noisy_estimate", {"seed": 5, "crash": True}, name="crash", allow_code=True))
    res = run_batch(specs, tmp_path / "dask", client=client, progress=False)
    assert res.workers == 2 and len(res.warm_up) == 2
    by_name = {r["name"]: r for r in res.rows}
    assert by_name["crash"]["status"] == "failed" and "KilledWorker" in by_name["crash"]["error"]
    assert res.n_ok == 4 and res.n_failed == 4
    seq = run_sequential(specs[:-1], tmp_path / "seq", report=False)
    assert [r["metrics"] for r in res.rows if r["status"] == "ok"] == \
           [r["metrics"] for r in seq.rows if r["status"] == "ok"]
    assert {r["worker"] for r in res.rows if r["status"] == "ok"} != {seq.rows[0]["worker"]}
    # resume on the cluster: nothing of the finished work is submitted again
    res2 = run_batch(specs[:4], tmp_path / "dask", client=client, progress=False, report=False)
    assert res2.n_skipped == 4 and res2.warm_up == []
    # an existing cluster named by its scheduler address (as --scheduler does)
    addr = client.scheduler.address
    client.wait_for_workers(2, timeout=120)   # the killed worker's nanny restarts it: wait, under load
    assert addr.startswith("tcp://127.0.0.1:")
    extra = montecarlo_specs(RunSpec("test_batch:noisy_estimate", {"n": 50}, allow_code=True), 2, seed0=500)
    res3 = run_batch(extra, tmp_path / "addr", scheduler=addr, progress=False, report=False)
    assert res3.scheduler == addr and res3.workers == 2 and res3.n_ok == 2
    from terranav.analysis.evaluate import to_jsonable
    assert res3.rows[1]["metrics"] == to_jsonable(noisy_estimate(501, 50))


def test_a_group_with_a_run_that_kills_its_worker_is_split_and_only_that_run_fails(client, tmp_path):
    """Runs grouped 3 per task; the second group holds a run that kills its worker: the
    group's task dies, its runs are run again one per task, so its two good runs succeed."""
    good = montecarlo_specs(RunSpec("test_batch:noisy_estimate", {"n": 100}, allow_code=True), 5, seed0=600)
    crash = RunSpec("test_batch:noisy_estimate", {"seed": 7, "crash": True}, name="crash", allow_code=True)
    res = run_batch(good + [crash], tmp_path, client=client, progress=False, report=False, warm=False,
                    runs_per_task=3)
    assert res.n_ok == 5 and res.n_failed == 1 and res.n_tasks == 2 + 3
    assert "KilledWorker" in res.rows[-1]["error"]
    from terranav.analysis.evaluate import to_jsonable
    assert [r["metrics"] for r in res.rows[:5]] == [to_jsonable(noisy_estimate(600 + k, 100)) for k in range(5)]
    t = read_runs_parquet(tmp_path / "metrics")
    assert sorted(t.column("run_id").to_pylist()) == sorted(r["run_id"] for r in res.rows)
    client.wait_for_workers(2, timeout=120)


def test_metrics_dataset_parts_share_one_schema_and_a_retried_failure_is_stored_once(tmp_path):
    """Parts written with different columns (a failed run has no metrics, an integer metric
    in one part is a float in another) are given one schema, so pandas reads the folder in
    one call; a failure that is run again replaces its row instead of adding one."""
    import pandas as pd

    from terranav.batch import read_dataset, rows_from_table
    from terranav.batch.store import part_files, write_part

    base = RunSpec("test_batch:noisy_estimate", {"n": 50}, allow_code=True)
    specs = montecarlo_specs(base, 3, seed0=0) + [base.with_params(name="bad", seed=9, fail=True)]
    res = run_sequential(specs, tmp_path, report=False, task_seconds=1e-9)    # one part per run
    assert len(part_files(tmp_path / "metrics")) == 4
    extra = {"run_id": "x" * 20, "name": "int", "kind": "k", "status": "ok", "error": "", "traceback": "",
             "worker": "w", "started_unix_s": 1.0, "wall_time_s": 0.5, "cpu_time_s": 0.5, "params": {"seed": 1},
             "metrics": {"mean": 2, "only_here": "text"}}
    write_part(tmp_path / "metrics", [extra])
    from terranav.batch.store import normalize_dataset
    assert normalize_dataset(tmp_path / "metrics") >= 4
    df = pd.read_parquet(tmp_path / "metrics")
    assert len(df) == 5 and df["metric.mean"].dtype == np.float64 and df["metric.only_here"].notna().sum() == 1
    assert set(df.loc[df["status"] == "failed", "error"]) == {"ValueError: requested failure for seed 9"}
    rows = {r["run_id"]: r for r in rows_from_table(read_dataset(tmp_path / "metrics"))}
    assert rows["x" * 20]["metrics"] == {"mean": 2, "only_here": "text"}       # exact values back
    assert [rows[r["run_id"]]["metrics"] for r in res.rows] == [r["metrics"] for r in res.rows]
    # resume: the stored failure is run again (and fails again): still one row for it
    bad_id = res.rows[-1]["run_id"]
    res2 = run_sequential(specs, tmp_path, report=False)
    assert res2.n_skipped == 3 and res2.n_failed == 1
    ids = read_dataset(tmp_path / "metrics").column("run_id").to_pylist()
    assert ids.count(bad_id) == 1 and len(ids) == 5
    # no resume: every run of the batch is replaced, none is added
    run_sequential(specs, tmp_path, report=False, resume=False)
    assert sorted(read_dataset(tmp_path / "metrics").column("run_id").to_pylist()) == sorted(ids)

def test_plan_groups_gives_every_worker_the_same_number_of_equal_tasks():
    """Single runs until a run's cost is known; then the fewest tasks of at most
    task_seconds of work, a multiple of the workers, with sizes differing by at most one."""
    from terranav.batch import plan_groups

    assert plan_groups(100, 2, None) == [1] and plan_groups(0, 2, 0.1) == []
    assert plan_groups(16, 2, 0.07) == [8, 8]                      # 1.12 s of work: one task per worker
    assert plan_groups(100, 2, 0.07) == [13, 13, 13, 13, 12, 12, 12, 12]   # 7 s: 8 tasks, 4 per worker
    assert plan_groups(100, 2, 0.1) == [10] * 10 and plan_groups(1, 2, 0.1) == [1]
    assert plan_groups(3, 4, 0.1) == [1, 1, 1]                     # fewer runs than workers
    assert plan_groups(100, 2, 5.0) == [1] * 100
    assert plan_groups(100, 2, 0.1, runs_per_task=30) == [30, 30, 30, 10]
    for n, w, c in ((37, 3, 0.05), (1000, 7, 0.013), (5, 2, 0.4)):
        sizes = plan_groups(n, w, c)
        assert sum(sizes) == n and max(sizes) - min(sizes) <= 1
        assert len(sizes) % w == 0 or len(sizes) == n
        assert max(sizes) * c <= 1.0 + c or len(sizes) == n


def test_tune_malloc_stops_the_page_faults_of_a_dask_worker():
    """Under the nanny's MALLOC_TRIM_THRESHOLD_=65536 a process page-faults every large
    array in again; after tune_malloc it reuses the memory (the cause of the slower runs in
    Dask workers, terranav.batch.tasks.tune_malloc)."""
    import subprocess
    import sys

    code = ("import resource, numpy as np, sys\n"
            "sys.path.insert(0, 'src')\n"
            "from terranav.batch.tasks import tune_malloc\n"
            "def faults():\n"
            "    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
            "    for _ in range(50):\n"
            "        a = np.ones(200_000); a += 1.0; del a\n"
            "    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0\n"
            "faults()\n"
            "before = faults(); ok = tune_malloc(); faults(); after = faults()\n"
            "print(before, after, ok)\n")
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.returncode == 0, out.stderr
    before, after, ok = out.stdout.split()
    if sys.platform.startswith("linux") and ok == "True":
        # 50 arrays of 1.6 MB: 390 pages each, faulted in every time before, reused after
        assert int(before) > 50 * 300 and int(after) < 100, (before, after)
    else:  # pragma: no cover - not glibc
        assert ok == "False"


def test_expand_items(tmp_path, shared_data):
    drive = shared_data(KITTI)
    bf = tmp_path / "b.toml"
    bf.write_text('[batch]\nkind = "kitti"\nname = "k"\n[batch.params]\ndrive_dir = "%s"\n'
                  '[[batch.runs]]\nparams = { gnss_rate = 1.0 }\n[[batch.runs]]\nname = "2 Hz"\n'
                  'params = { gnss_rate = 2.0 }\n' % drive)
    cfg = tmp_path / "run.toml"
    cfg.write_text('[run]\nmode = "gnss-ins"\n')
    specs = expand_items([str(drive), str(tmp_path / "*.toml")])
    assert [s.kind for s in specs] == ["kitti", "kitti", "kitti", "config"]
    assert specs[2].name == "2 Hz" and specs[2].params == {"drive_dir": str(drive), "gnss_rate": 2.0}
    with pytest.raises(ConfigError):
        expand_items([str(tmp_path / "nothing*.toml")])
    with pytest.raises(ConfigError):
        expand_items([str(tmp_path)])


# --------------------------------------------------------------------------------------
# KITTI on the cluster
# --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_kitti_montecarlo_on_two_workers_equals_one_by_one(client, tmp_path, shared_data):
    """8 Monte Carlo runs of the KITTI drive (simulated GNSS noise, a randomly placed 20 s
    GNSS outage and odometer scale error per seed) on 2 worker processes give exactly the
    metrics of the same 8 runs executed one by one in this process."""
    drive = str(shared_data(KITTI))
    base = RunSpec("kitti", {"drive_dir": drive, "mode": "gnss-ins-odo"}, name="kitti 0042")
    vary = {"odometer_scale_error": "normal(0, 0.005)", "outages": "outage(length=20, start=10:90)"}
    res = run_montecarlo(base, 8, tmp_path / "mc", seed0=0, vary=vary, client=client, progress=False)
    assert res.n_ok == 8, [r["error"] for r in res.failed]
    assert len({r["worker"] for r in res.rows}) == 2  # both workers took part
    specs = montecarlo_specs(base, 8, seed0=0, vary=vary)
    ids = [run_id(s) for s in specs]
    assert [r["run_id"] for r in res.rows] == ids
    for spec, rid, row in zip(specs, ids, res.rows):
        local = execute(spec, rid, None)
        assert local["status"] == "ok"
        assert _strip_timing(row["metrics"]) == _strip_timing(local["metrics"])
    # the outage of each run is where its spec put it, and was scored
    for spec, row in zip(specs, res.rows):
        (start, length), = spec.params["outages"]
        o = row["metrics"]["outages"][0]
        assert o["length_s"] == pytest.approx(length) and o["covered"]
        assert o["start_s"] - row["metrics"]["t_start_s"] == pytest.approx(start, abs=0.02)
    dist = res.extra["distribution"]
    x = np.array([r["metrics"]["outage_horizontal_error_max_rms_m"] for r in res.rows])
    d = dist["outage_horizontal_error_max_rms_m"]
    assert d["n"] == 8 and d["median"] == float(np.median(x)) and d["p95"] == float(np.percentile(x, 95))
    assert len(set(x)) == 8 and np.all(x > 0)  # the seeds differ
    mc = json.loads((tmp_path / "mc" / "montecarlo.json").read_text())
    assert mc["distribution"]["outage_horizontal_error_max_rms_m"]["median"] == pytest.approx(d["median"])
    assert (tmp_path / "mc" / "cdf_outage_horizontal_error_max_rms_m.png").stat().st_size > 5000


@pytest.mark.slow
def test_kitti_sweep_ranks_and_writes_a_reusable_best_config(client, tmp_path, shared_data):
    drive = str(shared_data(KITTI))
    base = RunSpec("kitti", {"drive_dir": drive, "mode": "gnss-ins", "outages": [[40, 20]], "seed": 3},
                   name="kitti sweep")
    grid = {"filter.gate_probability": [0.99, 0.9999], "filter.cov_every": [1, 4]}
    metric = "outage_horizontal_error_max_rms_m"
    res = run_sweep(base, tmp_path / "sw", metric=metric, grid=grid, client=client, progress=False)
    assert res.n_ok == 4
    vals = [v for _, v in res.extra["ranking"]]
    assert vals == sorted(vals) and len(set(vals)) > 1
    best = res.extra["best"]
    assert best["metrics"][metric] == vals[0]
    spec, = specs_from_batch_file(res.extra["best_config"])
    assert spec.params == best["params"]
    again = execute(spec, run_id(spec), None)
    assert again["metrics"][metric] == vals[0]
    html = (tmp_path / "sw" / "summary.html").read_text()
    assert "Ranking by" in html and "best_config.toml" in html
    # the override reached the filter: cov_every changes the result
    by = {(r["params"]["filter"]["gate_probability"], r["params"]["filter"]["cov_every"]): r for r in res.rows}
    assert by[(0.9999, 1)]["metrics"][metric] != by[(0.9999, 4)]["metrics"][metric]
    assert math.isfinite(vals[-1])


# --------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------
def test_cli_batch_montecarlo_and_sweep_in_process(tmp_path):
    from typer.testing import CliRunner

    from terranav.cli import app

    bf = tmp_path / "toy.toml"
    bf.write_text('[batch]\nkind = "test_batch:noisy_estimate"\nname = "toy"\n[batch.params]\nn = 300\n')
    runner = CliRunner()
    r = runner.invoke(app, ["batch", str(bf), "--out", str(tmp_path / "b"), "--seeds", "3", "--in-process",
                            "--allow-code", "--vary", "bias=uniform(0, 1)", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert out["ok"] == 3 and out["failed"] == 0
    # a failing run: listed, exit code 1, the other runs still done
    r = runner.invoke(app, ["batch", str(bf), "--out", str(tmp_path / "b"), "--seeds", "3", "--in-process",
                            "--allow-code", "--vary", "bias=uniform(0, 1)", "--set", "fail=true", "--quiet"])
    assert r.exit_code == 1 and "FAILED" in r.output and "requested failure" in r.output
    r = runner.invoke(app, ["montecarlo", str(bf), "--out", str(tmp_path / "mc"), "--runs", "5", "--in-process",
                            "--allow-code", "--metric", "mean", "--metric", "abs_p95"])
    assert r.exit_code == 0, r.output
    x = np.array([noisy_estimate(s, 300)["mean"] for s in range(5)])
    line = next(ln for ln in r.output.splitlines() if ln.startswith("mean "))
    assert f"{np.median(x):.4g}" in line and f"{np.percentile(x, 95):.4g}" in line
    r = runner.invoke(app, ["sweep", str(bf), "--out", str(tmp_path / "sw"), "--metric", "mean", "--in-process",
                            "--allow-code", "--grid", "bias=0.0,0.5,-0.5", "--grid", "n=100,200", "--set", "seed=1"])
    assert r.exit_code == 0, r.output
    best = tomllib.loads((tmp_path / "sw" / "best_config.toml").read_text())["batch"]
    assert best["params"]["bias"] == -0.5
    # bad input: one line, exit 2
    r = runner.invoke(app, ["montecarlo", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "x"),
                            "--in-process"])
    assert r.exit_code == 2 and "not found" in r.output
    r = runner.invoke(app, ["sweep", str(bf), "--out", str(tmp_path / "x"), "--metric", "mean", "--in-process",
                            "--allow-code", "--random", "bias=gauss(0, 1)"])
    assert r.exit_code == 2 and "unknown" in r.output


@pytest.mark.slow
def test_config_runs_sweep_and_best_config_is_a_loadable_run_configuration(client, tmp_path, shared_data):
    """``config`` runs: the KITTI example run configuration (its paths point at ../shared) with
    overrides, on the cluster; the best configuration is a complete run configuration whose
    inputs resolve from another folder."""
    from terranav.config import load_config

    shared_data(KITTI)
    example = os.path.join(os.path.dirname(__file__), "..", "examples", "kitti_0042_highway.toml")
    base = RunSpec("config", {"config": os.path.abspath(example),
                              "set": {"output": {"report": False, "formats": ["csv"]}, "run.smoother": False,
                                      "run.time_offset": 0.0}})
    metric = "outage_horizontal_error_max_rms_m"
    res = run_sweep(base, tmp_path / "cfg", metric=metric, grid={"filter.cov_every": [1, 10]}, client=client,
                    progress=False, run_outputs=True)
    assert res.n_ok == 2, [r["error"] for r in res.failed]
    vals = sorted(flatten(r["metrics"])[metric] for r in res.rows)
    assert vals[0] < vals[1]
    # every run carries the reference-free score, so a sweep can also rank by it
    assert all(math.isfinite(flatten(r["metrics"])["innovations.neg2ll_gnss"]) for r in res.rows)
    cfg = load_config(res.extra["best_config"])
    assert cfg.filter.cov_every == res.extra["best"]["params"]["set"]["filter"]["cov_every"]
    assert os.path.isabs(str(cfg.path_of("imu"))) and os.path.exists(str(cfg.path_of("imu")))
    # with run_outputs, the worker wrote each run's output folder with the pipeline's files
    rid = res.extra["best"]["run_id"]
    assert (tmp_path / "cfg" / "runs" / rid / "metrics.json").exists()


def test_run_id_fingerprint_cache_gives_the_same_ids(tmp_path):
    from terranav.batch.spec import RunSpec, run_id

    d = tmp_path / "drive"
    d.mkdir()
    (d / "a.txt").write_text("1 2 3\n")
    specs = [RunSpec("kitti", {"drive_dir": str(d), "seed": s}) for s in range(3)]
    cache: dict = {}
    with_cache = [run_id(s, cache=cache) for s in specs]
    assert with_cache == [run_id(s) for s in specs]
    assert len(set(with_cache)) == 3 and list(cache) == [str(d)]


def test_batch_progress_bar_goes_to_stderr(capsys):
    """The progress bar of batch/montecarlo/sweep is on stderr: redirected stdout holds only
    the summary (before: the bar was written to stdout)."""
    from terranav.batch.runner import _progress

    with _progress(True, 3, "runs") as prog:
        task = prog.add_task("runs", total=3, status="")
        for _ in range(3):
            prog.advance(task)
    cap = capsys.readouterr()
    assert cap.out == ""
    assert "3/3" in cap.err


# --------------------------------------------------------------------------------------
# a real cluster: scheduler and workers started with the Dask command line
# --------------------------------------------------------------------------------------
def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_cli_batch_on_a_dask_cli_cluster_loses_and_duplicates_nothing_when_a_worker_is_killed(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes on localhost, ``terranav batch
    --scheduler ADDRESS`` as a third process; one worker is killed (SIGKILL) while the batch
    runs. Every run is in the metrics dataset exactly once, with the value its seed gives."""
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    import pyarrow.dataset as pds

    bindir = Path(sys.executable).parent
    src = Path(__file__).resolve().parents[1] / "src"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(src), os.path.dirname(os.path.abspath(__file__))]))
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    logs = tmp_path / "logs"
    logs.mkdir()
    procs = []

    def start(name, args):
        log = open(logs / f"{name}.log", "wb")
        p = subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path)
        procs.append(p)
        return p

    n_runs, sleep_s = 30, 0.2
    bf = tmp_path / "toy.toml"
    bf.write_text('[batch]\nkind = "test_batch:noisy_estimate"\nname = "toy"\n[batch.params]\nn = 200\n'
                  f'sleep_s = {sleep_s}\n')
    out = tmp_path / "out"
    try:
        start("scheduler", [str(bindir / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                            "--no-dashboard"])
        workers = [start(f"worker{k}", [str(bindir / "dask"), "worker", addr, "--nthreads", "1", "--no-nanny",
                                        "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{k}"])
                   for k in range(2)]
        from distributed import Client

        with Client(addr, timeout=60, set_as_default=False) as c:
            c.wait_for_workers(2, timeout=90)
        terranav = [sys.executable, "-c", "import sys; from terranav.cli import app; sys.argv[0] = 'terranav'; app()"]
        batch = start("batch", terranav + ["batch", str(bf), "--out", str(out),
                                "--seeds", str(n_runs), "--allow-code", "--scheduler", addr, "--runs-per-task", "3",
                                "--quiet", "--json"])
        # kill a worker (a process of its own: --no-nanny) once it has stored a part, while runs go on
        victim = workers[0]
        deadline = time.monotonic() + 300        # generous: a loaded machine starts processes slowly
        victim_runs = 0
        while time.monotonic() < deadline and batch.poll() is None and not victim_runs:
            time.sleep(0.05)
            victim_runs = sum(w.endswith(f":{victim.pid}") for w in _stored_workers(out / "metrics"))
        assert batch.poll() is None and victim_runs, \
            f"no part of the victim stored, batch returned {batch.poll()}: {(logs / 'batch.log').read_text()[-2000:]}"
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=10)
        stored_at_kill = len(_stored_workers(out / "metrics"))
        assert stored_at_kill < n_runs
        assert batch.wait(timeout=300) == 0, (logs / "batch.log").read_text()[-3000:]
        summary = json.loads((logs / "batch.log").read_text()[(logs / "batch.log").read_text().index("{"):])
        assert summary["ok"] == n_runs and summary["failed"] == 0 and summary["scheduler"] == addr
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    # the dataset, read in one call: every run once, each with its seed's value
    table = pds.dataset(str(out / "metrics"), format="parquet").to_table()
    ids = table.column("run_id").to_pylist()
    base = RunSpec("test_batch:noisy_estimate", {"n": 200, "sleep_s": sleep_s}, name="toy", allow_code=True)
    specs = montecarlo_specs(base, n_runs, seed0=0)
    assert sorted(ids) == sorted(run_id(s) for s in specs) and len(set(ids)) == n_runs
    by_id = dict(zip(ids, table.column("metric.mean").to_pylist()))
    for s in specs:
        assert by_id[run_id(s)] == noisy_estimate(s.params["seed"], 200)["mean"]
    assert set(table.column("status").to_pylist()) == {"ok"}
    # the runs not stored when the worker died were done by the other one (a task the victim
    # had stored but not yet reported is run again there and rewrites the same part)
    by_worker = collections.Counter(table.column("worker").to_pylist())
    survivor = sum(n for w, n in by_worker.items() if w.endswith(f":{workers[1].pid}"))
    assert survivor >= n_runs - stored_at_kill and sum(by_worker.values()) == n_runs


def _stored_workers(metrics_dir) -> list:
    """The ``worker`` of every row stored so far (parts being renamed into place are skipped)."""
    import pyarrow.parquet as pq

    out = []
    for p in sorted(metrics_dir.glob("part-*.parquet")) if metrics_dir.is_dir() else []:
        try:
            out += pq.read_table(p, columns=["worker"]).column("worker").to_pylist()
        except (OSError, ValueError):
            pass
    return out


def _alloc_faults() -> int:
    import resource

    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(50):
        a = np.ones(200_000)
        a += 1.0
        del a
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0


def test_local_cluster_workers_keep_quiet_and_a_task_makes_them_allocate_like_a_plain_process(tmp_path):
    """local_cluster's workers run with the housekeeping intervals of QUIET_CLUSTER_CONFIG;
    a Dask worker page-faults 50 freed arrays of 1.6 MB in again (> 15,000 faults) under
    the nanny's MALLOC_TRIM_THRESHOLD_, and after one terranav task (run_group calls
    tune_malloc) re-uses them."""
    import sys

    from distributed import Client

    from terranav.batch import local_cluster, run_group
    from terranav.batch.runner import QUIET_CLUSTER_CONFIG

    with local_cluster(1) as cluster, Client(cluster, set_as_default=False) as c:
        def config():
            import dask

            return {k: dask.config.get(k) for k in QUIET_CLUSTER_CONFIG}

        assert next(iter(c.run(config).values())) == QUIET_CLUSTER_CONFIG
        spec = RunSpec("test_batch:noisy_estimate", {"n": 10, "seed": 1}, allow_code=True)
        st = c.submit(run_group, [spec.to_dict()], ["r" * 20], str(tmp_path), pure=False).result()
        assert st[0]["status"] == "ok", st
        c.run(_alloc_faults)
        faults = next(iter(c.run(_alloc_faults).values()))
        if sys.platform.startswith("linux"):
            assert faults < 1000, faults
