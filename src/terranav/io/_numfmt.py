"""Whole-block text formatting of float columns, byte for byte what printf-style ``%`` gives.

The text writers used to format their output row by row in Python (``line % tuple(row)``:
about 0.5 us per value, some 10 s for an hour of 200 Hz solution). :func:`format_rows`
formats a block of rows in one compiled loop instead. Every value is rounded *exactly*:
its product with a power of ten is carried as the unevaluated sum ``hi + lo`` of Dekker's
two-product, so the rounding to an integer sees the exact binary value and breaks ties to
even, as Python's (and C's) correctly rounded conversions do; the digits of that integer
are then laid out as ``%`` would. Values outside the exact path (NaN, infinities, and the
magnitudes noted below) are formatted by Python's ``%`` beforehand and copied in, so the
text is always that of ``spec % value``.

Formats: ``"%.Nf"`` (1 <= N <= 15; exact path for |x| < 1e14), ``"%.Ng"``
(1 <= N <= 15) and ``"%.Ne"`` (0 <= N <= 14) (exact path for zero and for
``1e-21 * 10**(P-1) <= |x| < 10**(P-1)``, P the significant digits).
"""

from __future__ import annotations

import os
import re

import numpy as np
from numba import njit

__all__ = ["format_rows", "write_rows", "parse_spec"]

_SPEC = re.compile(r"%\.(\d+)([feg])\Z")
_KIND = {"f": 0, "g": 1, "e": 2}
_POW10 = 10.0 ** np.arange(23)                   # exact in binary64 up to 1e22 (a global: numba freezes it)


def parse_spec(spec: str) -> tuple[str, int]:
    """``"%.9f"`` -> ``("f", 9)``; raises ValueError for a format this module cannot write."""
    m = _SPEC.match(spec)
    if not m:
        raise ValueError(f"unsupported format {spec!r} (expected %.Nf, %.Ng or %.Ne)")
    kind, prec = m.group(2), int(m.group(1))
    lo, hi = {"f": (1, 15), "g": (1, 15), "e": (0, 14)}[kind]
    if not lo <= prec <= hi:
        raise ValueError(f"{spec!r}: %.N{kind} needs {lo} <= N <= {hi}")
    return kind, prec


def _parse_or_none(spec: str):
    """:func:`parse_spec`, or ``(None, 0)`` for another ``%`` format (then every value of
    the column goes through Python's ``%``)."""
    try:
        return parse_spec(spec)
    except ValueError:
        spec % 0.0                      # still a valid single-float format, else TypeError/ValueError
        return None, 0


def _exact_ok(x: np.ndarray, kind: str, prec: int) -> np.ndarray:
    """Mask of the values :func:`_format_block` formats itself (the others go through ``%``)."""
    a = np.abs(x)
    with np.errstate(invalid="ignore", divide="ignore"):
        if kind == "f":
            return np.isfinite(x) & (a < 1e14)
        P = prec + 1 if kind == "e" else prec
        return (a == 0) | ((a < 10.0 ** (P - 1)) & (a >= 1e-21 * 10.0 ** (P - 1)))


@njit(cache=True)
def _two_prod(a, b):
    """``(p, e)`` with ``p = fl(a*b)`` and ``a*b = p + e`` exactly (Veltkamp split)."""
    p = a * b
    c = 134217729.0 * a
    ah = c - (c - a)
    al = a - ah
    c = 134217729.0 * b
    bh = c - (c - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


@njit(cache=True)
def _rint_exact(hi, lo):
    """Nearest integer to the exact ``hi + lo`` (``0 <= hi < 2**52``, ``|lo| <= ulp(hi)/2``),
    ties to even: ``hi - rint(hi)`` is exact and a multiple of ulp(hi), so only an exact
    half can be moved by ``lo``."""
    r = np.rint(hi)
    f = hi - r
    if f == 0.5 and lo > 0.0:
        r += 1.0
    elif f == -0.5 and lo < 0.0:
        r -= 1.0
    return r


@njit(cache=True)
def _put_int(out, pos, n, width):
    """Write the integer ``n`` (>= 0) with exactly ``width`` digits (``width`` = 0: as many
    as it has, at least one) at ``out[pos]``; return the next position."""
    if width == 0:
        width = 1
        t = n
        while t >= 10:
            t //= 10
            width += 1
    for k in range(width - 1, -1, -1):
        out[pos + k] = 48 + n % 10
        n //= 10
    return pos + width


@njit(cache=True, nogil=True)
def _format_block(cols, kinds, precs, fb_index, fb_bytes, fb_start, sep, out):
    """Format ``cols`` (m, ncol) row by row into ``out``; cells with ``fb_index >= 0`` are
    copied from ``fb_bytes[fb_start[i]:fb_start[i + 1]]``. Returns the bytes written."""
    m, ncol = cols.shape
    digits = np.empty(20, np.int64)
    pos = 0
    for i in range(m):
        for c in range(ncol):
            fb = fb_index[i, c]
            if fb >= 0:
                for b in range(fb_start[fb], fb_start[fb + 1]):
                    out[pos] = fb_bytes[b]
                    pos += 1
            else:
                x = cols[i, c]
                kind = kinds[c]
                prec = precs[c]
                if np.signbit(x):
                    out[pos] = 45
                    pos += 1
                a = abs(x)
                if kind == 0:                                   # %.Nf
                    ai = np.floor(a)
                    hi, lo = _two_prod(a - ai, _POW10[prec])
                    nf = _rint_exact(hi, lo)
                    if nf >= _POW10[prec]:
                        nf -= _POW10[prec]
                        ai += 1.0
                    pos = _put_int(out, pos, np.int64(ai), 0)
                    out[pos] = 46
                    pos += 1
                    pos = _put_int(out, pos, np.int64(nf), prec)
                else:                                           # %.Ng, %.Ne
                    P = prec + 1 if kind == 2 else prec
                    if a == 0.0:
                        n = np.int64(0)
                        X = 0
                    else:
                        X = int(np.floor(np.log10(a)))
                        nr = 0.0
                        for _ in range(4):                      # log10 may be off by one
                            hi, lo = _two_prod(a, _POW10[P - 1 - X])
                            nr = _rint_exact(hi, lo)
                            if nr >= _POW10[P]:
                                X += 1
                            elif nr < _POW10[P - 1]:
                                X -= 1
                            else:
                                break
                        n = np.int64(nr)
                    for k in range(P - 1, -1, -1):
                        digits[k] = n % 10
                        n //= 10
                    last = P - 1                                # last digit written
                    if kind == 1:
                        while last > 0 and digits[last] == 0:
                            last -= 1
                    if kind == 1 and -4 <= X < P:               # fixed notation
                        if X < 0:
                            out[pos] = 48
                            out[pos + 1] = 46
                            pos += 2
                            for _ in range(-X - 1):
                                out[pos] = 48
                                pos += 1
                            for k in range(last + 1):
                                out[pos] = 48 + digits[k]
                                pos += 1
                        else:
                            for k in range(max(last, X) + 1):
                                if k == X + 1:
                                    out[pos] = 46
                                    pos += 1
                                out[pos] = 48 + digits[k]
                                pos += 1
                    else:                                       # exponent notation
                        out[pos] = 48 + digits[0]
                        pos += 1
                        if last >= 1:
                            out[pos] = 46
                            pos += 1
                            for k in range(1, last + 1):
                                out[pos] = 48 + digits[k]
                                pos += 1
                        out[pos] = 101
                        out[pos + 1] = 45 if X < 0 else 43
                        pos = _put_int(out, pos + 2, abs(X), 3 if abs(X) >= 100 else 2)
            out[pos] = sep if c < ncol - 1 else 10
            pos += 1
    return pos



def format_rows(columns, specs, sep: str = ",") -> bytes:
    """The text of ``len(columns[0])`` lines, ``sep.join(spec % value)`` each, ``\\n``-ended.

    Parameters
    ----------
    columns : sequence of array_like
        Equal-length float columns.
    specs : sequence of str
        One ``%`` format of one float per column: ``%.Nf``, ``%.Ng`` and ``%.Ne`` (in the
        ranges of the module docstring) are formatted in the compiled loop, any other
        (e.g. ``%.17g``) by Python's ``%``, value by value.
    sep : str
        One ASCII character between the fields.
    """
    if len(columns) != len(specs) or not columns:
        raise ValueError("one format per column, at least one column")
    sep_b = sep.encode("ascii")
    if len(sep_b) != 1:
        raise ValueError("the separator must be one ASCII character")
    cols = np.ascontiguousarray(np.column_stack([np.asarray(c, dtype=np.float64).ravel() for c in columns]))
    m, ncol = cols.shape
    parsed = [_parse_or_none(s) for s in specs]
    fb_index = np.full((m, ncol), -1, np.int64)
    pool, widths = [], 0
    for c, (kind, prec) in enumerate(parsed):
        ok = _exact_ok(cols[:, c], kind, prec) if kind is not None else np.zeros(m, bool)
        rest = np.flatnonzero(~ok)
        fb_index[rest, c] = np.arange(len(pool), len(pool) + len(rest))
        strs = [(specs[c] % float(v)).encode("ascii") for v in cols[rest, c]]
        pool.extend(strs)
        longest = max((len(s) for s in strs), default=0)
        # widest exact text: sign, 14 integer digits, point, prec digits / sign, "0.000", 15 digits, e-308
        widths += max(longest, 17 + prec if kind == "f" else 32) + 1
    fb_start = np.zeros(len(pool) + 1, np.int64)
    fb_start[1:] = np.cumsum([len(s) for s in pool]) if pool else []
    fb_bytes = np.frombuffer(b"".join(pool), np.uint8) if pool else np.zeros(0, np.uint8)
    out = np.empty(m * widths, np.uint8)
    kinds = np.array([_KIND.get(k, 0) for k, _ in parsed], np.int64)
    precs = np.array([p for _, p in parsed], np.int64)
    n = _format_block(cols, kinds, precs, fb_index, fb_bytes, fb_start, sep_b[0], out)
    return out[:n].tobytes()


def _kernel_ready() -> bool:
    """Whether :func:`_format_block` is compiled in this process already."""
    return bool(_format_block.signatures)


#: below this many values :func:`write_rows` formats with Python's ``%`` (the same text, a
#: fraction of a second) rather than compile :func:`_format_block` on a first run (~2 s)
PY_BELOW_VALUES = 300_000


#: rows formatted at a time by :func:`write_rows`
CHUNK_ROWS = 65536
#: threads formatting blocks at once (the compiled loop runs without the GIL)
FORMAT_THREADS = min(2, os.cpu_count() or 1)


def write_rows(f, columns, specs, sep: str = ",", chunk_rows: int | None = None, *,
               compiled: bool = False) -> None:
    """Write the lines of :func:`format_rows` to the binary file ``f``, ``chunk_rows``
    (default :data:`CHUNK_ROWS`) at a time, :data:`FORMAT_THREADS` blocks being formatted
    at once and written in order (the working buffers stay a few blocks whatever the
    length); small tables (fewer than :data:`PY_BELOW_VALUES` values) through Python's
    ``%``, row by row, unless ``compiled`` (a file written a block at a time: small blocks,
    a large file)."""
    chunk_rows = CHUNK_ROWS if chunk_rows is None else int(chunk_rows)
    cols = [np.asarray(c, dtype=np.float64) for c in columns]
    n = len(cols[0]) if cols else 0
    if not compiled and n * len(cols) < PY_BELOW_VALUES and not _kernel_ready():
        line = sep.join(specs) + "\n"
        mat = np.column_stack(cols) if cols else np.zeros((0, 0))
        f.write("".join(line % row for row in map(tuple, mat.tolist())).encode("ascii"))
        return
    starts = range(0, n, chunk_rows)

    def block(a):
        return format_rows([c[a:a + chunk_rows] for c in cols], specs, sep)

    if FORMAT_THREADS < 2 or len(starts) < 2:
        for a in starts:
            f.write(block(a))
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(FORMAT_THREADS) as ex:
        pending = deque()
        for a in starts:
            pending.append(ex.submit(block, a))
            if len(pending) > FORMAT_THREADS:          # at most a few formatted blocks in memory
                f.write(pending.popleft().result())
        while pending:
            f.write(pending.popleft().result())
