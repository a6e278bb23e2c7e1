"""Owner-point fusion (paper §3.5; the authors' code) and streaming accumulation to disk.

Per block: the confidence threshold is ``coef x mean(conf)`` over the **whole** block (all views, masked
zeros included), applied to the views the block owns only (each global view has exactly one owner, so no
view is fused twice). ``round(sample_ratio x n)`` of the n eligible pixels (conf >= thr, conf > min_conf,
finite positive depth) are sampled uniformly without replacement (:func:`sample_eligible`) with a generator
seeded by ``SeedSequence([seed, block_index])``, then
back-projected with the block's predicted K and (repaired) poses and moved to the world by the block's
``G`` from the pose graph. Only sampled pixels are back-projected.

:class:`StreamingFusion` appends each block's points to one raw file in the PLY vertex layout, so memory
does not grow with the number of blocks; ``finalize`` runs the occupancy cleanup over all points (one
pass, memory proportional to the output cloud) and returns the kept points; the ``fuse`` unit stores them.
"""
from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import numpy as np

from rigor.config.stages import FusionConfig
from rigor.core.numerics import nth_true, unravel_3d
from rigor.errors import PredictionError, RigorError
from rigor.geometry.sim3 import Sim3
from rigor.method.blocks import Block
from rigor.method.fuse.cleanup import (CHUNK_POINTS, FusionStats, cleanup_stats, column_max, column_min,
                                       dense_table, finite_rows, keep_from_keys, kept_table, occupied_voxels,
                                       voxel_grid, voxel_keys_xyz)

log = logging.getLogger(__name__)

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes; the unit key
# covers every config section listed here.
VERSION = "2"  # 2: the sampler draws pixels (sample_eligible) instead of permuting all eligible ones
CONFIG_SECTIONS = ("fusion",)

VERTEX = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])


def owned_local(block: Block) -> range:
    """The block's owned views as local indices into its prediction arrays."""
    return range(block.own_start - block.start, block.own_stop - block.start)


def fusion_threshold(conf: np.ndarray, cfg: FusionConfig) -> float:
    """``coef x mean(conf)`` over every pixel of every view of the block (non-finite counted as 0)."""
    c = np.asarray(conf)
    mean = c.mean(dtype=np.float64)  # finite iff every value is (a float64 sum of float32 cannot overflow)
    if not np.isfinite(mean):
        mean = np.where(np.isfinite(c), c, 0.0).mean(dtype=np.float64)
    return float(cfg.conf_threshold_coef * mean)


def block_rng(cfg: FusionConfig, block_index: int) -> np.random.Generator:
    """The block's sampler: deterministic per (seed, block index), independent across blocks."""
    return np.random.default_rng(np.random.SeedSequence([int(cfg.seed), int(block_index)]))


DRAW_MAX_RATIO = 0.25  # above this kept fraction of the eligible pixels, a permutation is cheaper than draws


def sample_eligible(eligible: np.ndarray, n_keep: int, rng: np.random.Generator) -> np.ndarray:
    """Flat indices (n_keep,) int64, sorted, of ``n_keep`` distinct True pixels of ``eligible`` (any shape),
    every such subset equally likely; raises ValueError when fewer pixels are True.

    Pixels are drawn uniformly over the whole mask and the eligible ones kept (iid uniform over the
    eligible pixels), repeated until ``n_keep`` are distinct, then the surplus is dropped at random: by
    symmetry a uniform subset, for O(n_keep) random numbers and no index of every eligible pixel (a
    permutation of all of them cost ~1/4 of the fusion). Above ``DRAW_MAX_RATIO`` of the eligible pixels,
    a permutation of them (``rng.choice``) instead."""
    flat_mask = np.ascontiguousarray(eligible).reshape(-1)
    n_eligible = int(np.count_nonzero(flat_mask))
    if n_keep > n_eligible:
        raise ValueError(f"cannot sample {n_keep} of {n_eligible} eligible pixels")
    if n_keep == 0:
        return np.zeros(0, dtype=np.int64)
    if n_keep > DRAW_MAX_RATIO * n_eligible:
        return nth_true(flat_mask, np.sort(rng.choice(n_eligible, size=n_keep, replace=False)))
    picks = np.zeros(0, dtype=np.int64)
    while len(picks) < n_keep:
        need = n_keep - len(picks)
        draws = rng.integers(0, flat_mask.size, size=int(1.1 * need * flat_mask.size / n_eligible) + 64)
        picks = np.sort(np.concatenate([picks, draws[flat_mask[draws]]]))
        picks = picks[np.r_[True, picks[1:] != picks[:-1]]]  # distinct (np.union1d is ~30x slower here)
    if len(picks) > n_keep:
        picks = np.delete(picks, rng.choice(len(picks), size=len(picks) - n_keep, replace=False))
    return picks


def owner_points(depth: np.ndarray, conf: np.ndarray, K: np.ndarray, T_block_cam: np.ndarray,
                 images: np.ndarray, owned: range | tuple[int, int], G: Sim3, block_index: int,
                 cfg: FusionConfig) -> tuple[np.ndarray, np.ndarray]:
    """World points and colours a block contributes.

    ``depth``, ``conf`` (N, h, w) float32 (z-depth, block units); ``K`` (N, 3, 3); ``T_block_cam`` (N, 4, 4)
    camera-to-block (rig-repaired); ``images`` (N, h, w, 3) uint8; ``owned`` local view range; ``G`` block ->
    world. Returns points (M, 3) float32 world and colours (M, 3) uint8, in (view, row, column) order.
    """
    N, h, w = depth.shape
    if conf.shape != depth.shape or images.shape[:3] != depth.shape or K.shape != (N, 3, 3) or T_block_cam.shape != (N, 4, 4):
        raise PredictionError(f"block {block_index}: fusion inputs disagree in shape "
                              f"(depth {depth.shape}, conf {conf.shape}, images {images.shape}, K {K.shape})")
    lo, hi = (owned.start, owned.stop) if isinstance(owned, range) else owned
    if not 0 <= lo <= hi <= N:
        raise RigorError(f"block {block_index}: owned views [{lo}, {hi}) outside its {N} views")
    eligible = _eligible(conf[lo:hi], depth[lo:hi], fusion_threshold(conf, cfg), cfg.min_conf)
    n_keep = int(round(cfg.sample_ratio * int(np.count_nonzero(eligible))))
    flat = sample_eligible(eligible, n_keep, block_rng(cfg, block_index))  # (view, row, column) order
    v, r, col = unravel_3d(flat, eligible.shape)
    v = v + lo
    at = flat + lo * h * w  # flat pixel index into the block's (N, h, w) maps
    d_m = depth.reshape(-1)[at] if depth.flags.c_contiguous else depth[v, r, col]
    X_block = _block_points(np.linalg.inv(np.asarray(K, dtype=np.float64)), T_block_cam, v, r, col,
                            d_m.astype(np.float64))
    rgb = images.reshape(-1, 3)[at] if images.flags.c_contiguous else images[v, r, col]
    return G.apply(X_block).astype(np.float32), np.ascontiguousarray(rgb, dtype=np.uint8)


def _eligible(c: np.ndarray, d: np.ndarray, thr: float, min_conf: float) -> np.ndarray:
    """(n, h, w) bool ``conf >= thr & conf > min_conf & depth finite & depth > 0``, view by view into
    preallocated buffers. ``conf > min_conf`` is implied (and skipped) when ``thr > min_conf`` in both
    float64 and float32, whichever precision numpy compares a float32 map with a Python float in."""
    out = np.empty(c.shape, dtype=bool)
    tmp = np.empty(c.shape[1:], dtype=bool)
    check_min = not (thr > min_conf and np.float32(thr) > np.float32(min_conf))
    with np.errstate(invalid="ignore"):
        for k in range(len(c)):
            m = out[k]
            np.greater_equal(c[k], thr, out=m)
            if check_min:
                m &= np.greater(c[k], min_conf, out=tmp)
            m &= np.isfinite(d[k], out=tmp)
            m &= np.greater(d[k], 0, out=tmp)
    return out


def _block_points(Kinv: np.ndarray, T: np.ndarray, v: np.ndarray, r: np.ndarray, col: np.ndarray,
                  d: np.ndarray) -> np.ndarray:
    """Block-frame points (M, 3) ``R_v K_v^-1 [col, r, 1] d + t_v`` of pixels of views ``v`` (sorted).

    ``Kinv`` (N, 3, 3) float64, ``T`` (N, 4, 4); ``d`` (M,) float64. One pass per view with that view's
    coefficients as scalars; each 3-term sum is added in the order numpy's ``einsum("mij,mj->mi")`` uses
    ((j0 + j2) + j1), so the points equal the per-point einsum formulation bit for bit.
    """
    out = np.empty((len(d), 3))
    bounds = np.searchsorted(v, np.arange(len(T) + 1))
    for k in np.flatnonzero(np.diff(bounds)):
        sl = slice(bounds[k], bounds[k + 1])
        u, y, z = col[sl].astype(np.float64), r[sl].astype(np.float64), d[sl]
        A, R, t = Kinv[k], T[k, :3, :3], T[k, :3, 3]
        cam = [(A[i, 0] * u + A[i, 2] * 1.0 + A[i, 1] * y) * z for i in range(3)]
        for i in range(3):
            out[sl, i] = (R[i, 0] * cam[0] + R[i, 2] * cam[2]) + R[i, 1] * cam[1] + t[i]
    return out


class StreamingFusion:
    """Accumulate fused points on disk: ``add`` per block, then ``finalize`` once.

    ``tmp_dir`` holds ``points.raw`` (the PLY vertex layout, 15 bytes per point). ``finalize`` reads it in
    chunks: peak memory is about 17 bytes per input point (keys + sort) or the output cloud, whichever is
    larger; never the per-block arrays."""

    def __init__(self, tmp_dir: str | Path):
        self.tmp_dir = Path(tmp_dir)
        self.tmp_dir.mkdir(parents=True, exist_ok=True)
        self.raw_path = self.tmp_dir / "points.raw"
        self.raw_path.write_bytes(b"")
        self.n_points = 0
        self.n_blocks = 0
        self._lo = np.full(3, np.inf)
        self._hi = np.full(3, -np.inf)

    def add(self, points: np.ndarray, colors: np.ndarray) -> None:
        """Append (M, 3) float points and (M, 3) uint8 colours."""
        if points.ndim != 2 or points.shape[1] != 3 or colors.shape != points.shape:
            raise RigorError(f"fusion add needs matching (M, 3) points and colours, got {points.shape}, {colors.shape}")
        rec = np.empty(len(points), dtype=VERTEX)
        rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
        rec["red"], rec["green"], rec["blue"] = colors[:, 0], colors[:, 1], colors[:, 2]
        f = finite_rows(points)
        fin = points if f.all() else points[f]
        if len(fin):
            self._lo = np.minimum(self._lo, column_min(fin))
            self._hi = np.maximum(self._hi, column_max(fin))
        with open(self.raw_path, "ab") as f:
            f.write(rec.tobytes())
        self.n_points += len(points)
        self.n_blocks += 1

    def _chunks(self):
        """Yield (offset, records) over the raw file in chunks of ``CHUNK_POINTS`` points."""
        with open(self.raw_path, "rb") as f:
            off = 0
            while off < self.n_points:
                rec = np.fromfile(f, dtype=VERTEX, count=min(CHUNK_POINTS, self.n_points - off))
                yield off, rec
                off += len(rec)

    def _voxelise(self, cfg: FusionConfig):
        """First pass over the raw file: voxel keys (n,) int64 (0 where not finite), finite mask (n,), the
        occupied voxels and their keep flags (:func:`rigor.method.fuse.cleanup.occupied_voxels`) and the dense table
        (or None) that marks the occupied voxels."""
        n = self.n_points
        finite = np.zeros(n, dtype=bool)
        keys = np.zeros(n, dtype=np.int64)
        occ, ok, table = np.empty(0, np.int64), np.empty(0, bool), None
        if not np.isfinite(self._lo).all():
            return keys, finite, occ, ok, table
        origin, dims = voxel_grid(self._lo, self._hi, cfg.cleanup_voxel_m)
        for off, rec in self._chunks():
            x, y, z = rec["x"], rec["y"], rec["z"]
            f = np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
            finite[off:off + len(rec)] = f
            if f.all():
                keys[off:off + len(rec)] = voxel_keys_xyz(x, y, z, cfg.cleanup_voxel_m, origin, dims)
            else:
                keys[off:off + len(rec)][f] = voxel_keys_xyz(x[f], y[f], z[f], cfg.cleanup_voxel_m, origin, dims)
        sorted_keys = keys[finite]
        sorted_keys.sort()
        table = dense_table(dims, len(sorted_keys))
        occ, ok = occupied_voxels(sorted_keys, dims, cfg, table)
        return keys, finite, occ, ok, table

    def finalize(self, cfg: FusionConfig) -> tuple[np.ndarray, np.ndarray, FusionStats]:
        """Occupancy cleanup over all added points. Returns the kept points (M, 3) float32 in the world
        frame, their colours (M, 3) uint8 and the cleanup's :class:`FusionStats` (with ``n_blocks``)."""
        n = self.n_points
        keys, finite, occ, ok, table = self._voxelise(cfg)
        keep = finite.copy()
        if len(occ):
            table = kept_table(table, occ, ok)
            for a in range(0, n, CHUNK_POINTS):
                keep[a:a + CHUNK_POINTS] &= keep_from_keys(keys[a:a + CHUNK_POINTS], occ, ok, table)
        del keys, finite, table
        pts = np.empty((int(keep.sum()), 3), dtype=np.float32)
        cols = np.empty((len(pts), 3), dtype=np.uint8)
        at = 0
        for off, rec in self._chunks():
            m = keep[off:off + len(rec)]
            k = int(np.count_nonzero(m))
            for out, names in ((pts, ("x", "y", "z")), (cols, ("red", "green", "blue"))):
                for i, name in enumerate(names):  # field by field: much faster than rec[m] on 15-byte records
                    out[at:at + k, i] = rec[name][m]
            at += k
        stats = replace(cleanup_stats(n, pts, len(occ), int(ok.sum()), cfg), n_blocks=self.n_blocks)
        log.info("fusion: %d blocks, %d points -> %d after cleanup", self.n_blocks, n, stats.n_kept)
        self.raw_path.unlink(missing_ok=True)
        return pts, cols, stats
