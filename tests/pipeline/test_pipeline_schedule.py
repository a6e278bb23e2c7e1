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
from rigor.pipeline.schedule import DEVICE_SLOTS, Scheduler, batch_label, thread_launcher, units_of_task_run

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
    for mode, batch in (("barrier", 4), ("pipelined", 4), ("pipelined", 1)):
        outs[mode, batch] = tmp_path / f"{mode}-{batch}"
        cfg = load_config("fast", None, {**TINY, "schedule.mode": mode, "schedule.batch_units": batch})
        run_recipe(prepare_run(small_capture, outs[mode, batch], cfg))
    ref = outs["barrier", 4]
    files = sorted(p.name for p in (ref / "reconstruction").iterdir() if p.name != "report.html")
    assert "reconstruction.ply" in files and "loops.csv" in files
    for other in (outs["pipelined", 4], outs["pipelined", 1]):
        for name in files:  # report.html holds the run's timings
            assert (ref / "reconstruction" / name).read_bytes() == (other / "reconstruction" / name).read_bytes(), name
        assert (ref / "eval" / "metrics.json").read_bytes() == (other / "eval" / "metrics.json").read_bytes()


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


class CountingLauncher:
    """A thread launcher that records each launch's name."""

    def __init__(self, workers: int):
        self.names, self._launch, self.close = [], *thread_launcher(workers)

    def __call__(self, stage, fn, args):
        self.names.append(stage)
        return self._launch(stage, fn, args)


def test_ready_units_start_in_batches_that_leave_no_slot_idle():
    rec, launch = Recorder(), CountingLauncher(4)
    s = Scheduler(launch, cpu_workers=2, batch=4)
    gate = s.submit("retrieve", rec.unit("gate", 0.05))  # everything below waits for it
    renders = [s.submit("render", rec.unit("render", 0.01), c, gate) for c in range(8)]
    graph = s.submit("graph", rec.unit("graph", 0.01), gate)
    s.wait_all()
    launch.close()
    # 8 renders ready on 2 free slots: 4 + 4 (each slot its share); the graph is never batched
    assert sorted(launch.names) == sorted(["retrieve", "render[4]", "render[4]", "graph"]), launch.names
    assert [s.result(r)[1][0] for r in renders] == list(range(8))  # every unit its own result
    assert s.result(graph)[0] == "graph"
    assert sum(units_of_task_run(f"{name}-{i}") for i, name in enumerate(launch.names)) == 10


def test_two_ready_units_on_two_free_slots_run_apart():
    launch = CountingLauncher(4)
    s = Scheduler(launch, cpu_workers=2, batch=4)
    both = [s.submit("align", Recorder().unit("align", 0.01), k) for k in range(2)]
    s.wait_all()
    launch.close()
    assert launch.names == ["align", "align"] and all(s.result(n)[0] == "align" for n in both)


def test_a_failing_unit_fails_its_batch_with_its_own_error():
    launch = CountingLauncher(2)
    s = Scheduler(launch, cpu_workers=1, batch=4)

    def bad(c):
        raise CaptureError(f"chunk {c}: truncated PNG")

    first = s.submit("describe", Recorder().unit("describe", 0.05))  # holds the one slot
    units = [s.submit("render", bad if c == 2 else Recorder().unit("render", 0.01), c) for c in range(4)]
    with pytest.raises(CaptureError, match="chunk 2: truncated"):
        s.wait_all()
    launch.close()
    assert launch.names == ["describe", "render[4]"] and first.value[0] == "describe"
    assert all(u.done for u in units)


def test_batch_label_names_stages_once_and_counts_units():
    assert batch_label(["align", "repair", "align"]) == "align+repair[3]"
    assert units_of_task_run("align+repair[3]-7fa") == 3 and units_of_task_run("graph-77c") == 1
    assert units_of_task_run("render[4]") == 4
