"""The package's layers: module-level imports point one way, and there are no cycles.

Ranks (a module may import, at module level, only modules of its own subpackage or of a
lower rank; imports inside functions, which defer a heavy dependency, are not counted):

    0  core/, _modes, the package itself (``__version__``)
    1  sensors/registry (the kinds; imports nothing), engine/kernel_layout (the compiled
       loop's storage, derived from the registry; the sensor modules read their option
       slots from it), io/, sim/
    2  sensors/ (one module per aiding sensor), then measurements (0.1's re-exports)
    3  engine/ (event table, compiled loop, navigator, streaming, checkpoint, health)
    4  analysis/ (metrics, consistency, plots, report)
    5  estimation/ (alignment, time calibration, tuning, budget, calibration, Allan)
    6  config (the run configuration)
    7  pipeline (the one run path; pipeline_chunked, its path for long logs)
    8  experiments/, cli/, batch/
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PKG = SRC / "terranav"

#: rank of a module: the longest matching prefix wins
RANKS = {
    "terranav": 0, "terranav._modes": 0, "terranav._moved": 0, "terranav.core": 0,
    "terranav.sensors.registry": 0.5, "terranav.engine.kernel_layout": 1,
    "terranav.io": 1, "terranav.sim": 1,
    "terranav.sensors": 2, "terranav.measurements": 2.5,
    "terranav.engine": 3, "terranav.analysis": 4, "terranav.estimation": 5,
    "terranav.config": 6, "terranav.pipeline": 7, "terranav.pipeline_chunked": 7,
    "terranav.experiments": 8, "terranav.cli": 8, "terranav.batch": 8,
}


def _module(p: Path) -> tuple[str, bool]:
    parts = list(p.relative_to(SRC).with_suffix("").parts)
    pkg = parts[-1] == "__init__"
    return ".".join(parts[:-1] if pkg else parts), pkg


def _rank(mod: str) -> tuple[float, str]:
    best = max((k for k in RANKS if mod == k or mod.startswith(k + ".")), key=len)
    return RANKS[best], best


def _module_level_imports(p: Path) -> list[tuple[int, str]]:
    mod, is_pkg = _module(p)
    out = []
    tree = ast.parse(p.read_text())
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.If, ast.Try)):          # guarded module-level imports count
            stack.extend(ast.iter_child_nodes(node))
            continue
        if isinstance(node, ast.ExceptHandler):
            stack.extend(node.body)
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                tgt = ".".join(base + ([node.module] if node.module else []))
            else:
                tgt = node.module or ""
            if tgt.startswith("terranav"):
                # ``from pkg import name``: name may be a submodule
                for a in node.names:
                    sub = f"{tgt}.{a.name}"
                    has = (SRC / Path(*sub.split("."))).with_suffix(".py").exists() or \
                        (SRC / Path(*sub.split(".")) / "__init__.py").exists()
                    out.append((node.lineno, sub if has else tgt))
        elif isinstance(node, ast.Import):
            out.extend((node.lineno, a.name) for a in node.names if a.name.startswith("terranav"))
    return out


MODULES = sorted(PKG.rglob("*.py"))


def _edges():
    for p in MODULES:
        mod, _ = _module(p)
        for line, tgt in _module_level_imports(p):
            if tgt != mod:
                yield p, line, mod, tgt


def test_every_module_has_a_rank():
    for p in MODULES:
        _rank(_module(p)[0])


def test_module_level_imports_point_down():
    bad = []
    for p, line, mod, tgt in _edges():
        (rm, km), (rt, kt) = _rank(mod), _rank(tgt)
        if km == kt or (rt == rm == 0):
            continue                                  # inside one layer of one subpackage; the base
        if not rt < rm:
            bad.append(f"{p.relative_to(SRC)}:{line}: {mod} (rank {rm}) imports {tgt} (rank {rt})")
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_no_import_cycles():
    graph: dict[str, set[str]] = {}
    for _, _, mod, tgt in _edges():
        graph.setdefault(mod, set()).add(tgt)
    cycles = []
    state: dict[str, int] = {}

    def visit(n, path):
        state[n] = 1
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                cycles.append(" -> ".join(path[path.index(m):] + [m]))
            elif state.get(m) is None:
                visit(m, path + [m])
        state[n] = 2

    for n in sorted(graph):
        if state.get(n) is None:
            visit(n, [n])
    assert not cycles, "module-level import cycles:\n" + "\n".join(cycles)


@pytest.mark.parametrize("old,new", [("navigator", "engine.navigator"), ("evaluate", "analysis.evaluate"),
                                     ("kitti_experiment", "experiments.kitti"), ("cli_tune", "cli.tune")])
def test_old_names_are_the_new_modules(old, new):
    import importlib
    import sys
    import warnings

    sys.modules.pop(f"terranav.{old}", None)          # the alias only: the module stays loaded
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        a = importlib.import_module(f"terranav.{old}")
    b = importlib.import_module(f"terranav.{new}")
    assert a is b
    assert any(issubclass(x.category, DeprecationWarning) and f"terranav.{new}" in str(x.message) for x in w)
