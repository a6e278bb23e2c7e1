"""Voxel-occupancy cleanup of the fused cloud (paper §3.5 "5 cm occupancy-support cleanup"; the authors' code).

Voxel index ``floor(p / voxel)``. A voxel is kept iff it holds ``>= min_points`` points and at least
``min_neighbors`` occupied voxels lie in its 3x3x3 neighbourhood (26-connectivity, counting itself).
All points of a kept voxel are kept (no downsampling). Vectorised: shifted integer voxel coordinates are
hashed to one int64 key, occupied keys found by sorting, the 27 neighbours and each point's voxel looked
up in a dense per-voxel byte table when the grid is small enough (:func:`dense_table`), else with
``searchsorted`` (same results).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rigor.config.stages import FusionConfig
from rigor.core.records import JsonRecord
from rigor.errors import RigorError

_OFFSETS = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3)


CHUNK_POINTS = 1 << 20
DENSE_MIN_VOXELS = 1 << 24  # a dense per-voxel table of up to this many bytes is always fine ...
DENSE_BYTES_PER_POINT = 16  # ... and up to this many bytes per input point (else sorted-key lookups)

def voxel_grid(lo: np.ndarray, hi: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Hashing grid for points within [lo, hi] (3,): origin (3,) int64 voxel index (one-voxel margin) and
    dims (3,) int64, so that every neighbour of an occupied voxel has a valid, unique key."""
    origin = np.floor(np.asarray(lo, dtype=np.float64) / voxel_m).astype(np.int64) - 1
    dims = np.floor(np.asarray(hi, dtype=np.float64) / voxel_m).astype(np.int64) - origin + 2
    if float(np.prod(dims.astype(np.float64))) >= 2.0 ** 62:
        raise RigorError(f"point cloud extent {dims * voxel_m} m is too large for {voxel_m} m voxels; "
                         "check the reconstruction scale or raise fusion.cleanup_voxel_m")
    return origin, dims


def voxel_keys(points: np.ndarray, voxel_m: float, origin: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """int64 key of ``floor(p / voxel)`` for finite points (N, 3) on the grid of :func:`voxel_grid`,
    computed in chunks (transient memory independent of N)."""
    points = np.asarray(points)
    return voxel_keys_xyz(points[:, 0], points[:, 1], points[:, 2], voxel_m, origin, dims)


def voxel_keys_xyz(x: np.ndarray, y: np.ndarray, z: np.ndarray, voxel_m: float, origin: np.ndarray,
                   dims: np.ndarray) -> np.ndarray:
    """:func:`voxel_keys` from the coordinate columns (N,) each (strided views are fine): one column at a
    time, as numpy is slow on a length-3 last axis; the same integer keys."""
    keys = np.empty(len(x), dtype=np.int64)
    for a in range(0, len(x), CHUNK_POINTS):
        k = keys[a:a + CHUNK_POINTS]
        for axis, col in enumerate((x, y, z)):
            t = col[a:a + CHUNK_POINTS].astype(np.float64)
            t /= voxel_m
            v = np.floor(t, out=t).astype(np.int64)
            v -= origin[axis]
            if axis == 0:
                k[:] = v
            else:
                k *= dims[axis]
                k += v
    return keys


def dense_table(dims: np.ndarray, n_points: int) -> np.ndarray | None:
    """A zeroed (prod(dims),) uint8 table indexed by voxel key, or None when it would take more than
    ``max(DENSE_MIN_VOXELS, DENSE_BYTES_PER_POINT x n_points)`` bytes (then the sorted-key lookups are used)."""
    n = int(np.prod(dims.astype(np.float64)))
    return np.zeros(n, dtype=np.uint8) if n <= max(DENSE_MIN_VOXELS, DENSE_BYTES_PER_POINT * n_points) else None


def occupied_voxels(sorted_keys: np.ndarray, dims: np.ndarray, cfg: FusionConfig,
                    table: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """From the sorted keys of all points: occupied voxel keys (V,) and whether each is kept (V,) bool.
    With a zeroed :func:`dense_table` the 27 neighbours are looked up in it (same counts; the table is
    left marking the occupied voxels), else by binary search in the occupied keys."""
    start = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    occ = sorted_keys[start]
    counts = np.diff(np.r_[start, len(sorted_keys)])
    strides = np.array([dims[1] * dims[2], dims[2], 1], dtype=np.int64)
    neighbours = np.zeros(len(occ), dtype=np.int64)
    if table is not None:
        table[occ] = 1
        near = np.zeros(len(occ), dtype=np.uint8)  # <= 27
        q = np.empty_like(occ)
        for off in _OFFSETS @ strides:
            near += table[np.add(occ, off, out=q)]
        neighbours[:] = near
    else:
        neighbours = _sparse_neighbours(occ, strides)
    return occ, (counts >= cfg.cleanup_min_points) & (neighbours >= cfg.cleanup_min_neighbors)


def _sparse_neighbours(occ: np.ndarray, strides: np.ndarray) -> np.ndarray:
    """Occupied voxels (V,) int64 in the 3x3x3 neighbourhood of each of the sorted unique keys ``occ``.
    Per (dx, dy) column one binary search for ``key - 1``: the next three occupied keys that are
    ``<= key + 1`` are exactly the occupied ones of (dz = -1, 0, 1) (9 searches instead of 27)."""
    V = len(occ)
    neighbours = np.zeros(V, dtype=np.int64)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            centre = occ + (dx * strides[0] + dy * strides[1])
            first = np.searchsorted(occ, centre - 1)
            for k in range(3):
                at = first + k
                neighbours += (at < V) & (occ[np.minimum(at, V - 1)] <= centre + 1)
    return neighbours


def kept_table(table: np.ndarray | None, occ: np.ndarray, voxel_ok: np.ndarray) -> np.ndarray | None:
    """Reuse a :func:`dense_table` (any content) as the per-key keep flag of the kept occupied voxels."""
    if table is not None:
        table[:] = 0
        table[occ[voxel_ok]] = 1
    return table


def keep_from_keys(keys: np.ndarray, occ: np.ndarray, voxel_ok: np.ndarray,
                   table: np.ndarray | None = None) -> np.ndarray:
    """Per-point keep mask (N,) bool from point keys and the kept occupied voxels (or their
    :func:`kept_table`)."""
    if table is not None:
        return table[keys].view(bool)
    return voxel_ok[np.searchsorted(occ, keys)]


def occupancy_cleanup(points: np.ndarray, colors: np.ndarray | None, cfg: FusionConfig) -> np.ndarray:
    """Keep mask (N,) bool of the occupancy rule. ``points`` (N, 3) world metres; ``colors`` (N, 3) uint8 or
    None, not used by the rule (accepted so the call mirrors the stored cloud; its length is checked).
    Non-finite points are never kept."""
    return occupancy_cleanup_with_stats(points, colors, cfg)[0]


def occupancy_cleanup_with_stats(points: np.ndarray, colors: np.ndarray | None,
                                 cfg: FusionConfig) -> tuple[np.ndarray, FusionStats]:
    """:func:`occupancy_cleanup` plus its :class:`FusionStats`."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise RigorError(f"cleanup needs (N, 3) points, got {points.shape}")
    if colors is not None and len(colors) != len(points):
        raise RigorError(f"cleanup got {len(points)} points but {len(colors)} colours")
    keep = np.zeros(len(points), dtype=bool)
    finite = finite_rows(points)
    occ, ok = np.empty(0, np.int64), np.empty(0, bool)
    if finite.any():
        p = points if finite.all() else points[finite]
        origin, dims = voxel_grid(column_min(p), column_max(p), cfg.cleanup_voxel_m)
        keys = voxel_keys(p, cfg.cleanup_voxel_m, origin, dims)
        table = dense_table(dims, len(keys))
        occ, ok = occupied_voxels(np.sort(keys), dims, cfg, table)
        keep[finite] = keep_from_keys(keys, occ, ok, kept_table(table, occ, ok))
    kept = points[keep]
    return keep, cleanup_stats(len(points), kept, len(occ), int(ok.sum()), cfg)


@dataclass(frozen=True)
class FusionStats(JsonRecord):
    """Counts of one cleanup: input/kept/removed points, occupied voxels before/after, the rule's parameters
    (``voxel_m`` metres), the kept points' bounds (world metres; None when nothing is kept) and, for a
    fused cloud, the number of blocks that contributed (None for a cleanup on its own)."""

    n_input: int
    n_kept: int
    n_removed: int
    voxels_input: int
    voxels_kept: int
    voxel_m: float
    min_points: int
    min_neighbors: int
    bounds_min: tuple[float, float, float] | None
    bounds_max: tuple[float, float, float] | None
    n_blocks: int | None = None


def cleanup_stats(n_input: int, kept: np.ndarray, voxels_input: int, voxels_kept: int,
                  cfg: FusionConfig) -> FusionStats:
    """The :class:`FusionStats` of a cleanup of ``n_input`` points that kept ``kept`` (M, 3)."""
    n_kept = int(len(kept))
    return FusionStats(int(n_input), n_kept, int(n_input) - n_kept, int(voxels_input), int(voxels_kept),
                       cfg.cleanup_voxel_m, cfg.cleanup_min_points, cfg.cleanup_min_neighbors,
                       tuple(column_min(kept).astype(float).tolist()) if n_kept else None,
                       tuple(column_max(kept).astype(float).tolist()) if n_kept else None)


def column_min(points: np.ndarray) -> np.ndarray:
    """``points.min(axis=0)`` of (N, 3) points, one column at a time (~10x faster; the same values)."""
    return np.array([points[:, i].min() for i in range(points.shape[1])], dtype=points.dtype)


def column_max(points: np.ndarray) -> np.ndarray:
    """``points.max(axis=0)`` of (N, 3) points, one column at a time (~10x faster; the same values)."""
    return np.array([points[:, i].max() for i in range(points.shape[1])], dtype=points.dtype)


def finite_rows(points: np.ndarray) -> np.ndarray:
    """``np.isfinite(points).all(axis=1)`` of (N, 3) points, one column at a time (the same mask)."""
    out = np.isfinite(points[:, 0])
    for i in range(1, points.shape[1]):
        out &= np.isfinite(points[:, i])
    return out
