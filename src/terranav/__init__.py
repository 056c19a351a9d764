"""terranav: multisensor positioning of land vehicles (strapdown INS, GNSS/INS,
INS/odometry with non-holonomic constraints, error-state Kalman filtering)."""

__version__ = "0.2.0.dev0"


def _numba_source_digest(pkg) -> str:
    """SHA-1 (16 hex digits) of the package's modules that use numba (path and bytes)."""
    import hashlib
    from pathlib import Path

    pkg = Path(pkg)
    h = hashlib.sha1()
    for p in sorted(pkg.rglob("*.py")):
        src = p.read_bytes()
        if b"numba" in src:
            h.update(p.relative_to(pkg).as_posix().encode())
            h.update(src)
    return h.hexdigest()[:16]


_NUMBA_DIGEST = ""            #: digest of the numba sources at import (names the cache folder)


#: marker file inside every numba cache folder terranav creates; only such folders are pruned
NUMBA_CACHE_MARKER = ".terranav-numba-cache"


def _configure_numba_cache(keep: int = 8) -> None:
    """Key numba's on-disk cache by the package's source.

    numba invalidates a cached function only when *its own* file changes, not when a
    jitted function it calls from another module does (the compiled filter loop in
    ``filter_kernel`` inlines the measurement models of ``measurements``, the
    mechanization of ``ins``, ...). A stale cache then runs old code silently. The cache
    therefore lives in a folder named by a digest of the package's numba-compiled sources
    (every module that uses numba),
    under ``$NUMBA_CACHE_DIR`` when set, else ``~/.cache/terranav/numba``.

    Each such folder carries the marker file :data:`NUMBA_CACHE_MARKER`. Pruning keeps the
    newest ``keep`` of them and considers only folders directly inside the cache root that
    carry the marker: ``$NUMBA_CACHE_DIR`` may be a working folder holding other
    ``terranav-*`` folders (``terranav run`` names its default output ``terranav-<name>``),
    and those are never touched.
    """
    import os
    import shutil
    from pathlib import Path

    try:
        import numba
    except ImportError:          # pragma: no cover - numba is a hard dependency
        return
    global _NUMBA_DIGEST
    digest = _NUMBA_DIGEST = _numba_source_digest(Path(__file__).resolve().parent)
    base = Path(os.environ.get("NUMBA_CACHE_DIR") or Path.home() / ".cache" / "terranav" / "numba")
    target = base / f"terranav-{__version__}-{digest}"
    try:
        target.mkdir(parents=True, exist_ok=True)
        os.utime(target)
    except OSError:              # read-only home: numba's default (__pycache__) stays in force
        return
    try:
        marker = target / NUMBA_CACHE_MARKER
        if not marker.exists():
            marker.write_bytes(b"numba cache of terranav (this folder may be deleted by terranav)\n")
    except OSError:              # a read-only shared cache is still used, just never pruned
        pass
    numba.config.CACHE_DIR = str(target)
    try:
        ours = [d for d in base.glob("terranav-*")
                if d != target and not d.is_symlink() and d.is_dir() and (d / NUMBA_CACHE_MARKER).is_file()]
        ours.sort(key=lambda d: d.stat().st_mtime, reverse=True)
        for d in ours[keep - 1:]:
            shutil.rmtree(d, ignore_errors=True)
    except OSError:
        pass


def _configure_numba_cache_on_import() -> None:
    """Run :func:`_configure_numba_cache` as soon as numba is imported (now if it already
    is), so that ``import terranav`` itself does not import numba (about 1 s): the CLI's
    help and configuration checks never need it. The hook finishes numba's own import,
    then sets its cache folder before any ``@njit(cache=True)`` of terranav runs."""
    import sys

    if "numba" in sys.modules:
        _configure_numba_cache()
        return

    class _AfterNumba:                 # a meta-path finder (duck-typed: importlib.abc costs 50 ms)
        def find_spec(self, name, path=None, target=None):
            if name != "numba":
                return None
            sys.meta_path.remove(self)
            spec = next((s for s in (f.find_spec(name, path, target) for f in sys.meta_path
                                     if hasattr(f, "find_spec")) if s is not None), None)
            if spec is None or spec.loader is None:
                return spec
            exec_numba = spec.loader.exec_module

            def exec_module(module):
                exec_numba(module)
                _configure_numba_cache()

            spec.loader.exec_module = exec_module
            return spec

    sys.meta_path.insert(0, _AfterNumba())


_configure_numba_cache_on_import()

# the module names of 0.1 (terranav.navigator, terranav.evaluate, ...) stay importable for one release
from . import _moved  # noqa: E402

_moved.install()
