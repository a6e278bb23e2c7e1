"""The plan fits of the blocks as a tracking registration (``localize.block_track``; docs/localization.md).

A long walk drifts: far from the given pose a block's slice, placed by the global fit alone, can lie metres
from its walls, beyond any local search window. So the blocks are fitted outward from the block of the given
pose (where the global fit holds), forward then backward, each from the map correction its already-fitted
neighbour found (``BlockFit.C_map``): the drift between two neighbouring blocks is small, so every local
search starts close. A block without a good fit passes its prior on unchanged; after
``localize.block_relocate_after`` such blocks the next is searched like the global fit in a wider window, and
kept only if that search finds one unambiguous answer (a relocalization).
"""
from __future__ import annotations

import numpy as np

from rigor.config.localize import LocalizeConfig
from rigor.geometry.sim3 import Sim3
from rigor.method.plan.field import PlanField
from rigor.method.plan.fit import BlockFit, block_fit


def anchor_block(block_times_s: list[np.ndarray], t0_s: float) -> int:
    """Index of the block whose own panorama times (one array per block) come nearest ``t0_s``."""
    gaps = [float(np.min(np.abs(np.asarray(t, dtype=np.float64) - t0_s))) if len(t) else np.inf
            for t in block_times_s]
    return int(np.argmin(gaps))


def track_blocks(field_c: PlanField, field_f: PlanField, T_map_world: np.ndarray, G: list[Sim3],
                 points: list[np.ndarray], centres: list[np.ndarray], anchor: int,
                 cfg: LocalizeConfig) -> list[BlockFit]:
    """Every block's :func:`block_fit` (``points`` / ``centres`` (N, 3) / (V, 3) per block, block frame), in
    block order. With ``cfg.block_track`` the fits run outward from ``anchor``, each from its neighbour's
    correction; without, each from the global fit alone."""
    K = len(G)
    fits: list[BlockFit | None] = [None] * K

    def run(k: int, prior: np.ndarray | None, lost: int) -> tuple[np.ndarray | None, int]:
        window = None
        if cfg.block_track and prior is not None:  # about the neighbour's prediction: small, growing while lost
            window = (min(cfg.block_track_search_m * (1 + lost), cfg.block_search_m),
                      min(cfg.block_track_search_yaw_deg * (1 + lost), cfg.block_search_yaw_deg))
        relocate = cfg.block_track and 0 < cfg.block_relocate_after <= lost
        fits[k] = block_fit(field_c, field_f, T_map_world, G[k], points[k], k, centres[k], cfg, prior, window, relocate)
        lost = 0 if fits[k].constraint is not None else lost + 1
        return (np.asarray(fits[k].C_map) if cfg.block_track else None), lost

    start, _ = run(anchor, None, 0)
    for steps in (range(anchor + 1, K), range(anchor - 1, -1, -1)):
        prior, lost = start, 0
        for k in steps:
            prior, lost = run(k, prior, lost)
    return fits
