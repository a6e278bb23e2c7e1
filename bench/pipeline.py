"""The schedule beside a GPU: wall time of a reconstruction over the time its predictor takes, barrier vs pipelined.

On the demo capture (``rigor demo``'s loop world and walk, seed 0; by default 120 panoramas at 256x128 so that
it fits our 2-core machines; synthesized once into ``--cache`` unless ``--capture`` is given) with the demo's
config (preset fast, simulated predictor seeded 0, oracle masker) at small view sizes, and the timed
predictor stand-in ``predictor.simulated.latency_s_per_view`` (default 0.025 s per view, our estimate of
DA3-Large on an H100 at 504x336; the simulation's own work counts toward it, the rest is slept). In one
process, for each schedule in ``--modes`` (fresh output directory and store, every unit computed):

- wall: ``run_recipe`` from its start to the run directory written (the evaluation against ground truth,
  the lab's check and not part of a reconstruction, is left out of the run);
- predictor: the sum of the wall time of every predictor call (blocks and joint predictions);
- ratio = wall / predictor: 1.0 means the CPU stages are hidden behind the predictor (aim: pipelined <= 1.10).

    .venv/bin/python bench/pipeline.py [--capture DIR] [--cache DIR] [--panoramas 120] [--size 256x128]
        [--latency-s-per-view 0.025] [--modes barrier,pipelined] [--cpu-workers 2] [--batch-units 4]

Prints the date, the machine and one line per schedule.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

SMALL = {"render.width_px": 128, "render.height_px": 96, "predictor.simulated.process_width_px": 84,
         "predictor.simulated.process_height_px": 56}


class TimedPredictor:
    """A predictor that sums the wall time of its calls (calls are serialised by the run's predict lock)."""

    def __init__(self, inner):
        self.inner, self.seconds, self.calls, self.views = inner, 0.0, 0, 0

    @property
    def identity(self) -> dict:
        return self.inner.identity

    def predict(self, views):
        t0 = time.perf_counter()
        try:
            return self.inner.predict(views)
        finally:
            self.seconds += time.perf_counter() - t0
            self.calls += 1
            self.views += len(views)


def demo_capture(args) -> Path:
    if args.capture:
        return Path(args.capture)
    from rigor.cli.demo import ensure_capture

    w, h = (int(x) for x in args.size.lower().split("x"))
    params = {"world": "loop", "n_panoramas": args.panoramas, "size": (w, h), "seed": 0, "trajectory_tum": None,
              "floorplan": None, "floorplan_resolution_m": 0.01, "people": 0}
    cache = Path(args.cache or Path(tempfile.gettempdir()) / f"rigor-bench-pipeline-{args.panoramas}-{args.size}")
    cache.mkdir(parents=True, exist_ok=True)
    return ensure_capture(cache, params)


def run_once(capture: Path, out: Path, mode: str, args) -> dict:
    import rigor.pipeline.run as run_mod
    from rigor.config import load_config
    from rigor.pipeline.prepare import prepare_run

    cfg = load_config("fast", None, {**SMALL, "predictor.kind": "simulated", "masker.kind": "oracle",
                                     "predictor.simulated.seed": 0, "schedule.mode": mode,
                                     "schedule.cpu_workers": args.cpu_workers,
                                     "schedule.batch_units": args.batch_units,
                                     "predictor.simulated.latency_s_per_view": args.latency_s_per_view})
    ctx = prepare_run(capture, out, cfg)
    timed = TimedPredictor(ctx.predictor)
    ctx.__dict__["predictor"] = timed  # RunContext's cached backend property
    evaluate = run_mod.evaluate_against_capture
    run_mod.evaluate_against_capture = lambda ctx: None  # the lab's check, not part of the reconstruction
    try:
        t0 = time.perf_counter()
        result = run_mod.run_recipe(ctx)
        wall = time.perf_counter() - t0
    finally:
        run_mod.evaluate_against_capture = evaluate
    return {"mode": mode, "wall_s": wall, "predictor_s": timed.seconds, "calls": timed.calls, "views": timed.views,
            "blocks": result["summary"]["blocks"], "loops_verified": result["summary"]["loops_verified"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--capture", help="capture folder (default: the demo capture, synthesized into --cache)")
    p.add_argument("--cache", help="where the demo capture is synthesized once")
    p.add_argument("--panoramas", type=int, default=120, help="panoramas of the demo capture")
    p.add_argument("--size", default="256x128", help="equirect size WxH of the demo capture")
    p.add_argument("--latency-s-per-view", type=float, default=0.025, help="predictor stand-in, s per view")
    p.add_argument("--modes", default="barrier,pipelined", help="schedules to run, in this order")
    p.add_argument("--cpu-workers", type=int, default=2, help="schedule.cpu_workers")
    p.add_argument("--batch-units", type=int, default=4, help="schedule.batch_units (units per launch)")
    p.add_argument("--work", help="parent of the output directories (default: a temporary one)")
    args = p.parse_args(argv)
    capture = demo_capture(args)
    import rigor.pipeline.run  # noqa: F401  (imports paid before any timing)
    import rigor.synthetic.simulator  # noqa: F401

    work = Path(args.work or tempfile.mkdtemp(prefix="rigor-bench-pipeline-"))
    print(f"# {machine()}")
    print(f"# capture {capture}, latency {args.latency_s_per_view} s/view, cpu_workers {args.cpu_workers}")
    for i, mode in enumerate(args.modes.split(",")):  # a fresh directory each, so a mode can be repeated
        r = run_once(capture, work / f"{i}-{mode}", mode, args)
        print(f"{r['mode']:<10} wall {r['wall_s']:7.2f} s  predictor {r['predictor_s']:7.2f} s "
              f"({r['calls']} calls, {r['views']} views)  wall/predictor {r['wall_s'] / r['predictor_s']:.3f}  "
              f"[{r['blocks']} blocks, {r['loops_verified']} loops verified]", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
