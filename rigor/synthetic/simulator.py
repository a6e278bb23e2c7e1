"""The simulated predictor: ground truth + a DA3-like error model (docs/simulator.md).

| call | input | output |
|---|---|---|
| ``SimulatedPredictor(cfg, capture, render_cfg, gt=None)`` | config, synthetic capture | a ``Predictor`` |
| ``predict(views)`` | N ``ViewInput`` (H, W) | ``BlockPrediction`` at (h, w) = (process_height_px, process_width_px) |

Frames: the block frame is the first given view's predicted camera frame (``T_block_cam[0] = I``); depth
and poses share one scale, metres up to the block scale error (or an arbitrary scale with metric=false).
Every prediction is a pure function of (cfg, the tuple of global view ids, ground truth): its random streams
are keyed by ``cfg.seed`` and the ids, so a block predicted twice is bit-identical. The RGB of the views is
only resized into ``images``; it does not influence the prediction.
"""
from __future__ import annotations

import logging
import time
from typing import Sequence

import cv2
import numpy as np

from rigor.config.base import key_dump
from rigor.config.simulator import SimulatorConfig
from rigor.config.stages import RenderConfig
from rigor.core.prediction import BlockPrediction, ViewInput
from rigor.errors import BackendError
from rigor.geometry.camera import intrinsics_from_hfov, scale_intrinsics
from rigor.geometry.poses import invert_pose
from rigor.geometry.views import N_VIEWS
from rigor.io.capture import Capture
from rigor.synthetic import sim_errors as E
from rigor.synthetic import sim_joint as J
from rigor.synthetic.sim_gt import NO_GT_MESSAGE, CaptureGroundTruth, GroundTruthViews

log = logging.getLogger(__name__)

NOTICE = ("SIMULATED PREDICTIONS: depth, confidence, intrinsics and poses were simulated from the synthetic "
          "ground truth with an error model (docs/simulator.md); no network was run")


class SimulatedPredictor:
    """:class:`~rigor.backends.protocols.Predictor` on synthetic captures (see module docstring)."""

    def __init__(self, cfg: SimulatorConfig, capture: Capture | None, render_cfg: RenderConfig,
                 gt: GroundTruthViews | None = None):
        if gt is None:
            if capture is None or capture.ground_truth is None:
                raise BackendError(NO_GT_MESSAGE)
            gt = CaptureGroundTruth(capture)
        self.cfg = cfg
        self.render_cfg = render_cfg
        self.gt = gt
        w, h = cfg.process_width_px, cfg.process_height_px
        K_render = intrinsics_from_hfov(render_cfg.width_px, render_cfg.height_px, render_cfg.fov_deg)
        self.K = scale_intrinsics(K_render, w / render_cfg.width_px, h / render_cfg.height_px)

    @property
    def identity(self) -> dict:
        return {"kind": "simulated", "simulated": True, "note": "predictions simulated from ground truth",
                "notice": NOTICE, "config": key_dump(self.cfg)}

    def predict(self, views: Sequence[ViewInput]) -> BlockPrediction:
        """Simulate one block (one run of views) or a joint prediction of several runs; with
        ``latency_s_per_view`` > 0 the call takes at least that many seconds per view (the rest slept)."""
        if len(views) == 0:
            raise BackendError("the simulated predictor got an empty list of views")
        t0 = time.perf_counter()
        pred = self._simulate(views)
        rest = self.cfg.latency_s_per_view * len(views) - (time.perf_counter() - t0)
        if rest > 0:
            time.sleep(rest)  # a timed stand-in for a GPU: wall time without CPU
        return pred

    def _simulate(self, views: Sequence[ViewInput]) -> BlockPrediction:
        cfg, w, h = self.cfg, self.cfg.process_width_px, self.cfg.process_height_px
        ids = [N_VIEWS * int(v.pano_index) + int(v.view_index) for v in views]
        panos = np.array([v.pano_index for v in views])
        vidx = np.array([v.view_index for v in views])
        Tw = np.stack([self.gt.pose(g) for g in ids])
        depth = np.stack([self.gt.depth(g, self.K, w, h) for g in ids]).astype(np.float64)
        rng = E.stream(cfg.seed, "predict", ids)
        runs = J.split_runs(ids)
        Tw, depth, false_runs, joint_info = self._place_runs(runs, Tw, depth, panos, vidx, rng)

        T = invert_pose(Tw[0]) @ Tw  # GT (or placed) poses in the first view's frame
        up = Tw[0, :3, :3].T @ J.WORLD_UP
        for r in runs:
            T[r], factors = E.drift_run(T[r], panos[r], vidx[r], up, cfg, rng)
            depth[r] *= factors[:, None, None]
        T = E.pose_noise(T, cfg, rng)
        T, broken = self._break_rigs(T, depth, runs, panos, false_runs, rng)
        T = invert_pose(T[0]) @ T  # re-anchor: the block frame is the first view's predicted frame
        scale = self._block_scale(rng)
        T[:, :3, 3] *= scale
        depth_p, conf, K = self._maps(depth * scale, scale, broken, ids, rng)
        images = np.stack([cv2.resize(v.image, (w, h), interpolation=cv2.INTER_AREA) for v in views])
        info = {"simulated": True, "block_scale": scale, "runs": [[ids[r.start], ids[r.stop - 1]] for r in runs],
                "broken_views": [ids[i] for i in np.flatnonzero(broken)], "joint": joint_info}
        return BlockPrediction(depth_p, conf, K, T, images, info).validate(len(views))

    def _place_runs(self, runs, Tw, depth, panos, vidx, rng):
        """Keep or hallucinate the placement of every run after the first (world frame, sim_joint)."""
        cfg, info, false_runs = self.cfg, [], set()
        if len(runs) < 2:
            return Tw, depth, false_runs, info
        a = runs[0]
        pts_a = J.gt_points(depth[a], self.K, Tw[a])
        for k, r in enumerate(runs[1:], start=1):
            frac = J.overlap_fraction(pts_a, J.gt_points(depth[r], self.K, Tw[r]), cfg.joint_overlap_distance_m)
            shared = frac >= cfg.joint_overlap_min_fraction
            if shared:
                Tw[r] = J.true_joint_error(Tw[r], cfg, rng)
            else:
                Tw[r], s = J.hallucinate(Tw[a], vidx[a], Tw[r], vidx[r], cfg, rng)
                depth[r] *= s
                false_runs.add(k)
            info.append({"run": k, "overlap_fraction": frac, "shares_surfaces": bool(shared)})
            log.debug("joint run %d: GT overlap %.2f -> %s", k, frac, "true" if shared else "hallucinated")
        return Tw, depth, false_runs, info

    def _break_rigs(self, T, depth, runs, panos, false_runs, rng):
        """Break 0-3 views per panorama (more in hallucinated runs). Returns (poses, broken (N,) bool)."""
        cfg, broken, out = self.cfg, np.zeros(len(T), bool), T.copy()
        for k, r in enumerate(runs):
            idx = np.arange(r.start, r.stop)
            for p in dict.fromkeys(panos[r].tolist()):
                members = idx[panos[r] == p]
                n = E.break_count(cfg, int(p), rng)
                if k in false_runs and rng.random() < cfg.false_loop_break_fraction:
                    n = max(n, 2)
                for i in rng.permutation(members)[:n]:
                    finite = depth[i][np.isfinite(depth[i])]
                    med = float(np.median(finite)) if finite.size else 3.0
                    out[i] = E.break_view(T[i], med, cfg, rng)
                    broken[i] = True
        return out, broken

    def _block_scale(self, rng) -> float:
        cfg = self.cfg
        if cfg.metric:
            return float(np.exp(rng.normal(0.0, cfg.block_scale_sigma_log)))
        lo, hi = np.log(cfg.nonmetric_scale_min), np.log(cfg.nonmetric_scale_max)
        return float(np.exp(rng.uniform(lo, hi)))

    def _maps(self, depth, scale, broken, ids, rng):
        """Noisy depth, confidence and predicted K per view. depth (N, h, w) float64 already scaled; ``ids`` the
        global view ids (their own streams fix most of each view's depth error)."""
        cfg = self.cfg
        focal_block = rng.normal(0.0, cfg.focal_block_sigma_log)
        out_d, out_c, out_k = [], [], []
        for i, d in enumerate(depth):
            view_rng = E.stream(cfg.seed, "view-depth", (ids[i],))
            err = E.depth_log_error(d / scale, cfg, rng, view_rng)
            view_s = np.exp(cfg.view_depth_scale_sigma_log * float(
                E.mixed_normal(view_rng, rng, cfg.depth_view_share, lambda g: g.normal())))
            miss = ~np.isfinite(d)
            pred = np.where(miss, cfg.miss_depth_m * scale, d * np.exp(err) * view_s)
            conf = E.confidence(np.where(miss, np.nan, d / scale), err, cfg)
            if broken[i]:
                conf *= cfg.outlier_conf_factor
            K = self.K.copy()
            K[:2, :2] *= np.exp(focal_block + rng.normal(0.0, cfg.focal_view_sigma_log))  # fx, fy alike
            out_d.append(pred.astype(np.float32))
            out_c.append(conf)
            out_k.append(K)
        return np.stack(out_d), np.stack(out_c), np.stack(out_k)
