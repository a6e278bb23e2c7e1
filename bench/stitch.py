"""Benchmark: stitching one panorama from a bag frame on one core (issue 10, Show).

Per panorama, the three paths of ``stitch.levelling_remap``: two_pass = JPEG decode of both fisheye images,
the stitch (two ``cv2.remap`` with the fixed-point maps built once per calibration + the inverse-distance
blend) and the levelling (one equirect-to-equirect remap whose map is computed per frame); folded = decode and
one remap per camera straight into the levelled equirect, its maps computed per frame on the coarse grid
(``rigor.method.stitch_folded``); regions (the default) = the folded path computed only where each camera is
needed (``rigor.method.stitch_regions``); each written into an output array as the stage does. Against the
plain ``cv2.remap`` of the two-pass maps, in the same run (variants interleaved per round: the same load for
each); wall time and the process's CPU time (less sensitive to a loaded machine). The pixel difference of
each coarse path against the same with a coarse step below one pixel (exact per-pixel maps), of regions
against folded, and of both against the two-pass path. The fisheye images are ray-cast once from the loop
world through the calibration (``rigor.synthetic.bag_writer.render_fisheye``), JPEG-encoded at quality 90 and
decoded as the stage does (``rigor.io.images.decode_image_bytes``, RGB). ``--against REV`` also times the
regions path (and the decode) of a git revision in the same rounds and prints the ratio of the two: on a
loaded machine that ratio, and each path's ratio to the plain remap, are what to compare across runs.
``cv2.setNumThreads(1)`` and numpy on one thread: one core. The last line but the diffs sums up the default.

Usage: ``OPENBLAS_NUM_THREADS=1 python bench/stitch.py --calib CAMCHAIN [--scale 1] [--width W] [--runs 20]
[--against main]`` (W default: the size rule, 2944 for the 1472-wide Hilti cameras).
"""
from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.common import machine  # noqa: E402
from rigor.config.capture_in import StitchConfig  # noqa: E402
from rigor.geometry.so3 import rot_x, rot_z  # noqa: E402
from rigor.io.calib import read_kalibr  # noqa: E402
from rigor.io.images import decode_image_bytes, encode_jpeg  # noqa: E402
from rigor.method.level import levelling_rotation, rotate_equirect  # noqa: E402
from rigor.method.stitch import R_S_CAM0, build_maps, equirect_size, remap_pair, stitch  # noqa: E402
from rigor.method.stitch_folded import build_folded, coarse_maps, stitch_levelled  # noqa: E402
from rigor.method.stitch_regions import build_regions, classify_cells, stitch_regions  # noqa: E402


def fisheye_jpegs(calib, masks) -> list[bytes]:
    from rigor.synthetic.bag_writer import fisheye_rays, render_fisheye
    from rigor.synthetic.loopworld import loop_world_params
    from rigor.synthetic.raycast import Renderer
    from rigor.synthetic.trajectories import loop_walk
    from rigor.synthetic.worlds import world_from_params

    params = loop_world_params(60, 3.0, 0, 0)
    renderer = Renderer(world_from_params(params))
    T_world_S = loop_walk(params, 60, 3.0).T_world_pano[5]
    T0 = T_world_S.copy()
    T0[:3, :3] = T_world_S[:3, :3] @ R_S_CAM0
    T1 = T0 @ np.linalg.inv(calib.T_cam1_cam0)
    out = []
    for name, T, m in (("cam0", T0, masks[0]), ("cam1", T1, masks[1])):
        img = render_fisheye(renderer, T, *fisheye_rays(calib, name), getattr(calib, name).lens.size, m, 0.0)
        out.append(encode_jpeg(img, 90).tobytes())
    return out


def interleaved_ms(fns: dict, runs: int) -> dict[str, tuple[list[float], list[float]]]:
    """Wall and CPU times (ms) of each function over ``runs`` rounds, one call of each per round after a
    warm-up call, so that every variant sees the same load of a shared machine."""
    out = {k: ([], []) for k in fns}
    for k, fn in fns.items():
        fn()
    for _ in range(runs):
        for k, fn in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            out[k][0].append(1000.0 * (time.perf_counter() - t0))
            out[k][1].append(1000.0 * (time.process_time() - c0))
    return out


def _module_at(rev: str, path: str, name: str, replace: dict[str, str]):
    """The module ``path`` (e.g. rigor/method/stitch_regions.py) as it was at git revision ``rev``, imported
    under ``name``, with the module names in ``replace`` swapped in its source (to pair it with other
    modules of the same revision)."""
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], check=True, capture_output=True,
                         text=True).stdout
    for a, b in replace.items():
        src = src.replace(a, b)
    with tempfile.TemporaryDirectory(prefix="rigor-bench-") as tmp:  # the code is compiled at import: then gone
        f = Path(tmp) / f"{name}.py"
        f.write_text(src)
        spec = importlib.util.spec_from_file_location(name, f)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod  # dataclasses look their module up
        spec.loader.exec_module(mod)
    return mod


def regions_at(rev: str, calib, cfg, masks, jpegs, R_S_P, out):
    """The regions path and the stage's JPEG decode as they were at ``rev`` (its stitch_folded, stitch_regions
    and rigor.io.images): a function timing one panorama like ``regions`` below, and its output."""
    images = _module_at(rev, "rigor/io/images.py", "images_at_rev", {})
    _module_at(rev, "rigor/method/stitch_folded.py", "stitch_folded_at_rev", {})  # imported by the next one
    regions = _module_at(rev, "rigor/method/stitch_regions.py", "stitch_regions_at_rev",
                         {"rigor.method.stitch_folded": "stitch_folded_at_rev"})
    rs = regions.build_regions(calib, cfg, tuple(masks))

    def run():
        a, b = (images.decode_image_bytes(j) for j in jpegs)
        regions.stitch_regions(rs, a, b, R_S_P, out=out)

    imgs = [images.decode_image_bytes(j) for j in jpegs]
    return run, regions.stitch_regions(rs, *imgs, R_S_P)


def _blend_fraction(rs, R_S_P) -> float:
    """Fraction of the coarse cells the regions path blends (the rest is one camera's remap)."""
    return float((classify_cells(rs, coarse_maps(rs.fs, R_S_P)) == 3).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calib", required=True, help="Kalibr camchain (mask_cam0/1.png beside it are used)")
    ap.add_argument("--scale", type=float, default=1.0, help="image scale of the cameras (default 1)")
    ap.add_argument("--width", type=int, default=None, help="equirect width (default: the size rule)")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--against", default=None, help="also time the regions path of this git revision (e.g. "
                    "main), interleaved with this one: the ratio of the two is what a loaded machine keeps")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    calib = read_kalibr(args.calib)
    masks = [cv2.imread(str(Path(args.calib).parent / f"mask_cam{i}.png"), cv2.IMREAD_GRAYSCALE) for i in (0, 1)]
    if args.scale != 1:
        calib = calib.scaled(args.scale)
        masks = [None if m is None else cv2.resize(m, c.lens.size, interpolation=cv2.INTER_NEAREST)
                 for m, c in zip(masks, (calib.cam0, calib.cam1))]
    cfg = StitchConfig(width_px=args.width)
    t0 = time.perf_counter()
    maps = build_maps(calib, cfg, tuple(masks))
    t_maps = time.perf_counter() - t0
    W, H = equirect_size(calib, cfg)
    jpegs = fisheye_jpegs(calib, masks)
    imgs = [decode_image_bytes(j) for j in jpegs]
    R_P_cam0 = levelling_rotation(rot_x(np.radians(9.0)) @ rot_z(np.radians(-6.0)) @ np.array([0.0, 1.0, 0.0]))
    R_S_P = R_S_CAM0 @ R_P_cam0.T
    eq = stitch(maps, *imgs)

    def decode():  # the stage's decode (rigor.pipeline.units_stitch): JPEG -> RGB in one pass
        return [decode_image_bytes(j) for j in jpegs]

    def full():
        a, b = decode()
        out[:] = rotate_equirect(stitch(maps, a, b), R_S_P)

    fs = build_folded(calib, cfg, tuple(masks))
    out = np.empty((H, W, 3), np.uint8)  # the stage copies each panorama into its chunk array: so do both here

    def folded():
        a, b = decode()
        stitch_levelled(fs, a, b, R_S_P, out=out)

    rs = build_regions(calib, cfg, tuple(masks))

    def regions():
        a, b = decode()
        stitch_regions(rs, a, b, R_S_P, out=out)

    exact = rotate_equirect(stitch(maps, *imgs), R_S_P)
    fold = stitch_levelled(fs, *imgs, R_S_P)
    step1 = cfg.model_copy(update={"coarse_step_deg": 1e-6})
    fold1 = stitch_levelled(build_folded(calib, step1, tuple(masks)), *imgs, R_S_P)
    reg = stitch_regions(rs, *imgs, R_S_P)
    reg1 = stitch_regions(build_regions(calib, step1, tuple(masks)), *imgs, R_S_P)
    fns = {"decode both JPEGs": decode,
           "stitch (2 remaps + blend)": lambda: stitch(maps, *imgs),
           "level (map + remap)": lambda: rotate_equirect(eq, R_S_P),
           "total per panorama, two_pass": full,
           "folded: coarse maps only": lambda: coarse_maps(fs, R_S_P),
           "total per panorama, folded": folded,
           "total per panorama, regions": regions,
           "plain cv2.remap x2, same maps": lambda: remap_pair(maps, *imgs)}
    diffs = {}
    if args.against:
        fns[f"total per panorama, regions at {args.against}"], then = regions_at(
            args.against, calib, cfg, masks, jpegs, R_S_P, np.empty_like(out))
        diffs[f"regions vs regions at {args.against}"] = (reg, then)
    times = interleaved_ms(fns, args.runs)
    print(f"# {machine()}\n# cameras {calib.cam0.lens.size}, equirect {W}x{H}, one core (cv2 threads 1), "
          f"maps built once in {t_maps:.2f} s; regions blends {_blend_fraction(rs, R_S_P):.1%} of the cells; "
          f"interleaved runs: wall median (min), CPU median, of {args.runs}")
    plain = np.median(times["plain cv2.remap x2, same maps"][1])
    plain_wall = np.median(times["plain cv2.remap x2, same maps"][0])
    for k, (wall, cpu) in times.items():
        print(f"{k:36s} {np.median(wall):8.1f} ms ({min(wall):.1f})  cpu {np.median(cpu):7.1f} ms "
              f"= {np.median(cpu) / plain:.2f} x plain")
    wall, cpu = times["total per panorama, regions"]
    print(f"# regions (the default), JPEG decode included: wall median {np.median(wall):.1f} ms = "
          f"{np.median(wall) / plain_wall:.2f} x the plain remap's wall time ({plain_wall:.1f} ms); CPU median "
          f"{np.median(cpu):.1f} ms = {np.median(cpu) / plain:.2f} x ({plain:.1f} ms); aim <= 60 ms, ~1.6 x")
    if args.against:
        _, cpu_then = times[f"total per panorama, regions at {args.against}"]
        print(f"# regions now / regions at {args.against}: CPU median {np.median(cpu) / np.median(cpu_then):.3f}, "
              f"CPU min {min(cpu) / min(cpu_then):.3f} (same rounds)")
    for name, (x, y) in {"folded vs folded at step 1 (exact maps)": (fold, fold1),
                         "regions vs regions at step 1 (exact)": (reg, reg1), "regions vs folded": (reg, fold),
                         "regions vs two_pass": (reg, exact), "folded vs two_pass": (fold, exact),
                         "folded step 1 vs two_pass": (fold1, exact), **diffs}.items():
        d = np.abs(x.astype(np.int16) - y.astype(np.int16)).mean(axis=2)
        print(f"{name:40s} |diff| 0-255: mean {d.mean():.3f}, p99 {np.percentile(d, 99):.2f}, max {d.max():.1f}")


if __name__ == "__main__":
    main()
