"""Benchmark: one progress write of ``run.json`` for a run of many units, the cached unit lines against the whole
record serialised again (what every write did before 2026-12-25), in one process, alternated.

A record of ``--units`` units (the 5,353-panorama tour's 7,535 by default, with a config of the fast preset's
size) is built in memory, or read from ``--run RUN_DIR``; each round changes ``--changed`` units (what finishes
between two writes) and times a write of each kind (CPU time: serialise + the file's write and replace). Prints
the median and minimum of each, their ratio and the file sizes.

    python bench/runlog.py [--units 7535] [--changed 20] [--rounds 15] [--run RUN_DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rigor.config import preset_config  # noqa: E402
from rigor.io import runlog  # noqa: E402
from rigor.io.store import make_key  # noqa: E402


def _record_log(path: Path, units: int, run: str | None) -> runlog.RunLog:
    if run:
        rec = runlog.load(run)
        log = runlog.RunLog(path, **rec.model_dump(exclude={"units"}))
        log.set_pending([(u.name, u.key, u.kind) for u in rec.units])
        return log
    log = runlog.RunLog(path, capture="/data/tour", input_digest="d" * 64,
                        config=preset_config("fast").model_dump(mode="json"), versions=runlog.installed_versions())
    log.set_pending([(f"predict/block-{i:05d}", make_key("predict", "1", {"i": i}, None, [])) for i in range(units)])
    return log


def _old_write(log: runlog.RunLog) -> int:
    """What a write did before: the whole record dumped and serialised with indent 1."""
    text = json.dumps(log.record.model_dump(mode="json"), indent=1)
    tmp = log.path.with_name(".old.tmp")
    tmp.write_text(text)
    os.replace(tmp, log.path.with_name("old.json"))
    return len(text)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--units", type=int, default=7535)
    p.add_argument("--changed", type=int, default=20)
    p.add_argument("--rounds", type=int, default=15)
    p.add_argument("--run", default=None, help="take the units of this run directory's run.json")
    args = p.parse_args(argv)
    print(machine())
    with tempfile.TemporaryDirectory() as tmp:
        log = _record_log(Path(tmp), args.units, args.run)
        log.write_interval_s = 3600.0  # only the timed writes below
        names = [u.name for u in log.record.units]
        new_ms, old_ms, sizes = [], [], {}
        for r in range(args.rounds):
            for name in names[r * args.changed:(r + 1) * args.changed]:
                log.start_unit(name, "")
                log.finish_unit(name, "executed")
            for kind in (("new", "old") if r % 2 == 0 else ("old", "new")):
                t0 = time.process_time()
                if kind == "new":
                    log._write()
                    sizes["new"] = log.path.stat().st_size
                else:
                    sizes["old"] = _old_write(log)
                (new_ms if kind == "new" else old_ms).append(1e3 * (time.process_time() - t0))
        assert json.loads(log.path.read_text()) == json.loads(log.path.with_name("old.json").read_text())
    nm, om = statistics.median(new_ms), statistics.median(old_ms)
    print(f"{len(names)} units, {args.changed} changed per write, {args.rounds} rounds (CPU ms per write)")
    print(f"cached lines: median {nm:.1f} ms (min {min(new_ms):.1f}), {sizes['new'] / 1e6:.2f} MB")
    print(f"whole record: median {om:.1f} ms (min {min(old_ms):.1f}), {sizes['old'] / 1e6:.2f} MB")
    print(f"ratio cached / whole: {nm / om:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
