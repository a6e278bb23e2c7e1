"""`rigor export RUN --format challenge|colmap|nerfstudio|las|laz|e57 --out DIR`: a finished run for other
tools (docs/exports.md)."""
from __future__ import annotations

import json
from pathlib import Path

FORMATS = ("challenge", "colmap", "nerfstudio", "las", "laz", "e57")


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="export a run for the benchmark, COLMAP, nerfstudio, LAS/LAZ or E57",
                       description="Write a finished run directory in another tool's format (docs/exports.md).")
    p.add_argument("run_dir", type=Path, help="run directory (rigor run ... --out RUN)")
    p.add_argument("--format", required=True, choices=FORMATS, help="what to write")
    p.add_argument("--out", required=True, type=Path, help="output folder (created)")
    p.add_argument("--name", help="challenge: the sequence name floor_X_YYYY-MM-DD_run_Z (file <name>.txt)")
    p.add_argument("--gt-trajectory", type=Path, help="challenge: check coverage against this GT TUM instead of "
                   "the capture's frame list")
    p.add_argument("--ignore-before-s", type=float, help="challenge: GT poses before this time are not scored "
                   "(Hilti: 10005)")
    p.add_argument("--max-points", type=int, default=500_000,
                   help="colmap / nerfstudio: at most this many cloud points (evenly subsampled; default 500000)")
    p.set_defaults(func=run)


def run(args) -> int:
    from rigor.pipeline.deliver.run_data import ExportError

    if args.format == "challenge":
        result = _challenge(args)
    elif args.format in ("las", "laz", "e57"):
        from rigor.pipeline.deliver.clouds import export_cloud

        result = export_cloud(args.run_dir, args.out, args.format)
    else:
        from rigor.pipeline.deliver.run_data import load_run

        if args.max_points < 0:
            raise ExportError(f"--max-points must be >= 0, got {args.max_points}")
        run_data = load_run(args.run_dir)
        if args.format == "colmap":
            from rigor.pipeline.deliver.colmap import export_colmap

            result = export_colmap(run_data, args.out, args.max_points)
        else:
            from rigor.pipeline.deliver.nerfstudio import export_nerfstudio

            result = export_nerfstudio(run_data, args.out, args.max_points)
    print(json.dumps({"format": args.format, **result}, indent=1))
    return 0


def _challenge(args) -> dict:
    from rigor.io.readers import open_capture
    from rigor.io.tum import read_tum
    from rigor.pipeline.deliver.challenge import export_challenge
    from rigor.pipeline.deliver.run_data import ExportError

    if not args.name:
        raise ExportError("--format challenge needs --name floor_X_YYYY-MM-DD_run_Z (the sequence's name)")
    gt = read_tum(args.gt_trajectory) if args.gt_trajectory else None
    capture = None
    if gt is None:
        run_json = args.run_dir / "run.json"
        if not run_json.is_file():
            raise ExportError(f"{run_json}: not found; is {args.run_dir} a finished run directory?")
        capture = open_capture(Path(json.loads(run_json.read_text())["capture"]))
    return export_challenge(args.run_dir, args.out, args.name, capture, gt, args.ignore_before_s)
