"""Whole-block parsing of whitespace-separated numeric text, value for value what Python's
``float`` gives (issue #16: readers at disk speed).

:func:`parse_block` reads ``rows`` lines of ``fields`` numbers each from a byte buffer in one
compiled pass (no Python string per line or per value). It accepts only the plain notation
``[+-]digits[.digits][(e|E)[+-]digits]`` (or ``[+-].digits...``) separated by spaces, tabs
and a carriage return before the line feed. A value whose decimal digits form an integer
``m < 2**53`` scaled by ``10**e`` with ``|e| <= 22`` is converted in the compiled pass: both
are exact in binary64, so the one multiplication or division is correctly rounded, as
Python's (and C's) conversion is (Clinger's fast path: W. D. Clinger, "How to read floating
point numbers accurately", PLDI 1990); the few others (more digits, a larger exponent) are
converted by Python's ``float`` from their bytes. Anything else (another field count, a
blank line, an underscore, ``nan``/``inf``, a value that overflows, any other byte) makes it
stop and say so: the caller then takes its line-by-line path, which gives the same values
for what this accepts and the one-line error (file, line, field) otherwise.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["parse_block", "OK", "MAX_DEFERRED"]

OK = 0                 #: status: every row parsed
_POW10 = 10.0 ** np.arange(23)              # exact in binary64 up to 1e22 (a global: numba freezes it)
_TWO53 = 1 << 53


@njit(cache=True, nogil=True)
def _parse(buf, pos, end, rows, fields, out, max_line, deferred):
    """Parse ``rows`` lines starting at ``buf[pos]`` (``end``: one past the last byte that
    may be read) into ``out[:rows, :fields]``. Returns ``(status, n_deferred, next_pos)``:
    status 0 when every row was parsed (``next_pos`` after the last line's line feed, or
    ``end`` for an unterminated last line), else 1 (something this path does not take).
    Values in the notation but outside the exact path are left to the caller:
    ``deferred[i] = (flat index into out, first byte, end byte)`` for ``i < n_deferred``
    (status 1 when more than ``len(deferred)``)."""
    n_def = 0
    r = 0
    while r < rows:
        line_start = pos
        f = 0
        while True:
            while pos < end and (buf[pos] == 32 or buf[pos] == 9):
                pos += 1
            if pos >= end:
                break
            c = buf[pos]
            if c == 10 or c == 13:
                break
            if f >= fields:
                return 1, n_def, pos
            tok = pos
            neg = False
            if c == 45 or c == 43:
                neg = c == 45
                pos += 1
            m = np.int64(0)
            nd = 0               # significant digits in m
            e10 = 0
            seen = 0             # mantissa digits, leading zeros included
            exact = True
            while pos < end and 48 <= buf[pos] <= 57:
                d = buf[pos] - 48
                if nd > 0 or d != 0:
                    if nd < 18:
                        m = m * 10 + d
                    else:
                        exact = False
                    nd += 1
                seen += 1
                pos += 1
            if pos < end and buf[pos] == 46:
                pos += 1
                while pos < end and 48 <= buf[pos] <= 57:
                    d = buf[pos] - 48
                    if nd > 0 or d != 0:
                        if nd < 18:
                            m = m * 10 + d
                        else:
                            exact = False
                        nd += 1
                    e10 -= 1
                    seen += 1
                    pos += 1
            if seen == 0:
                return 1, n_def, pos
            if pos < end and (buf[pos] == 101 or buf[pos] == 69):
                pos += 1
                eneg = False
                if pos < end and (buf[pos] == 45 or buf[pos] == 43):
                    eneg = buf[pos] == 45
                    pos += 1
                ex = 0
                ne = 0
                while pos < end and 48 <= buf[pos] <= 57:
                    if ex < 100000:
                        ex = ex * 10 + (buf[pos] - 48)
                    ne += 1
                    pos += 1
                if ne == 0:
                    return 1, n_def, pos
                e10 += -ex if eneg else ex
            # the value must end here: a blank, CR or LF
            if pos < end:
                c = buf[pos]
                if not (c == 32 or c == 9 or c == 13 or c == 10):
                    return 1, n_def, pos
            if m == 0 and exact:
                out[r, f] = -0.0 if neg else 0.0
            elif exact and m < _TWO53 and -22 <= e10 <= 22:
                v = float(m) * _POW10[e10] if e10 >= 0 else float(m) / _POW10[-e10]
                out[r, f] = -v if neg else v
            else:
                if n_def >= deferred.shape[0]:
                    return 1, n_def, pos
                deferred[n_def, 0] = r * fields + f
                deferred[n_def, 1] = tok
                deferred[n_def, 2] = pos
                n_def += 1
            f += 1
        # end of the line: an optional CR, then LF or the end of the buffer
        if pos < end and buf[pos] == 13:
            pos += 1
            if pos < end and buf[pos] != 10:
                return 1, n_def, pos
        if f != fields:
            return 1, n_def, pos
        if pos - line_start > max_line:
            return 1, n_def, pos
        if pos < end:
            pos += 1                 # the line feed
        elif r < rows - 1:
            return 1, n_def, pos     # fewer lines than asked for
        r += 1
    return 0, n_def, pos


#: values per block left to Python's ``float`` at most (else the block takes the line path)
MAX_DEFERRED = 4096


def parse_block(buf: np.ndarray, pos: int, end: int, rows: int, fields: int, max_line: int):
    """``(values, next_pos)``: ``rows`` lines of ``fields`` numbers from the bytes
    ``buf[pos:end]`` (``np.uint8``) as a ``(rows, fields)`` float64 array, or ``(None, pos)``
    when a line is not in the plain notation of this module (or longer than ``max_line``,
    or a value is not finite). Values the compiled pass cannot convert exactly (more than
    18 significant digits, ``|exponent| > 22`` after scaling) are converted by Python's
    ``float`` from their bytes."""
    out = np.empty((rows, fields), np.float64)
    deferred = np.empty((MAX_DEFERRED, 3), np.int64)
    status, n_def, nxt = _parse(buf, pos, end, rows, fields, out, max_line, deferred)
    if status != OK:
        return None, pos
    if n_def:
        flat = out.reshape(-1)
        raw = buf[:end].tobytes() if n_def > 8 else None
        for i, a, b in deferred[:n_def].tolist():
            flat[i] = float(raw[a:b] if raw is not None else buf[a:b].tobytes())
        if not np.isfinite(flat[deferred[:n_def, 0]]).all():
            return None, pos
    return out, int(nxt)
