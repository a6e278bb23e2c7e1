"""`rigor ablate CAPTURE --out DIR`: the paper's ablation (Tables 2-3) on one capture."""
from __future__ import annotations

import csv
import json
from pathlib import Path

from rigor.cli.options import add_config_args, config_from_args
from rigor.cli.progress import progress
from rigor.cli.run import reconstruct
from rigor.cli.tables import METRIC_COLUMNS, format_table
from rigor.config import PRESETS, nested_to_dotted
from rigor.errors import ConfigError
from rigor.eval.loop_truth import accepted_truth_counts
from rigor.io.readers import has_ground_truth

ABLATION_PRESETS = ("sequential", "legacy", "no-repair", "paper-reference-graph", "paper")
ABLATION_COLUMNS = METRIC_COLUMNS + (("n_loops_accepted_true", "true acc."), ("n_loops_accepted_false", "false acc."))


def add_parser(sub) -> None:
    p = sub.add_parser("ablate", help="run sequential, legacy, no-repair, paper-reference-graph and paper on one "
                                      "capture")
    p.add_argument("capture", help="capture folder")
    p.add_argument("--out", required=True, help="ablation directory (one run per preset inside)")
    p.add_argument("--presets", nargs="+", default=list(ABLATION_PRESETS), help="presets to run")
    add_config_args(p, preset_help="base preset applied under every ablation preset, e.g. fast for its sizes "
                                   "(--set still wins)")
    p.set_defaults(func=run)


def base_overrides(base: str) -> list[str]:
    """``--set`` items of a base preset (e.g. ``fast``: its sizes) laid under each ablation preset. A base that
    is itself an ablation preset (other than the empty ``paper``) would override every run: refused."""
    if base in ABLATION_PRESETS and PRESETS[base]:
        raise ConfigError(f"--preset {base} would override every ablation preset; choose the runs with --presets")
    return [f"{k}={json.dumps(v)}" for k, v in nested_to_dotted(PRESETS[base]).items()]


def loop_truth_counts(run_dir: Path) -> dict[str, int | None]:
    """Accepted loops of a run that are true / false by ground truth (GT distance <= 1.5 m), from its
    ``loops.csv`` (None without ground truth or without the file)."""
    path = run_dir / "reconstruction" / "loops.csv"
    if not path.is_file():
        return {"n_loops_accepted_true": None, "n_loops_accepted_false": None}
    with open(path, newline="") as f:
        return accepted_truth_counts(list(csv.DictReader(f)))


def run(args) -> int:
    args.set = base_overrides(args.preset) + list(args.set)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    synthetic = has_ground_truth(args.capture)  # a video is not decoded here
    store = args.store or str((out / "artifacts").resolve())  # shared: presets reuse each other's units
    rows = []
    for preset in args.presets:
        args.preset = preset
        cfg = config_from_args(args, synthetic)
        with progress(label=f"[{len(rows) + 1}/{len(args.presets)}] {preset}: "):
            res = reconstruct(args.capture, str(out / preset), cfg, store, args.force, args.no_flow)
        s = res["summary"]
        rows.append({"preset": preset, **(res.get("metrics") or {}), "n_loops_accepted": s["loops_accepted"],
                     "n_repairs_applied": s["repairs_applied"], **loop_truth_counts(out / preset)})
    table = format_table(rows, ABLATION_COLUMNS, label="preset")
    (out / "ablation.json").write_text(json.dumps(rows, indent=1))
    (out / "ablation.md").write_text(table + "\n")
    print(table)
    return 0
