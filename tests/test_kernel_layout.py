"""The compiled loop's storage layout (terranav.engine.kernel_layout): blocks allocated from one
table never overlap, every array's size covers its blocks, the per-kind blocks follow
the sensor registry, and the layout is part of the checkpoint fingerprint."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.engine import checkpoint, kernel_layout as kl
from terranav.core.errors import StateLayout
from terranav.engine.filter_kernel import FilterState
from terranav.sensors import KINDS, N_KINDS


@pytest.mark.parametrize("n", [15, 21, 26])
def test_blocks_of_each_array_are_disjoint_and_contiguous(n):
    by_array: dict = {}
    for arr, name, off, size in kl.tables(n):
        by_array.setdefault(arr, []).append((off, size, name))
    assert set(by_array) == {"sv", "sm", "si", "iopts", "fopts", "upd", "hl"}
    for arr, blocks in by_array.items():
        blocks.sort()
        end = 0
        for off, size, name in blocks:
            assert size >= 1, (arr, name)
            assert off == end, f"{arr}.{name} starts at {off}, the previous block ends at {end}"
            end = off + size
        length = {"sv": kl.sv_size(n), "sm": kl.SM_SIZE, "si": kl.SI_SIZE, "iopts": kl.IOPTS_SIZE,
                  "fopts": kl.FOPTS_SIZE, "upd": kl.upd_cols(n), "hl": kl.HL_COLS}[arr]
        assert end == length, (arr, end, length)


def test_per_kind_blocks_are_sized_by_the_registry():
    sizes = {(a, name): size for a, name, _, size in kl.tables(15)}
    for key in (("sv", "nis_ema"), ("si", "accepted"), ("si", "rejected_run"), ("si", "nis_high")):
        assert sizes[key] == N_KINDS == len(KINDS)


def test_filter_state_arrays_have_the_layout_sizes():
    lay = StateLayout(scale_factors=True, time_offset=True)
    n = lay.n
    st = FilterState.initial(np.r_[0.8, 0.1, 100.0, 0, 0, 0, 1.0, 0, 0, 0], np.zeros(n), np.eye(n))
    assert st.sv.shape == (kl.sv_size(n),)
    assert st.sm.shape == (kl.SM_SIZE, n, n)
    assert st.si.shape == (kl.SI_SIZE,)
    # the NIS averages of every kind start at 1, nothing beyond them
    assert np.all(st.sv[kl.SV_NIS:kl.SV_NIS + N_KINDS] == 1.0)
    assert st.sv[kl.SV_NAVGOOD + 6] == 1.0      # q_w of the good copy, right after the NIS block


def test_layout_fingerprint_covers_blocks_and_sensor_kinds(monkeypatch):
    table = dict(checkpoint.layout_table())
    assert table["SENSOR_KINDS"] == list(KINDS)
    assert table["sv.nis_ema[n=0]"] == [kl.SV_NIS, N_KINDS]
    fp = checkpoint.layout_fingerprint()
    # a registry with one more kind is another layout
    monkeypatch.setattr("terranav.sensors.KINDS", KINDS + ("barometer",))
    assert checkpoint.layout_fingerprint() != fp


def test_allocator_refuses_fixed_blocks_after_per_state_ones():
    b = kl.Blocks("x")
    b.add("a", 2)
    b.add_per_state("p", 1)
    with pytest.raises(RuntimeError):
        b.add("late")
    with pytest.raises(ValueError):
        kl.Blocks("y").add("empty", 0)
    assert b.length(4) == 6
