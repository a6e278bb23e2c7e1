"""The localize unit (``rigor run --floorplan``, ``rigor localize --refine``): the walk's global fit to the
floor plan from the first graph's cloud and, with ``graph.floorplan_factors``, every block's local fit, i.e.
the plan factors the graph unit then adds (docs/localization.md)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import rigor.method.plan.fit as plan_stage
from rigor.core.records import JsonRecord, from_json, to_json
from rigor.geometry.sim3 import Sim3
from rigor.geometry.views import N_VIEWS
from rigor.io.capture import Capture
from rigor.io.store import ArtifactRef
from rigor.method.blocks import Block
from rigor.method.fuse.fusion import owner_points
from rigor.method.graph_plan import PlanFactors
from rigor.method.plan.fit import BlockFit, GlobalFit, global_fit, whole_plan_fields
from rigor.method.plan.register import Placement
from rigor.method.plan.track import anchor_block, track_blocks
from rigor.pipeline.context import RunContext
from rigor.pipeline.export.outputs import panorama_poses, view_poses
from rigor.pipeline.stage_keys import unit_key
from rigor.pipeline.units_back import graph_digest, read_cloud, read_graph, read_repair
from rigor.pipeline.units_front import load_prediction
from rigor.synthetic.floorplan import file_sha256, read_plan


@dataclass(frozen=True)
class PlanSpec(JsonRecord):
    """The floor plan and the given pose: ``plan`` (PNG path), ``resolution_m`` (m/px), its ``sha256``,
    ``init_time_s`` and ``T_map_body0`` (4x4 nested tuples, the body's pose in the plan frame then)."""

    plan: str
    resolution_m: float
    sha256: str
    init_time_s: float
    T_map_body0: tuple[tuple[float, ...], ...]

    @staticmethod
    def of(plan: str | Path, resolution_m: float, init_time_s: float, T_map_body0: np.ndarray) -> "PlanSpec":
        path = Path(plan).resolve()
        return PlanSpec(str(path), float(resolution_m), file_sha256(path), float(init_time_s),
                        tuple(map(tuple, np.asarray(T_map_body0, dtype=float))))

    def walls(self) -> np.ndarray:
        """(H, W) bool, rows from the bottom (rigor.synthetic.floorplan.read_plan)."""
        return read_plan(self.plan)


@dataclass(frozen=True)
class Localization(JsonRecord):
    """The localize unit's attrs: the initial and registered ``T_map_world`` (4x4), the global fit's best
    placement and distinct ``answers`` about ``pivot``, slice size, camera height, the per-block fits and the
    resulting plan ``factors`` (None without ``graph.floorplan_factors``)."""

    T_map_world_init: tuple[tuple[float, ...], ...]
    T_map_world: tuple[tuple[float, ...], ...]
    best: Placement
    answers: tuple[Placement, ...]
    pivot: tuple[float, float]
    n_points: int
    camera_z_m: float
    blocks: tuple[BlockFit, ...]
    factors: PlanFactors | None


def body_poses(capture: Capture, T_world_pano: np.ndarray) -> np.ndarray:
    """``T_world_body`` (P, 4, 4): each panorama pose times its ``R_pano_body`` (identity when None)."""
    out = np.array(T_world_pano, dtype=np.float64)
    for k, p in enumerate(capture.panoramas):
        if p.R_pano_body is not None:
            out[k, :3, :3] = out[k, :3, :3] @ np.asarray(p.R_pano_body, dtype=np.float64).reshape(3, 3)
    return out


def localize(ctx: RunContext, spec: PlanSpec, blocks: list[Block], pred_refs: list[ArtifactRef],
             repair_refs: list[ArtifactRef], graph_ref: ArtifactRef, fuse_ref: ArtifactRef,
             frame_ref: ArtifactRef | None = None) -> ArtifactRef:
    """Localize unit: :class:`Localization` attrs and the registered slice ``slice_xy`` (M, 2) (map metres).
    With ``frame_ref`` (an earlier localize unit: a later round of plan factors) its global fit is kept and
    only the block fits are redone from ``graph_ref``'s G."""
    g = ctx.cfg.graph
    floor_priors = ctx.cfg.scale.camera_height_m is not None and ctx.cfg.scale.block_sigma_log > 0
    scale_free = (g.scale_prior_sigma_log > 0 or floor_priors) and not g.fix_scale  # scale priors hold the scale
    # the block points follow the fusion config, which fuse_ref's key covers; the graph flags are key parts
    key = unit_key("localize", plan_stage, ctx.cfg, None,
                   [r.key for r in pred_refs] + [r.key for r in repair_refs] + [graph_digest(ctx, graph_ref), fuse_ref.key]
                   + ([frame_ref.key] if frame_ref is not None else []),
                   extra={"plan": to_json(spec), "factors": g.floorplan_factors, "scale_free": scale_free})
    cfg = ctx.cfg.localize

    def compute():
        walls = spec.walls()
        G = list(read_graph(ctx, graph_ref).G)
        rep = read_repair(ctx, blocks, repair_refs)
        T_body = body_poses(ctx.capture, panorama_poses(view_poses(blocks, rep.T_block_cam, G,
                                                                    4 * len(ctx.capture.panoramas))))
        if frame_ref is None:
            fit = global_fit(walls, spec.resolution_m, ctx.capture.timestamps(), T_body,
                             read_cloud(ctx, fuse_ref).points, spec.init_time_s, np.asarray(spec.T_map_body0), cfg)
        else:
            prev, xy = read_localization(ctx, frame_ref)
            fit = GlobalFit(np.asarray(prev.T_map_world_init), np.asarray(prev.T_map_world), prev.best,
                            list(prev.answers), np.asarray(prev.pivot), prev.n_points, prev.camera_z_m, xy)
        fits, factors = [], None
        if ctx.cfg.graph.floorplan_factors:
            coarse, fine = whole_plan_fields(walls, spec.resolution_m, cfg)
            pts, centres, times = [], [], []
            for b, ref in zip(blocks, pred_refs):
                p = load_prediction(ctx, ref)
                owned = range(b.own_start - b.start, b.own_stop - b.start)
                pts.append(owner_points(p.depth, p.conf, p.K, rep.T_block_cam[b.index], p.images, owned,
                                        Sim3.identity(), b.index, ctx.cfg.fusion)[0])
                centres.append(np.asarray(rep.T_block_cam[b.index])[:, :3, 3])
                times.append(ctx.capture.timestamps()[b.own_start // N_VIEWS:(b.own_stop - 1) // N_VIEWS + 1])
            fits = track_blocks(coarse, fine, fit.T_map_world, G, pts, centres,
                                anchor_block(times, spec.init_time_s), cfg)
            cons = tuple(f.constraint for f in fits if f.constraint is not None)
            factors = PlanFactors(tuple(map(tuple, fit.T_map_world)), cons, cfg.block_robust_k, scale_free) \
                if cons else None
        rec = Localization(tuple(map(tuple, fit.T_map_world_init)), tuple(map(tuple, fit.T_map_world)), fit.best,
                           tuple(fit.answers), tuple(map(float, fit.pivot)), fit.n_points, fit.camera_z_m,
                           tuple(fits), factors)
        used = sum(1 for f in fits if f.constraint is not None)
        return ({"slice_xy": fit.slice_xy.astype(np.float32)}, to_json(rec),
                {"inliers": fit.best.inliers, "block_factors": used})

    return ctx.unit("localize", "localize", "localization", key, compute)


def read_localization(ctx: RunContext, ref: ArtifactRef) -> tuple[Localization, np.ndarray]:
    """The localize unit's record and registered slice."""
    arrays, attrs = ctx.store.read(ref)
    return from_json(Localization, attrs), np.asarray(arrays["slice_xy"], dtype=np.float64)
