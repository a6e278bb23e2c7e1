"""`rigor run CAPTURE --out DIR`: reconstruct a capture (through the Prefect flow in embedded mode).

A ROS 2 bag folder (``metadata.yaml``) is a capture too: it is first stitched and levelled into
``DIR/capture`` (cached units in the run's store, docs/bags.md), then reconstructed like any folder."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from rigor.cli.bag_options import add_bag_args, bag_overrides, require_calib, stitch_from_args, synthetic_bag
from rigor.cli.localize import add_plan_args, plan_spec
from rigor.cli.options import add_config_args, config_from_args
from rigor.cli.progress import progress
from rigor.errors import ConfigError, RigorError
from rigor.io.bag import is_bag_dir
from rigor.io.readers import has_ground_truth

STITCHED_DIR = "capture"


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="reconstruct a capture")
    p.add_argument("capture", help="capture folder (capture.json or equirect images), a video file or a ROS 2 "
                                   "bag folder (with --calib)")
    p.add_argument("--out", required=True, help="run directory")
    add_config_args(p)
    add_bag_args(p)
    add_plan_args(p, required=False)
    p.set_defaults(func=run)


def reconstruct(capture: str, out: str, cfg, store: str | None, force: bool, no_flow: bool, plan=None) -> dict:
    """Run one reconstruction (flow or direct) and its evaluation, with ``plan`` also its localization in
    the floor plan; returns {summary, metrics, localization}. Progress goes to the command's display
    (:func:`rigor.cli.progress.progress`) when one is open."""
    if no_flow:
        from rigor.pipeline.prepare import prepare_run
        from rigor.pipeline.run import run_recipe

        ctx = prepare_run(capture, out, cfg, store, force)
        return run_recipe(ctx, plan=plan)
    from rigor.core.records import to_json
    from flows.reconstruct import reconstruct_sequence

    return reconstruct_sequence(capture, out, cfg, store, force=force,  # the model itself (flows/reconstruct.py)
                                plan=to_json(plan) if plan is not None else None)


def run(args) -> int:
    plan = None
    if args.floorplan is not None:  # plan factors on unless --set graph.floorplan_factors=... says otherwise
        plan = plan_spec(args)
        if not any(s.startswith("graph.floorplan_factors") for s in args.set):
            args.set.append("graph.floorplan_factors=true")
    path = Path(args.capture)
    if is_bag_dir(path):
        require_calib(args, path)
        args.set = list(args.set) + bag_overrides(args)
        cfg = config_from_args(args, synthetic_bag(path))
        store = args.store or str((Path(args.out) / "artifacts").resolve())
        stitched = Path(args.out) / STITCHED_DIR
        fresh = not Path(args.out).exists()
        Path(args.out).mkdir(parents=True, exist_ok=True)
        try:
            with progress() as show:
                stitch_from_args(args, path, cfg, store, stitched, show)
        except RigorError:
            if fresh:  # bad input: leave nothing behind (an interrupted stitch keeps its chunks to resume)
                shutil.rmtree(args.out, ignore_errors=True)
            raise
        capture = str(stitched)
    else:
        if args.calib is not None or args.device_mask or args.rate_hz is not None:
            raise ConfigError(f"{path}: --calib, --device-mask and --rate-hz are for ROS 2 bag folders "
                              "(with metadata.yaml)")
        cfg = config_from_args(args, has_ground_truth(args.capture))  # a video is not decoded here
        capture = args.capture
    with progress():
        result = reconstruct(capture, args.out, cfg, args.store, args.force, args.no_flow, plan)
    print(json.dumps(result["summary"], indent=1))
    return 0
