"""`rigor run CAPTURE --out DIR`: reconstruct a capture (through the Prefect flow in embedded mode)."""
from __future__ import annotations

import json

from rigor.cli.options import add_config_args, config_from_args, progress_printer
from rigor.io.readers import has_ground_truth


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="reconstruct a capture")
    p.add_argument("capture", help="capture folder (capture.json or equirect images) or a video file")
    p.add_argument("--out", required=True, help="run directory")
    add_config_args(p)
    p.set_defaults(func=run)


def reconstruct(capture: str, out: str, cfg, store: str | None, force: bool, no_flow: bool) -> dict:
    """Run one reconstruction (flow or direct) and its evaluation; returns {summary, metrics}."""
    if no_flow:
        from rigor.pipeline.prepare import prepare_run
        from rigor.pipeline.run import run_recipe

        ctx = prepare_run(capture, out, cfg, store, force, progress=progress_printer())
        return run_recipe(ctx)
    from flows.reconstruct import reconstruct_sequence

    return reconstruct_sequence(capture, out, cfg, store, force=force)  # the model itself (flows/reconstruct.py)


def run(args) -> int:
    synthetic = has_ground_truth(args.capture)  # a video is not decoded here
    cfg = config_from_args(args, synthetic)
    result = reconstruct(args.capture, args.out, cfg, args.store, args.force, args.no_flow)
    print(json.dumps(result["summary"], indent=1))
    return 0
