"""Ground-truth point cloud: the static surfaces a LiDAR carried along the walk would record.

1. Visibility (:class:`SeenVoxels`): voxels (``voxel_m``, 0.1 m) holding a ray hit within ``max_range_m``
   (15 m) of a panorama are seen. The capture writer adds every rendered panorama's static hits (people
   occlude, as for a real LiDAR) and, for panoramas narrower than 1024 px, a static cast at 1024 x 512 so
   the cloud's coverage does not depend on the capture's resolution.
2. Sampling: every triangle is sampled on a jittered lattice of ``spacing_m`` (seeded: one sample per
   lattice cell, so the density is even, not clumped); samples in seen voxels are kept, coloured with the
   renderer's texture. The cloud is thus drawn from the *mesh*, independent of the rendered ranges.
3. Bound: if more than ``max_points`` survive, the spacing grows by sqrt(count / max_points) and the
   sampling is redone (still even, just coarser).
"""
from __future__ import annotations

import logging

import numpy as np

from rigor.synthetic.raycast import Renderer, equirect_dirs_flat, rotate_dirs

log = logging.getLogger(__name__)
_OFF = 1 << 20


def voxel_keys(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """(N, 3) world points -> (N,) int64 voxel keys (21 bits per axis, +-1e6 voxels)."""
    ijk = np.floor(points / voxel_m).astype(np.int64) + _OFF
    return (ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2]


class SeenVoxels:
    """Accumulates the voxels (``voxel_m``) hit by rays within ``max_range_m`` of their origin."""

    def __init__(self, voxel_m: float = 0.1, max_range_m: float = 15.0) -> None:
        self.voxel_m, self.max_range_m = float(voxel_m), float(max_range_m)
        self._parts: list[np.ndarray] = []
        self._keys = np.zeros(0, dtype=np.int64)

    def add(self, origin: np.ndarray, dirs: np.ndarray, range_m: np.ndarray) -> None:
        """origin (3,), unit dirs (N, 3), range (N,) (NaN/inf = miss; exclude people before calling)."""
        r = np.asarray(range_m, dtype=np.float64).ravel()
        ok = r <= self.max_range_m
        self._parts.append(np.unique(voxel_keys(np.asarray(origin) + dirs[ok] * r[ok, None], self.voxel_m)))
        if len(self._parts) >= 16:
            self._merge()

    def add_pano(self, renderer: Renderer, T_world_pano: np.ndarray, width: int) -> None:
        """Cast a static-only equirect (width x width/2) from a panorama pose and add its hits."""
        T = np.asarray(T_world_pano, dtype=np.float64)
        d = rotate_dirs(equirect_dirs_flat(int(width), int(width) // 2), T[:3, :3])
        self.add(T[:3, 3], d, renderer.static_range(np.broadcast_to(T[:3, 3], d.shape), d))

    def _merge(self) -> None:
        self._keys = np.unique(np.concatenate([self._keys, *self._parts]))
        self._parts = []

    def keys(self) -> np.ndarray:
        """Sorted unique int64 voxel keys seen so far."""
        self._merge()
        return self._keys


def _voxel_centres(keys: np.ndarray, voxel_m: float) -> np.ndarray:
    mask = (1 << 21) - 1
    ijk = np.stack([(keys >> 42) & mask, (keys >> 21) & mask, keys & mask], axis=1) - _OFF
    return (ijk + 0.5) * voxel_m


def _touches(tri: np.ndarray, coarse: np.ndarray, coarse_m: float) -> bool:
    """Whether the triangle's bounding box overlaps any seen coarse cell (a cheap pre-test)."""
    lo, hi = np.floor(tri.min(0) / coarse_m).astype(int), np.floor(tri.max(0) / coarse_m).astype(int)
    axes = [np.arange(a, b + 1) for a, b in zip(lo, hi)]
    cells = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    k = voxel_keys((cells + 0.5) * coarse_m, coarse_m)
    pos = np.minimum(np.searchsorted(coarse, k), len(coarse) - 1)
    return bool(np.any(coarse[pos] == k))


def _triangle_samples(tri: np.ndarray, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """Jittered-lattice samples (M, 3) of one triangle (3, 3), lattice on the edges of its widest angle."""
    ang = []
    for k in range(3):
        e1, e2 = tri[(k + 1) % 3] - tri[k], tri[(k + 2) % 3] - tri[k]
        ang.append(np.dot(e1, e2) / (np.linalg.norm(e1) * np.linalg.norm(e2) + 1e-300))
    k = int(np.argmin(ang))
    o, e1, e2 = tri[k], tri[(k + 1) % 3] - tri[k], tri[(k + 2) % 3] - tri[k]
    n1 = max(1, int(np.ceil(np.linalg.norm(e1) / spacing)))
    n2 = max(1, int(np.ceil(np.linalg.norm(e2) / spacing)))
    i, j = np.meshgrid(np.arange(n1), np.arange(n2), indexing="ij")
    u = (i.ravel() + rng.random(n1 * n2)) / n1
    v = (j.ravel() + rng.random(n1 * n2)) / n2
    keep = u + v <= 1.0
    u, v = u[keep], v[keep]
    return o + u[:, None] * e1 + v[:, None] * e2


def sample_seen_surfaces(renderer: Renderer, seen: np.ndarray, *, spacing_m: float, voxel_m: float,
                         seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Even samples of the static mesh inside seen voxels: points (M, 3) float64, colours (M, 3) uint8."""
    world = renderer.world
    pts_out, prim_out = [], []
    coarse_m = 10 * voxel_m
    coarse = np.unique(voxel_keys(_voxel_centres(seen, voxel_m), coarse_m))
    for f, tri in enumerate(world.vertices[world.triangles]):
        if not _touches(tri, coarse, coarse_m):
            continue
        s = _triangle_samples(tri, spacing_m, np.random.default_rng([seed, 11, f]))  # own stream per triangle
        k = voxel_keys(s, voxel_m)
        pos = np.searchsorted(seen, k)
        hit = seen[np.minimum(pos, len(seen) - 1)] == k
        if hit.any():
            pts_out.append(s[hit])
            prim_out.append(np.full(int(hit.sum()), f, dtype=np.int64))
    if not pts_out:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.uint8)
    pts, prim = np.concatenate(pts_out), np.concatenate(prim_out)
    return pts, renderer.surface_colors(prim, pts)


def gt_cloud(renderer: Renderer, seen: SeenVoxels, *, spacing_m: float = 0.015, max_points: int = 4_000_000,
             seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The ground-truth cloud of a walk (see module docstring): (M, 3) float64 points, (M, 3) uint8."""
    keys = seen.keys()
    pts, cols = sample_seen_surfaces(renderer, keys, spacing_m=spacing_m, voxel_m=seen.voxel_m, seed=seed)
    if len(pts) > max_points:
        spacing_m *= 1.01 * np.sqrt(len(pts) / max_points)
        log.info("GT cloud: %d points > %d, resampling at %.4f m", len(pts), max_points, spacing_m)
        pts, cols = sample_seen_surfaces(renderer, keys, spacing_m=spacing_m, voxel_m=seen.voxel_m, seed=seed)
    log.info("GT cloud: %d points at %.3f m spacing from %d seen voxels", len(pts), spacing_m, len(keys))
    return pts, cols
