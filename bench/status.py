"""Benchmark: ``rigor status`` on the record of a long run that has just started (issue 13: <= 1 s during the run).

Writes, once, a ``run.json`` of ``--units`` units (default 7,535: the 5,353-panorama tour) of which the first
``--done`` are executed and the rest pending, and a local artifact store holding the done units and every
500th pending one (finished by another worker, so ``in store``). Then times the whole command ``python -m rigor
status RUN`` (Python's start and every import included) ``--runs`` times in fresh processes, wall and the child's
CPU, with the ``rigor`` that ``PYTHONPATH`` names (compare two versions of the code that way; the record and the
store are the same files).

    python bench/status.py [--work DIR] [--units 7535] [--done 1000] [--runs 7]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

KINDS = ("render", "describe", "predict", "normalise", "align", "repair", "joint", "verify")


def write_run(root: Path, units: int, done: int) -> Path:
    """``root/out/run.json`` and ``root/store`` as described in the module docstring (kept if present)."""
    from rigor.io.runlog import RunRecord, UnitRecord
    from rigor.io.store import ArtifactStore

    out = root / f"out-{units}-{done}"
    if (out / "run.json").exists():
        return out
    store = ArtifactStore(str(root / f"store-{units}-{done}"))
    records = []
    for i in range(units):
        kind = KINDS[i % len(KINDS)]
        key = hashlib.sha256(f"unit {i}".encode()).hexdigest()
        if i < done or i % 500 == 0:
            store.write_json(kind, key, {"i": i})
        records.append(UnitRecord(name=f"{kind}/unit-{i:05d}", stage=kind, key=key, kind=kind,
                                  status="executed" if i < done else "pending"))
    out.mkdir(parents=True, exist_ok=True)
    record = RunRecord(capture="synthetic", store=store.url, units=records)
    (out / "run.json").write_text(record.model_dump_json(indent=1))
    return out


def time_status(run_dir: Path) -> tuple[float, float, str]:
    """(wall s, child CPU s, last line) of one ``python -m rigor status run_dir``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "rigor", "status", str(run_dir)], capture_output=True, text=True,
                          env=os.environ.copy(), cwd=run_dir)  # not a checkout: `-m` puts the cwd first on sys.path
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"rigor status failed: {proc.stderr.strip()}")
    return wall, cpu, proc.stdout.strip().splitlines()[-1]


def rigor_used(run_dir: Path) -> str:
    """The rigor package the timed child imports (PYTHONPATH, else the installed one)."""
    return subprocess.run([sys.executable, "-c", "import rigor, os; print(os.path.dirname(rigor.__file__))"],
                          capture_output=True, text=True, check=True, cwd=run_dir).stdout.strip()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--work", type=Path, default=Path("/tmp/rigor-bench-status"))
    p.add_argument("--units", type=int, default=7535)
    p.add_argument("--done", type=int, default=1000)
    p.add_argument("--runs", type=int, default=7)
    args = p.parse_args()
    run_dir = write_run(args.work, args.units, args.done)
    time_status(run_dir)  # warm the page cache
    walls, cpus = [], []
    for _ in range(args.runs):
        wall, cpu, last = time_status(run_dir)
        walls.append(wall)
        cpus.append(cpu)
    print(machine())
    print(json.dumps({"units": args.units, "done": args.done, "runs": args.runs,
                      "wall_s_median": round(statistics.median(walls), 3), "wall_s_max": round(max(walls), 3),
                      "cpu_s_median": round(statistics.median(cpus), 3), "cpu_s_max": round(max(cpus), 3),
                      "totals": last, "rigor": rigor_used(run_dir)}))


if __name__ == "__main__":
    main()
