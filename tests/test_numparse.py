"""The compiled block parser (issue #16: readers at disk speed) gives Python's ``float`` of
every value, bit for bit, or refuses the block; the byte blocks are the line blocks; the
block reader's errors are those of the whole-file reader."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core.exceptions import InputError
from terranav.io import kfgins
from terranav.io._common import MAX_LINE_BYTES
from terranav.io._numparse import MAX_DEFERRED, parse_block
from terranav.io.blocks import iter_byte_blocks, iter_line_blocks, kfgins_imu_blocks, kfgins_nav_blocks


def _parse(text: str, rows: int, fields: int):
    b = text.encode()
    v, _ = parse_block(np.frombuffer(b, np.uint8), 0, len(b), rows, fields, MAX_LINE_BYTES)
    return v


def _tokens(rng, n):
    """Numbers in every plain notation: digits before/after the point, exponents of every
    size, signs, leading and trailing zeros, more digits than binary64 holds, subnormals."""
    out = []
    for _ in range(n):
        kind = rng.integers(0, 8)
        sign = rng.choice(["", "-", "+"])
        if kind == 0:
            s = f"{rng.standard_normal() * 10.0 ** rng.integers(-30, 30):.{rng.integers(1, 17)}e}"
        elif kind == 1:
            s = f"{rng.standard_normal() * 10.0 ** rng.integers(-8, 12):.{rng.integers(0, 13)}f}"
        elif kind == 2:
            s = "".join(rng.choice(list("0123456789"), rng.integers(1, 30))) + "." + \
                "".join(rng.choice(list("0123456789"), rng.integers(0, 30)))
        elif kind == 3:
            s = "." + "".join(rng.choice(list("0123456789"), rng.integers(1, 25)))
        elif kind == 4:
            s = f"{rng.integers(0, 10 ** 9)}E{rng.integers(-330, 299):+d}"
        elif kind == 5:
            s = "0" * int(rng.integers(0, 5)) + f"{rng.random():.17g}"
        elif kind == 6:
            s = repr(float(rng.standard_normal() * 10.0 ** rng.integers(-320, -300)))
        else:
            s = f"{rng.integers(-10 ** 15, 10 ** 15)}"
        s = s.lstrip("+-") if sign else s
        out.append(sign + s)
    return out


def test_values_are_pythons_float_bit_for_bit():
    rng = np.random.default_rng(7)
    rows, fields = 3000, 7
    toks = _tokens(rng, rows * fields)
    seps = [" ", "  ", "\t", " \t "]
    lines = []
    for r in range(rows):
        row = toks[r * fields:(r + 1) * fields]
        lead = rng.choice(["", " ", "\t"])
        tail = rng.choice(["", " ", "\r"])
        lines.append(lead + "".join(t + (rng.choice(seps) if j < fields - 1 else "") for j, t in enumerate(row))
                     + tail)
    want = np.array([float(t) for t in toks]).reshape(rows, fields)
    per = 500                     # blocks of 3,500 values: fewer than MAX_DEFERRED left to Python
    for a in range(0, rows, per):
        v = _parse("\n".join(lines[a:a + per]) + "\n", per, fields)
        assert v is not None
        assert np.array_equal(v.view(np.int64), want[a:a + per].view(np.int64))   # -0.0 and every bit
    # more values outside the compiled path than it keeps: refused (the line path reads them)
    assert _parse("\n".join(["1e-300 1e-300"] * (MAX_DEFERRED // 2 + 1)), MAX_DEFERRED // 2 + 1, 2) is None


@pytest.mark.parametrize("text", [
    "1 2 3\n4 5 6\n",                # another field count (3, not 2)
    "1 2\n\n3 4\n",                  # a blank line
    "1 2\n3 nan\n", "1 2\ninf 3\n", "1_000 2\n3 4\n", "0x10 2\n3 4\n", "1e 2\n3 4\n", "- 2\n3 4\n",
    "1.2.3 2\n3 4\n", ". 2\n3 4\n", "1,5 2\n3 4\n", "1 2\n3 4\x0c\n", "1 2\n3 \u00e94\n", "1 2\n3 1e400\n",
    "1 2\n3 4\r5\n",
])
def test_what_it_does_not_take_is_refused(text):
    assert _parse(text, 2, 2) is None


def test_a_line_longer_than_the_limit_is_refused():
    b = ("1 " + "0" * 100 + "2\n3 4\n").encode()
    v, _ = parse_block(np.frombuffer(b, np.uint8), 0, len(b), 2, 2, 50)
    assert v is None
    v, _ = parse_block(np.frombuffer(b, np.uint8), 0, len(b), 2, 2, 200)
    assert v is not None and v[0, 1] == 2.0


@pytest.mark.parametrize("body", ["a\nb\nc\nd\ne\nf\ng\n", "a\nb\nc\nd\ne\nf\ng", "a\r\nb\r\nc\r\nd\r\ne\r\n\r\n",
                                  "\ufeffa\nb\nc\nd\ne\nf\n\n\n  \n", "a\nb\n", "", "a\nb\nc\nd\ne\nf\ng\nh\n\n"])
def test_byte_blocks_are_the_line_blocks(tmp_path, body):
    p = tmp_path / "t.txt"
    p.write_bytes(body.encode())
    for rows in (2, 3, 4):
        lines = list(iter_line_blocks(p, rows))
        raw = list(iter_byte_blocks(p, rows))
        assert [(f, last) for _, f, last in raw] == [(f, last) for _, f, last in lines]
        for (b, _, last), (ls, _, _) in zip(raw, lines):
            got = b.decode().split("\n")
            if last:
                while got and not got[-1].strip():
                    got.pop()
            else:
                assert got.pop() == ""
            assert got == ls


def test_block_reader_values_and_errors_are_the_whole_readers(tmp_path):
    rng = np.random.default_rng(3)
    n = 2500
    t = 100.0 + 0.005 * np.arange(n)
    inc = rng.standard_normal((n, 6)) * np.r_[1e-6, 1e-6, 1e-6, 1e-3, 1e-3, 1e-3]
    inc[:, 5] -= 9.8 * 0.005                           # gravity in the velocity increments (FRD)
    inc[::97, 0] = 3e-12                               # values outside the compiled exact path
    lines = [f"{t[k]:.4f} " + " ".join(f"{x:.12e}" for x in inc[k]) for k in range(n)]
    p = tmp_path / "imu.txt"
    p.write_text("\n".join(lines) + "\n")
    whole, _ = kfgins.read_imu(p)
    parts = [d for d, _ in kfgins_imu_blocks(p, 700)]
    assert np.array_equal(np.vstack([d.gyro for d in parts]), whole.gyro)
    assert np.array_equal(np.vstack([d.accel for d in parts]), whole.accel)
    # a bad value in the third block, a blank line in the second: the first error read
    bad = list(lines)
    bad[1650] = bad[1650].replace(bad[1650].split()[4], "1.2.3", 1)
    p.write_text("\n".join(bad) + "\n")
    with pytest.raises(InputError) as whole_e:
        kfgins.read_imu(p)
    with pytest.raises(InputError) as blk_e:
        for _ in kfgins_imu_blocks(p, 700):
            pass
    assert (blk_e.value.line, blk_e.value.field) == (whole_e.value.line, whole_e.value.field) == (1651, "dvel_x")
    assert str(blk_e.value) == str(whole_e.value)
    bad[900] = ""
    p.write_text("\n".join(bad) + "\n")
    with pytest.raises(InputError) as blk_e:
        for _ in kfgins_imu_blocks(p, 700):
            pass
    assert blk_e.value.line == 901 and "empty line" in blk_e.value.message


def test_nav_blocks_with_windows_line_ends_and_a_bom(tmp_path):
    rows = [f"2200 {456250 + k * 0.01:.4f} 30.44478580540 114.47186611620 21.0950 0.5 -0.25 0.0 0.8 -1.5 "
            f"{359.5 - k * 1e-3:.8f}" for k in range(1000)]
    p = tmp_path / "truth.nav"
    p.write_bytes(b"\xef\xbb\xbf" + "\r\n".join(rows).encode() + b"\r\n\r\n")
    whole, _ = kfgins.read_nav(p)
    parts = [d for d, _ in kfgins_nav_blocks(p, 300)]
    assert np.array_equal(np.concatenate([d.t for d in parts]), whole.t)
    assert np.array_equal(np.vstack([d.rpy for d in parts]), whole.rpy)
