"""Voxel-occupancy cleanup of the fused cloud (paper §3.5 "5 cm occupancy-support cleanup"; reference §9).

Voxel index ``floor(p / voxel)``. A voxel is kept iff it holds ``>= min_points`` points and at least
``min_neighbors`` occupied voxels lie in its 3x3x3 neighbourhood (26-connectivity, counting itself).
All points of a kept voxel are kept (no downsampling). Vectorised: shifted integer voxel coordinates are
hashed to one int64 key, occupied keys found with ``np.unique``, the 27 neighbours looked up with
``searchsorted``.
"""
from __future__ import annotations

import numpy as np

from rigor.config.stages import FusionConfig
from rigor.errors import RigorError

_OFFSETS = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3)


CHUNK_POINTS = 1 << 20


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
    keys = np.empty(len(points), dtype=np.int64)
    for a in range(0, len(points), CHUNK_POINTS):
        v = np.floor(points[a:a + CHUNK_POINTS].astype(np.float64) / voxel_m).astype(np.int64) - origin
        keys[a:a + CHUNK_POINTS] = (v[:, 0] * dims[1] + v[:, 1]) * dims[2] + v[:, 2]
    return keys


def occupied_voxels(sorted_keys: np.ndarray, dims: np.ndarray, cfg: FusionConfig) -> tuple[np.ndarray, np.ndarray]:
    """From the sorted keys of all points: occupied voxel keys (V,) and whether each is kept (V,) bool."""
    start = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    occ = sorted_keys[start]
    counts = np.diff(np.r_[start, len(sorted_keys)])
    strides = np.array([dims[1] * dims[2], dims[2], 1], dtype=np.int64)
    neighbours = np.zeros(len(occ), dtype=np.int64)
    for off in _OFFSETS @ strides:
        q = occ + off
        pos = np.minimum(np.searchsorted(occ, q), len(occ) - 1)
        neighbours += occ[pos] == q
    return occ, (counts >= cfg.cleanup_min_points) & (neighbours >= cfg.cleanup_min_neighbors)


def keep_from_keys(keys: np.ndarray, occ: np.ndarray, voxel_ok: np.ndarray) -> np.ndarray:
    """Per-point keep mask (N,) bool from point keys and the kept occupied voxels."""
    return voxel_ok[np.searchsorted(occ, keys)]


def occupancy_cleanup(points: np.ndarray, colors: np.ndarray | None, cfg: FusionConfig) -> np.ndarray:
    """Keep mask (N,) bool of the occupancy rule. ``points`` (N, 3) world metres; ``colors`` (N, 3) uint8 or
    None, not used by the rule (accepted so the call mirrors the stored cloud; its length is checked).
    Non-finite points are never kept."""
    return occupancy_cleanup_with_stats(points, colors, cfg)[0]


def occupancy_cleanup_with_stats(points: np.ndarray, colors: np.ndarray | None,
                                 cfg: FusionConfig) -> tuple[np.ndarray, dict]:
    """:func:`occupancy_cleanup` plus JSON stats (:func:`cleanup_stats`)."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise RigorError(f"cleanup needs (N, 3) points, got {points.shape}")
    if colors is not None and len(colors) != len(points):
        raise RigorError(f"cleanup got {len(points)} points but {len(colors)} colours")
    keep = np.zeros(len(points), dtype=bool)
    finite = np.isfinite(points).all(axis=1)
    occ, ok = np.empty(0, np.int64), np.empty(0, bool)
    if finite.any():
        p = points[finite]
        origin, dims = voxel_grid(p.min(axis=0), p.max(axis=0), cfg.cleanup_voxel_m)
        keys = voxel_keys(p, cfg.cleanup_voxel_m, origin, dims)
        occ, ok = occupied_voxels(np.sort(keys), dims, cfg)
        keep[finite] = keep_from_keys(keys, occ, ok)
    kept = points[keep]
    return keep, cleanup_stats(len(points), kept, len(occ), int(ok.sum()), cfg)


def cleanup_stats(n_input: int, kept: np.ndarray, voxels_input: int, voxels_kept: int, cfg: FusionConfig) -> dict:
    """Input/kept/removed counts, occupied voxels before/after, bounds of the kept points (JSON)."""
    n_kept = int(len(kept))
    return {"n_input": int(n_input), "n_kept": n_kept, "n_removed": int(n_input) - n_kept,
            "voxels_input": int(voxels_input), "voxels_kept": int(voxels_kept), "voxel_m": cfg.cleanup_voxel_m,
            "min_points": cfg.cleanup_min_points, "min_neighbors": cfg.cleanup_min_neighbors,
            "bounds_min": kept.min(axis=0).astype(float).tolist() if n_kept else None,
            "bounds_max": kept.max(axis=0).astype(float).tolist() if n_kept else None}
