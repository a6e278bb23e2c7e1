"""The plan as a cost field: a truncated distance transform of its walls, sampled on a grid of cells.

Plan convention (the Hilti plans, ``rigor.synthetic.floorplan``): ``walls`` (H, W) bool, rows counted from the
*bottom*, pixel (c, r) covers x in [c res, (c+1) res), y in [r res, (r+1) res) of the map frame (metres).
A field cell (i, j) (row i, column j) is centred at ``origin + (j + 0.5, i + 0.5) cell``.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class PlanField:
    """``cost`` (H, W) float32: ``min(d, truncate)^2 / truncate^2`` with ``d`` the distance (m) from the cell
    centre to the nearest wall cell; ``dist`` (H, W) float32 the untruncated distance; lower-left corner
    ``origin_m`` (2,) map metres; square ``cell_m``."""

    cost: np.ndarray
    dist: np.ndarray
    origin_m: np.ndarray
    cell_m: float
    truncate_m: float

    def cells(self, xy: np.ndarray) -> np.ndarray:
        """Map points (N, 2) metres -> continuous (row, col) cell coordinates (N, 2), cell centres integral."""
        rc = (np.asarray(xy, dtype=np.float64) - self.origin_m) / self.cell_m - 0.5
        return rc[:, ::-1]

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Bilinear distance to the nearest wall (N,) metres; outside the field: the truncation distance."""
        return ndimage.map_coordinates(self.dist, self.cells(xy).T, order=1, mode="constant",
                                       cval=self.truncate_m)


def wall_cells(walls: np.ndarray, resolution_m: float, origin_m: np.ndarray, shape: tuple[int, int],
               cell_m: float) -> np.ndarray:
    """Walls resampled to ``shape`` (rows, cols) cells of ``cell_m`` from ``origin_m``: a cell is wall if any
    plan pixel in it is (plan pixels outside the plan are free). ``cell_m`` is rounded to whole pixels."""
    f = max(1, int(round(cell_m / resolution_m)))
    c0, r0 = (np.floor(np.asarray(origin_m) / resolution_m)).astype(int)
    H, W = shape[0] * f, shape[1] * f
    out = np.zeros((H, W), dtype=bool)
    rs, cs = max(r0, 0), max(c0, 0)
    re, ce = min(r0 + H, walls.shape[0]), min(c0 + W, walls.shape[1])
    if re > rs and ce > cs:
        out[rs - r0:re - r0, cs - c0:ce - c0] = walls[rs:re, cs:ce]
    return out.reshape(shape[0], f, shape[1], f).any(axis=(1, 3))


def plan_field(walls: np.ndarray, resolution_m: float, lo_m: np.ndarray, hi_m: np.ndarray, cell_m: float,
               truncate_m: float) -> PlanField:
    """The truncated-distance field of ``walls`` over the map box [lo_m, hi_m] (2,) metres."""
    f = max(1, int(round(cell_m / resolution_m)))
    cell = f * resolution_m
    origin = np.floor(np.asarray(lo_m, dtype=np.float64) / cell) * cell
    shape = tuple(int(v) for v in np.ceil((np.asarray(hi_m) - origin) / cell).astype(int)[::-1] + 1)
    wall = wall_cells(walls, resolution_m, origin, shape, cell)
    if wall.any():
        free = np.ascontiguousarray((~wall).astype(np.uint8))
        dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float32) * np.float32(cell)
    else:
        dist = np.full(shape, np.float32(truncate_m * 10), dtype=np.float32)
    cost = (np.minimum(dist, truncate_m) / truncate_m) ** 2
    return PlanField(cost.astype(np.float32), dist, origin, float(cell), float(truncate_m))
