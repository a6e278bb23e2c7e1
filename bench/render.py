"""Benchmark of rigor.method.render: four 768x512 views from a 2048x1024 equirect (uint8 RGB, bilinear).

Run: ``.venv/bin/python bench/render.py [--runs 50]``. Prints the date, the machine and the median time per
panorama (maps cached, as in the pipeline), plus the one-off map construction and the nearest-neighbour mask
path. Numbers are wall-clock on whatever else the machine is doing: compare runs on the same machine only.
"""
from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import time

import cv2
import numpy as np
from common import median_ms  # bench/common.py (scripts run as bench/<name>.py)

from rigor.config.stages import RenderConfig
from rigor.method.render import _maps, _remap_maps, equirect_mask_to_views, equirect_to_views


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--eq-width", type=int, default=2048)
    args = ap.parse_args()
    cfg = RenderConfig()
    ew, eh = args.eq_width, args.eq_width // 2
    rng = np.random.default_rng(0)
    pano = rng.integers(0, 256, (eh, ew, 3), dtype=np.uint8)
    mask = rng.random((eh, ew)) < 0.1

    _maps.cache_clear()
    _remap_maps.cache_clear()
    t0 = time.perf_counter()
    equirect_to_views(pano, cfg)
    first_ms = 1e3 * (time.perf_counter() - t0)
    views_ms = median_ms(lambda: equirect_to_views(pano, cfg), args.runs)
    mask_ms = median_ms(lambda: equirect_mask_to_views(mask, cfg), args.runs)

    print(f"date: {dt.datetime.now().astimezone().isoformat(timespec='seconds')}")
    print(f"machine: {platform.node()} {platform.machine()} {platform.processor() or platform.platform()}, "
          f"{os.cpu_count()} cpus, opencv {cv2.__version__} ({cv2.getNumThreads()} threads)")
    print(f"input: {ew}x{eh} uint8 RGB -> 4 x {cfg.width_px}x{cfg.height_px}, fov {cfg.fov_deg} deg, "
          f"median of {args.runs}")
    print(f"first call (maps built + render): {first_ms:.1f} ms")
    print(f"render, maps cached: {views_ms:.2f} ms per panorama ({views_ms / 4:.2f} ms per view)")
    print(f"mask (nearest, bool): {mask_ms:.2f} ms per panorama")


if __name__ == "__main__":
    main()
