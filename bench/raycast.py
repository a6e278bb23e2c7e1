"""Benchmark: milliseconds to ray-cast a 1024 x 512 equirect of the loop world (median of several runs).

Run: ``.venv/bin/python bench/raycast.py [--runs 7] [--width 1024]``. Prints one line with the date, the
machine (nproc) and the medians of (a) the bare static cast (open3d), (b) a full panorama render
(cast + float64 refinement + procedural textures + shading), without and with 3 people.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform

import numpy as np
from common import median_ms  # bench/common.py (scripts run as bench/<name>.py)

from rigor.geometry.poses import pose_from_rt
from rigor.geometry.views import pano_rotation_from_heading
from rigor.synthetic.loopworld import loop_world_params
from rigor.synthetic.raycast import Renderer, equirect_dirs_flat, rotate_dirs
from rigor.synthetic.worlds import world_from_params


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--width", type=int, default=1024)
    args = ap.parse_args()
    w, h = args.width, args.width // 2
    params = loop_world_params(120, 3.0, people=3, seed=0)
    T = pose_from_rt(pano_rotation_from_heading(0.0), np.array([params["ring_x_m"] / 2, 0.0, 1.6]))
    static = Renderer(world_from_params({**params, "people": []}))
    crowd = Renderer(world_from_params(params))
    d = rotate_dirs(equirect_dirs_flat(w, h), T[:3, :3])
    o = np.broadcast_to(T[:3, 3], d.shape)
    cast = median_ms(lambda: static.static_range(o, d), args.runs)
    full = median_ms(lambda: static.render_equirect(T, w, h, 0.0), args.runs)
    ppl = median_ms(lambda: crowd.render_equirect(T, w, h, 0.0), args.runs)
    print(f"{datetime.date.today().isoformat()} {platform.node()} nproc={os.cpu_count()} loop world "
          f"{static.world.n_triangles} triangles, {w}x{h} equirect: cast {cast:.1f} ms, render {full:.1f} ms, "
          f"render with 3 people {ppl:.1f} ms (median of {args.runs})")


if __name__ == "__main__":
    main()
