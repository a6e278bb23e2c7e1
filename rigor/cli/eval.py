"""`rigor eval RUN_DIR --gt-trajectory TUM [--gt-cloud PLY] [--floorplan PNG ...]`: metrics of a run against
ground truth, written to RUN_DIR/eval/metrics.json (see docs/evaluation.md)."""
from __future__ import annotations

from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("eval", help="evaluate a run directory against ground truth (metrics.json)")
    p.add_argument("run_dir", type=Path, help="run directory holding reconstruction/")
    p.add_argument("--gt-trajectory", type=Path, required=True, help="GT TUM trajectory (any rate)")
    p.add_argument("--gt-cloud", type=Path, help="GT point cloud (PLY, GT frame, metres)")
    p.add_argument("--floorplan", type=Path, help="floor plan PNG (0 = wall, 255 = free, bottom-left = (0,0))")
    p.add_argument("--floorplan-resolution-m", type=float, default=0.01, help="metres per floor-plan pixel")
    p.add_argument("--floor-z", type=float, help="floor height (m); default: z-histogram peak of the GT cloud")
    p.add_argument("--ceiling-z", type=float, help="ceiling height (m); default: z-histogram peak of the GT cloud")
    p.add_argument("--ignore-before-s", type=float, help="GT samples before this absolute time are not "
                   "evaluated (Hilti challenge: 10005)")
    p.add_argument("--no-icp", action="store_true", help="keep the trajectory Sim(3); no ICP proposal")
    p.add_argument("--localization", action="store_true", help="also score RUN_DIR/localization/ (frames_map.tum, "
                   "else trajectory_map.tum) against the GT in the floor-plan frame: no alignment, x and y")
    p.set_defaults(func=run)


def _fmt(x) -> str:
    if x is None:
        return "-"
    return f"{x:.4f}" if isinstance(x, float) else str(x)


def format_table(m: dict) -> str:
    """Compact two-column table of the contract keys and the selected registration."""
    keys = ["ate_rmse_m", "ate_sim3_rmse_m", "scale", "rpe10_rmse_m", "coverage", "cd_m", "precision_25",
            "recall_25", "fscore_25", "coverage_strict", "score_slam", "score_localization",
            "localization_xy_rmse_m", "n_panoramas", "n_loops_candidates", "n_loops_accepted", "n_repairs_applied"]
    rows = [(k, _fmt(m.get(k))) for k in keys if k in m]
    if m.get("registration"):
        rows.append(("registration", m["registration"]["selected"]))
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


def run(args) -> int:
    from rigor.cli.progress import progress
    from rigor.eval.config import EvalConfig
    from rigor.eval.evaluate import evaluate_run, to_strict_json, write_metrics

    cfg = EvalConfig.model_validate({"association": {"ignore_before_s": args.ignore_before_s},
                                     "icp": {"enabled": not args.no_icp}})
    with progress() as show:
        metrics = evaluate_run(args.run_dir, args.gt_trajectory, args.gt_cloud, args.floorplan,
                               args.floorplan_resolution_m, args.floor_z, args.ceiling_z, cfg, progress=show,
                               localization=args.localization)
    path = write_metrics(args.run_dir, metrics)
    print(format_table(to_strict_json(metrics.to_json())))
    print(f"wrote {path}" + (" and errors.csv" if (path.parent / "errors.csv").exists() else ""))
    return 0
