"""From retrieval candidates to verification jobs: block pairs and joint-prediction windows (paper §3.4).

Each candidate's representative views are assigned to their owner blocks; side a is the block owning the
*later* panorama (``candidate.pano_b``), side b the block owning the earlier one, as in the reference
(the loop edge maps block a into block b). Each side's window is ``window_views // 4`` whole panoramas
inside the owner block's predicted range ``[start, stop)``, centred on the candidate's panorama and clamped
to the block. Global view ids ``g = 4 pano + v``; ranges are half-open ``(start, stop)`` view ids.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

from rigor.config.stages import VerifyConfig
from rigor.geometry.views import N_VIEWS
from rigor.method.blocks import Block, owner_of_view
from rigor.method.loops.retrieval import LoopCandidate

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LoopJob:
    """One joint verification: ``block_a`` owns the later panorama, ``block_b`` the earlier one;
    ``range_a``/``range_b`` are the global view ranges ``(start, stop)`` of the two windows (side a first
    in the joint context)."""

    candidate: LoopCandidate
    block_a: Block
    block_b: Block
    range_a: tuple[int, int]
    range_b: tuple[int, int]

    @property
    def block_pair(self) -> tuple[int, int]:
        return (self.block_a.index, self.block_b.index)

    @property
    def view_ids(self) -> list[int]:
        """The joint context's global view ids: window a then window b."""
        return list(range(*self.range_a)) + list(range(*self.range_b))


def window_in_block(block: Block, pano: int, window_views: int) -> tuple[int, int]:
    """Views ``(start, stop)`` of ``window_views // 4`` whole panoramas centred on ``pano`` (for an even
    count one more panorama after it than before), clamped to the block; the whole block if it is smaller."""
    n = max(1, window_views // N_VIEWS)
    first, last = block.start // N_VIEWS, block.stop // N_VIEWS  # panoramas [first, last)
    if last - first <= n:
        return block.start, block.stop
    p0 = min(max(pano - (n - 1) // 2, first), last - n)
    return p0 * N_VIEWS, (p0 + n) * N_VIEWS


def loop_jobs(cands: list[LoopCandidate], blocks: list[Block], cfg: VerifyConfig) -> list[LoopJob]:
    """Verification jobs for ``cands``: same-block pairs dropped, at most ``cfg.loops_per_block_pair`` per
    unordered block pair (the best scores; ties by panorama ids). Returned best score first."""
    jobs = []
    for c in cands:
        ba = owner_of_view(blocks, c.global_view_b)  # the later panorama's owner = side a
        bb = owner_of_view(blocks, c.global_view_a)
        if ba.index == bb.index:
            continue
        jobs.append(LoopJob(c, ba, bb, window_in_block(ba, c.pano_b, cfg.window_views),
                            window_in_block(bb, c.pano_a, cfg.window_views)))
    jobs.sort(key=lambda j: (-j.candidate.score, j.candidate.pano_a, j.candidate.pano_b,
                             j.candidate.view_a, j.candidate.view_b))
    per_pair: dict[tuple[int, int], int] = {}
    kept = []
    for j in jobs:
        key = tuple(sorted(j.block_pair))
        if per_pair.get(key, 0) < cfg.loops_per_block_pair:
            per_pair[key] = per_pair.get(key, 0) + 1
            kept.append(j)
    log.info("loop jobs: %d candidates -> %d cross-block -> %d kept", len(cands), len(jobs), len(kept))
    return kept
