"""Ground truth of the views, as the simulated predictor sees it (an injected source, so the error model is
testable without a world).

Global view id ``g = 4 * pano_index + view_index`` (rigor.method.blocks). Poses are ``T_world_cam`` (4, 4) float64,
camera-to-world, OpenCV camera frame, z-up world; depth is z-depth in metres, (h, w) float32, NaN where the
ray hits nothing.

:class:`CaptureGroundTruth` reads a synthetic capture: panorama poses from ``gt/trajectory.tum`` (row i =
panorama i) composed with ``Q_v``; depth by ray casting the rebuilt world (``rigor.synthetic.raycast``) at the
requested K and size, or, when the capture has no world parameters, by resampling the stored equirect range
images (nearest neighbour, so edges are a pixel off).
"""
from __future__ import annotations

import functools
import logging
from typing import Protocol, runtime_checkable

import numpy as np

from rigor.errors import BackendError
from rigor.geometry.camera import pixel_rays
from rigor.geometry.equirect import dirs_to_equirect_pixels
from rigor.geometry.views import N_VIEWS, view_poses_from_pano, view_rotation
from rigor.io.capture import Capture, load_gt_range
from rigor.io.tum import read_tum

log = logging.getLogger(__name__)

NO_GT_MESSAGE = ("the simulated predictor works only on synthetic captures with ground truth; "
                 "use --predictor da3 (predictor.kind: da3) for real captures")


@runtime_checkable
class GroundTruthViews(Protocol):
    """Where the simulator gets exact view poses and depth."""

    def pose(self, view_id: int) -> np.ndarray:
        """``T_world_cam`` (4, 4) float64 of global view ``view_id``."""
        ...

    def depth(self, view_id: int, K: np.ndarray, width: int, height: int) -> np.ndarray:
        """Exact z-depth (height, width) float32 in metres of the view seen through ``K``, NaN on a miss."""
        ...


class CaptureGroundTruth:
    """:class:`GroundTruthViews` of a synthetic capture (see module docstring)."""

    def __init__(self, capture: Capture):
        if capture.ground_truth is None:
            raise BackendError(NO_GT_MESSAGE)
        self.capture = capture
        traj = read_tum(capture.gt_path(capture.ground_truth.trajectory))
        if len(traj) != capture.n_panoramas:
            raise BackendError(f"{capture.ground_truth.trajectory} has {len(traj)} poses for "
                               f"{capture.n_panoramas} panoramas; re-synthesise the capture")
        self._view_poses = view_poses_from_pano(traj.poses)  # (P, 4, 4, 4)
        self._times = capture.timestamps()
        self._renderer = None
        self.source = "raycast" if capture.ground_truth.world else "equirect"

    def _split(self, view_id: int) -> tuple[int, int]:
        p, v = divmod(int(view_id), N_VIEWS)
        if not 0 <= p < len(self._view_poses):
            raise BackendError(f"view {view_id} is outside the capture ({len(self._view_poses)} panoramas)")
        return p, v

    def pose(self, view_id: int) -> np.ndarray:
        p, v = self._split(view_id)
        return self._view_poses[p, v].copy()

    def depth(self, view_id: int, K: np.ndarray, width: int, height: int) -> np.ndarray:
        p, v = self._split(view_id)
        if self.source == "raycast":
            z = self._get_renderer().depth_pinhole(self._view_poses[p, v], K, width, height,
                                                   float(self._times[p]))
            return np.asarray(z, dtype=np.float32)
        return depth_from_range(self._range(p), v, K, width, height)

    def _get_renderer(self):
        if self._renderer is None:
            try:
                from rigor.synthetic.raycast import Renderer
                from rigor.synthetic.worlds import world_from_params
            except ImportError as exc:  # pragma: no cover - both modules ship with rigor
                raise BackendError(f"cannot rebuild the synthetic world ({exc})") from exc
            self._renderer = Renderer(world_from_params(dict(self.capture.ground_truth.world)))
        return self._renderer

    @functools.lru_cache(maxsize=8)
    def _range(self, pano: int) -> np.ndarray:
        return load_gt_range(self.capture, pano)


def depth_from_range(rng: np.ndarray, view_index: int, K: np.ndarray, width: int, height: int) -> np.ndarray:
    """Z-depth of view ``view_index`` from an equirect range image (H, 2H) float32 (metres, NaN = no hit).

    Each view pixel's ray ``Q_v K^-1 [u, v, 1]`` picks the nearest equirect pixel; z-depth = range x the
    ray's unit z component. Returns (height, width) float32.
    """
    H, W = rng.shape
    rays = pixel_rays(K, height, width)
    unit = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    u, r = dirs_to_equirect_pixels(unit @ view_rotation(view_index).T, W, H)
    iu = np.mod(np.floor(u + 0.5), W).astype(np.int64)
    ir = np.clip(np.floor(r + 0.5), 0, H - 1).astype(np.int64)
    return (rng[ir, iu] * unit[..., 2]).astype(np.float32)
