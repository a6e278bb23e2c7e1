"""`rigor localize RUN --floorplan PNG --floorplan-resolution-m R --init-pose ...`: the walk in the floor-plan
frame, written to RUN/localization/ (docs/localization.md); `--refine` adds plan factors to the pose graph."""
from __future__ import annotations

import json
from pathlib import Path


def add_plan_args(p, required: bool) -> None:
    """--floorplan, --floorplan-resolution-m, --init-pose, --sequence (rigor localize and rigor run)."""
    p.add_argument("--floorplan", type=Path, required=required,
                   help="floor plan PNG (0 = wall, 255 = free; bottom-left pixel = map (0, 0), x right, y up)")
    p.add_argument("--floorplan-resolution-m", type=float, default=0.01, help="metres per plan pixel (default 0.01)")
    p.add_argument("--init-pose", help="the body's pose in the plan at one time: 't x y z qx qy qz qw', or the "
                   "benchmark's init_gt_poses.csv with --sequence")
    p.add_argument("--sequence", help="row of the --init-pose CSV (e.g. floor_1_2025-05-05_run_1)")


def add_parser(sub) -> None:
    p = sub.add_parser("localize", help="the walk of a run in the floor-plan frame (RUN/localization/)")
    p.add_argument("run_dir", type=Path, help="run directory (rigor run --out)")
    add_plan_args(p, required=True)
    p.add_argument("--refine", action="store_true", help="add plan factors to the pose graph (graph.floorplan_factors)"
                   " and re-run the graph and fusion from the run's store; reconstruction/ is rewritten")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a localize.* or graph.* field for this call, e.g. --set localize.search_radius_m=2")
    p.set_defaults(func=run)


def plan_spec(args):
    """The PlanSpec of --floorplan / --init-pose (an error names what is missing)."""
    from rigor.errors import ConfigError
    from rigor.pipeline.localize import parse_init_pose
    from rigor.pipeline.units_plan import PlanSpec

    if not args.init_pose:
        raise ConfigError("--floorplan needs --init-pose ('t x y z qx qy qz qw', or a CSV with --sequence)")
    if not args.floorplan.is_file():
        raise ConfigError(f"--floorplan {args.floorplan}: no such file")
    t0, T0 = parse_init_pose(args.init_pose, args.sequence)
    return PlanSpec.of(args.floorplan, args.floorplan_resolution_m, t0, T0)


def _config(record, overrides: list[str], refine: bool):
    import yaml

    from rigor.config import RigorConfig, deep_merge, dotted_to_nested
    from rigor.errors import ConfigError

    over = {}
    for item in overrides:
        if "=" not in item or not item.split("=", 1)[0].startswith(("localize.", "graph.")):
            raise ConfigError(f"--set {item!r}: expected localize.KEY=VALUE or graph.KEY=VALUE")
        k, v = item.split("=", 1)
        over[k.strip()] = yaml.safe_load(v)
    if refine:
        over.setdefault("graph.floorplan_factors", True)
    return RigorConfig.model_validate(deep_merge(record.config, dotted_to_nested(over)))


def run(args) -> int:
    from rigor.io.readers import open_capture
    from rigor.io.runlog import load
    from rigor.pipeline.localize import localize_files

    spec = plan_spec(args)
    record = load(args.run_dir)
    cfg = _config(record, args.set, args.refine)
    if args.refine:
        from rigor.cli.progress import progress
        from rigor.pipeline.prepare import prepare_run
        from rigor.pipeline.run import run_recipe

        with progress():
            ctx = prepare_run(record.capture, args.run_dir, cfg, record.store)
            doc = run_recipe(ctx, plan=spec)["localization"]
    else:
        doc = localize_files(args.run_dir, open_capture(Path(record.capture)), spec, cfg.localize)
    reg = doc["registration"]
    print(json.dumps({"yaw_deg": reg["yaw_deg"], "t_m": reg["t_m"], "inliers": reg["inliers"], "score": reg["score"],
                      "plan_factors": (doc.get("plan_factors") or {}).get("used")}, indent=1))
    print(f"wrote {Path(args.run_dir) / 'localization'}")
    return 0
