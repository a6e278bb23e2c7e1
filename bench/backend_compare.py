"""Benchmark: this checkout's back end against a frozen copy of other code, in one sitting (issue 13 part 4).

Runs ``bench/backend.py`` (this checkout's script) alternately on the baseline code and on this checkout's
code, in fresh processes (``PYTHONPATH`` picks which ``rigor`` is imported), ``--rounds`` times each (the order
swapped every round, so load drifts hit both alike), and prints per stage the best process-CPU ms per
panorama of each, their ratio, and whether the stage's output digests (``bench/backend.py``'s
:class:`Digests`) are equal: equal digests = bit-identical outputs.

Usage: ``python bench/backend_compare.py (--ref REV | --baseline DIR) [--rounds 2] [--panoramas 120]
[--work DIR] [--cv-threads 1] [--quality]``. ``--ref`` extracts ``git archive REV`` into a temporary folder (the frozen
copy); ``--baseline`` uses a folder holding a ``rigor/`` package. Run it with ``OPENBLAS_NUM_THREADS=1`` for
the one-thread numbers (the children inherit the environment).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def frozen_copy(ref: str, dest: Path) -> Path:
    """``git archive ref`` of this repository extracted into ``dest`` (returned)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def run_once(code_dir: Path, args, out: Path) -> dict:
    """One ``bench/backend.py`` run importing ``rigor`` from ``code_dir``; its JSON result."""
    env = dict(os.environ, PYTHONPATH=str(code_dir))
    cmd = [sys.executable, str(HERE / "backend.py"), "--panoramas", str(args.panoramas), "--work", str(args.work),
           "--json", str(out)]
    if args.cv_threads is not None:
        cmd += ["--cv-threads", str(args.cv_threads)]
    if args.quality:
        cmd.append("--quality")
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.read_text())


def best(runs: list[dict], key: str) -> dict[str, float]:
    return {k: min(r[key][k] for r in runs) for k in runs[0][key]}


def report(base: list[dict], new: list[dict]) -> None:
    P = new[0]["panoramas"]
    bc, nc = best(base, "cpu_s"), best(new, "cpu_s")
    loads = [r[k] for r in base + new for k in ("load_before", "load_after")]
    print(f"{len(new)} rounds, {P} panoramas, load {min(loads):.1f}-{max(loads):.1f}; best process CPU ms per "
          f"panorama (one thread if OPENBLAS_NUM_THREADS=1 and --cv-threads 1)")
    print(f"  {'stage':18s} {'baseline':>9s} {'this':>9s} {'ratio':>7s}  outputs")
    for k in nc:
        same = all(r["digests"].get(k) == base[0]["digests"].get(k) for r in base + new)
        print(f"  {k:18s} {1e3 * bc[k] / P:9.2f} {1e3 * nc[k] / P:9.2f} {nc[k] / bc[k]:7.3f}  "
              f"{'identical' if same else 'DIFFERENT'}")
    total = [sum(d[k] for k in d if not k.endswith("_io")) for d in (bc, nc)]
    print(f"  {'TOTAL (compute)':18s} {1e3 * total[0] / P:9.2f} {1e3 * total[1] / P:9.2f} "
          f"{total[1] / total[0]:7.3f}  (*_io rows excluded)")
    for name, runs in (("baseline", base), ("this", new)):
        print(f"  {name}: " + ", ".join(f"{k} {v:.4f}" if isinstance(v, float) else f"{k} {v}"
                                      for k, v in runs[0]["info"].items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--ref", help="git revision to compare against (extracted with git archive)")
    src.add_argument("--baseline", type=Path, help="folder holding the baseline's rigor/ package")
    ap.add_argument("--rounds", type=int, default=2, help="runs of each version (alternating)")
    ap.add_argument("--panoramas", type=int, default=120)
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "rigor-bench-backend")
    ap.add_argument("--cv-threads", type=int, default=1)
    ap.add_argument("--quality", action="store_true", help="also ATE and CD of both (bench/backend_quality.py)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base_dir = args.baseline or frozen_copy(args.ref, Path(tmp))
        base, new = [], []
        for i in range(args.rounds):
            order = [(base_dir, base), (ROOT, new)]
            for code, runs in order if i % 2 == 0 else order[::-1]:
                runs.append(run_once(code, args, Path(tmp) / "result.json"))
        report(base, new)


if __name__ == "__main__":
    main()
