"""Shared machinery of the readers and writers: the read report, safe file access, strict
table parsing with exact line/field error locations, plausibility checks, time-stamp
checks and atomic file writing.

Safe file access (issue #13): every reader opens its files through :func:`open_regular`
(regular files only -- FIFOs, devices, sockets, directories and symbolic-link loops are
refused before anything opens them -- and a size cap with the limit in the message) and
reads text through :func:`read_text`, which reads in bounded chunks and refuses a NUL byte
(binary, sparse or damaged files), a line longer than the format's limit and invalid UTF-8
at their line, and drops a leading UTF-8 byte-order mark. Error messages quote at most
:data:`EXCERPT_CHARS` characters of a bad token (:func:`excerpt`).

Every reader in :mod:`terranav.io` validates its input and raises
:class:`~terranav.core.exceptions.InputError` naming the file, the 1-based line (text files:
the physical line of the file, header included) and the field. Anything a reader repairs
or drops is counted in a :class:`ReadReport` that is returned with the data.
"""

from __future__ import annotations

import codecs
import errno
import io
import os
import stat
import tempfile
from collections import Counter
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ..core.exceptions import InputError


@dataclass
class ReadReport:
    """What a reader found: counts of repaired/dropped/flagged records and their descriptions.

    Attributes
    ----------
    source : str
        The file (or archive member) read.
    n_read : int
        Records found in the input.
    n_returned : int
        Records in the returned stream (``n_read`` minus the dropped ones).
    counts : Counter
        Per-kind counters, e.g. ``{"duplicate_dropped": 1, "gap": 1}``.
    issues : list of str
        One human-readable line per repaired, dropped or suspicious record (never empty when
        anything was changed).
    notes : list of str
        Assumptions the reader made (time base, datum, default uncertainties).
    """

    source: str
    n_read: int = 0
    n_returned: int = 0
    counts: Counter = field(default_factory=Counter)
    issues: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    def add(self, kind: str, message: str, n: int = 1) -> None:
        """Count ``n`` records of ``kind`` and record the message."""
        self.counts[kind] += n
        self.issues.append(f"{kind}: {message}")

    def note(self, message: str) -> None:
        self.notes.append(message)

    @property
    def n_dropped(self) -> int:
        return self.n_read - self.n_returned

    @property
    def clean(self) -> bool:
        """True when nothing was repaired, dropped or flagged."""
        return not self.issues

    def merge(self, other: "ReadReport") -> "ReadReport":
        """Append another report's issues and notes (prefixed with its source)."""
        for k, v in other.counts.items():
            self.counts[k] += v
        self.issues.extend(f"[{other.source}] {s}" for s in other.issues)
        self.notes.extend(f"[{other.source}] {s}" for s in other.notes)
        return self

    def summary(self) -> str:
        head = f"{self.source}: {self.n_read} records read, {self.n_returned} returned"
        if self.counts:
            head += " (" + ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items())) + ")"
        return "\n".join([head] + ["  " + s for s in self.issues] + ["  note: " + s for s in self.notes])

    __str__ = summary


# --- safe file access -------------------------------------------------------------------
#: the longest bad token an error message quotes (characters)
EXCERPT_CHARS = 80
#: default cap on the size of a text input [bytes] (a table, a log): far above any drive
MAX_TEXT_BYTES = 4 << 30
#: default maximum length of one text line [bytes]
MAX_LINE_BYTES = 256 << 10
#: bytes read at a time by :func:`read_text`
CHUNK_BYTES = 1 << 20
_BOM = b"\xef\xbb\xbf"


def excerpt(token, n: int = EXCERPT_CHARS) -> str:
    """``repr`` of at most ``n`` characters of ``token`` for an error message; a longer token
    is cut and its length given (``'abc...' (1234567 characters)``)."""
    s = token if isinstance(token, str) else str(token)
    if len(s) <= n:
        return repr(s)
    return f"{s[:n]!r}... ({len(s)} characters)"


def clip(text: str, n: int = EXCERPT_CHARS) -> str:
    """``text`` unquoted, cut to ``n`` characters (with its length) when longer."""
    return text if len(text) <= n else f"{text[:n]}... ({len(text)} characters)"


def _kind_of(mode: int) -> str | None:
    """What a non-regular file is, in words (None for a regular file)."""
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a directory, expected a file"
    if stat.S_ISFIFO(mode):
        return "is a FIFO (named pipe), not a regular file: not read"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "is a device, not a regular file: not read"
    if stat.S_ISSOCK(mode):
        return "is a socket, not a regular file: not read"
    return "is not a regular file: not read"


def check_regular(path, what: str = "file") -> os.stat_result:
    """``stat`` of ``path`` (following symbolic links) when it is a regular file; otherwise
    :class:`InputError` in one line: not found, a symbolic-link loop, a directory, a FIFO, a
    device or a socket. Nothing is opened (a FIFO would block)."""
    src = str(path)
    try:
        return _stat_regular(os.stat(path), src)
    except FileNotFoundError:
        if os.path.islink(path):
            raise InputError(f"{what} is a symbolic link to a missing target", src) from None
        raise InputError(f"{what} not found", src) from None
    except OSError as e:
        raise InputError(_os_reason(e), src) from None


def _stat_regular(st: os.stat_result, src: str) -> os.stat_result:
    why = _kind_of(st.st_mode)
    if why is not None:
        raise InputError(why, src)
    return st


def _os_reason(e: OSError) -> str:
    if e.errno == errno.ELOOP:
        return "symbolic link loop (too many levels of symbolic links)"
    if isinstance(e, PermissionError):
        return "permission denied"
    return f"cannot open ({e.strerror or type(e).__name__})"


def _open_fd(path, max_bytes: int | None, what: str, limit_hint: str) -> tuple[int, int]:
    """:func:`open_regular` as a raw descriptor: ``(fd, size)``."""
    src = str(path)
    st = check_regular(path, what)
    if max_bytes is not None and st.st_size > max_bytes:
        raise InputError(f"{what} of {st.st_size} bytes exceeds the limit of {max_bytes} bytes"
                         + (f" ({limit_hint})" if limit_hint else ""), src)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise InputError(_os_reason(e), src) from None
    try:
        st2 = _stat_regular(os.fstat(fd), src)
        if (st2.st_dev, st2.st_ino) != (st.st_dev, st.st_ino):
            raise InputError("file changed while it was opened", src)
    except BaseException:
        os.close(fd)
        raise
    return fd, st2.st_size        # O_NONBLOCK has no effect on a regular file's reads


def open_regular(path, *, max_bytes: int | None = MAX_TEXT_BYTES, what: str = "file", limit_hint: str = ""):
    """Open a regular file for binary reading, refusing anything else up front.

    The path is resolved once (``os.stat`` follows links); FIFOs, devices, sockets,
    directories, missing targets and symbolic-link loops raise :class:`InputError` without
    being opened. The file is opened non-blocking and ``fstat`` must show the same regular
    file (no swap between the check and the open). A file larger than ``max_bytes`` is
    refused with the limit in the message (``limit_hint`` says where it comes from).

    Returns
    -------
    f : buffered binary file object (the caller closes it)
    size : its size in bytes
    """
    fd, size = _open_fd(path, max_bytes, what, limit_hint)
    try:
        return os.fdopen(fd, "rb"), size
    except BaseException:
        os.close(fd)
        raise


class _TextCheck:
    """Incremental NUL / line-length check and UTF-8 decoding of byte chunks."""

    def __init__(self, src: str, max_line: int | None):
        self.src = src
        self.max_line = max_line
        self.line = 1              # 1-based line of the start of the current chunk
        self.run = 0               # bytes of the current (unterminated) line before this chunk
        self.first = True
        self.dec = codecs.getincrementaldecoder("utf-8")()
        self.parts: list[str] = []

    def feed(self, b: bytes, final: bool = False) -> None:
        if self.first and b:      # the first chunk holds the whole mark (chunks are >= 3 bytes)
            if b.startswith(_BOM):
                b = b[len(_BOM):]
            self.first = False
        z = b.find(b"\0")
        if z >= 0:
            line = self.line + b.count(b"\n", 0, z)
            raise InputError("NUL byte: not a text file (binary, or a sparse/damaged file)", self.src, line=line)
        if self.max_line is not None and b:
            self._check_lines(b)
        try:
            self.parts.append(self.dec.decode(b, final))
        except UnicodeDecodeError as e:
            line = self.line + b.count(b"\n", 0, max(e.start, 0))
            raise InputError(f"not a UTF-8/ASCII text file ({e.reason})", self.src, line=line) from None
        self.line += b.count(b"\n")

    def _check_lines(self, b: bytes) -> None:
        m = self.max_line
        nl = b.find(b"\n")
        if nl < 0:
            if self.run + len(b) > m:
                self._too_long(self.line, b[:EXCERPT_CHARS] if self.run == 0 else b"")
            self.run += len(b)
            return
        if self.run + nl > m:
            self._too_long(self.line, b[:EXCERPT_CHARS] if self.run == 0 else b"")
        if len(b) > m:             # a line longer than m can only hide in a chunk longer than m
            pos = np.flatnonzero(np.frombuffer(b, dtype=np.uint8) == 10)
            gaps = np.diff(pos) - 1
            if len(gaps) and gaps.max() > m:
                k = int(np.argmax(gaps > m))
                start = int(pos[k]) + 1
                self._too_long(self.line + k + 1, b[start:start + EXCERPT_CHARS])
            last = int(pos[-1])
        else:
            last = b.rfind(b"\n")
        self.run = len(b) - last - 1
        if self.run > m:
            start = last + 1
            self._too_long(self.line + b.count(b"\n"), b[start:start + EXCERPT_CHARS])

    def _too_long(self, line: int, head: bytes) -> None:
        what = f" (starts {excerpt(head.decode('utf-8', 'replace'))})" if head else ""
        raise InputError(f"line longer than {self.max_line} bytes{what}: not a text table of this format",
                         self.src, line=line)

    def text(self) -> str:
        return "".join(self.parts)


def _read_fd(fd: int, src: str, n: int = CHUNK_BYTES) -> bytes:
    try:
        return os.read(fd, n)                    # a regular file: short only at the end
    except OSError as e:
        raise InputError(_os_reason(e), src) from None


def _small_text(b: bytes, src: str) -> str | None:
    """Decode a whole small file (no line of it can exceed the limit); None when it holds a
    NUL byte or invalid UTF-8 (the chunked path then names the line)."""
    if b"\0" in b:
        return None
    try:
        return (b[3:] if b.startswith(_BOM) else b).decode("utf-8")
    except UnicodeDecodeError:
        return None


def read_text(path, text=None, *, max_bytes: int | None = MAX_TEXT_BYTES,
              max_line: int | None = MAX_LINE_BYTES, limit_hint: str = "") -> tuple[str, str]:
    """Return (decoded text, source name), read in bounded chunks.

    ``text`` (str or bytes) overrides reading ``path``, which is then only the name used in
    messages (e.g. a zip member). A file is opened with :func:`open_regular` (regular files
    only, at most ``max_bytes``); a leading UTF-8 byte-order mark is dropped; a NUL byte, a
    line longer than ``max_line`` bytes or invalid UTF-8 raise :class:`InputError` naming the
    line, after reading at most one chunk past it.
    """
    src = str(path)
    if text is None:
        fd, size = _open_fd(path, max_bytes, "file", limit_hint)
        try:
            b = _read_fd(fd, src)
            if len(b) < CHUNK_BYTES and (max_line is None or len(b) <= max_line):
                small = _small_text(b, src)       # the common case: one read, no line scan needed
                if small is not None:
                    return small, src
            chk = _TextCheck(src, max_line)
            n = 0
            while b:
                n += len(b)
                if max_bytes is not None and n > max_bytes:
                    raise InputError(f"file grew beyond the limit of {max_bytes} bytes while it was read", src)
                chk.feed(b)
                b = _read_fd(fd, src)
            chk.feed(b"", final=True)
        finally:
            os.close(fd)
    else:
        chk = _TextCheck(src, max_line)
        data = text.encode() if isinstance(text, str) else bytes(text)
        if max_bytes is not None and len(data) > max_bytes:
            raise InputError(f"{len(data)} bytes exceed the limit of {max_bytes} bytes"
                             + (f" ({limit_hint})" if limit_hint else ""), src)
        if len(data) < CHUNK_BYTES and (max_line is None or len(data) <= max_line):
            small = _small_text(data, src)
            if small is not None:
                return small, src
        for k in range(0, max(len(data), 1), CHUNK_BYTES):
            chk.feed(data[k:k + CHUNK_BYTES])
        chk.feed(b"", final=True)
    return chk.text(), src


# --- table parsing --------------------------------------------------------------------
def _locate_bad_value(lines: list[str], first_line_no: int, names: Sequence[str], sep: str | None,
                      source: str, allow_nan: Iterable[str] = ()):
    """Scan the data lines one by one and raise at the first malformed one."""
    n = len(names)
    for i, raw in enumerate(lines):
        line_no = first_line_no + i
        s = raw.strip()
        if not s:
            raise InputError("empty line inside the data", source, line=line_no)
        parts = s.split(sep) if sep else s.split()
        if len(parts) != n:
            fld = names[len(parts)] if len(parts) < n else None
            raise InputError(f"expected {n} fields ({', '.join(names)}), found {len(parts)}"
                             + (" (truncated line?)" if len(parts) < n else ""), source, line=line_no, field=fld)
        for j, tok in enumerate(parts):
            try:
                v = float(tok)
            except ValueError:
                raise InputError(f"not a number: {excerpt(tok.strip())}", source, line=line_no,
                                 field=names[j]) from None
            if not np.isfinite(v) and not (np.isnan(v) and names[j] in allow_nan):
                raise InputError(f"non-finite value {excerpt(tok.strip())}", source, line=line_no, field=names[j])
    return None


#: inputs at least this large are parsed by :func:`_fast_table` first (smaller ones take the
#: line-by-line path directly: same result, no gain)
FAST_TABLE_BYTES = 1 << 20


#: ASCII characters other than LF and CR that ``str.splitlines`` breaks lines at
_OTHER_BREAKS = (b"\x0b", b"\x0c", b"\x1c", b"\x1d", b"\x1e")
#: bytes read at a time by :func:`_scan_clean`
SCAN_CHUNK_BYTES = 16 * CHUNK_BYTES


def _lines_ok(b: bytes, start: int, max_line: int) -> bool:
    """No line of ``b[start:]`` (but a last unterminated one) is longer than ``max_line``
    bytes, checked on aligned windows of ``max_line // 2`` bytes: a longer line covers one
    of them entirely, so a window without a line feed gives False (conservative)."""
    w = max(max_line // 2, 1)
    end = b.rfind(b"\n")
    return all(b.find(b"\n", k, k + w) >= 0 for k in range(start, end - w + 1, w))


@dataclass
class _Scan:
    head: bytes            # the first chunk
    tail: bytes            # at least the last 4 KiB (or the whole file)
    n_lf: int              # line feeds in the file
    size: int
    marks: list            # per chunk: (offset, line feeds before it, offset of its first line feed or -1)


def _scan_clean(fd: int, src: str, max_bytes: int | None, max_line: int) -> "_Scan | None":
    """Read a regular file's descriptor once, in chunks, keeping only its head and tail:
    ``None`` as soon as a chunk holds a NUL byte, a line may be longer than ``max_line``
    (conservative: a line between ``max_line // 2`` and ``max_line`` may also give it), a
    line break other than LF / CR LF or a lone CR (the line-by-line path names or handles
    it, having read at most one chunk past a bad byte)."""
    head, prev, last = b"", b"", b""
    marks = []
    n, run, n_lf, cr_end = 0, 0, 0, False
    while True:
        b = _read_fd(fd, src, SCAN_CHUNK_BYTES)
        if not b:
            break
        n += len(b)
        if max_bytes is not None and n > max_bytes:
            raise InputError(f"file grew beyond the limit of {max_bytes} bytes while it was read", src)
        if b.find(b"\0") >= 0 or any(b.find(c) >= 0 for c in _OTHER_BREAKS):
            return None
        nl = b.find(b"\n")
        marks.append((n - len(b), n_lf, -1 if nl < 0 else n - len(b) + nl))
        if nl < 0:
            run += len(b)
            if run > max_line:
                return None
        else:
            if run + nl > max_line or not _lines_ok(b, nl, max_line):
                return None
            run = len(b) - b.rfind(b"\n") - 1
        if b.find(b"\r") >= 0 or cr_end:
            n_cr = b.count(b"\r")
            n_crlf = b.count(b"\r\n") + (cr_end and b[:1] == b"\n")
            if n_cr + cr_end != n_crlf + (b[-1:] == b"\r"):
                return None
        cr_end = b[-1:] == b"\r"
        n_lf += b.count(b"\n")
        if not head:
            head = b
        prev, last = last, b
    if cr_end:
        return None
    tail = last if len(last) >= 4096 or not prev else prev[-4096:] + last
    return _Scan(head=head, tail=tail, n_lf=n_lf, size=n, marks=marks)


#: files of at least this many bytes are parsed in :data:`PARSE_THREADS` parts at once
PARALLEL_TABLE_BYTES = 8 << 20
PARSE_THREADS = min(2, os.cpu_count() or 1)


def _parts(sc: _Scan, pos: int, k: int, n_lines: int) -> list:
    """``(offset, length, first row, rows)`` of the parts a table is parsed in: one, or
    :data:`PARSE_THREADS` split at the first line feed of a chunk (the scan counted the lines
    before it), the last part running to the end of the file (its blank tail is never
    parsed: ``rows`` bounds it)."""
    cuts = [pos]
    rows = [0]
    if sc.size >= PARALLEL_TABLE_BYTES and PARSE_THREADS > 1 and len(sc.marks) >= PARSE_THREADS:
        for q in range(1, PARSE_THREADS):
            off, lf_before, first_nl = sc.marks[q * len(sc.marks) // PARSE_THREADS]
            r = lf_before + 1 - k                      # data lines before the cut
            if first_nl < 0 or first_nl + 1 <= cuts[-1] or not rows[-1] < r < n_lines:
                continue
            cuts.append(first_nl + 1)
            rows.append(r)
    cuts.append(sc.size)
    rows.append(n_lines)
    return [(cuts[i], cuts[i + 1] - cuts[i], rows[i], rows[i + 1] - rows[i]) for i in range(len(cuts) - 1)]


def _fast_table(path, names, sep, header, comment, min_rows, allow_nan, require_header):
    """:func:`read_table` of a large, clean file in one columnar parse (pandas C engine on
    the open file, no per-line Python): ``(values, first_line_no)``, or ``None`` whenever
    anything is unusual (a small file, a NUL byte, a long line, an unusual line break,
    non-ASCII or unexpected header text, a row count that is not the line count, a value
    that is not finite, a comment or blank line in the data) -- the caller then takes the
    line-by-line path, which gives the same values for a clean file and the one-line error
    otherwise."""
    src = str(path)
    fd, size = _open_fd(path, MAX_TEXT_BYTES, "file", "")
    try:
        if size < FAST_TABLE_BYTES:
            return None
        sc = _scan_clean(fd, src, MAX_TEXT_BYTES, MAX_LINE_BYTES)
        if sc is None or sc.size < FAST_TABLE_BYTES or sc.head.startswith(_BOM):
            return None
        raw = sc.head
        pos = k = 0

        def next_line(pos):
            e = raw.find(b"\n", pos)
            if e < 0:
                return None, pos
            try:
                return raw[pos:e].decode("ascii"), e + 1
            except UnicodeDecodeError:
                return None, pos

        line, nxt = next_line(pos)
        while comment and line is not None and line.lstrip().startswith(comment):
            k, pos = k + 1, nxt
            line, nxt = next_line(pos)
        if line is None:
            return None
        if header:
            hdr = [h.strip() for h in (line.split(sep) if sep else line.split())]
            if hdr != list(require_header if require_header is not None else names):
                return None
            k, pos = k + 1, nxt
        # the data: from byte ``pos`` to the last non-blank byte (trailing blank lines ignored)
        body_tail = sc.tail.rstrip()
        if not body_tail or sc.size - (len(sc.tail) - len(body_tail)) <= pos:
            return None
        n_lines = sc.n_lf - k - sc.tail.count(b"\n", len(body_tail)) + 1
        if n_lines < max(min_rows, 1):
            return None
        parts = _parts(sc, pos, k, n_lines)
        vals = np.empty((n_lines, len(names)))
        import pandas as pd           # here: a module-level import costs 75 MB of resident memory (issue #16)

        def parse(part):
            offset, length, row0, nrows = part
            data = os.pread(fd, length, offset)
            if len(data) != length:
                return False
            try:
                df = pd.read_csv(io.BytesIO(data), sep=sep if sep else r"\s+", header=None, dtype=np.float64,
                                 engine="c", na_filter=True, skip_blank_lines=False, nrows=nrows)
            except (ValueError, pd.errors.ParserError, UnicodeDecodeError):
                return False
            if df.shape != (nrows, len(names)):
                return False
            for j in range(df.shape[1]):
                vals[row0:row0 + nrows, j] = df.iloc[:, j].to_numpy(dtype=np.float64)
            return True

        if len(parts) == 1:
            ok = parse(parts[0])
        else:                  # the C parser releases the GIL: the parts are read at once
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(len(parts)) as ex:
                ok = all(list(ex.map(parse, parts)))
        if not ok:
            return None
    finally:
        os.close(fd)
    bad = ~np.isfinite(vals)
    for j, nm in enumerate(names):
        if nm in allow_nan:
            bad[:, j] &= ~np.isnan(vals[:, j])
    if bad.any():
        return None
    return vals, k + 1


def read_table(path, names: Sequence[str], *, sep: str | None = ",", header: bool = True,
               comment: str | None = None, text=None, min_rows: int = 1,
               allow_nan: Iterable[str] = (), require_header: Sequence[str] | None = None
               ) -> tuple[np.ndarray, int, str]:
    """Parse a numeric text table strictly.

    Parameters
    ----------
    names : field names used in error messages (and compared with the header).
    sep : "," for CSV, ``None`` for whitespace-separated.
    header : the first non-comment line is a header that must equal ``require_header``
        (default ``names``); a different header is an error naming the first differing
        field (this is where wrong units show up: units are in the column names).
    allow_nan : fields in which NaN is accepted.

    Returns
    -------
    values : (N, len(names)) float64
    first_line_no : 1-based file line of ``values[0]``
    source : the name used in messages
    """
    if text is None:
        src = str(path)
        fast = _fast_table(path, names, sep, header, comment, min_rows, set(allow_nan), require_header)
        if fast is not None:
            return fast[0], fast[1], src
        # anything unusual: the exact line-by-line path below (it names the line and field)
    text, src = read_text(path, text)
    all_lines = text.splitlines()
    # skip leading comment lines (and count them for the line numbers)
    k = 0
    while k < len(all_lines) and comment and all_lines[k].lstrip().startswith(comment):
        k += 1
    if header:
        if k >= len(all_lines) or not all_lines[k].strip():
            raise InputError("empty file (no header line)", src, line=k + 1)
        hdr = [h.strip() for h in (all_lines[k].split(sep) if sep else all_lines[k].split())]
        want = list(require_header if require_header is not None else names)
        if hdr != want and not set(hdr) & set(want):
            # not this table's header at all (another file?): name it, do not echo its text
            raise InputError(f"not the expected header: none of the columns {', '.join(want[:4])}"
                             f"{', ...' if len(want) > 4 else ''} is in this line ({len(hdr)} fields; wrong file?)",
                             src, line=k + 1, field=want[0])
        if hdr != want:
            for j in range(max(len(hdr), len(want))):
                a = hdr[j] if j < len(hdr) else "<missing>"
                b = want[j] if j < len(want) else "<none>"
                if a != b:
                    raise InputError(f"unexpected header column {j + 1}: {excerpt(a)}, expected {b!r} "
                                     "(wrong file, column order or units?)", src, line=k + 1,
                                     field=b if b != "<none>" else a[:EXCERPT_CHARS])
        k += 1
    first = k + 1
    data_lines = all_lines[k:]
    # a single trailing empty line is normal; trailing blank lines at the very end are ignored
    while data_lines and not data_lines[-1].strip():
        data_lines.pop()
    if comment:
        if any(ln.lstrip().startswith(comment) for ln in data_lines):
            # comments inside the data: keep line numbers by blanking is not possible for the
            # fast parser, so reject them explicitly
            j = next(i for i, ln in enumerate(data_lines) if ln.lstrip().startswith(comment))
            raise InputError("comment line inside the data", src, line=first + j)
    if len(data_lines) < min_rows:
        raise InputError(f"empty file: {len(data_lines)} data rows, need at least {min_rows}", src,
                         line=first if data_lines else max(first - 1, 1))
    import pandas as pd               # here: a module-level import costs 75 MB of resident memory (issue #16)

    allow_nan = set(allow_nan)
    body = "\n".join(data_lines)
    vals = None
    try:
        df = pd.read_csv(io.StringIO(body), sep=sep if sep else r"\s+", header=None, dtype=np.float64,
                         engine="c", na_filter=True, skip_blank_lines=False)
        if df.shape[1] == len(names):
            vals = df.to_numpy(dtype=np.float64)
            if vals.shape[0] != len(data_lines):
                vals = None
    except (ValueError, pd.errors.ParserError):
        vals = None
    if vals is not None:
        bad = ~np.isfinite(vals)
        for j, nm in enumerate(names):
            if nm in allow_nan:
                bad[:, j] &= ~np.isnan(vals[:, j])
        if bad.any():
            r = int(np.argwhere(bad.any(axis=1))[0][0])
            # re-scan that line to tell NaN text from a missing field
            _locate_bad_value(data_lines[r:r + 1], first + r, names, sep, src, allow_nan=allow_nan)
            vals = None
    if vals is None:
        _locate_bad_value(data_lines, first, names, sep, src, allow_nan=allow_nan)
        # only NaN in allowed fields remains: parse slowly
        rows = [[float(x) for x in (ln.split(sep) if sep else ln.split())] for ln in data_lines]
        vals = np.array(rows, dtype=np.float64)
        for j, nm in enumerate(names):
            if nm not in allow_nan and (~np.isfinite(vals[:, j])).any():
                r = int(np.argmax(~np.isfinite(vals[:, j])))
                raise InputError("non-finite value", src, line=first + r, field=nm)
    return vals, first, src


def check_range(values: np.ndarray, lo: float, hi: float, name: str, source: str, first_line: int,
                hint: str = "") -> None:
    """Raise at the first row with a value outside [lo, hi]."""
    v = np.asarray(values)
    bad = (v < lo) | (v > hi)
    if bad.any():
        r = int(np.argmax(bad.reshape(len(v), -1).any(axis=1)))
        raise InputError(f"value {v[r].tolist()!r} outside the plausible range [{lo}, {hi}]" + (f" ({hint})" if hint else ""),
                         source, line=first_line + r, field=name)


def check_imu_columns(v: np.ndarray, accel_cols, gyro_cols, names, source: str, first_line: int,
                      accel_field: str) -> None:
    """Plausibility of IMU columns read in SI units: accelerations within +-160 m/s^2 and
    rates within +-35 rad/s (row-wise, naming the line), and a median |f| of 7-13 m/s^2
    (an accelerometer at rest or driving measures about 1 g: anything else is in g or
    missing gravity)."""
    for j in accel_cols:
        check_range(v[:, j], -160.0, 160.0, names[j], source, first_line, "m/s^2")
    for j in gyro_cols:
        check_range(v[:, j], -35.0, 35.0, names[j], source, first_line, "rad/s; degrees?")
    a = list(accel_cols)[:3]
    amag = float(np.median(np.linalg.norm(v[:, a], axis=1)))
    if not 7.0 < amag < 13.0:
        raise InputError(f"median |f| = {amag:.3g}: expected m/s^2 with gravity (about 9.8); in g?", source,
                         field=accel_field)


def check_increasing(t: np.ndarray, source: str, first_line: int, name: str = "time",
                     line_of=None) -> None:
    """Raise at the first time stamp that does not increase."""
    d = np.diff(t)
    bad = ~(d > 0)
    if bad.any():
        i = int(np.argmax(bad)) + 1
        line = line_of(i) if line_of else first_line + i
        what = "duplicate time stamp" if d[i - 1] == 0 else "time stamp goes backwards"
        raise InputError(f"{what}: {t[i - 1]!r} then {t[i]!r} (step {d[i - 1]:+.6g} s)", source, line=line,
                         field=name)


def report_gaps(t: np.ndarray, report: ReadReport, *, factor: float = 1.5, min_gap: float = 0.0,
                line_of=None, first_line: int = 1, max_listed: int = 20, what: str = "line") -> np.ndarray:
    """Count and describe steps longer than ``max(factor * median, min_gap)``; returns their indices.
    ``what`` names the record unit in the messages ("line", "message", "row")."""
    if len(t) < 3:
        return np.zeros(0, dtype=int)
    d = np.diff(t)
    med = float(np.median(d))
    thr = max(factor * med, min_gap)
    idx = np.nonzero(d > thr)[0]
    for n, i in enumerate(idx):
        line = line_of(i + 1) if line_of else first_line + i + 1
        if n < max_listed:
            report.add("gap", f"{what} {line}: {d[i] * 1e3:.1f} ms step after t = {t[i]:.6f} "
                              f"(median {med * 1e3:.2f} ms, missing samples: about {max(round(d[i] / med) - 1, 0)}); "
                              "kept, the data are not interpolated")
        else:
            report.counts["gap"] += 1
    if len(idx) > max_listed:
        report.issues.append(f"gap: ... and {len(idx) - max_listed} more gaps")
    return idx


def enforce_increasing(t, vals: dict, line_no, policy: str, src: str, label: str, report: ReadReport,
                       what_line: str = "line"):
    """Make ``t`` strictly increasing, or raise.

    ``policy="raise"``: the first non-increasing step raises :class:`InputError` at the line
    (``line_no[i]``) of the later record. ``policy="drop"``: a record equal in every value
    to its predecessor is dropped (``duplicate_dropped``); a single record out of sequence
    -- the one whose removal leaves both neighbours in order, the more regular spacing
    deciding when both qualify -- is dropped (``out_of_sequence_dropped``); anything else
    (a block going back) still raises. Every drop is counted and listed. ``vals`` (dict of
    per-record arrays) and ``line_no`` are filtered alike; returns ``(t, vals, line_no)``.
    """
    n_listed = 0

    def drop(i, kind, why):
        nonlocal t, vals, line_no, n_listed
        if n_listed < 20:
            report.issues.append(f"{kind}: {what_line} {int(line_no[i])} ({why}); dropped")
        report.counts[kind] += 1
        n_listed += 1
        m = np.ones(len(t), bool)
        m[i] = False
        t = t[m]
        vals = {f: x[m] for f, x in vals.items()}
        line_no = line_no[m]

    for _ in range(len(t) + 1):
        d = np.diff(t)
        badi = np.nonzero(~(d > 0))[0]
        if len(badi) == 0:
            break
        i = int(badi[0])           # t[i+1] <= t[i]
        what = "duplicate time stamp" if d[i] == 0 else "time goes backwards"
        if policy == "raise":
            raise InputError(f"{what}: {t[i]:.9g} ({what_line} {int(line_no[i])}) then {t[i + 1]:.9g} "
                             f"(step {d[i]:+.6g} s)", src, line=int(line_no[i + 1]), field=label)
        if d[i] == 0 and all(np.array_equal(x[i], x[i + 1]) for x in vals.values()):
            drop(i + 1, "duplicate_dropped", f"same values as {what_line} {int(line_no[i])}")
            continue
        n = len(t)
        cands = []
        if i == 0 or t[i - 1] < t[i + 1]:
            cands.append(i)
        if i + 2 >= n or t[i] < t[i + 2]:
            cands.append(i + 1)
        if not cands:
            raise InputError(f"{what} over more than one row (step {d[i]:+.6g} s at {what_line} "
                             f"{int(line_no[i + 1])}): not a single out-of-sequence row, cannot be repaired", src,
                             line=int(line_no[i + 1]), field=label)
        pos = d[d > 0]
        med = float(np.median(pos)) if len(pos) else 0.0

        def irregularity(k):
            tt = np.delete(t, k)
            lo, hi = max(k - 2, 0), min(k + 2, len(tt))
            seg = np.diff(tt[lo:hi])
            return float(np.max(np.abs(seg - med))) if len(seg) else 0.0

        k = min(cands, key=irregularity)
        drop(k, "out_of_sequence_dropped", f"t = {t[k]:.9g} out of sequence between its neighbours")
    if len(t) < 1:
        raise InputError("no rows left", src)
    return t, vals, line_no


# --- atomic writing -------------------------------------------------------------------
@contextmanager
def atomic_path(path):
    """Yield a temporary path in the target's folder; on success it replaces ``path``
    (``os.replace``, atomic on POSIX), on any error it is removed and ``path`` is untouched."""
    path = Path(path)
    if not path.parent.exists():
        raise InputError("output folder does not exist", str(path.parent))
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


@contextmanager
def atomic_open(path, mode: str = "w", encoding: str | None = "utf-8", newline: str | None = "\n"):
    """Open a temporary file for writing that atomically becomes ``path`` when the block ends."""
    binary = "b" in mode
    with atomic_path(path) as tmp:
        with open(tmp, mode, encoding=None if binary else encoding, newline=None if binary else newline) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
