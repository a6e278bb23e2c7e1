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
from rigor.pipeline.schedule import DEVICE_SLOTS, Scheduler, thread_launcher

TINY = {"render.width_px": 128, "render.height_px": 96, "predictor.simulated.process_width_px": 84,
        "predictor.simulated.process_height_px": 56, "predictor.kind": "simulated", "masker.kind": "oracle"}


class Recorder:
    """Units that sleep ``dt`` and record (stage, start, end); a device unit sleeps ``dt`` outside and ``dt``
    inside the one predictor lock, like predict_views, and ``device_max`` counts predictor calls at once."""

    def __init__(self):
        self.spans, self.lock, self.predictor_lock = [], threading.Lock(), threading.Lock()
        self.device_now = self.device_max = self.units_now = self.units_max = 0

    def unit(self, stage, dt=0.05, device=False):
        def fn(*inputs):
            t0 = time.perf_counter()
            with self.lock:
                self.units_now += device
                self.units_max = max(self.units_max, self.units_now)
            time.sleep(dt)
            if device:
                with self.predictor_lock:
                    with self.lock:
                        self.device_now += 1
                        self.device_max = max(self.device_max, self.device_now)
                    time.sleep(dt)
                    with self.lock:
                        self.device_now -= 1
            with self.lock:
                self.units_now -= device
                self.spans.append((stage, t0, time.perf_counter()))
            return (stage, inputs)
        return fn


def run_toy(barrier: bool) -> Recorder:
    """Three renders -> three predictions (device lane) -> one align per prediction."""
    rec = Recorder()
    launch, close = thread_launcher(4)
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
    assert piped.device_max == barrier.device_max == 1  # one predictor call at a time
    assert piped.units_max == DEVICE_SLOTS  # the next unit reads its views meanwhile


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


def test_after_puts_a_unit_right_behind_another_in_its_lane():
    rec = Recorder()
    launch, close = thread_launcher(4)
    s = Scheduler(launch, cpu_workers=1)
    preds = [s.submit("predict", rec.unit(f"p{i}", 0.02, device=True)) for i in range(4)]
    joint = s.submit("joint", rec.unit("j", 0.02, device=True), after=preds[0])  # submitted last
    s.wait_all()
    close()
    order = [name for name, t0, _ in sorted(rec.spans, key=lambda x: x[1])]
    assert order.index("j") < order.index("p2") and order.index("j") < order.index("p3"), order
    assert s.result(joint) == ("j", ())
