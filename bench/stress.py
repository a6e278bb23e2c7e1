"""The stress suite (issue 15): long walks, each run with sequential, the reference graph and the default.

Usage::

    python bench/stress.py --hilti DIR --out STRESS [--walks NAME ...] [--tour PLAN:LENGTH:REVISITS:SEED ...]
        [--presets sequential paper] [--reference-preset paper-reference-graph] [--size 768x384]
        [--flow] [--plan-only]
    python bench/stress.py --hilti DIR --out TABLE_DIR --merge STRESS1 STRESS2 ...

``DIR`` holds the Hilti ``floorplans/`` and ``groundtruth/``. The default walks (``--walks`` picks some by
name, ``--tour`` replaces them with tours of your own) are eight tours of 150-400 m with 2-4 revisits on
``floor_1.png`` and ``floor_2.png`` (seeds 0-3), the two GT walks and the loop world. Each capture is
synthesised once into ``STRESS/captures/NAME@WxH`` (``rigor synth``'s ``synthesize_capture``; an existing
capture is reused). Each walk is then run like ``rigor ablate CAPTURE --preset fast --presets ...`` (its own
machinery: fast sizes under every preset), all walks sharing one artifact store ``STRESS/artifacts``, so a
rerun only recomputes what changed. A preset that does not exist (the reference graph while it is being
added) is skipped with a message. Writes ``STRESS/stress.md`` and ``stress.json``: walk, length, panoramas,
ATE per preset, accepted loops per preset and, from the run's loops.csv (``gt_distance_m``, ``true_loop``,
``graph_kept``), the true/false accepted loops, the false ones still in the final graph and the largest GT
distance of a kept loop; plus synth and run wall times per walk. ``--plan-only`` plans every walk (no rendering) and prints lengths and panorama counts. ``--merge`` runs
nothing (bench/stress_table.py): it joins several suite folders' tables into one (the loop truth re-read from each run's loops.csv)
and adds, per preset, the ATE ratio to sequential (median, worst), the walks more than 5 % worse and the
false loops kept.

Panorama size: 768x384 by default. Measured on one tour (``--tour floor_1:90:1:0``: 90 m, 1 revisit, 252
panoramas; 2 shared cores, load 4-6; wall / process CPU seconds per panorama), presets sequential + paper:

| size | synth s/panorama | 2 runs s/panorama | ATE sequential | ATE paper | loops paper | CD paper | F@.25 paper |
|---|---|---|---|---|---|---|---|
| 1024x512 | 1.28 / 0.74 | 1.05 / 0.84 | 1.214 m | 0.409 m | 6 | 0.642 m | 0.675 |
| 768x384 | 0.84 / 0.54 | 1.11 / 0.86 | 1.214 m | 0.417 m | 5 | 0.594 m | 0.666 |

768x384 synthesises a third faster (the GT cloud's visibility is still cast at 1024x512, so not 44 %), the
runs cost the same (the fast preset's views are 384x256 either way), sequential is unchanged (the simulated
predictor reads the ground truth, not the pixels) and paper moves by 2 % ATE and one accepted loop of six
(retrieval and verification see the pixels). A rerun with everything cached took 0.11 s per panorama.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without install

from rigor.cli import ablate  # noqa: E402
from rigor.cli.synth import parse_size  # noqa: E402
from rigor.config import PRESETS  # noqa: E402
from rigor.io.tum import read_tum  # noqa: E402
from stress_table import loop_truth, markdown, merge_suites  # noqa: E402  (bench/, beside this script)

GT_FILES = {"floor_1": "floor_1_2025-05-05_run_1.txt", "floor_2": "floor_2_2025-05-05_run_1.txt"}


@dataclass(frozen=True)
class WalkSpec:
    """One walk of the suite: kind "tour" (plan, length_m, revisits, seed), "gt" (plan's GT walk) or "loop"."""

    name: str
    kind: str
    plan: str = ""
    length_m: float = 0.0
    revisits: int = 0
    seed: int = 0


def default_walks() -> list[WalkSpec]:
    tours = [(150, 2, 0), (250, 3, 1), (300, 3, 3), (400, 4, 2)]
    out = [WalkSpec(f"tour-{p[-1]}-{L}m-r{n}-s{s}", "tour", p, float(L), n, s)
           for p in ("floor_1", "floor_2") for L, n, s in tours]
    return out + [WalkSpec("gt-1", "gt", "floor_1"), WalkSpec("gt-2", "gt", "floor_2"), WalkSpec("loop", "loop")]


def parse_tour(text: str) -> WalkSpec:
    """'floor_1:80:1:0' -> a tour of 80 m with 1 revisit, seed 0, on floor_1.png."""
    try:
        plan, length, revisits, seed = text.split(":")
        return WalkSpec(f"tour-{plan[-1]}-{length}m-r{revisits}-s{seed}", "tour", plan, float(length),
                        int(revisits), int(seed))
    except ValueError:
        raise SystemExit(f"--tour {text!r}: expected PLAN:LENGTH_M:REVISITS:SEED, e.g. floor_1:80:1:0") from None


def capture_kwargs(spec: WalkSpec, hilti: Path) -> dict:
    """synthesize_capture's arguments for a walk (rate 3 Hz, no people: the suite is about loops)."""
    if spec.kind == "loop":
        return dict(world="loop", n_panoramas=120, seed=spec.seed)
    plan = hilti / "floorplans" / f"{spec.plan}.png"
    if spec.kind == "gt":
        return dict(world="floorplan", floorplan=plan, trajectory_tum=hilti / "groundtruth" / GT_FILES[spec.plan])
    return dict(world="floorplan", floorplan=plan, walk="tour", length_m=spec.length_m, revisits=spec.revisits,
                seed=spec.seed)


def synth_walk(spec: WalkSpec, hilti: Path, root: Path, size: tuple[int, int]) -> tuple[Path, dict]:
    """The walk's capture (synthesised unless already there) and the wall and CPU seconds its synthesis took
    (kept beside it in NAME.synth.json; ``cached`` says whether it was there already)."""
    from rigor.synthetic.capture_writer import synthesize_capture

    out = root / "captures" / f"{spec.name}@{size[0]}x{size[1]}"
    record = out.parent / f"{out.name}.synth.json"
    if (out / "capture.json").is_file():
        times = json.loads(record.read_text()) if record.is_file() else {"synth_s": None, "synth_cpu_s": None}
        return out, {**times, "cached": True}
    t0, c0 = time.perf_counter(), time.process_time()
    synthesize_capture(out, size=size, **capture_kwargs(spec, hilti))
    times = {"synth_s": time.perf_counter() - t0, "synth_cpu_s": time.process_time() - c0}
    record.write_text(json.dumps(times))
    return out, {**times, "cached": False}


def run_presets(capture: Path, out: Path, presets: list[str], store: Path, flow: bool) -> list[dict]:
    """`rigor ablate CAPTURE --out OUT --preset fast --presets ... --store STORE`: the ablation rows."""
    parser = argparse.ArgumentParser()
    ablate.add_parser(parser.add_subparsers())
    argv = ["ablate", str(capture), "--out", str(out), "--preset", "fast", "--presets", *presets,
            "--store", str(store)] + ([] if flow else ["--no-flow"])
    args = parser.parse_args(argv)
    args.func(args)
    return json.loads((out / "ablation.json").read_text())


def walk_length_m(capture: Path) -> tuple[float, int]:
    """Metres walked (horizontal) and panoramas of a capture, from its GT trajectory."""
    P = read_tum(capture / "gt" / "trajectory.tum").positions
    return float(np.linalg.norm(np.diff(P[:, :2], axis=0), axis=1).sum()), len(P)


def stress_row(spec: WalkSpec, capture: Path, out: Path, presets: list[str], times: dict[str, float],
               ablation: list[dict]) -> dict:
    """One row of the table: the walk, its size, wall/CPU seconds and, per preset, ATE and accepted loops."""
    length, n = walk_length_m(capture)
    row = {"walk": spec.name, "length_m": round(length, 1), "panoramas": n,
           **{k: round(v, 1) if isinstance(v, float) else v for k, v in times.items()}}
    by_preset = {r["preset"]: r for r in ablation}
    for p in presets:
        r = by_preset.get(p, {})
        row[f"ate_m:{p}"] = r.get("ate_rmse_m")
        row[f"loops:{p}"] = r.get("n_loops_accepted")
        row[f"true_false:{p}"] = loop_truth(out / p)
    return row


def _seconds(r: dict, key: str) -> str:
    """'W s wall, C s CPU (w / c s per panorama)' of the row's KEY_s and KEY_cpu_s ('?' when unknown)."""
    wall, cpu, n = r.get(f"{key}_s"), r.get(f"{key}_cpu_s"), r["panoramas"]
    if wall is None or cpu is None:
        return "? s"
    return f"{wall:.0f} s wall, {cpu:.0f} s CPU ({wall / n:.2f} / {cpu / n:.2f} s per panorama)"


def progress_line(r: dict, n_presets: int) -> str:
    """'stress: WALK: N panoramas, L m; synth ...; N preset runs ...' (wall and process CPU time)."""
    cached = " (cached; when made)" if r.get("cached") else ""
    return (f"stress: {r['walk']}: {r['panoramas']} panoramas, {r['length_m']:.0f} m; synth{cached} "
            f"{_seconds(r, 'synth')}; {n_presets} preset runs {_seconds(r, 'run')}")


def plan_only(walks: list[WalkSpec], hilti: Path) -> None:
    from rigor.synthetic.capture_writer import plan_capture

    for spec in walks:
        kw = dict(n_panoramas=None, rate_hz=3.0, trajectory_tum=None, floorplan=None, floorplan_resolution_m=0.01,
                  people=0, seed=0)
        kw.update(capture_kwargs(spec, hilti))
        t0 = time.perf_counter()
        walk, _ = plan_capture(**kw)
        P = walk.T_world_pano[:, :2, 3]
        print(f"{spec.name}: {len(walk)} panoramas, {np.linalg.norm(np.diff(P, axis=0), axis=1).sum():.0f} m "
              f"(planned in {time.perf_counter() - t0:.1f} s)")


def choose_presets(args) -> list[str]:
    presets = [p if p != "REFERENCE" else args.reference_preset for p in args.presets]
    kept = [p for p in presets if p in PRESETS]
    for p in presets:
        if p not in PRESETS:
            print(f"stress: preset {p!r} does not exist (yet): skipped", file=sys.stderr)
    return kept


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hilti", type=Path, required=True, help="folder with floorplans/ and groundtruth/")
    ap.add_argument("--out", type=Path, required=True, help="suite folder (captures/, artifacts/, runs/)")
    ap.add_argument("--walks", nargs="+", default=None, help="names of default walks to run (default: all)")
    ap.add_argument("--tour", action="append", default=[], help="PLAN:LENGTH_M:REVISITS:SEED instead")
    ap.add_argument("--presets", nargs="+", default=["sequential", "REFERENCE", "paper"],
                    help="presets to run (REFERENCE = --reference-preset)")
    ap.add_argument("--reference-preset", default="paper-reference-graph", help="the reference graph's preset")
    ap.add_argument("--size", default="768x384", help="panorama size WxH of the captures")
    ap.add_argument("--flow", action="store_true", help="run through the Prefect flow (default: direct)")
    ap.add_argument("--plan-only", action="store_true", help="only plan the walks and print their sizes")
    ap.add_argument("--merge", type=Path, nargs="+", default=None,
                    help="instead of running: one table from these suite folders or stress JSON files (rows of one walk "
                         "merged in order, later columns win)")
    args = ap.parse_args(argv)
    if args.merge:
        rows, text = merge_suites(args.merge, choose_presets(args))
        (args.out / "stress.md").write_text(text + "\n")
        (args.out / "stress.json").write_text(json.dumps({"rows": rows}, indent=1))
        print(text)
        return 0
    walks = [parse_tour(t) for t in args.tour] or [w for w in default_walks()
                                                   if args.walks is None or w.name in args.walks]
    if args.plan_only:
        plan_only(walks, args.hilti)
        return 0
    presets, size = choose_presets(args), parse_size(args.size)
    rows = []
    for spec in walks:
        capture, times = synth_walk(spec, args.hilti, args.out, size)
        t0, c0 = time.perf_counter(), time.process_time()
        run_dir = args.out / "runs" / capture.name
        ablation = run_presets(capture, run_dir, presets, args.out / "artifacts", args.flow)
        times.update(run_s=time.perf_counter() - t0, run_cpu_s=time.process_time() - c0)
        rows.append(stress_row(spec, capture, run_dir, presets, times, ablation))
        print(progress_line(rows[-1], len(presets)), flush=True)
    table = markdown(rows, presets)
    (args.out / "stress.md").write_text(table + "\n")
    (args.out / "stress.json").write_text(json.dumps({"walks": [asdict(w) for w in walks], "rows": rows}, indent=1))
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
