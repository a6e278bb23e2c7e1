"""Issue 13 part 7: resume at scale. kill -9 a long run at random points, rerun, compare with an uninterrupted run.

Usage::

    python bench/resume_scale.py --capture CAPTURE --reference RUN --work DIR [--kills 3] [--seed 0]
        [--no-flow] [--set KEY=VALUE ...]

``RUN`` is an uninterrupted run of ``CAPTURE`` made with the same options (``bench/scale.py`` makes them:
``--preset fast`` at the test sizes, plus the ``--set`` given here). The run in ``DIR/run`` (its own store) is
started ``--kills`` times and each time killed with SIGKILL (its whole process group: the embedded Prefect
server too) once a random number of artifacts is published: seeded uniform fractions of the reference's
total between 5 % and 90 %, sorted (and at least one more than at the last kill); then it runs to the end.
Checked and printed (also ``DIR/resume.json``):

- every output file of ``RUN/reconstruction`` is byte-identical in ``DIR/run/reconstruction`` (but
  ``report.html``, which holds the run's own unit timings);
- nothing published before a kill was computed again: every completion marker seen at a kill is unchanged
  at the end (same bytes: a unit computed again would write a new one, with its own ``written_at``), and the
  final run's ``run.json`` calls every unit whose artifact existed at the last kill ``reused``;
- per attempt: wall time, artifacts published, units executed / reused in the final attempt.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402
from scale import SMALL  # noqa: E402

from rigor.io.store_layout import MARKER  # noqa: E402  (the store's layout: <kind>/<xx>/<key>.zarr/MARKER)


def published(store: Path) -> dict[str, bytes]:
    """Completion records of a local store: ``kind/key`` -> the marker's (or the JSON artifact's) bytes."""
    out: dict[str, bytes] = {}
    if not store.is_dir():
        return out
    for kind in os.scandir(store):
        if not kind.is_dir() or kind.name.startswith("."):
            continue
        for prefix in os.scandir(kind.path):
            if not prefix.is_dir():
                continue
            for entry in os.scandir(prefix.path):
                name = entry.name
                if name.endswith(".zarr"):
                    marker = Path(entry.path) / MARKER
                    if marker.exists():
                        out[f"{kind.name}/{name[:-5]}"] = marker.read_bytes()
                elif name.endswith(".json") and not name.startswith("."):
                    out[f"{kind.name}/{name[:-5]}"] = Path(entry.path).read_bytes()
    return out


def attempt(cmd: list[str], log: Path, store: Path, kill_at: int | None) -> dict:
    """Run ``cmd``; with ``kill_at``, SIGKILL its process group once ``kill_at`` artifacts are published."""
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
        while kill_at is not None and proc.poll() is None:
            if len(published(store)) >= kill_at:
                os.killpg(proc.pid, signal.SIGKILL)
                break
            time.sleep(1.0)
        rc = proc.wait()
    return {"rc": rc, "killed": rc == -signal.SIGKILL, "wall_s": round(time.perf_counter() - t0, 1),
            "published": len(published(store))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--capture", required=True)
    p.add_argument("--reference", required=True, help="an uninterrupted run of the capture, same options")
    p.add_argument("--work", required=True)
    p.add_argument("--kills", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-flow", action="store_true", help="run without Prefect (default: the flow)")
    p.add_argument("--set", action="append", default=[], help="extra config override (as the reference's)")
    args = p.parse_args(argv)
    ref, work = Path(args.reference), Path(args.work)
    run_dir, store = work / "run", work / "run" / "artifacts"
    shutil.rmtree(run_dir, ignore_errors=True)
    work.mkdir(parents=True, exist_ok=True)
    total = len(published(ref / "artifacts"))
    cmd = [sys.executable, "-m", "rigor", "run", args.capture, "--out", str(run_dir), "--preset", "fast", *SMALL,
           *[a for kv in args.set for a in ("--set", kv)], *(["--no-flow"] if args.no_flow else [])]
    rng = random.Random(args.seed)
    fractions = sorted(rng.uniform(0.05, 0.9) for _ in range(args.kills))
    print(machine(), f"reference publishes {total} artifacts", flush=True)
    attempts, seen = [], {}
    for k in range(args.kills + 1):
        last = k == args.kills
        kill_at = None if last else max(int(fractions[k] * total), len(seen) + 1)
        row = {"attempt": k + 1, "kill_at": kill_at,
               **attempt(cmd, work / f"attempt-{k + 1}.log", store, kill_at)}
        print(json.dumps(row), flush=True)
        if not last and not row["killed"]:
            raise SystemExit(f"attempt {k + 1} ended (exit {row['rc']}) before its kill at {kill_at} artifacts")
        attempts.append(row)
        if not last:
            seen = published(store)
    if attempts[-1]["rc"] != 0:
        raise SystemExit(f"the final attempt failed (exit {attempts[-1]['rc']}): see {work}/attempt-*.log")
    now = published(store)
    rewritten = sorted(k for k, v in seen.items() if now.get(k) != v)
    units = json.loads((run_dir / "run.json").read_text())["units"]
    recomputed = sorted(u["name"] for u in units if f"{u['kind']}/{u['key']}" in seen and u["status"] != "reused")
    compared = sorted(f for f in (ref / "reconstruction").iterdir() if f.is_file() and f.name != "report.html")
    differ = [f.name for f in compared if f.read_bytes() != (run_dir / "reconstruction" / f.name).read_bytes()]
    status = {s: sum(u["status"] == s for u in units) for s in ("executed", "reused")}
    result = {"machine": machine(), "attempts": attempts, "artifacts_total": total, "published_at_last_kill": len(seen),
              "markers_rewritten": rewritten, "units_recomputed": recomputed, "final_units": status,
              "outputs_differ": differ, "outputs_compared": [f.name for f in compared]}
    (work / "resume.json").write_text(json.dumps(result, indent=1))
    print(json.dumps({k: v for k, v in result.items() if k != "attempts"}), flush=True)
    return 0 if not (rewritten or recomputed or differ) else 1


if __name__ == "__main__":
    raise SystemExit(main())
