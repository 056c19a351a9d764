"""Two versions of terranav on a shared machine, interleaved (issue #16): ``terranav run
examples/bench_kfgins_hour.toml`` or ``terranav demo`` from two source folders, run in
turns so that both see the same load; one untimed round first (caches warm), then
``--repeats`` timed rounds. Prints per version the median wall and CPU seconds (user +
system, children included: ``os.wait4``), the peak RSS, the load at each start, and for
``run`` whether both wrote the same solution.csv.

Usage::

    python benchmarks/bench_interleaved.py run --a /work/main/src --b src [--repeats 3]
    python benchmarks/bench_interleaved.py demo --a /work/main/src --b src
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_end_to_end as B  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=("run", "demo"))
    ap.add_argument("--a", type=Path, required=True, help="first source folder (e.g. main's src)")
    ap.add_argument("--b", type=Path, required=True, help="second source folder")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    if a.what == "run":
        B.generate()
    srcs = {"a": a.a.resolve(), "b": a.b.resolve()}
    res = {k: [] for k in srcs}
    same = None
    with tempfile.TemporaryDirectory(prefix="terranav-interleaved-") as tmp:
        for r in range(a.repeats + 1):
            for name, src in srcs.items():
                env = dict(os.environ, PYTHONPATH=str(src))
                out = f"{tmp}/{name}"
                args = (B.terranav("run", str(B.CONFIG), "--out", out, "--quiet") if a.what == "run"
                        else B.terranav("demo", "--out", out, "--quiet"))
                load = os.getloadavg()[0]
                wall, rss, rc, err = B.timed(args, env)
                B.check(rc, err, f"{a.what} ({src})")
                if r:
                    res[name].append((wall, B.LAST_CPU[0], rss, load))
        if a.what == "run":
            same = (Path(tmp, "a", "solution.csv").read_bytes() == Path(tmp, "b", "solution.csv").read_bytes())
    print(f"terranav {a.what}, interleaved, {os.cpu_count()} CPUs; {a.repeats} timed rounds after one untimed")
    for name, v in res.items():
        w = statistics.median(x[0] for x in v)
        c = statistics.median(x[1] for x in v)
        line = (f"{name} = {srcs[name]}: wall {w:.2f} s, CPU {c:.2f} s, peak RSS {statistics.median(x[2] for x in v):.1f}"
                f" MB; walls {', '.join(f'{x[0]:.2f}' for x in v)}; CPUs {', '.join(f'{x[1]:.2f}' for x in v)}; "
                f"load at the starts {', '.join(f'{x[3]:.1f}' for x in v)}")
        if a.what == "run":
            line += f"; {720_000 / w:,.0f} IMU samples per wall-second"
        print(line)
    if same is not None:
        print(f"solution.csv byte-identical: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
