"""Cost of running the recipe through Prefect: stage functions called directly vs the reconstruct flow.

On the demo capture (``rigor demo``'s default: loop world, 120 panoramas, 1024x512, seed 0; synthesized once
into ``--cache`` unless ``--capture`` is given) with the demo's config (preset fast, simulated predictor
seeded 0, oracle masker), in one process:

(a) direct: ``prepare_run`` + ``run_recipe`` on its thread pool, fresh output directory and store;
(b) flow: ``flows.reconstruct.reconstruct_sequence`` in embedded mode, fresh output directory and store.

Both compute every unit. The embedded Prefect server is started (and timed) before (b), so (b) is the flow's
own overhead; the server start (a fresh PREFECT_HOME, so it includes the DB migrations) is reported apart.
Heavy modules are imported before either timing so neither pays first-import costs.

    .venv/bin/python bench/flow_overhead.py [--capture DIR] [--cache DIR] [--work DIR] [--order direct,flow]

Prints the date, the machine and one line per measurement, then the ratio flow/direct (target <= 1.15).
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

DEMO = {"world": "loop", "n_panoramas": 120, "size": (1024, 512), "seed": 0}


def machine() -> str:
    model = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    return (f"{platform.node()}: nproc {os.cpu_count()}, CPU {model}, Python {platform.python_version()}, "
            f"load average {' '.join(f'{x:.2f}' for x in load)}")


def demo_capture(cache: Path) -> Path:
    """The demo capture, synthesized once into ``cache`` (reused when its parameters match)."""
    from rigor.synthetic.capture_writer import synthesize_capture

    cap, stamp = cache / "capture", cache / "capture.params.json"
    key = json.dumps(DEMO, sort_keys=True)
    if (cap / "capture.json").exists() and stamp.exists() and stamp.read_text() == key:
        return cap
    shutil.rmtree(cap, ignore_errors=True)
    t0 = time.perf_counter()
    synthesize_capture(cap, **DEMO)
    stamp.write_text(key)
    print(f"synthesized the demo capture in {time.perf_counter() - t0:.1f} s -> {cap}")
    return cap


def demo_config():
    """What `rigor demo` runs with (rigor/cli/demo.py + options.py on a synthetic capture)."""
    from rigor.config import load_config

    return load_config("fast", None, {"predictor.kind": "simulated", "masker.kind": "oracle",
                                      "predictor.simulated.noise": "default",
                                      "predictor.simulated.seed": DEMO["seed"]})


def warm_imports() -> None:
    import rigor.eval.evaluate  # noqa: F401
    import rigor.method.fuse.fusion  # noqa: F401
    import rigor.method.graph  # noqa: F401
    import rigor.pipeline.run  # noqa: F401
    import rigor.synthetic.simulator  # noqa: F401


def run_direct(capture: Path, out: Path, cfg) -> dict:
    from rigor.pipeline.prepare import prepare_run
    from rigor.pipeline.run import run_recipe

    return run_recipe(prepare_run(capture, out, cfg))


def run_flow(capture: Path, out: Path, cfg) -> dict:
    from flows.reconstruct import reconstruct_sequence

    return reconstruct_sequence(str(capture), str(out), cfg.model_dump(mode="json"))


def start_embedded_server() -> float:
    """Seconds until the embedded (temporary) Prefect server answers: what the first flow call would pay."""
    from prefect.client.orchestration import get_client

    t0 = time.perf_counter()
    with get_client(sync_client=True) as client:
        client.api_healthcheck()
    return time.perf_counter() - t0


def executed(out: Path) -> str:
    from rigor.io import runlog

    totals = runlog.load(out).totals()
    return f"{totals['executed']} units executed, {totals['reused']} reused"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--capture", help="capture to use instead of the demo capture")
    p.add_argument("--cache", default=str(REPO / "runs" / "bench-cache" / "demo-loop120-1024x512-s0"),
                   help="where the demo capture is synthesized once")
    p.add_argument("--work", help="directory for the two runs (default: a temporary one, removed after)")
    p.add_argument("--order", default="direct,flow", help="order of the runs, e.g. flow,direct")
    args = p.parse_args(argv)

    work = Path(args.work or tempfile.mkdtemp(prefix="rigor-flow-overhead-"))
    work.mkdir(parents=True, exist_ok=True)
    from flows.settings import configure_prefect

    os.environ.pop("PREFECT_API_URL", None)
    os.environ.setdefault("PREFECT_LOGGING_TO_API_WHEN_MISSING_FLOW", "ignore")  # rigor logs of run (a)
    configure_prefect(work / "prefect-home", log_level="WARNING")
    print(f"# flow overhead — {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}")
    print(f"# {machine()}")
    capture = Path(args.capture) if args.capture else demo_capture(Path(args.cache))
    cfg = demo_config()
    warm_imports()
    import flows.reconstruct as fr

    print(f"# capture {capture}, preset {cfg.preset}, flow task workers {fr.WORKERS}")
    times = {}
    for name in args.order.split(","):
        if name == "flow":
            times["server_start"] = start_embedded_server()
            print(f"embedded server start: {times['server_start']:.1f} s")
        out = work / f"run-{name}"
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        (run_flow if name == "flow" else run_direct)(capture, out, cfg)
        times[name] = time.perf_counter() - t0
        print(f"{name:>6}: {times[name]:.1f} s ({executed(out)})")
    ratio = times["flow"] / times["direct"]
    print(f"flow/direct = {ratio:.3f} (target <= 1.15); with the server start: "
          f"{(times['flow'] + times['server_start']) / times['direct']:.3f}")
    print("RESULT " + json.dumps({k: round(v, 2) for k, v in times.items()} | {"ratio": round(ratio, 3)}))
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
