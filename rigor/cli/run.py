"""`rigor run CAPTURE --out DIR`: reconstruct a capture (through the Prefect flow in embedded mode)."""
from __future__ import annotations

import json
from pathlib import Path

from rigor.cli.localize import add_plan_args, plan_spec
from rigor.cli.options import add_config_args, config_from_args, progress_printer
from rigor.io.readers import open_capture


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="reconstruct a capture")
    p.add_argument("capture", help="capture folder (capture.json or equirect images) or a video file")
    p.add_argument("--out", required=True, help="run directory")
    add_config_args(p)
    add_plan_args(p, required=False)
    p.set_defaults(func=run)


def reconstruct(capture: str, out: str, cfg, store: str | None, force: bool, no_flow: bool, plan=None) -> dict:
    """Run one reconstruction (flow or direct) and its evaluation, with ``plan`` also its localization in
    the floor plan; returns {summary, metrics, localization}."""
    if no_flow:
        from rigor.pipeline.prepare import prepare_run
        from rigor.pipeline.run import run_recipe

        ctx = prepare_run(capture, out, cfg, store, force, progress=progress_printer())
        return run_recipe(ctx, plan=plan)
    from rigor.core.records import to_json
    from flows.reconstruct import reconstruct_sequence

    return reconstruct_sequence(capture, out, cfg, store, force=force,  # the model itself (flows/reconstruct.py)
                                plan=to_json(plan) if plan is not None else None)


def run(args) -> int:
    synthetic = open_capture(Path(args.capture)).ground_truth is not None
    plan = None
    if args.floorplan is not None:  # plan factors on unless --set graph.floorplan_factors=... says otherwise
        plan = plan_spec(args)
        if not any(s.startswith("graph.floorplan_factors") for s in args.set):
            args.set.append("graph.floorplan_factors=true")
    cfg = config_from_args(args, synthetic)
    result = reconstruct(args.capture, args.out, cfg, args.store, args.force, args.no_flow, plan)
    print(json.dumps(result["summary"], indent=1))
    return 0
