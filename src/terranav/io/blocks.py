"""Block-wise reading of long text logs (issue #16: bounded memory): a file is read a block
of ``rows`` lines at a time and every block goes through the format's own reader, so the
validation and the error messages (file, line, field) are those of a whole-file read.

:class:`BlockReader` yields ``(data, first_line)`` per block; its ``report`` collects the
counts of the whole stream when the iteration ends. What differs from a whole-file read:

* time stamps must also increase across block boundaries (checked here, naming the line);
* gaps are reported against the median step of their own block (not of the whole file);
* the increment plausibility check of a block's first IMU row uses the row's own interval
  (the whole-file reader uses the next interval for row 0 of the file only).

The terranav run uses it for ``[run] chunk_s`` (:mod:`terranav.chunked_run`).
"""

from __future__ import annotations

from typing import Callable, Iterator

import numpy as np

from ..core.exceptions import InputError
from ._common import (_BOM, CHUNK_BYTES, MAX_LINE_BYTES, MAX_TEXT_BYTES, ReadReport, _TextCheck, open_regular,
                      report_gaps)

__all__ = ["iter_line_blocks", "iter_byte_blocks", "BlockReader", "kfgins_imu_blocks", "kfgins_nav_blocks", "kfgins_gnss_blocks",
           "read_kfgins_gnss", "peek_last_time", "CsvBlockWriter"]


def iter_line_blocks(path, rows: int, *, max_bytes: int | None = MAX_TEXT_BYTES
                     ) -> Iterator[tuple[list[str], int, bool]]:
    """Yield ``(lines, first_line, last)`` for blocks of ``rows`` lines of a text file.

    The file is opened with :func:`terranav.io._common.open_regular` and checked as
    :func:`terranav.io._common.read_text` checks it (NUL bytes, line length, UTF-8, BOM),
    a chunk of bytes at a time. Every block but the last has exactly ``rows`` lines and the
    last at least two (when the file has two), so a reader's minimum row count holds.
    Trailing blank lines of the file are dropped; a blank line anywhere else is an error
    naming its line (as the whole-file reader says).
    """
    if rows < 2:
        raise ValueError("rows must be >= 2")
    f, _ = open_regular(path, max_bytes=max_bytes)
    src = str(path)
    chk = _TextCheck(src, MAX_LINE_BYTES)
    pending = ""
    lines: list[str] = []
    first = 1
    try:
        while True:
            b = f.read(CHUNK_BYTES)
            chk.feed(b, final=not b)
            s = pending + "".join(chk.parts)
            chk.parts.clear()
            parts = s.split("\n")
            pending = parts.pop()
            lines.extend(parts)
            while len(lines) >= rows + 2:
                blk = lines[:rows]
                if not blk[-1].strip():
                    raise InputError("empty line inside the data", src, line=first + rows - 1)
                yield blk, first, False
                first += rows
                del lines[:rows]
            if not b:
                break
    finally:
        f.close()
    if pending:
        lines.append(pending)
    while lines and not lines[-1].strip():
        lines.pop()
    yield lines, first, True


def iter_byte_blocks(path, rows: int, *, max_bytes: int | None = MAX_TEXT_BYTES
                     ) -> Iterator[tuple[bytes, int, bool]]:
    """:func:`iter_line_blocks` without the strings: yield ``(data, first_line, last)``, the
    bytes of the same blocks (every block but the last exactly ``rows`` lines, each with its
    line feed; the last the rest of the file, trailing blank lines included).

    The file is checked a chunk at a time as :func:`iter_line_blocks` checks it (NUL bytes,
    line length, UTF-8; a leading byte-order mark is dropped), so a block's bytes decode as
    UTF-8 and the errors are raised at the same point of the iteration.
    """
    if rows < 2:
        raise ValueError("rows must be >= 2")
    f, _ = open_regular(path, max_bytes=max_bytes)
    chk = _TextCheck(str(path), MAX_LINE_BYTES)
    buf = b""
    pos = 0                               # start of the next block in buf
    lf = np.zeros(0, np.int64)            # offsets of the line feeds in buf from pos on
    li = 0                                # the next of them
    first = 1
    head = True
    try:
        while True:
            b = f.read(CHUNK_BYTES)
            chk.feed(b, final=not b)
            chk.parts.clear()
            if head and b:
                if b.startswith(_BOM):
                    b = b[len(_BOM):]
                head = False
            if b:
                if pos:
                    buf = buf[pos:]
                    lf = lf[li:] - pos
                    pos = li = 0
                new = np.flatnonzero(np.frombuffer(b, np.uint8) == 10) + len(buf)
                lf = np.concatenate([lf, new]) if len(lf) else new
                buf += b
            while len(lf) - li >= rows + 2:
                end = int(lf[li + rows - 1]) + 1
                yield buf[pos:end], first, False
                first += rows
                li += rows
                pos = end
            if not b:
                break
    finally:
        f.close()
    yield buf[pos:], first, True


class BlockReader:
    """Iterate over a text log a block at a time through a whole-file reader.

    Parameters
    ----------
    path : str or Path
    reader : callable
        ``reader(path, text=block_text) -> (data, ReadReport)``, e.g.
        :func:`terranav.io.kfgins.read_imu`; its errors are re-raised with the line
        numbers of the file.
    rows : int
        Lines per block.
    time_of : callable
        ``time_of(data) -> (M,) time stamps`` of a block (checked to increase across blocks).

    Attributes
    ----------
    report : ReadReport
        Rows read and returned, gaps, and the reader's notes (complete after the iteration).
    """

    def __init__(self, path, reader: Callable, rows: int, time_of: Callable, fields: int | None = None,
                 from_table: Callable | None = None):
        self.path = path
        self.src = str(path)
        self.reader = reader
        self.rows = int(rows)
        self.time_of = time_of
        self.fields = fields
        self.from_table = from_table
        self.report = ReadReport(self.src)

    def _read(self, lines: list[str], first: int):
        """The block through ``from_table`` when every line is ``fields`` plain finite
        numbers (numpy parses them), else through the whole reader (its error message)."""
        if self.from_table is not None and len(lines) >= 2:
            v = _parse_plain(lines, self.fields)
            if v is not None:
                return self.from_table(v, first, self.src)      # its errors name the file's lines
        try:
            return self.reader(self.src, text="\n".join(lines))
        except InputError as e:
            if e.line is None or (e.source is not None and e.source != self.src):
                raise
            raise InputError(e.message, e.source, e.line + first - 1, e.field) from None

    def _parse_bytes(self, data: bytes, first: int, last: bool):
        """A block of :func:`iter_byte_blocks` in one compiled pass
        (:func:`terranav.io._numparse.parse_block`) when every line is ``fields`` plain
        numbers, then ``from_table``; else its lines through :meth:`_read` (the same values
        for plain lines, the reader's error message otherwise)."""
        if self.from_table is not None:
            from ._numparse import parse_block

            body = data.rstrip() if last else data
            n = (body.count(b"\n") + (1 if body else 0)) if last else self.rows
            if n >= 2:
                v, _ = parse_block(np.frombuffer(body, np.uint8), 0, len(body), n, self.fields, MAX_LINE_BYTES)
                if v is not None:
                    return self.from_table(v, first, self.src)
        lines = data.decode("utf-8").split("\n")
        if last:
            while lines and not lines[-1].strip():
                lines.pop()
        else:
            lines.pop()                                    # after the block's last line feed
            if not lines[-1].strip():
                raise InputError("empty line inside the data", self.src, line=first + self.rows - 1)
        return self._read(lines, first)

    def __iter__(self):
        t_last = None
        for block, first, last in iter_byte_blocks(self.path, self.rows):
            data, rep = self._parse_bytes(block, first, last)
            t = np.asarray(self.time_of(data), float)
            if t_last is not None:
                if not t[0] > t_last:
                    what = "duplicate time stamp" if t[0] == t_last else "time stamp goes backwards"
                    raise InputError(f"{what}: {t_last!r} then {t[0]!r} (step {t[0] - t_last:+.6g} s)", self.src,
                                     line=first, field="time")
                report_gaps(np.r_[t_last, t], self.report, first_line=first - 1)
            else:
                report_gaps(t, self.report, first_line=first)
                for s in getattr(rep, "notes", []):
                    self.report.note(s)
            self.report.n_read += len(t)
            self.report.n_returned += len(t)
            t_last = float(t[-1])
            yield data, first


def _parse_plain(lines: list[str], fields: int):
    """``(len(lines), fields)`` float64 values when every line holds exactly ``fields``
    finite numbers in the plain notation both parsers read alike; else None."""
    parts = [ln.split() for ln in lines]
    if any(len(p) != fields for p in parts):
        return None
    try:
        v = np.array(parts, dtype=np.float64)
    except ValueError:
        return None
    if not np.isfinite(v).all():
        return None
    if any("_" in ln for ln in lines):       # Python's float reads 1_000; the table reader refuses it
        return None
    return v


def kfgins_imu_blocks(path, rows: int) -> BlockReader:
    """KF-GINS IMU increments (:func:`terranav.io.kfgins.read_imu`) a block at a time."""
    from . import kfgins

    return BlockReader(path, kfgins.read_imu, rows, lambda d: d.t, len(kfgins.IMU_FIELDS), kfgins.imu_from_table)


def kfgins_gnss_blocks(path, rows: int) -> BlockReader:
    """KF-GINS GNSS positions (:func:`terranav.io.kfgins.read_gnss`) a block at a time."""
    from . import kfgins

    return BlockReader(path, kfgins.read_gnss, rows, lambda d: d.t, len(kfgins.GNSS_FIELDS), kfgins.gnss_from_table)


def read_kfgins_gnss(path, rows: int = 100_000):
    """The whole KF-GINS GNSS file through :func:`kfgins_gnss_blocks` (numpy parsing: no
    pandas import for a run that needs none). Returns ``(GnssData, ReadReport)``."""
    from ..core.types import GnssData

    reader = kfgins_gnss_blocks(path, rows)
    parts = [d for d, _ in reader]
    g = parts[0]
    if len(parts) > 1:
        cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
        g = GnssData(cat("t"), cat("lla"), cat("std_ned"), source=g.source, time_base=g.time_base)
    return g, reader.report


def kfgins_nav_blocks(path, rows: int) -> BlockReader:
    """KF-GINS navigation file (:func:`terranav.io.kfgins.read_nav`) a block at a time."""
    from . import kfgins

    return BlockReader(path, kfgins.read_nav, rows, lambda d: d.t, len(kfgins.NAV_FIELDS), kfgins.nav_from_table)


def peek_last_time(path, max_tail: int = 1 << 16) -> float | None:
    """The first field of the last non-blank line of a text table (its time stamp), read
    from the file's tail; ``None`` when it cannot be read as a number (the block reader
    then reports the real problem at its line). Used to know a log's end before reading it."""
    f, size = open_regular(path)
    try:
        f.seek(max(0, size - max_tail))
        tail = f.read()
    finally:
        f.close()
    for raw in reversed(tail.split(b"\n")):
        s = raw.strip()
        if s:
            try:
                return float(s.split()[0].split(b",")[0])
            except (ValueError, IndexError):
                return None
    return None


class CsvBlockWriter:
    """``solution.csv`` a block of rows at a time: the text of
    :func:`terranav.io.writers.write_csv` for the whole trajectory (same header, formats).
    The file is written in place: the run writes it into its staging folder, which is
    published whole (:mod:`terranav.io.publish`)."""

    def __init__(self, path, precision: int = 10):
        self.path = path
        self.precision = precision
        self.f = open(path, "wb")
        self.names = None
        self.rows = 0

    def write(self, traj) -> None:
        from . import writers
        from ._numfmt import write_rows

        writers._check_core_finite(traj)
        cols = writers.solution_columns(traj)
        names = [nm for nm, _ in cols]
        if self.names is None:
            self.names = names
            self.f.write((",".join(names) + "\n").encode("utf-8"))
        elif names != self.names:
            raise InputError(f"the columns changed between blocks: {names} after {self.names}", str(self.path))
        fmt = {"time_s": "%.9f", "lat_deg": "%.11f", "lon_deg": "%.11f", "height_m": "%.4f"}
        write_rows(self.f, [c[1] for c in cols], [fmt.get(nm, f"%.{self.precision}g") for nm in names], ",",
                   compiled=True)
        self.rows += len(traj.t)

    def close(self) -> None:
        if not self.f.closed:
            self.f.close()
