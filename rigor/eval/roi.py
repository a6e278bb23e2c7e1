"""Region of interest: building footprint from a floor plan x floor/ceiling heights (the authors' code;
the reference's ROI construction is not public, so this is our own, documented in docs/evaluation.md).

Floor-plan convention: uint8 image, < 128 = wall, >= 128 = free; the bottom-left pixel is world (0, 0);
x grows with columns, y with rows counted from the bottom; pixel (c, r_bottom) is centred at
(c * res, r_bottom * res) (the project's pixel-centre convention), so x maps to column ``round(x / res)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rigor.eval.config import EvalError, RoiConfig


def read_floorplan(path: str | Path) -> np.ndarray:
    """Read a floor-plan image as (H, W) uint8 grey; raise :class:`EvalError` if unreadable."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None or img.size == 0:
        raise EvalError(f"{path}: cannot read floor plan (expected a PNG, 0 = wall, 255 = free)")
    return img


def _dilate(mask: np.ndarray, radius_px: float, exact: bool = True) -> np.ndarray:
    """Euclidean dilation: pixels within ``radius_px`` of a True pixel (``exact=False``: the 5x5-mask
    approximation, about 2 % off, enough for the closing radius and several times faster)."""
    if radius_px <= 0 or not mask.any():
        return mask.copy()
    kind = cv2.DIST_MASK_PRECISE if exact else cv2.DIST_MASK_5
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, kind) <= radius_px


def _border_connected(free: np.ndarray) -> np.ndarray:
    """Pixels of the True region (4-connected) that touch the image border."""
    _, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    return np.isin(labels, border[border > 0]) & free


def footprint_from_floorplan(plan: np.ndarray, resolution_m: float, config: RoiConfig | None = None) -> np.ndarray:
    """Building footprint (H, W) bool in image rows (row 0 = top): walls + interior, dilated by the margin.

    The outside is the free space connected to the image border once the walls are grown by
    ``closing_radius_m`` (so it cannot enter through facade gaps, column rows or doors narrower than twice
    that), grown back by the same radius and never over a wall pixel. The footprint is everything else.
    """
    cfg = config or RoiConfig()
    r = cfg.closing_radius_m / resolution_m
    pad = int(np.ceil(r)) + 2                       # free frame: the outside always reaches the border
    wall = np.pad(np.asarray(plan) < 128, pad, constant_values=False)
    outside = _border_connected(~_dilate(wall, r, exact=False))
    outside = _dilate(outside, r, exact=False) & ~wall
    return _dilate(~outside, cfg.margin_m / resolution_m)[pad:-pad, pad:-pad]


def floor_ceiling_from_cloud(points: np.ndarray, bin_m: float = 0.05) -> tuple[float, float]:
    """Floor and ceiling heights (m) from z-histogram peaks of a GT cloud (N, 3), z up.

    The z range between the 1st and 99th percentiles is split at its middle; the fullest bin of each half is
    the floor (lower) / ceiling (upper) peak, refined to the median z of the points within one bin of it.
    """
    z = np.asarray(points, np.float64)[:, 2]
    if len(z) < 10:
        raise EvalError("the GT cloud has too few points to find floor and ceiling; give --floor-z and --ceiling-z")
    lo, hi = np.percentile(z, [1, 99])
    mid = 0.5 * (lo + hi)
    edges = np.arange(z.min(), z.max() + bin_m, bin_m)
    if len(edges) < 3:
        raise EvalError("the GT cloud is flat: cannot find floor and ceiling; give --floor-z and --ceiling-z")
    counts, edges = np.histogram(z, bins=edges)
    centres = 0.5 * (edges[:-1] + edges[1:])
    peaks = []
    for half in (centres < mid, centres >= mid):
        c = centres[half][np.argmax(counts[half])]
        near = np.abs(z - c) <= bin_m
        peaks.append(float(np.median(z[near])))
    return peaks[0], peaks[1]


@dataclass(frozen=True)
class Roi:
    """``footprint`` (H, W) bool (row 0 = top) or None for a height-only ROI; ``resolution_m`` per pixel;
    heights ``floor_z_m`` / ``ceiling_z_m`` and the slack ``z_margin_m`` (m, GT frame)."""

    footprint: np.ndarray | None
    resolution_m: float
    floor_z_m: float
    ceiling_z_m: float
    z_margin_m: float

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) GT-frame points -> (N,) bool: footprint pixel (in bounds) and z within the slab."""
        p = np.asarray(points, np.float64)
        inside = (p[:, 2] >= self.floor_z_m - self.z_margin_m) & (p[:, 2] <= self.ceiling_z_m + self.z_margin_m)
        if self.footprint is None:
            return inside
        H, W = self.footprint.shape
        col = np.round(p[:, 0] / self.resolution_m)
        row = (H - 1) - np.round(p[:, 1] / self.resolution_m)
        ok = inside & (col >= 0) & (col < W) & (row >= 0) & (row < H)
        out = np.zeros(len(p), bool)
        out[ok] = self.footprint[row[ok].astype(np.int64), col[ok].astype(np.int64)]
        return out

    def to_json(self) -> dict:
        return {"floorplan": self.footprint is not None, "resolution_m": self.resolution_m,
                "floor_z_m": self.floor_z_m, "ceiling_z_m": self.ceiling_z_m, "z_margin_m": self.z_margin_m}


def build_roi(gt_points: np.ndarray, plan: np.ndarray | None, resolution_m: float, floor_z_m: float | None = None,
              ceiling_z_m: float | None = None, config: RoiConfig | None = None) -> Roi:
    """ROI from an optional floor plan and heights (explicit, or z-histogram peaks of ``gt_points``)."""
    cfg = config or RoiConfig()
    if resolution_m <= 0:
        raise EvalError(f"floor-plan resolution must be positive, got {resolution_m}")
    if floor_z_m is None or ceiling_z_m is None:
        f, c = floor_ceiling_from_cloud(gt_points, cfg.z_bin_m)
        floor_z_m = f if floor_z_m is None else floor_z_m
        ceiling_z_m = c if ceiling_z_m is None else ceiling_z_m
    if ceiling_z_m <= floor_z_m:
        raise EvalError(f"ceiling height {ceiling_z_m} m must be above the floor height {floor_z_m} m")
    fp = None if plan is None else footprint_from_floorplan(plan, resolution_m, cfg)
    return Roi(fp, float(resolution_m), float(floor_z_m), float(ceiling_z_m), cfg.z_margin_m)
