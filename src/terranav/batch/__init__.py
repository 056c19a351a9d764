"""Fleet-scale processing on dask.distributed: batch runs, Monte Carlo studies and
parameter sweeps (issue 8; docs/batch.md).

>>> from terranav.batch import RunSpec, run_montecarlo                       # doctest: +SKIP
>>> base = RunSpec("kitti", {"drive_dir": "kitti/2011_10_03_drive_0042_extract",
...                          "outages": [[30, 30]]})                          # doctest: +SKIP
>>> res = run_montecarlo(base, 100, "mc-out", workers=2)                      # doctest: +SKIP
>>> res.extra["distribution"]["outage_horizontal_error_max_rms_m"]["p95"]     # doctest: +SKIP
"""

from .report import plot_metric_cdf, write_summary
from .runner import (BatchResult, flatten, plan_groups, load_results, local_cluster, read_runs_parquet,
                     rows_to_table, run_batch, run_sequential, write_runs_parquet)
from .store import read_dataset, rows_from_table
from .spec import RunSpec, canonical_json, fingerprint_path, input_paths, run_id
from .studies import (Distribution, distribution_summary, grid_specs, montecarlo_specs, parse_distribution,
                      random_specs, rank, toml_dumps, write_best_config)
from .study_runs import run_montecarlo, run_sweep
from .items import expand_items, parse_assignment, specs_from_batch_file
from .tasks import execute, filter_config_with, run_group, warm_up

__all__ = ["RunSpec", "run_id", "fingerprint_path", "input_paths", "canonical_json", "BatchResult", "run_batch",
           "run_sequential", "load_results", "read_dataset", "rows_from_table", "plan_groups", "run_group",
           "flatten", "rows_to_table", "write_runs_parquet", "read_runs_parquet",
           "local_cluster", "execute", "warm_up", "filter_config_with", "Distribution", "parse_distribution",
           "montecarlo_specs", "grid_specs", "random_specs", "distribution_summary", "rank", "write_best_config",
           "toml_dumps", "run_montecarlo", "run_sweep", "write_summary", "plot_metric_cdf", "expand_items",
           "parse_assignment", "specs_from_batch_file"]
