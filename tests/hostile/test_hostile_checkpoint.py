"""Hostile checkpoints (issue 13, "Checkpoints"): wrong shapes and dtypes, absurd counters,
truncated / empty / bit-flipped files, old versions, other layouts, pickles, compressed
and lying ``.npy`` headers. Each is refused with one line (InputError) before anything
reaches the compiled kernel; the cases run in subprocesses so that a crash (heap
corruption, exit 134) fails the test instead of killing pytest. A hypothesis fuzzer over
member mutations runs in a subprocess too.

A valid checkpoint is written at test time (a short simulated drive, history and
smoother records kept, GNSS 0.25 s late and one odometer sample ahead of the IMU so that
in-window and pending events exist);
every hostile file is derived from it in ``tmp_path``.
"""

from __future__ import annotations

import io
import json
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from _harness import REPO, assert_refused, run_python

from terranav.engine.checkpoint import content_digest

#: the configuration of the saved stream (the same text builds it in the children)
CFG_CODE = ("import numpy as np\n"
            "from terranav.core.filter_config import FilterConfig\n"
            "from terranav.core.imu import filter_noise\n"
            "cfg = FilterConfig(noise=filter_noise('tactical'), smoother=True,\n"
            "                   init_att_std=np.radians([0.1, 0.1, 0.5]), init_pos_std=np.full(3, 1.0),\n"
            "                   init_vel_std=np.full(3, 0.1))\n")

#: a child that resumes the checkpoint like a user program would: one line, exit 2
RESUME_CODE = CFG_CODE + (
    "import sys\n"
    "from terranav.core.exceptions import TerranavError\n"
    "from terranav.engine.streaming import StreamNavigator\n"
    "try:\n"
    "    sn = StreamNavigator.resume(sys.argv[1], cfg)\n"
    "except TerranavError as e:\n"
    "    sys.stderr.write(f'terranav: error: {e}\\n'); sys.exit(2)\n"
    "print('resumed', sn.state.samples)\n")


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """A valid stream checkpoint after ~14 s of a simulated drive."""
    sys.path.insert(0, str(REPO / "tests"))
    from _sim_drives import tactical_streams

    from terranav.engine.streaming import GnssFix, ImuSample, OdometerSample, StreamNavigator

    ns: dict = {}
    exec(CFG_CODE, ns)
    imu, gnss, odo, _, nav0 = tactical_streams(8.0, seed=5)
    msgs = [(imu.t[k], 1, ImuSample(imu.t[k], imu.gyro[k], imu.accel[k])) for k in range(len(imu.t))]
    msgs += [(gnss.t[i] + 0.25, 0, GnssFix(gnss.t[i], gnss.lla[i], gnss.std_ned[i], gnss.vel_n[i], gnss.vel_std[i]))
             for i in range(len(gnss))]
    msgs += [(odo.t[i], 0, OdometerSample(odo.t[i], odo.speed[i], odo.std[i] if odo.std is not None else None))
             for i in range(len(odo))]
    msgs.sort(key=lambda m: (m[0], m[1]))
    sn = StreamNavigator(ns["cfg"], nav0, imu_kind="increment")
    for _, _, m in msgs[:1777]:
        sn.push(m)
    sn.push(OdometerSample(sn._t_last + 0.3, 5.0, 0.1))      # ahead of the IMU: pending
    path = tmp_path_factory.mktemp("ckpt") / "good.npz"
    sn.save(path)
    return path


def members(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def write(path: Path, m: dict, rehash: bool = True, compressed: bool = False) -> Path:
    """Write members ``m`` as a checkpoint archive, with a recomputed integrity hash
    (a deliberately crafted file) unless ``rehash`` is False."""
    m = dict(m)
    if rehash:
        m.pop("integrity", None)
        m["integrity"] = np.array(content_digest(m))
    (np.savez_compressed if compressed else np.savez)(path, **m)
    return path


def with_meta(m: dict, **changes) -> dict:
    meta = json.loads(str(m["meta"]))
    meta.update(changes)
    return {**m, "meta": np.array(json.dumps(meta))}


def lying_header(path: Path, m: dict, name: str, shape: tuple) -> Path:
    """The archive with member ``name`` replaced by a .npy header claiming ``shape`` over 8 bytes."""
    hdr = io.BytesIO()
    np.lib.format.write_array_header_1_0(hdr, {"descr": "<f8", "fortran_order": False, "shape": shape})
    with zipfile.ZipFile(path, "w") as zf:
        for k, a in m.items():
            if k == name:
                zf.writestr(name + ".npy", hdr.getvalue() + b"\0" * 8)
            else:
                buf = io.BytesIO()
                np.lib.format.write_array(buf, a, allow_pickle=False)
                zf.writestr(k + ".npy", buf.getvalue())
    return path


def test_kernel_crash_and_huge_allocation_cases_refused(good, tmp_path):
    """The issue's headline cases through a resuming program: a wrong ``sm`` shape (was
    heap corruption, exit 134) and ``si[SI_K] = 2**40`` (was an 8 TiB allocation), both
    with a recomputed integrity hash (a crafted file, not a corrupted one)."""
    from terranav.engine.filter_kernel import SI_K

    m = members(good)
    n = m["sm"].shape[1]
    si = m["si"].copy()
    si[SI_K] = 2**40
    cases = {
        "sm_shape": (write(tmp_path / "sm.npz", {**m, "sm": np.zeros((4, n - 3, n - 3))}), "shape"),
        "si_2e40": (write(tmp_path / "si.npz", {**m, "si": si}), "1099511627775"),
    }
    for name, (path, word) in cases.items():
        o = _resume(path, tmp_path)
        line = assert_refused(o, contains=word)
        assert path.name in line, (name, line)


def _with_argv(code: str, *args) -> str:
    """``code`` run as ``python -c code args...``."""
    return f"import sys\nsys.argv[1:] = {[str(a) for a in args]!r}\n" + code


def _resume(path: Path, cwd: Path):
    return run_python(_with_argv(RESUME_CODE, path), cwd)


# every other case of the issue (and a few more), as (file, expected words in the message)
def _cases(good: Path, d: Path) -> dict:
    from terranav.engine.filter_kernel import SI_N_GAP, SI_SIZE

    m = members(good)
    n = m["sm"].shape[1]
    si_neg = m["si"].copy()
    si_neg[SI_N_GAP] = -5
    snap_g = m["snap_g"].copy()
    snap_g[0] = -50_000
    pk = m["pending_kind"].copy()
    assert len(pk), "the saved stream must hold pending events"
    pk[0] = 99
    nested = "[" * 200_000 + "]" * 200_000
    raw = good.read_bytes()
    v1 = {k: a for k, a in m.items() if k not in ("integrity", "layout")}
    v1["version"] = np.array(1)
    c = {
        "sv_truncated": ({**m, "sv": m["sv"][:-7]}, "shape"),
        "ring_truncated": ({**m, "ring_t": m["ring_t"][:-10]}, "shape"),
        "sv_text": ({**m, "sv": np.array("abc")}, "dtype"),
        "sv_2d": ({**m, "sv": m["sv"].reshape(1, -1)}, "shape"),
        "sv_float32": ({**m, "sv": m["sv"].astype(np.float32)}, "not allowed"),
        "si_float": ({**m, "si": m["si"].astype(float)}, "dtype"),
        "si_negative": ({**m, "si": si_neg}, "allowed range"),
        "si_short": ({**m, "si": m["si"][: SI_SIZE - 1]}, "shape"),
        "sm_big": ({**m, "sm": np.zeros((4, n + 2, n + 2))}, "shape"),
        "cap_negative": (with_meta(m, cap=-1), "cap"),
        "cap_huge": (with_meta(m, cap=2**40), "shape"),
        "history_oversized": ({**m, "h_t": np.concatenate([m["h_t"]] * 10)}, "shape"),
        "snap_outside_ring": ({**m, "snap_g": snap_g}, "snap_g"),
        "pending_kind": ({**m, "pending_kind": pk}, "pending_kind"),
        "meta_not_json": ({**m, "meta": np.array("{not json")}, "JSON"),
        "meta_nested": ({**m, "meta": np.array(nested)}, "JSON"),
        "meta_missing_key": ({**m, "meta": np.array("{}")}, "missing"),
        "meta_nav0_short": (with_meta(m, nav0=[0.0]), "nav0"),
        "extra_member": ({**m, "payload": np.zeros(3)}, "unexpected"),
        "missing_member": ({k: a for k, a in m.items() if k != "h_hl"}, "missing"),
        "other_layout": ({**m, "layout": np.array("0" * 64)}, "layout"),
        "not_terranav": ({**m, "format": np.array("something-else")}, "not a terranav checkpoint"),
    }
    out = {name: (write(d / f"{name}.npz", mm), w) for name, (mm, w) in c.items()}
    out["version_1"] = (write(d / "v1.npz", v1, rehash=False), "version 1")
    out["tampered_not_rehashed"] = (write(d / "tamper.npz", {**m, "sv": m["sv"] * 2}, rehash=False), "SHA-256")
    out["compressed"] = (write(d / "zipped.npz", m, compressed=True), "compressed")
    out["pickled_member"] = (write(d / "pickle.npz", {**m, "sv": np.array([{"a": 1}], dtype=object)}), "pickle")
    out["header_claims_8TiB"] = (lying_header(d / "lie.npz", m, "h_t", (2**40,)), "header says")
    flip = bytearray(raw)
    flip[len(raw) // 2] ^= 0x10
    for name, data in (("empty", b""), ("truncated", raw[: len(raw) // 2]), ("garbage", b"PK\x03\x04" + b"x" * 999),
                       ("truncated_tail", raw[:-100]), ("bitflip", bytes(flip))):
        (d / f"{name}.npz").write_bytes(data)
        out[name] = (d / f"{name}.npz", "")
    return out


GROUP_CODE = CFG_CODE + r"""
import json, sys
from terranav.core.exceptions import InputError
from terranav.engine.streaming import StreamNavigator
good, cases = sys.argv[1], json.loads(sys.argv[2])
bad = []
print("reference resumed at sample", StreamNavigator.resume(good, cfg).state.samples)
for name, (path, word) in cases.items():
    try:
        StreamNavigator.resume(path, cfg)
        bad.append(f"{name}: accepted")
    except InputError as e:
        msg = str(e)
        if "\n" in msg or path not in msg or word.lower() not in msg.lower():
            bad.append(f"{name}: {msg!r}")
        else:
            print(name, "->", msg)
if bad:
    sys.stderr.write(" | ".join(bad) + "\n"); sys.exit(1)
"""


def test_every_checkpoint_case_is_one_input_error(good, tmp_path):
    """Truncated, text, 2-D, float32 sv; negative / float / short si; wrong sm; cap < 0
    and 2**40; oversized history; stored state outside the ring; event kind 99 (an index
    past si in the kernel); bad, deeply nested or incomplete meta; extra / missing
    members; other layout, version 1, wrong format; edited without the hash; compressed,
    pickled, 8-TiB header; empty, truncated, garbage files: each an InputError of one
    line naming the file (and the member), in one bounded child, which first resumes the
    unmodified reference file."""
    cases = {k: (str(p), w) for k, (p, w) in _cases(good, tmp_path).items()}
    o = run_python(_with_argv(GROUP_CODE, good, json.dumps(cases)), tmp_path)
    assert o.returncode == 0 and not o.stderr.strip(), o.describe()
    assert o.max_rss_mb <= 500, o.describe()
    assert o.wall_s <= 10 + 0.2 * len(cases), o.describe()
    lines = o.stdout.splitlines()
    assert lines[0].startswith("reference resumed"), o.stdout   # the cases fail on their mutation
    assert len(lines) == len(cases) + 1, o.stdout


FUZZ_CODE = CFG_CODE + r"""
import json, sys, time, zipfile
import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st
from terranav.engine.checkpoint import content_digest
from terranav.core.exceptions import TerranavError
from terranav.engine.streaming import ImuSample, StreamNavigator

good, out = sys.argv[1], sys.argv[2]
raw = open(good, "rb").read()
with np.load(good, allow_pickle=False) as z:
    base = {k: z[k] for k in z.files}
names = sorted(k for k in base if k != "integrity")
VALUES = [np.nan, np.inf, -np.inf, -1, 0, 1, 2**31, 2**40, -2**62, 1e300, 99, 7]
stats = {"refused": 0, "accepted": 0}


def mutate_array(a, how, i, v, data):
    if how == "dtype":
        return a.astype(data.draw(st.sampled_from([np.float64, np.int64, np.float32, np.int32, "<U4", bool])))
    if how == "truncate":
        return a.reshape(-1)[: i % (a.size + 1)]
    if how == "extend":
        return np.concatenate([a.reshape(-1)] * 2) if a.ndim else np.array([a, a])
    if how == "reshape":
        return a.reshape((1,) + a.shape) if data.draw(st.booleans()) else a.reshape(-1)
    if how == "value" and a.size and a.dtype.kind in "fi":
        b = a.copy().reshape(-1)
        b[i % b.size] = v if a.dtype.kind == "f" else int(np.clip(np.nan_to_num(v), -2**62, 2**62))
        return b.reshape(a.shape)
    return a


@settings(max_examples=int(sys.argv[3]), deadline=None, database=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
@given(st.data())
def fuzz(data):
    how = data.draw(st.sampled_from(["dtype", "truncate", "extend", "reshape", "value", "value", "value",
                                     "drop", "bitflip", "cut"]))
    if how in ("bitflip", "cut"):
        b = bytearray(raw)
        i = data.draw(st.integers(0, len(b) - 1))
        if how == "bitflip":
            b[i] ^= 1 << data.draw(st.integers(0, 7))
        else:
            b = b[:i]
        open(out, "wb").write(bytes(b))
    else:
        m = dict(base)
        m.pop("integrity")
        name = data.draw(st.sampled_from(names))
        if how == "drop":
            m.pop(name)
        else:
            try:
                m[name] = mutate_array(m[name], how, data.draw(st.integers(0, 10**6)),
                                       data.draw(st.sampled_from(VALUES)), data)
            except (ValueError, TypeError, OverflowError):    # e.g. text to float: not a mutation
                pass
        if data.draw(st.booleans()) or how == "value":
            m["integrity"] = np.array(content_digest(m))
        np.savez(out, **m)
    try:
        sn = StreamNavigator.resume(out, cfg)
    except TerranavError as e:
        assert "\n" not in str(e) and out in str(e), repr(str(e))
        stats["refused"] += 1
        return
    stats["accepted"] += 1
    # an accepted file must run: a few more IMU samples through the kernel
    t = sn._t_last if sn._t_last is not None else 0.0
    for k in range(1, 6):
        sn.push(ImuSample(t - sn._clock_offset + 0.01 * k, (0.0, 0.0, 0.0), (0.0, 0.0, -0.098)))
    sn.solution() if sn.keep_history and sn.state.started else None


t0 = time.monotonic()
fuzz()
print(json.dumps({**stats, "seconds": round(time.monotonic() - t0, 1)}))
"""


def test_fuzz_checkpoint_members_in_a_subprocess(good, tmp_path):
    """Hypothesis over member mutations (dtype, truncation, extension, reshape, values,
    dropped members, with or without a recomputed hash) and file-level bit flips and
    cuts: every example is refused with one InputError line, or resumes and runs on.
    A crash of the child (exit 134, segfault) or any other exception fails the test."""
    o = run_python(_with_argv(FUZZ_CODE, good, tmp_path / "fuzz.npz", 80), tmp_path)
    assert o.returncode == 0, o.describe()
    stats = json.loads(o.stdout.strip().splitlines()[-1])
    assert stats["refused"] > 0
    assert o.max_rss_mb <= 500, o.describe()


@pytest.mark.parametrize("kw, sk", [(dict(smoother=True), dict(keep_history=True)),
                                    (dict(use_nhc=True), dict(keep_history=False, nhc_pseudo=True))],
                         ids=["history+smoother", "no-history+nhc"])
def test_schema_accepts_every_awkward_split_point(tmp_path, kw, sk):
    """The checks refuse no genuine checkpoint: saved at 10 awkward points (before any
    sample, after the first, the second, mid-run, right after late fixes, the end) and
    resumed, the run ends bit-identical to the uninterrupted one."""
    sys.path.insert(0, str(REPO / "tests"))
    import test_streaming as ts
    from _sim_drives import tactical_streams

    from terranav.engine.streaming import StreamNavigator

    imu, gnss, odo, _, nav0 = tactical_streams(21.0, seed=3)
    cfg = ts.config(**kw)
    msgs = ts.messages(imu, gnss, None if "use_nhc" in kw else odo, gnss_delay=0.2)
    full = ts.stream(cfg, nav0, msgs, **sk)
    for cut in (0, 1, 2, 3, 17, 500, 1234, 2001, len(msgs) - 1, len(msgs)):
        sn = ts.stream(cfg, nav0, msgs[:cut], **sk)
        sn.save(tmp_path / "c.npz")
        sn2 = StreamNavigator.resume(tmp_path / "c.npz", cfg)
        for m in msgs[cut:]:
            sn2.push(m)
        assert sn2.state.equal(full.state), cut
        np.testing.assert_array_equal(sn2.current.nav, full.current.nav)
