"""`rigor stitch BAG_DIR --calib CALIB --out CAPTURE_DIR`: a ROS 2 bag -> a levelled equirect capture folder."""
from __future__ import annotations

import time
from pathlib import Path

from rigor.cli.bag_options import add_bag_args, bag_overrides, stitch_from_args, synthetic_bag
from rigor.cli.options import add_store_options_arg
from rigor.errors import CaptureError


def add_parser(sub) -> None:
    p = sub.add_parser("stitch", help="stitch and level a ROS 2 bag of the dual-fisheye rig into a capture",
                       description="Stitch the two fisheyes of each selected bag frame into one IMU-levelled "
                                   "equirect; writes a capture folder any later run can start from.")
    p.add_argument("bag", type=Path, help="bag folder (the one holding metadata.yaml)")
    p.add_argument("--out", required=True, type=Path, help="capture folder to write (replaced when it exists)")
    add_bag_args(p)
    p.add_argument("--config", help="YAML file with config overrides (bag, stitch, level sections)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field, e.g. --set stitch.width_px=2048")
    p.add_argument("--store", help="artifact store URL (default: OUT.artifacts beside the capture folder)")
    add_store_options_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from rigor.cli.progress import progress
    from rigor.config import load_config
    from rigor.io.bag import is_bag_dir
    import yaml

    if not is_bag_dir(args.bag):
        raise CaptureError(f"{args.bag}: not a ROS 2 bag folder (no metadata.yaml)")
    over = {}
    for item in args.set + bag_overrides(args):
        k, _, v = item.partition("=")
        over[k.strip()] = yaml.safe_load(v)
    cfg = load_config("paper", args.config, over)
    store = args.store or str(args.out.resolve().parent / f"{args.out.name}.artifacts")
    t0 = time.perf_counter()
    with progress() as show:
        cap = stitch_from_args(args, args.bag, cfg, store, args.out, show)
    w, h = cap.equirect_size
    print(f"rigor stitch: {cap.n_panoramas} panoramas {w}x{h} of {len(cap.frame_timestamps_s)} cam0 frames"
          f"{' (synthetic: with ground truth)' if synthetic_bag(args.bag) else ''} -> {args.out} in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0
