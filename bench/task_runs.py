"""Benchmark: what one Prefect task run costs the embedded server and the flow process, with and without a setting.

Each measurement is a fresh process on a fresh ``PREFECT_HOME``: ``flows.settings.configure_prefect``, one warm-up
flow (the server's start is not counted), then ``--flows`` flows in a row, each ``--units`` trivial units through
the product's scheduler and launcher (``rigor.pipeline.schedule.Scheduler`` + ``flows.reconstruct.prefect_launcher``,
one unit per task run, chains of four), then ``--tail-s`` seconds of nothing: what the server still does for those
flows after they returned (it records and persists events from queues). Reports per task run the flow process's
and the server's CPU during the flows and in the tail, and the size of ``prefect.db`` (with its WAL) at the end.

``--compare VAR=VALUE [VAR=VALUE ...]`` runs ``--rounds`` pairs, alternately with the defaults and with those
variables set, and prints each pair and the mean of each side.

    python bench/task_runs.py [--units 500] [--flows 2] [--tail-s 3] [--rounds 3] [--compare VAR=VALUE ...]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402


def _cpu() -> tuple[float, float]:
    """(this process, its children = the embedded server) CPU seconds."""
    import psutil

    me = psutil.Process()
    t = me.cpu_times()
    server = 0.0
    for child in me.children(recursive=True):
        try:
            c = child.cpu_times()
            server += c.user + c.system
        except psutil.Error:
            pass
    return t.user + t.system, server


def _unit(i: int, prev=None) -> dict:
    return {"i": i}


def child(units: int, flows: int, tail_s: float) -> dict:
    sys.path.insert(0, str(ROOT))
    from flows.settings import configure_prefect

    configure_prefect()
    from prefect import flow

    from flows.reconstruct import prefect_launcher, reconstruct_sequence
    from rigor.pipeline.schedule import Scheduler

    def recipe() -> None:
        s = Scheduler(prefect_launcher, 2)
        prev = None
        for i in range(units):
            prev = s.submit("align", _unit, i, prev if i % 4 else None)
        s.wait_all()

    runner = reconstruct_sequence.task_runner.duplicate()  # the product flow's task runner
    trivial = flow(name="task-runs-bench", task_runner=runner)(recipe)
    flow(name="warm-up")(lambda: 1)()
    rows = []
    for _ in range(flows):
        (m0, s0), t0 = _cpu(), time.perf_counter()
        trivial()
        (m1, s1), wall = _cpu(), time.perf_counter() - t0
        rows.append({"flow_ms": round(1e3 * (m1 - m0) / units, 2), "server_ms": round(1e3 * (s1 - s0) / units, 2),
                     "wall_ms": round(1e3 * wall / units, 2)})
    (m0, s0) = _cpu()
    time.sleep(tail_s)
    m1, s1 = _cpu()
    home = Path(os.environ["PREFECT_HOME"])
    db = sum(p.stat().st_size for p in home.glob("prefect.db*"))
    n = units * flows
    return {"flows": rows, "tail_flow_ms": round(1e3 * (m1 - m0) / n, 2),
            "tail_server_ms": round(1e3 * (s1 - s0) / n, 2),
            "total_ms": round(sum(r["flow_ms"] + r["server_ms"] for r in rows) / flows
                              + 1e3 * ((m1 - m0) + (s1 - s0)) / n, 2),
            "db_mb_per_1000": round(db / 2**20 / n * 1000, 2)}


def measure(args, extra_env: dict[str, str]) -> dict:
    with tempfile.TemporaryDirectory(prefix="rigor-task-runs-") as home:
        env = dict(os.environ, PREFECT_HOME=home, **extra_env)
        out = subprocess.run([sys.executable, __file__, "--child", "--units", str(args.units), "--flows",
                              str(args.flows), "--tail-s", str(args.tail_s)], env=env, capture_output=True,
                             text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--units", type=int, default=500)
    p.add_argument("--flows", type=int, default=2)
    p.add_argument("--tail-s", type=float, default=3.0)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--compare", nargs="*", default=[])
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(json.dumps(child(args.units, args.flows, args.tail_s)))
        return
    print(machine())
    other = dict(x.split("=", 1) for x in args.compare)
    sides: dict[str, list[dict]] = {"defaults": [], "with": []}
    for r in range(args.rounds):
        for name, env in (("defaults", {}), ("with", other))[:: 1 if r % 2 == 0 or not other else -1]:
            if name == "with" and not other:
                continue
            res = measure(args, env)
            sides[name].append(res)
            print(f"round {r} {name}: {json.dumps(res)}", flush=True)
    for name, rows in sides.items():
        if rows:
            print(f"{name}{' ' + ' '.join(args.compare) if name == 'with' else ''}: total "
                  f"{statistics.mean(x['total_ms'] for x in rows):.2f} ms CPU a task run (flows + server + tail), "
                  f"tail {statistics.mean(x['tail_server_ms'] for x in rows):.2f} ms, prefect.db "
                  f"{statistics.mean(x['db_mb_per_1000'] for x in rows):.1f} MB per 1,000 task runs")


if __name__ == "__main__":
    main()
