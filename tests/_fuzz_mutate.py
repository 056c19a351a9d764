"""Line/field mutations shared by the fuzz tests of the text readers (tests/test_fuzz_*.py)."""

from __future__ import annotations

from hypothesis import strategies as st

TOKENS = ["", "nan", "NaN", "inf", "-inf", "1e309", "-0", "abc", "1e12", "-1e12", "0x1F", "1,2", "#", "\x00",
          "é", "٣", "1_0", "12.34.5", "+", ".", "0", "-1", "604801", "360.5", "95", "1e-300"]


LINE_OPS = ("truncate", "delete", "duplicate", "swap", "blank", "junk", "char")


def line_op(draw, lines, i, op):
    """Apply one whole-line mutation ``op`` (one of :data:`LINE_OPS`) to line ``i``; returns the lines."""
    s = lines[i]
    if op == "truncate":
        lines[i] = s[:draw(st.integers(0, len(s)))]
    elif op == "delete":
        del lines[i]
        if not lines:
            lines = [""]
    elif op == "duplicate":
        lines.insert(i, s)
    elif op == "swap":
        j = draw(st.integers(0, len(lines) - 1))
        lines[i], lines[j] = lines[j], lines[i]
    elif op == "blank":
        lines.insert(i, draw(st.sampled_from(["", " ", "\t"])))
    elif op == "junk":
        lines.insert(i, draw(st.text(max_size=30)))
    elif op == "char":
        k = draw(st.integers(0, max(len(s) - 1, 0)))
        lines[i] = s[:k] + draw(st.characters()) + s[k + 1:]
    else:
        raise ValueError(f"unknown line mutation {op!r}")
    return lines


@st.composite
def mutated_lines(draw, lines, sep=" "):
    lines = list(lines)
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        s = lines[i]
        op = draw(st.sampled_from(["field", "field", "drop_field", "dup_field", "truncate", "delete", "duplicate",
                                   "swap", "blank", "junk", "char", "extra_field"]))
        parts = s.split(sep)
        if op == "field":
            parts[draw(st.integers(0, len(parts) - 1))] = draw(st.sampled_from(TOKENS) | st.text(max_size=6))
            lines[i] = sep.join(parts)
        elif op == "drop_field":
            del parts[draw(st.integers(0, len(parts) - 1))]
            lines[i] = sep.join(parts)
        elif op == "dup_field":
            k = draw(st.integers(0, len(parts) - 1))
            lines[i] = sep.join(parts[:k + 1] + parts[k:])
        elif op == "extra_field":
            lines[i] = s + sep + draw(st.sampled_from(TOKENS))
        else:
            lines = line_op(draw, lines, i, op)
    eol = draw(st.sampled_from(["\n", "\r\n"]))
    return eol.join(lines) + draw(st.sampled_from([eol, ""]))
