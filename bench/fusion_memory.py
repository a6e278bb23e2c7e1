"""Benchmark: peak RSS of streaming owner-point fusion vs the number of panoramas.

Each size runs in a fresh subprocess (``resource.getrusage`` peak RSS is per process): synthetic blocks of
32 views (overlap 16, the real ownership) at 504x336 with random-but-plausible depth (a box room around each
panorama, multiplicative noise) and confidence, fused with ``owner_points`` into ``StreamingFusion``, then
``finalize`` (occupancy cleanup + PLY). Usage: ``python bench/fusion_memory.py [n_panoramas ...]``
(default 200 800).
"""
from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without install

H, W = 336, 504


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def synthetic_block(block, rng):
    """depth, conf (N, H, W) f32, K (N, 3, 3), T_block_cam (N, 4, 4), images (N, H, W, 3) u8 for a block
    whose frame is the world (the walk goes along +x, 0.3 m per panorama, yaw 90° per view)."""
    from rigor.geometry.camera import intrinsics_from_hfov, pixel_rays
    from rigor.geometry.views import view_rotation

    n = block.n_views
    K = intrinsics_from_hfov(W, H, 95.0)
    rays = pixel_rays(K, H, W).astype(np.float32)
    depth = np.empty((n, H, W), np.float32)
    T = np.repeat(np.eye(4)[None], n, axis=0)
    for i, g in enumerate(block.view_ids):
        pano, v = divmod(g, 4)
        T[i, :3, :3] = view_rotation(v)
        T[i, :3, 3] = [0.3 * pano, 0.0, 0.0]
        # a 4 m x 3 m box room around the camera: z-depth to the nearest wall along each ray
        d_world = rays @ T[i, :3, :3].T.astype(np.float32)
        with np.errstate(divide="ignore"):
            t = np.min(np.stack([np.where(np.abs(d_world[..., k]) > 1e-6, half / np.abs(d_world[..., k]), np.inf)
                                 for k, half in enumerate((2.0, 1.5, 2.0))]), axis=0)
        depth[i] = t * rng.uniform(0.97, 1.03, (H, W)).astype(np.float32)
    conf = rng.gamma(2.0, 1.0, (n, H, W)).astype(np.float32)
    images = rng.integers(0, 255, (n, H, W, 3), dtype=np.uint8)
    return depth, conf, np.repeat(K[None], n, axis=0), T, images


def child(n_panoramas: int) -> dict:
    from rigor.config.stages import FusionConfig
    from rigor.geometry.sim3 import Sim3
    from rigor.io.ply import write_ply
    from rigor.method.blocks import make_blocks
    from rigor.method.fuse.fusion import StreamingFusion, owned_local, owner_points

    cfg = FusionConfig()
    rng = np.random.default_rng(0)
    blocks = make_blocks(4 * n_panoramas, 32, 16)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        sf = StreamingFusion(Path(tmp) / "fusion")
        for b in blocks:
            depth, conf, K, T, images = synthetic_block(b, rng)
            pts, cols = owner_points(depth, conf, K, T, images, owned_local(b), Sim3.identity(), b.index, cfg)
            sf.add(pts, cols)
            del depth, conf, images
        rss_add = peak_rss_mib()
        kept, kept_cols, stats = sf.finalize(cfg)
        write_ply(Path(tmp) / "cloud.ply", kept, kept_cols)  # what the export step writes
        ply_mib = (Path(tmp) / "cloud.ply").stat().st_size / 2**20
    return {"n_panoramas": n_panoramas, "n_blocks": len(blocks), "n_points_fused": stats["n_input"],
            "n_points_kept": stats["n_kept"], "ply_mib": round(ply_mib, 1),
            "peak_rss_after_add_mib": round(rss_add, 1), "peak_rss_total_mib": round(peak_rss_mib(), 1),
            "seconds": round(time.perf_counter() - t0, 1)}


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        print(json.dumps(child(int(sys.argv[2]))))
        return
    sizes = [int(a) for a in sys.argv[1:]] or [200, 800]
    for n in sizes:
        out = subprocess.run([sys.executable, __file__, "--child", str(n)], capture_output=True, text=True,
                             check=True, cwd=Path(__file__).resolve().parents[1])
        print(out.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    main()
