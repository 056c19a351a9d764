"""The hostile-input harness itself: it must see a refusal, a traceback and a memory hog."""

from _harness import assert_refused, run_cli, run_python

import pytest


def test_harness_accepts_a_one_line_refusal(tmp_path):
    o = run_cli(["run", str(tmp_path / "missing.toml")], tmp_path)
    line = assert_refused(o)
    assert "missing.toml" in line


def test_harness_catches_a_traceback_and_memory(tmp_path):
    o = run_python("import sys; x = bytearray(700 << 20); x[::4096] = b'1' * len(x[::4096]); "
                   "sys.stderr.write('one line\\n'); sys.exit(2)", tmp_path)
    with pytest.raises(AssertionError, match="peak RSS"):
        assert_refused(o)
    o = run_python("raise ValueError('boom')", tmp_path)
    with pytest.raises(AssertionError):
        assert_refused(o)
