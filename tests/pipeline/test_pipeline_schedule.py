"""The run's schedule (rigor/pipeline/schedule.py): units start when their inputs exist, one predictor unit at
a time, the first failure is raised, and the pipelined schedule writes the same bytes as the barrier one."""
from __future__ import annotations

import threading
import time

import pytest

from rigor.config import load_config
from rigor.errors import CaptureError
from rigor.pipeline.prepare import prepare_run
from rigor.pipeline.run import run_recipe
from rigor.pipeline.schedule import Scheduler, thread_launcher

TINY = {"render.width_px": 128, "render.height_px": 96, "predictor.simulated.process_width_px": 84,
        "predictor.simulated.process_height_px": 56, "predictor.kind": "simulated", "masker.kind": "oracle"}


class Recorder:
    """Units that sleep ``dt`` and record (stage, start, end); ``busy`` counts device units running at once."""

    def __init__(self):
        self.spans, self.lock, self.device_now, self.device_max = [], threading.Lock(), 0, 0

    def unit(self, stage, dt=0.05, device=False):
        def fn(*inputs):
            with self.lock:
                self.device_now += device
                self.device_max = max(self.device_max, self.device_now)
            t0 = time.perf_counter()
            time.sleep(dt)
            with self.lock:
                self.device_now -= device
                self.spans.append((stage, t0, time.perf_counter()))
            return (stage, inputs)
        return fn


def run_toy(barrier: bool) -> Recorder:
    """Three renders -> three predictions (device lane) -> one align per prediction."""
    rec = Recorder()
    launch, close = thread_launcher(3)
    s = Scheduler(launch, cpu_workers=2, barrier=barrier)
    renders = [s.submit("render", rec.unit("render"), c) for c in range(3)]
    s.barrier()
    preds = [s.submit("predict", rec.unit("predict", 0.1, device=True), {c: renders[c]}) for c in range(3)]
    s.barrier()
    aligns = [s.submit("align", rec.unit("align"), [p]) for p in preds]
    s.barrier()
    assert s.result(aligns[2]) == ("align", ([("predict", ({2: ("render", (2,))},))],))  # inputs resolved
    s.wait_all()
    close()
    return rec


def overlaps(rec: Recorder, a: str, b: str) -> bool:
    return any(s1 < e2 and s2 < e1 for x, s1, e1 in rec.spans if x == a for y, s2, e2 in rec.spans if y == b)


def test_pipelined_overlaps_stages_and_barrier_does_not():
    piped, barrier = run_toy(barrier=False), run_toy(barrier=True)
    assert overlaps(piped, "align", "predict")  # align of block k while block k+1 is predicted
    assert not overlaps(barrier, "align", "predict") and not overlaps(barrier, "render", "predict")
    assert piped.device_max == barrier.device_max == 1  # one predictor unit at a time


def test_first_failure_is_raised_and_dependents_never_start():
    rec = Recorder()
    launch, close = thread_launcher(2)
    s = Scheduler(launch, cpu_workers=1)

    def bad():
        raise CaptureError("x.png: truncated PNG")

    broken = s.submit("render", bad)
    after = s.submit("predict", rec.unit("predict", device=True), broken)
    with pytest.raises(CaptureError, match="truncated"):
        s.result(after)
    close()
    assert rec.spans == []


def test_pipelined_and_barrier_runs_write_the_same_bytes(small_capture, tmp_path):
    outs = {}
    for mode in ("barrier", "pipelined"):
        outs[mode] = tmp_path / mode
        cfg = load_config("fast", None, {**TINY, "schedule.mode": mode})
        run_recipe(prepare_run(small_capture, outs[mode], cfg))
    files = sorted(p.name for p in (outs["barrier"] / "reconstruction").iterdir() if p.name != "report.html")
    assert "reconstruction.ply" in files and "loops.csv" in files
    for name in files:  # report.html holds the run's timings
        a = (outs["barrier"] / "reconstruction" / name).read_bytes()
        assert a == (outs["pipelined"] / "reconstruction" / name).read_bytes(), name
    assert (outs["barrier"] / "eval" / "metrics.json").read_bytes() == (outs["pipelined"] / "eval" / "metrics.json").read_bytes()
