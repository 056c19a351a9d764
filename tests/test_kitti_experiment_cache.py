"""kitti_experiment.read_drive memoizes the drive per process and re-reads an edited one."""

from __future__ import annotations

import os

from terranav.experiments import kitti as ke


def test_read_drive_memoizes_and_notices_edits(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(ke, "read_oxts", lambda p: calls.append(p) or object())
    monkeypatch.setattr(ke, "_OXTS_CACHE", {})
    z = tmp_path / "drive.zip"
    z.write_bytes(b"x" * 10)
    a = ke.read_drive(z)
    assert ke.read_drive(z) is a and len(calls) == 1
    st = z.stat()
    os.utime(z, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))      # edited: read again
    b = ke.read_drive(z)
    assert b is not a and len(calls) == 2
    # at most two drives are kept
    others = []
    for i in range(3):
        p = tmp_path / f"d{i}.zip"
        p.write_bytes(b"y")
        others.append(ke.read_drive(p))
    assert len(ke._OXTS_CACHE) == 2
    ke.read_drive(z)
    assert len(calls) == 6          # z was evicted by the three newer drives
