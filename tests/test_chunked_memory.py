"""The bounded-memory helpers of the chunked run (issue #16 point 2) give the arrays of the
code they replace, bit for bit: the update log built a column group at a time, the smoother
corrections from a window of the update nodes read back from disk, and the GNSS bracket
rows joined in one copy."""

from __future__ import annotations

import numpy as np

from terranav.core.errors import StateLayout
from terranav.core.types import Trajectory


def _update_rows(rng, k, n):
    from terranav.engine.kernel_layout import U_OK, U_TYPE, upd_cols

    rows = rng.normal(size=(k, upd_cols(n)))
    rows[:, U_TYPE] = rng.integers(0, 4, size=k)
    rows[:, U_OK] = rng.integers(0, 2, size=k)
    return rows


def test_update_log_of_blocks_equals_from_rows():
    from terranav.engine.chunked import _update_log_of_blocks
    from terranav.engine.navigator import UpdateLog

    rng = np.random.default_rng(1)
    lay = StateLayout(scale_factors=True)
    n = lay.n
    blocks = [_update_rows(rng, k, n) for k in (3, 0, 10, 1, 7)]
    ref = UpdateLog.from_rows(np.concatenate(blocks), n, lay.names())
    got = _update_log_of_blocks(blocks, n, lay.names())
    for f in ("t", "kind", "innovation", "innovation_var", "nis", "accepted", "estimates", "std"):
        a, b = getattr(got, f), getattr(ref, f)
        assert a.dtype == b.dtype and a.shape == b.shape, f
        np.testing.assert_array_equal(a, b, err_msg=f)
        assert a.flags.c_contiguous
    assert got.names == ref.names
    assert got.counts() == ref.counts()


def test_smoothed_rows_from_a_window_of_nodes_equal_all_nodes(tmp_path):
    """Blocks before the first update, across nodes (one repeated epoch), inside one
    interval and after the last update: the same rows as smooth_rows with every node."""
    from terranav.core.ins import nav_from
    from terranav.engine.chunked import _NodeSpill, _smooth_block
    from terranav.engine.navigator import smooth_rows

    rng = np.random.default_rng(2)
    lay = StateLayout(scale_factors=True)
    n = lay.n
    tu = np.r_[10.0, 11.0, 12.0, 12.0, 13.5, 15.0, 16.0]          # update epochs (a repeated one)
    K = len(tu)
    e_minus = rng.normal(scale=1e-3, size=(K, n))
    e_plus = rng.normal(scale=1e-3, size=(K, n))
    std_nodes = rng.uniform(0.1, 1.0, size=(K, 9))
    nodes = _NodeSpill(tmp_path / "nodes.f64", K, n)
    # written backwards in pieces, as the backward pass does
    for a, b in ((4, 7), (1, 4), (0, 1)):
        nodes.write(a, e_minus[a:b], e_plus[a:b], std_nodes[a:b])
    t = np.arange(8.0, 18.0, 0.05)
    nav0 = nav_from(np.radians([30.0, 114.0]).tolist() + [20.0], [5.0, 1.0, 0.0], [0.01, 0.02, 0.5])
    nav = np.tile(nav0, (len(t), 1))
    nav[:, 0] += np.arange(len(t)) * 1e-8
    std = rng.uniform(0.5, 2.0, size=(len(t), 9))
    lay_arr = lay.to_array()
    ref_nav, ref_std, _ = smooth_rows(t, nav, std, tu, e_minus, e_plus, std_nodes, lay_arr)
    for edges in ((0, 40, 41, 80, 81, 120, 200), (0, 1, 2, 3, 200), (0, 200), (0, 77, 78, 79, 160, 199, 200)):
        got_nav, got_std = [], []
        for a, b in zip(edges[:-1], edges[1:]):
            r_nav, r_std, _ = _smooth_block(t[a:b], nav[a:b], std[a:b], tu, nodes, lay_arr)
            got_nav.append(r_nav)
            got_std.append(r_std)
        np.testing.assert_array_equal(np.vstack(got_nav), ref_nav)
        np.testing.assert_array_equal(np.vstack(got_std), ref_std)
    # the corrections did something: before the first node, between nodes and none after the last
    assert not np.array_equal(ref_nav[t < 10.0], nav[t < 10.0])
    np.testing.assert_array_equal(ref_nav[t >= 16.0], nav[t >= 16.0])
    nodes.remove()
    assert not (tmp_path / "nodes.f64").exists()


def test_concat_many_equals_the_pairwise_fold():
    from terranav.analysis.stream_metrics import concat_many, concat_rows

    rng = np.random.default_rng(3)
    parts, t0 = [], 0.0
    for k in (2, 1, 4, 3):
        t = t0 + np.arange(k, dtype=float)
        t0 = t[-1] + 1.0
        parts.append(Trajectory(t, rng.normal(size=(k, 3)), rng.normal(size=(k, 3)), rng.normal(size=(k, 3)),
                                source=f"p{k}", std={"pos_ned": rng.uniform(size=(k, 3))},
                                extra={"week": np.full(k, 2100.0), "only_some": np.zeros(k)} if k != 1 else
                                {"week": np.full(k, 2100.0)}))
    fold = parts[0]
    for p in parts[1:]:
        fold = concat_rows(fold, p)
    got = concat_many(parts)
    for f in ("t", "lla", "v_n", "rpy"):
        np.testing.assert_array_equal(getattr(got, f), getattr(fold, f))
    assert got.std.keys() == fold.std.keys() and got.extra.keys() == fold.extra.keys() == {"week"}
    for k in got.std:
        np.testing.assert_array_equal(got.std[k], fold.std[k])
    np.testing.assert_array_equal(got.extra["week"], fold.extra["week"])
    assert got.source == fold.source == "p3"
    assert concat_many(parts[:1]) is parts[0]


def test_update_log_of_the_spill_equals_from_rows(tmp_path):
    """Read back in pieces (3 rows at a time), and appends after a read still land."""
    from terranav.engine.chunked import _Spill, _update_log_of_spill
    from terranav.engine.kernel_layout import upd_cols
    from terranav.engine.navigator import UpdateLog

    rng = np.random.default_rng(4)
    lay = StateLayout()
    n = lay.n
    sp = _Spill(tmp_path / "upd.f64", (upd_cols(n),))
    blocks = [_update_rows(rng, k, n) for k in (4, 0, 9)]
    for b in blocks:
        sp.append(b)
    first = _update_log_of_spill(sp, n, lay.names(), rows=3)
    np.testing.assert_array_equal(first.t, np.concatenate(blocks)[:, 0])
    blocks.append(_update_rows(rng, 5, n))
    sp.append(blocks[-1])
    got = _update_log_of_spill(sp, n, lay.names(), rows=3)
    ref = UpdateLog.from_rows(np.concatenate(blocks), n, lay.names())
    for f in ("t", "kind", "innovation", "innovation_var", "nis", "accepted", "estimates", "std"):
        a, b = getattr(got, f), getattr(ref, f)
        assert a.dtype == b.dtype and a.shape == b.shape, f
        np.testing.assert_array_equal(a, b, err_msg=f)
    sp.remove()
