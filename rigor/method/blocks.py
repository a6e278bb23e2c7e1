"""Blocks of views and their ownership (paper §3.2; the authors' code).

Views are numbered globally in capture-major, view-minor order: view id ``g = 4 * pano_index + v``.
A block covers global views ``[start, stop)``. With N views per block and overlap O (multiples of 4, so no
panorama is ever split), step = N - O: one block if n <= N, else ``ceil((n - O) / step)`` blocks,
block i = ``[step i, min(step i + N, n))``. Ownership: every block except the last owns its first ``step``
views ``[start, start + step)``; the last owns all of its views, so each view has exactly one owner.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from rigor.errors import ConfigError
from rigor.geometry.views import N_VIEWS


@dataclass(frozen=True)
class Block:
    """Block ``index`` over global views ``[start, stop)``; it owns ``[own_start, own_stop)``."""

    index: int
    start: int
    stop: int
    own_start: int
    own_stop: int

    @property
    def n_views(self) -> int:
        return self.stop - self.start

    @property
    def view_ids(self) -> range:
        return range(self.start, self.stop)

    @property
    def pano_range(self) -> range:
        return range(self.start // N_VIEWS, self.stop // N_VIEWS)


def make_blocks(n_views: int, size_views: int = 32, overlap_views: int = 16) -> list[Block]:
    """Cut ``n_views`` (a multiple of 4) into overlapping blocks with canonical ownership."""
    for name, v in (("size_views", size_views), ("overlap_views", overlap_views), ("n_views", n_views)):
        if v % N_VIEWS:
            raise ConfigError(f"{name}={v} must be a multiple of 4 so that no panorama is split")
    if not 0 < overlap_views < size_views:
        raise ConfigError(f"overlap_views={overlap_views} must be in (0, size_views={size_views})")
    if n_views <= 0:
        raise ConfigError("cannot make blocks of an empty capture")
    if n_views <= size_views:
        return [Block(0, 0, n_views, 0, n_views)]
    step = size_views - overlap_views
    count = math.ceil((n_views - overlap_views) / step)
    blocks = []
    for i in range(count):
        start, stop = i * step, min(i * step + size_views, n_views)
        last = i == count - 1
        blocks.append(Block(i, start, stop, start, stop if last else start + step))
    return blocks


def owner_of_view(blocks: list[Block], view_id: int) -> Block:
    """The block that owns global view ``view_id``."""
    for b in blocks:
        if b.own_start <= view_id < b.own_stop:
            return b
    raise ValueError(f"view {view_id} is outside the blocks (0..{blocks[-1].stop - 1})")


def shared_views(prev: Block, nxt: Block) -> range:
    """Global views predicted in both adjacent blocks (the alignment correspondences)."""
    return range(max(prev.start, nxt.start), min(prev.stop, nxt.stop))
