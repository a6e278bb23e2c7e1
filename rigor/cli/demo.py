"""`rigor demo --out DIR`: synthesize a site capture, reconstruct it, evaluate it, print the metrics."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from rigor.cli.options import add_config_args, config_from_args
from rigor.cli.progress import progress
from rigor.cli.run import reconstruct
from rigor.cli.tables import format_table
from rigor.errors import RigorError


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="synthesize a capture, reconstruct and evaluate it")
    p.add_argument("--out", required=True, help="demo directory (capture/ and run/ inside)")
    p.add_argument("--world", choices=["loop", "floorplan"], default="loop", help="synthetic world")
    p.add_argument("--panoramas", type=int, default=120, help="number of panoramas")
    p.add_argument("--seed", type=int, default=0, help="seed of world, walk and simulator")
    p.add_argument("--size", default="1024x512", help="equirect size WxH")
    p.add_argument("--floorplan", help="floor-plan PNG (floorplan world)")
    p.add_argument("--floorplan-resolution-m", type=float, default=0.01, help="metres per floor-plan pixel")
    p.add_argument("--trajectory", help="TUM walk for the floorplan world")
    p.add_argument("--people", type=int, default=0, help="people walking in the loop world")
    p.add_argument("--predictor-noise", choices=["default", "gentle", "perfect"], default="default",
                   help="simulated predictor error model")
    add_config_args(p, preset_default="fast")
    p.set_defaults(func=run)


def synth_params(args) -> dict:
    w, h = (int(x) for x in args.size.lower().split("x"))
    return {"world": args.world, "n_panoramas": args.panoramas, "size": (w, h), "seed": args.seed,
            "trajectory_tum": args.trajectory, "floorplan": args.floorplan,
            "floorplan_resolution_m": args.floorplan_resolution_m, "people": args.people}


def ensure_capture(out: Path, params: dict, show=None) -> Path:
    """Synthesize the capture once; reuse it when the same parameters made it."""
    from rigor.synthetic.capture_writer import synthesize_capture

    cap = out / "capture"
    stamp = out / "capture.params.json"
    key = json.dumps(params, sort_keys=True, default=str)
    if (cap / "capture.json").exists() and stamp.exists() and stamp.read_text() == key:
        return cap
    if cap.exists() and any(cap.iterdir()):
        import shutil

        shutil.rmtree(cap)
    synthesize_capture(cap, **params, progress=show)
    stamp.write_text(key)
    return cap


def run(args) -> int:
    if args.world == "floorplan" and not (args.floorplan and args.trajectory):
        raise RigorError("--world floorplan needs --floorplan PNG and --trajectory TUM (e.g. the Hilti samples)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"[1/3] synthesizing a {args.world} capture ({args.panoramas} panoramas) ...", file=sys.stderr)
    with progress() as show:
        cap = ensure_capture(out, synth_params(args), show)
    args.set = list(args.set) + [f"predictor.simulated.noise={args.predictor_noise}",
                                 f"predictor.simulated.seed={args.seed}"]
    cfg = config_from_args(args, synthetic=True)
    print(f"[2/3] reconstructing (preset {cfg.preset}, predictor {cfg.predictor.kind}) ...", file=sys.stderr)
    with progress():
        result = reconstruct(str(cap), str(out / "run"), cfg, args.store, args.force, args.no_flow)
    print("[3/3] evaluation against ground truth", file=sys.stderr)
    metrics = result.get("metrics") or {}
    print("NOTE: predictions were SIMULATED from ground truth (simulated predictor, noise "
          f"'{args.predictor_noise}').")
    print(format_table([{"run": cfg.preset, **metrics}]))
    print(f"outputs: {out / 'run' / 'reconstruction'}   report: {out / 'run' / 'reconstruction' / 'report.html'}")
    return 0
