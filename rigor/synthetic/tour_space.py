"""The walkable space of a floor plan, for tours: a clearance map, the building's interior, a graph of places.

Plan convention as in :mod:`rigor.synthetic.floorplan` (0 = wall, bottom-left pixel = world (0, 0), rows
counted from the bottom). Walls are first grown to ``FINE_CELL_M`` cells, as the world builder grows them
(a cell is wall if any of its pixels is), so the clearance is measured to the walls the renderer draws.

* **interior**: free space reached from the plan's border through openings wider than ``FACADE_GAP_M`` is
  outside the building (the Hilti plans' facades are columns with ~1.1 m windows between them) and is
  never walked, nor is the doorway of a narrower opening;
* **clearance** ``clearance_at(xy)``: a lower bound of the distance to the nearest wall, in metres (the
  cell-centre distance transform minus 1.5 cells, which covers the cell sizes and the bilinear lookup);
* **places**: centres of ``grid_m`` cells inside the building whose clearance is at least the tour's
  clearance + 0.75 ``grid_m`` (so every point of an edge between two neighbours keeps the clearance), the
  largest 8-connected component of them; edge cost = length x (1 + ``CENTRE_WEIGHT`` x the shortfall of the
  clearance below ``PREFER_CLEAR_M``), so shortest paths keep to the middle of corridors as people do.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from rigor.synthetic.floorplan import read_plan
from rigor.synthetic.worlds import WorldError

FINE_CELL_M = 0.05  # as floorplan_world_params' cell_m: the walls the renderer extrudes
FACADE_GAP_M = 2.5  # openings narrower than this to the plan's border are windows, not ways out
PREFER_CLEAR_M = 1.5  # people keep ~1.5 m from walls where the space allows it
CENTRE_WEIGHT = 2.0


class TourError(WorldError):
    """A tour cannot be planned in the given floor plan (no walkable space, too long, bad arguments)."""


@dataclass(frozen=True)
class WalkableSpace:
    """Places of a plan: xy (M, 2) float64 world metres, clear_m (M,) their clearance, graph (M, M) csr edge
    costs; index (h, w) int64 grid cell (rows from the bottom) -> place id or -1; clear_fine (H, W) float32."""

    fine_m: float
    clear_fine: np.ndarray
    grid_m: float
    index: np.ndarray
    xy: np.ndarray
    clear_m: np.ndarray
    graph: csr_matrix

    def clearance_at(self, xy: np.ndarray) -> np.ndarray:
        """Lower bound of the distance to the nearest wall (N,) metres at world points xy (N, 2)."""
        return _lookup(self.clear_fine, self.fine_m, xy)

    def place_of(self, xy: np.ndarray) -> int:
        """Place id of the grid cell holding xy (2,), or -1 when that cell is not a place."""
        r, c = int(np.floor(xy[1] / self.grid_m)), int(np.floor(xy[0] / self.grid_m))
        if 0 <= r < self.index.shape[0] and 0 <= c < self.index.shape[1]:
            return int(self.index[r, c])
        return -1

    def shortest_from(self, place: int) -> tuple[np.ndarray, np.ndarray]:
        """Path costs (M,) and predecessors (M,) of shortest paths from ``place`` (costs, not metres)."""
        cost, pred = dijkstra(self.graph, directed=False, indices=place, return_predecessors=True)
        return cost, pred


def _lookup(clear_fine: np.ndarray, fine_m: float, xy: np.ndarray) -> np.ndarray:
    xy = np.atleast_2d(xy)
    coords = [xy[:, 1] / fine_m - 0.5, xy[:, 0] / fine_m - 0.5]
    return ndimage.map_coordinates(clear_fine, coords, order=1, mode="constant", cval=0.0)


def path_to(pred: np.ndarray, target: int) -> list[int]:
    """Places from the source of ``pred`` to ``target`` (both included)."""
    out = [int(target)]
    while pred[out[-1]] >= 0:
        out.append(int(pred[out[-1]]))
    return out[::-1]


def _fine_walls(walls: np.ndarray, resolution_m: float) -> tuple[np.ndarray, float]:
    f = max(1, int(round(FINE_CELL_M / resolution_m)))
    h, w = -(-walls.shape[0] // f), -(-walls.shape[1] // f)
    grid = np.zeros((h * f, w * f), dtype=bool)
    grid[: walls.shape[0], : walls.shape[1]] = walls
    return grid.reshape(h, f, w, f).any(axis=(1, 3)), f * resolution_m


def _interior(fine: np.ndarray, fine_m: float) -> np.ndarray:
    """The building's footprint: walls grown by half of FACADE_GAP_M (sealing narrower openings), holes filled,
    shrunk back by as much (a closing that also spans openings between thin walls)."""
    k = max(3, int(round(FACADE_GAP_M / fine_m)) | 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    grown = cv2.dilate(np.pad(fine, k).astype(np.uint8), kernel)  # padded: nothing wraps at the border
    filled = ndimage.binary_fill_holes(grown > 0).astype(np.uint8)
    return cv2.erode(filled, kernel)[k:-k, k:-k] > 0


def walkable_space(plan: str | Path, resolution_m: float, clearance_m: float, grid_m: float = 0.2
                   ) -> WalkableSpace:
    """The walkable places of a plan PNG at ``resolution_m`` m/px (see module docstring); raises TourError
    when nothing inside the building keeps ``clearance_m`` from every wall."""
    if not resolution_m > 0 or not clearance_m > 0 or not grid_m > 0:
        raise TourError(f"resolution ({resolution_m} m/px), clearance ({clearance_m} m) and grid ({grid_m} m) "
                        "must be > 0")
    fine, fine_m = _fine_walls(read_plan(plan), resolution_m)
    inside = _interior(fine, fine_m) & ~fine
    framed = np.pad(~fine, 1, constant_values=False).astype(np.uint8)  # outside the plan counts as wall
    dist = cv2.distanceTransform(framed, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    clear_fine = np.where(inside, np.maximum(dist - 1.5, 0.0) * fine_m, 0.0).astype(np.float32)
    f = max(1, int(round(grid_m / fine_m)))
    grid_m = f * fine_m
    h, w = fine.shape[0] // f, fine.shape[1] // f
    rr, cc = np.mgrid[0:h, 0:w]
    centres = np.stack([(cc.ravel() + 0.5) * grid_m, (rr.ravel() + 0.5) * grid_m], axis=1)
    ok = (_lookup(clear_fine, fine_m, centres) >= clearance_m + 0.75 * grid_m).reshape(h, w)
    labels, n = ndimage.label(ok, structure=np.ones((3, 3)))
    if n == 0:
        raise TourError(f"{plan}: no place inside the building keeps {clearance_m} m from every wall (walls "
                        f"grown to {fine_m:.2f} m cells, windows under {FACADE_GAP_M} m closed); check the plan "
                        "(0 = wall, enclosed by walls) and --floorplan-resolution-m, or lower the clearance")
    keep = labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
    return _with_graph(clear_fine, fine_m, grid_m, keep)


def _with_graph(clear_fine: np.ndarray, fine_m: float, grid_m: float, keep: np.ndarray) -> WalkableSpace:
    h, w = keep.shape
    index = np.full((h, w), -1, np.int64)
    rows, cols = np.nonzero(keep)
    index[rows, cols] = np.arange(len(rows))
    xy = np.stack([(cols + 0.5) * grid_m, (rows + 0.5) * grid_m], axis=1)
    clear = _lookup(clear_fine, fine_m, xy)
    src, dst, cost = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r2, c2 = rows + dr, cols + dc
        inb = (r2 >= 0) & (r2 < h) & (c2 >= 0) & (c2 < w)
        j = np.full(len(rows), -1, np.int64)
        j[inb] = index[r2[inb], c2[inb]]
        i = np.flatnonzero(j >= 0)
        mid = 0.5 * (clear[i] + clear[j[i]])
        length = grid_m * np.hypot(dr, dc)
        src.append(i), dst.append(j[i])
        cost.append(length * (1.0 + CENTRE_WEIGHT * np.clip(1.0 - mid / PREFER_CLEAR_M, 0.0, None)))
    graph = csr_matrix((np.concatenate(cost), (np.concatenate(src), np.concatenate(dst))), shape=(len(xy),) * 2)
    return WalkableSpace(fine_m, clear_fine, grid_m, index, xy, clear, graph)
