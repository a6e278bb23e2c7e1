"""The typed results that stage units store and hand each other (house style: typed results between units).

Each unit's JSON attrs are ``to_json(record)`` of one record type here, read back by ``from_json`` in the
unit module's ``read_*`` function (rigor.core.records), so the layout has one definition. The layouts are
those of the stores written before these types existed, so existing artifacts are read as they are. Arrays
(poses, points) stay zarr arrays beside the attrs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rigor.core.records import JsonRecord
from rigor.geometry.sim3 import Sim3
from rigor.method.fuse.cleanup import FusionStats
from rigor.method.graph import GraphResult
from rigor.method.loops.retrieval import LoopCandidate
from rigor.method.loops.verify import LoopVerification
from rigor.method.repair.rig_fit import RigDecision
from rigor.method.sim3_fit import AlignResult


@dataclass(frozen=True)
class AlignEdge(JsonRecord):
    """Sequential edge ``k`` (k >= 1): ``S = S_{k-1,k}`` maps block k's frame into block k-1's (block units);
    ``diagnostics`` is the alignment that produced it (``ok`` False: bridged by poses or the identity)."""

    k: int
    S: Sim3
    diagnostics: AlignResult


@dataclass(frozen=True)
class Alignment(JsonRecord):
    """The attrs of the single align unit of stores before the per-edge units (each align unit now stores
    one :class:`AlignEdge`): the K-1 sequential edges of K blocks, in block order."""

    edges: tuple[AlignEdge, ...]


@dataclass(frozen=True)
class RepairRow(JsonRecord):
    """One row of rig_repair.csv (docs/outputs.md; a published layout): block ``block``'s decision on one
    panorama, as :meth:`RigDecision.to_row` flattens it (non-finite numbers and absent values None; per-view
    residuals in metres and degrees; ``inliers`` space-separated view indices). Field order = column order."""

    block: int
    pano_index: int
    eligible: bool
    accepted: bool
    n_inliers: int
    inliers: str
    candidate_view: int | None
    validated: bool | None
    applied: bool
    residual_center_m_v0: float | None
    residual_rot_deg_v0: float | None
    residual_center_m_v1: float | None
    residual_rot_deg_v1: float | None
    residual_center_m_v2: float | None
    residual_rot_deg_v2: float | None
    residual_center_m_v3: float | None
    residual_rot_deg_v3: float | None
    tau_c_m: float | None
    tau_r_deg: float | None
    score: float | None
    overlap_n_matches: int | None
    overlap_median_raw: float | None
    overlap_median_repaired: float | None
    overlap_p90_raw: float | None
    overlap_p90_repaired: float | None
    reason: str

    @staticmethod
    def of(block: int, decision: RigDecision) -> "RepairRow":
        """The row of ``decision`` on a panorama of block ``block``."""
        return RepairRow(block=block, **decision.to_row())


@dataclass(frozen=True)
class RepairDecisions(JsonRecord):
    """A repair unit's attrs: one row per (block, panorama) of its block."""

    decisions: tuple[RepairRow, ...]


@dataclass(frozen=True)
class BlockRepairs:
    """What the repair units produced: ``T_block_cam[k]`` (N_k, 4, 4) float64 repaired camera-to-block poses
    of block k (rigid, block units) and the decision rows."""

    T_block_cam: dict[int, np.ndarray]
    rows: tuple[RepairRow, ...]


@dataclass(frozen=True)
class Candidates(JsonRecord):
    """The retrieve unit's attrs: the loop candidates, best first."""

    candidates: tuple[LoopCandidate, ...]


@dataclass(frozen=True)
class VerifiedLoop(JsonRecord):
    """The verify unit's attrs: the gate's decision on ``candidate`` from the joint prediction of the global
    view ranges ``range_a`` (in block ``verification.block_a``) and ``range_b`` (half-open view ids)."""

    verification: LoopVerification
    candidate: LoopCandidate
    range_a: tuple[int, int]
    range_b: tuple[int, int]


@dataclass(frozen=True)
class PoseGraph(JsonRecord):
    """The graph unit's attrs: optimised ``G`` (K Sim3, block -> world = block 0's frame), the dead-reckoning
    chain ``G_pre_loop`` the optimisation started from, and the solver's result (iterations, errors)."""

    G: tuple[Sim3, ...]
    G_pre_loop: tuple[Sim3, ...]
    result: GraphResult


@dataclass(frozen=True)
class FuseAttrs(JsonRecord):
    """The fuse unit's attrs: the cleanup counts of the fused cloud."""

    stats: FusionStats


@dataclass(frozen=True)
class FusedCloud:
    """What the fuse unit produced: ``points`` (M, 3) float32 world metres, ``colors`` (M, 3) uint8 RGB."""

    points: np.ndarray
    colors: np.ndarray
    stats: FusionStats
