"""The numba cache is keyed by the package's numba sources, so that editing a jitted
callee in another module (which numba's own cache check misses) never runs stale code."""

from __future__ import annotations

from pathlib import Path

import numba

import terranav


def test_cache_dir_is_keyed_by_the_sources_at_import():
    digest = terranav._NUMBA_DIGEST
    assert len(digest) == 16
    assert Path(numba.config.CACHE_DIR).name == f"terranav-{terranav.__version__}-{digest}"
    # marked as terranav's own: only marked folders are ever pruned (tests/hostile/test_hostile_dataloss.py)
    assert (Path(numba.config.CACHE_DIR) / terranav.NUMBA_CACHE_MARKER).is_file()


def test_digest_follows_numba_modules_only(tmp_path):
    (tmp_path / "kernel.py").write_text("from numba import njit\n@njit(cache=True)\ndef f(x):\n    return x\n")
    (tmp_path / "callee.py").write_text("import numba\nA = 1\n")
    (tmp_path / "cli.py").write_text("print('no compiled code here')\n")
    d0 = terranav._numba_source_digest(tmp_path)
    (tmp_path / "cli.py").write_text("print('edited')\n")
    assert terranav._numba_source_digest(tmp_path) == d0
    (tmp_path / "callee.py").write_text("import numba\nA = 2\n")
    d1 = terranav._numba_source_digest(tmp_path)
    assert d1 != d0
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "k2.py").write_text("import numba\n")
    assert terranav._numba_source_digest(tmp_path) != d1
