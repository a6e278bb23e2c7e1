"""Blocks and ownership (rigor/method/blocks.py; the authors' ownership rules)."""
from __future__ import annotations

import pytest

from rigor.errors import ConfigError
from rigor.method.blocks import Block, make_blocks, owner_of_view, shared_views

LAYOUTS = [(32, 16), (24, 12), (40, 20), (32, 24), (12, 4), (8, 4), (32, 12)]


@pytest.mark.parametrize("size,overlap", LAYOUTS)
def test_ownership_covers_every_view_exactly_once(size, overlap):
    for n in range(4, 404, 4):
        blocks = make_blocks(n, size, overlap)
        owned = [g for b in blocks for g in range(b.own_start, b.own_stop)]
        assert owned == list(range(n)), (n, blocks)
        for b in blocks:
            assert b.start <= b.own_start < b.own_stop <= b.stop
        for g in range(n):
            assert owner_of_view(blocks, g).own_start <= g < owner_of_view(blocks, g).own_stop


@pytest.mark.parametrize("size,overlap", LAYOUTS)
def test_layout_invariants(size, overlap):
    step = size - overlap
    for n in range(size + 4, 404, 4):
        blocks = make_blocks(n, size, overlap)
        assert blocks[0].start == 0 and blocks[-1].stop == n
        assert [b.index for b in blocks] == list(range(len(blocks)))
        for b in blocks[:-1]:
            assert b.n_views == size and b.own_stop - b.own_start == step
        for prev, nxt in zip(blocks, blocks[1:]):
            assert nxt.start == prev.start + step
            assert shared_views(prev, nxt) == range(nxt.start, prev.stop)
            assert len(shared_views(prev, nxt)) >= min(overlap, nxt.n_views)
        # The last block reaches past its predecessor (never redundant) and keeps its tail.
        if len(blocks) > 1:
            assert blocks[-1].stop > blocks[-2].stop
        assert blocks[-1].own_start == blocks[-1].start and blocks[-1].own_stop == n
        for b in blocks:
            assert b.start % 4 == 0 and b.stop % 4 == 0  # no panorama is split


def test_paper_layout():
    blocks = make_blocks(48)
    assert [(b.start, b.stop, b.own_start, b.own_stop) for b in blocks] == [(0, 32, 0, 16), (16, 48, 16, 48)]
    assert shared_views(*blocks) == range(16, 32)
    blocks = make_blocks(100)
    assert [(b.start, b.stop) for b in blocks] == [(0, 32), (16, 48), (32, 64), (48, 80), (64, 96), (80, 100)]
    assert blocks[-1].n_views == 20 and (blocks[-1].own_start, blocks[-1].own_stop) == (80, 100)
    assert list(blocks[1].pano_range) == list(range(4, 12))


def test_reference_case_scaled_by_four():
    # The reference test's chunks (0,8), (5,13), (10,18), (15,20) (size 8, overlap 3), in whole panoramas.
    blocks = make_blocks(80, 32, 12)
    assert [(b.start, b.stop) for b in blocks] == [(0, 32), (20, 52), (40, 72), (60, 80)]
    assert [(b.own_start, b.own_stop) for b in blocks] == [(0, 20), (20, 40), (40, 60), (60, 80)]


@pytest.mark.parametrize("n", [4, 16, 28, 32])
def test_single_block_keeps_everything(n):
    assert make_blocks(n) == [Block(0, 0, n, 0, n)]


@pytest.mark.parametrize("args", [(30, 32, 16), (48, 30, 16), (48, 32, 14), (48, 32, 32), (48, 32, 0), (0, 32, 16),
                                  (-4, 32, 16)])
def test_bad_layouts_raise_config_error(args):
    with pytest.raises(ConfigError):
        make_blocks(*args)


def test_owner_of_view_outside_raises():
    blocks = make_blocks(48)
    with pytest.raises(ValueError):
        owner_of_view(blocks, 48)
    with pytest.raises(ValueError):
        owner_of_view(blocks, -1)
