"""Owner-point fusion (paper §3.5; reference §3 and §9) and streaming accumulation to disk.

Per block: the confidence threshold is ``coef x mean(conf)`` over the **whole** block (all views, masked
zeros included), applied to the views the block owns only (each global view has exactly one owner, so no
view is fused twice). Eligible pixels (conf >= thr, conf > min_conf, finite positive depth) are sampled
uniformly at ``sample_ratio`` with a generator seeded by ``SeedSequence([seed, block_index])``, then
back-projected with the block's predicted K and (repaired) poses and moved to the world by the block's
``G`` from the pose graph. Only sampled pixels are back-projected.

:class:`StreamingFusion` appends each block's points to one raw file in the PLY vertex layout, so memory
does not grow with the number of blocks; ``finalize`` runs the occupancy cleanup over all points (one
pass, memory proportional to the output cloud) and writes the PLY.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from rigor.blocks import Block
from rigor.cleanup import CHUNK_POINTS, cleanup_stats, keep_from_keys, occupied_voxels, voxel_grid, voxel_keys
from rigor.config.stages import FusionConfig
from rigor.errors import PredictionError, RigorError
from rigor.geometry.sim3 import Sim3
from rigor.io.ply import write_ply

log = logging.getLogger(__name__)

VERTEX = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])


def owned_local(block: Block) -> range:
    """The block's owned views as local indices into its prediction arrays."""
    return range(block.own_start - block.start, block.own_stop - block.start)


def fusion_threshold(conf: np.ndarray, cfg: FusionConfig) -> float:
    """``coef x mean(conf)`` over every pixel of every view of the block (non-finite counted as 0)."""
    c = np.asarray(conf)
    finite = np.isfinite(c)
    mean = c.mean(dtype=np.float64) if finite.all() else np.where(finite, c, 0.0).mean(dtype=np.float64)
    return float(cfg.conf_threshold_coef * mean)


def block_rng(cfg: FusionConfig, block_index: int) -> np.random.Generator:
    """The block's sampler: deterministic per (seed, block index), independent across blocks."""
    return np.random.default_rng(np.random.SeedSequence([int(cfg.seed), int(block_index)]))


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
    thr = fusion_threshold(conf, cfg)
    c, d = conf[lo:hi], depth[lo:hi]
    eligible = (c >= thr) & (c > cfg.min_conf) & np.isfinite(d) & (d > 0)
    flat = np.flatnonzero(eligible)
    n_keep = int(round(cfg.sample_ratio * len(flat)))
    pick = np.sort(block_rng(cfg, block_index).choice(len(flat), size=n_keep, replace=False))
    v, r, col = np.unravel_index(flat[pick], eligible.shape)
    v = v + lo
    Kinv = np.linalg.inv(np.asarray(K, dtype=np.float64))[v]  # (M, 3, 3)
    pix = np.stack([col, r, np.ones_like(col)], axis=1).astype(np.float64)
    X_cam = np.einsum("mij,mj->mi", Kinv, pix) * depth[v, r, col].astype(np.float64)[:, None]
    T = T_block_cam[v]
    X_block = np.einsum("mij,mj->mi", T[:, :3, :3], X_cam) + T[:, :3, 3]
    return G.apply(X_block).astype(np.float32), np.ascontiguousarray(images[v, r, col], dtype=np.uint8)


class StreamingFusion:
    """Accumulate fused points on disk: ``add`` per block, then ``finalize`` once.

    ``tmp_dir`` holds ``points.raw`` (the PLY vertex layout, 15 bytes per point). ``finalize`` reads it in
    chunks: peak memory is about 17 bytes per input point (keys + sort) or the output cloud plus
    ``write_ply``'s copies, whichever is larger; never the per-block arrays."""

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
        fin = points[np.isfinite(points).all(axis=1)]
        if len(fin):
            self._lo = np.minimum(self._lo, fin.min(axis=0))
            self._hi = np.maximum(self._hi, fin.max(axis=0))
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

    def finalize(self, ply_path: str | Path, cfg: FusionConfig) -> dict:
        """Occupancy cleanup over all added points, then the binary PLY at ``ply_path`` (atomic).
        Returns the cleanup stats (JSON dict) plus ``n_blocks``."""
        n = self.n_points
        finite = np.zeros(n, dtype=bool)
        keys = np.zeros(n, dtype=np.int64)
        occ, ok = np.empty(0, np.int64), np.empty(0, bool)
        if np.isfinite(self._lo).all():
            origin, dims = voxel_grid(self._lo, self._hi, cfg.cleanup_voxel_m)
            for off, rec in self._chunks():
                xyz = np.stack([rec["x"], rec["y"], rec["z"]], axis=1)
                f = np.isfinite(xyz).all(axis=1)
                finite[off:off + len(rec)] = f
                keys[off:off + len(rec)][f] = voxel_keys(xyz[f], cfg.cleanup_voxel_m, origin, dims)
            sorted_keys = keys[finite]
            sorted_keys.sort()
            occ, ok = occupied_voxels(sorted_keys, dims, cfg)
            del sorted_keys
        keep = finite.copy()
        for a in range(0, n, CHUNK_POINTS):
            keep[a:a + CHUNK_POINTS] &= keep_from_keys(keys[a:a + CHUNK_POINTS], occ, ok)
        del keys, finite
        pts = np.empty((int(keep.sum()), 3), dtype=np.float32)
        cols = np.empty((len(pts), 3), dtype=np.uint8)
        at = 0
        for off, rec in self._chunks():
            r = rec[keep[off:off + len(rec)]]
            pts[at:at + len(r)] = np.stack([r["x"], r["y"], r["z"]], axis=1)
            cols[at:at + len(r)] = np.stack([r["red"], r["green"], r["blue"]], axis=1)
            at += len(r)
        write_ply(ply_path, pts, cols)
        stats = cleanup_stats(n, pts, len(occ), int(ok.sum()), cfg)
        stats["n_blocks"] = self.n_blocks
        log.info("fusion: %d blocks, %d points -> %d after cleanup", self.n_blocks, n, stats["n_kept"])
        self.raw_path.unlink(missing_ok=True)
        return stats
