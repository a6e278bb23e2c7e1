"""Issue 13 part 3: the whole pipeline at thousands of panoramas, through the flow and ``--no-flow``.

Usage::

    python bench/scale.py --work DIR --panoramas 1000 5000 [--modes flow direct] [--size 128x64]
        [--status-every-s 5] [--set KEY=VALUE ...]

Per panorama count N: a walking tour of about N panoramas through the Hilti floor-1 plan (``--plan``; one
revisit per 500 panoramas; planned at 0.373 m per panorama at 3 Hz, the tour's own count follows from its
length: 1,086 for 1,000, 5,353 for 5,000) is synthesised once into ``DIR/captures/tour-N@WxH`` (GT
visibility cast at 64 px: the GT cloud is not what is measured). Each mode then runs ``rigor run CAPTURE
--preset fast`` at the test sizes (views 128x96,
predictions 84x56) as a child process with its own store ``DIR/runs/N-MODE/artifacts`` (``--fresh`` removes an
old run first). While it runs, every 0.5 s the RSS of the process tree is sampled and every
``--status-every-s`` ``rigor status RUN`` is run and timed (the whole command, Python start included: wall
and CPU time, as the wall time on a loaded machine is mostly waiting for a core). Printed per run and
written to ``DIR/scale.json``: wall; CPU time (user + system of the run and the processes it waited for, the
Prefect server among them, from ``os.wait4``: the ``rigor status`` calls are not in it); peak RSS of the tree
and of the run process, the peak without the output cloud (the issue's: outside the fusion, export and
evaluation units, and before the last other unit ended, since the run's outputs are written from the cloud
after its units; until 2026-12-25 the time after the units counted too), the stages it happened in, the peak
while each stage had a unit running (the highest six) and during retrieval; units by status and (flow) the
Prefect task runs of the flow run in
``$PREFECT_HOME/prefect.db``; store size and file count; ``rigor status`` latency (median, max); the ATE.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import threading
import time
from datetime import datetime
from pathlib import Path

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rigor.pipeline.schedule import units_of_task_run  # noqa: E402

SMALL = ["--set", "render.width_px=128", "--set", "render.height_px=96",
         "--set", "predictor.simulated.process_width_px=84", "--set", "predictor.simulated.process_height_px=56"]
SPACING_M = 0.373  # metres between panoramas of a tour at 3 Hz (rigor.synthetic.tours' walking speed)
CLOUD_STAGES = ("fuse", "export", "deliver", "evaluate")


def tour_capture(work: Path, n: int, size: str, plan: Path, seed: int) -> Path:
    """A tour of about ``n`` panoramas (covering the plan up to 8 times), synthesised once (reused after)."""
    from rigor.synthetic.capture_writer import synthesize_capture
    from rigor.synthetic.tours import tour_walk
    from rigor.synthetic.floorplan import floorplan_world_params

    out = work / "captures" / f"tour-{n}@{size}"
    if (out / "capture.json").exists():
        return out
    w, h = (int(x) for x in size.split("x"))
    t0 = time.perf_counter()
    tour = tour_walk(plan, 0.01, n * SPACING_M, 3.0, n // 500, seed, max_rounds=8)
    params = {**floorplan_world_params(plan, 0.01, tour.walk.T_world_pano[:, :3, 3], people=0, seed=seed),
              "tour": tour.params}
    synthesize_capture(out, world="floorplan", walk="tour", floorplan=plan, floorplan_resolution_m=0.01,
                       length_m=n * SPACING_M, revisits=n // 500, size=(w, h), seed=seed, gt_vis_width=64,
                       walk_and_world=(tour.walk, params))
    print(f"synthesised {out} in {time.perf_counter() - t0:.0f} s", flush=True)
    return out


class Sampler(threading.Thread):
    """RSS of a process tree every 0.5 s, and ``rigor status`` timed every ``status_every_s``."""

    def __init__(self, proc: subprocess.Popen, run_dir: Path, status_every_s: float) -> None:
        super().__init__(daemon=True)
        self.proc, self.run_dir, self.every = psutil.Process(proc.pid), run_dir, status_every_s
        self.samples: list[tuple[float, int, int]] = []  # (unix time, tree RSS, main RSS)
        self.status_s: list[float] = []
        self.status_cpu_s: list[float] = []  # user + system CPU of each `rigor status` (the load's share aside)
        self.stop = threading.Event()

    def run(self) -> None:
        next_status = time.time() + self.every
        while not self.stop.is_set():
            try:
                procs = [self.proc, *self.proc.children(recursive=True)]
                rss = [p.memory_info().rss for p in procs if p.is_running()]
                self.samples.append((time.time(), sum(rss), rss[0]))
            except psutil.Error:
                pass
            if time.time() >= next_status and (self.run_dir / "run.json").exists():
                t0 = time.perf_counter()
                self.status_cpu_s.append(run_reaped([sys.executable, "-m", "rigor", "status", str(self.run_dir)],
                                                    subprocess.DEVNULL)[1])
                self.status_s.append(time.perf_counter() - t0)
                next_status = time.time() + self.every
            self.stop.wait(0.5)


def reap(proc: subprocess.Popen) -> tuple[int, float]:
    """Wait for ``proc`` with ``os.wait4``: its exit code and its own CPU time (user + system, with the
    children it waited for). Per process, so a `rigor status` timed meanwhile cannot take the run's share."""
    _, status, ru = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, ru.ru_utime + ru.ru_stime


def run_reaped(cmd: list[str], out) -> tuple[int, float]:
    """Run ``cmd`` (stdout and stderr to ``out``) to its end: :func:`reap`'s exit code and CPU time."""
    return reap(subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT))


def _unit_windows(record: dict, stages) -> list[tuple[float, float]]:
    out = []
    for u in record["units"]:
        if u["stage"] in stages and u.get("started") and u.get("finished"):
            out.append((datetime.fromisoformat(u["started"]).timestamp(),
                        datetime.fromisoformat(u["finished"]).timestamp()))
    return out


def _peak(samples, windows, inside: bool, until: float | None = None) -> int:
    def within(t):
        return any(a - 0.5 <= t <= b + 0.5 for a, b in windows)
    vals = [tree for t, tree, _ in samples if within(t) == inside and (until is None or t <= until + 0.5)]
    return max(vals, default=0)


def _without_cloud(samples, record: dict) -> tuple[int, float | None]:
    """The peak tree RSS outside the cloud stages' units and before the last other unit ended (after it, the
    run writes its outputs from the cloud), and that last end."""
    others = _unit_windows(record, {u["stage"] for u in record["units"]} - set(CLOUD_STAGES))
    last = max((b for _, b in others), default=None)
    return _peak(samples, _unit_windows(record, CLOUD_STAGES), False, last), last


def _peak_stages(samples, record: dict, exclude=(), until: float | None = None) -> list[str]:
    """The stages whose units ran at the moment of the tree's peak RSS (none: between units, or after them);
    with ``exclude`` and ``until``, of the peak outside those stages' units and before ``until``."""
    windows = _unit_windows(record, exclude)
    outside = [s for s in samples if not any(a - 0.5 <= s[0] <= b + 0.5 for a, b in windows)
               and (until is None or s[0] <= until + 0.5)] or samples
    t_peak = max(outside, key=lambda s: s[1])[0]
    stages = {stage for stage in {u["stage"] for u in record["units"]}
              if any(a - 0.5 <= t_peak <= b + 0.5 for a, b in _unit_windows(record, (stage,)))}
    last = max((b for _, b in _unit_windows(record, {u["stage"] for u in record["units"]})), default=t_peak)
    return sorted(stages) or (["after the units"] if t_peak > last else ["between units"])


def _after_units(samples, record: dict) -> int:
    """The peak tree RSS after the last unit ended (the run's outputs written from the cloud)."""
    last = max((b for _, b in _unit_windows(record, {u["stage"] for u in record["units"]})), default=None)
    return max((tree for t, tree, _ in samples if last is not None and t > last), default=0)


def _stage_peaks(samples, record: dict, top: int = 6) -> dict[str, float]:
    """The highest tree RSS (GiB) sampled while each stage had a unit running, the ``top`` highest stages
    (units of several stages overlap in the pipelined schedule: a stage's peak may be another's)."""
    stages = {u["stage"] for u in record["units"]}
    peaks = {stage: _peak(samples, _unit_windows(record, (stage,)), True) for stage in stages}
    return {k: round(v / 2**30, 3) for k, v in sorted(peaks.items(), key=lambda kv: -kv[1])[:top]}


def prefect_task_runs() -> dict | None:
    """Task runs of the latest flow run in ``$PREFECT_HOME/prefect.db`` (the embedded server's SQLite): the
    count, the sum of their tries (retries show here), the count per final state and the units they ran (a
    batch's name says how many); None without the file."""
    import sqlite3

    db = Path(os.environ.get("PREFECT_HOME", Path.home() / ".prefect")) / "prefect.db"
    if not db.exists():
        return None
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        (flow_run,) = con.execute("select id from flow_run order by start_time desc limit 1").fetchone()
        n, tries = con.execute("select count(*), sum(run_count) from task_run where flow_run_id = ?",
                               (flow_run,)).fetchone()
        states = dict(con.execute("select state_type, count(*) from task_run where flow_run_id = ? "
                                  "group by state_type", (flow_run,)).fetchall())
        names = [r[0] for r in con.execute("select name from task_run where flow_run_id = ?", (flow_run,))]
    finally:
        con.close()
    return {"task_runs": n, "tries": tries, "states": states, "units": sum(map(units_of_task_run, names))}


def run_one(capture: Path, run_dir: Path, mode: str, args) -> dict:
    cmd = [sys.executable, "-m", "rigor", "run", str(capture), "--out", str(run_dir), "--preset", "fast", *SMALL]
    cmd += [a for kv in args.set for a in ("--set", kv)] + (["--no-flow"] if mode == "direct" else [])
    log = open(run_dir.parent / f"{run_dir.name}.log", "w")
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    sampler = Sampler(proc, run_dir, args.status_every_s)
    sampler.start()
    rc, cpu = reap(proc)  # the run and what it waited for (the Prefect server)
    wall = time.perf_counter() - t0
    sampler.stop.set()
    sampler.join()
    if rc != 0:
        raise SystemExit(f"{mode} run failed (exit {rc}): see {log.name}")
    record = json.loads((run_dir / "run.json").read_text())
    (run_dir.parent / f"{run_dir.name}.rss.json").write_text(json.dumps(  # the timeline, for a later look
        {"samples": [[t, tree, main] for t, tree, main in sampler.samples],
         "units": [[u["name"], u.get("started"), u.get("finished")] for u in record["units"]]}))
    counts: dict[str, int] = {}
    for u in record["units"]:
        counts[u["status"]] = counts.get(u["status"], 0) + 1
    files = [p for p in (run_dir / "artifacts").rglob("*") if p.is_file()]
    metrics = run_dir / "eval" / "metrics.json"
    ate = json.loads(metrics.read_text()).get("ate_rmse_m") if metrics.exists() else None
    gib = 2 ** 30
    return {"mode": mode, "panoramas": len(json.loads((capture / "capture.json").read_text())["panoramas"]),
            "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
            "peak_rss_tree_gib": round(max(s[1] for s in sampler.samples) / gib, 3),
            "peak_rss_main_gib": round(max(s[2] for s in sampler.samples) / gib, 3),
            "peak_rss_without_cloud_gib": round(_without_cloud(sampler.samples, record)[0] / gib, 3),
            "peak_rss_retrieval_gib": round(_peak(sampler.samples, _unit_windows(record, ("retrieve",)),
                                                  True) / gib, 3),
            "peak_during": _peak_stages(sampler.samples, record),
            "peak_without_cloud_during": _peak_stages(sampler.samples, record, CLOUD_STAGES,
                                                      _without_cloud(sampler.samples, record)[1]),
            "peak_rss_after_units_gib": round(_after_units(sampler.samples, record) / gib, 3),
            "peak_rss_by_stage_gib": _stage_peaks(sampler.samples, record),
            "units": len(record["units"]), "unit_status": counts,
            "prefect": prefect_task_runs() if mode == "flow" else None,
            "store_gib": round(sum(p.stat().st_size for p in files) / gib, 3), "store_files": len(files),
            "status_s_median": round(statistics.median(sampler.status_s), 2) if sampler.status_s else None,
            "status_s_max": round(max(sampler.status_s), 2) if sampler.status_s else None,
            "status_cpu_s_median": round(statistics.median(sampler.status_cpu_s), 2) if sampler.status_s else None,
            "status_cpu_s_max": round(max(sampler.status_cpu_s), 2) if sampler.status_s else None,
            "status_calls": len(sampler.status_s), "load_at_end": round(os.getloadavg()[0], 1), "ate_m": ate}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--work", required=True, help="captures/, runs/ and scale.json go here")
    p.add_argument("--panoramas", type=int, nargs="+", default=[1000, 5000], help="panorama counts (about)")
    p.add_argument("--modes", nargs="+", default=["flow", "direct"], choices=["flow", "direct"])
    p.add_argument("--size", default="128x64", help="panorama size WxH")
    p.add_argument("--plan", default="../shared/data/hilti/floorplans/floor_1.png", help="floor plan PNG")
    p.add_argument("--seed", type=int, default=0, help="tour and texture seed")
    p.add_argument("--status-every-s", type=float, default=5.0, help="seconds between timed `rigor status`")
    p.add_argument("--set", action="append", default=[], help="extra config override for every run")
    p.add_argument("--fresh", action="store_true", help="remove an existing run directory first")
    args = p.parse_args(argv)
    work = Path(args.work)
    print(machine(), flush=True)
    rows = []
    for n in args.panoramas:
        capture = tour_capture(work, n, args.size, Path(args.plan), args.seed)
        for mode in args.modes:
            run_dir = work / "runs" / f"{n}-{mode}"
            if args.fresh:
                shutil.rmtree(run_dir, ignore_errors=True)
            run_dir.parent.mkdir(parents=True, exist_ok=True)
            row = run_one(capture, run_dir, mode, args)
            print(json.dumps(row), flush=True)
            rows.append(row)
    (work / "scale.json").write_text(json.dumps({"machine": machine(), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
