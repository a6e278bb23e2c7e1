"""The run's schedule: which unit starts when (docs/architecture.md §6).

A :class:`Scheduler` takes units as ``submit(stage, fn, *args)``; an argument may be a :class:`Node` (another
unit's result) or a list / dict of them, and the unit starts once every one of them exists:

- ``pipelined`` (default): as soon as its inputs exist, so render chunk k+1 runs while block k is predicted,
  align / repair / describe of block k while block k+1 is predicted, retrieval and verification as soon as
  their inputs exist;
- ``barrier``: the recipe waits after each stage (:meth:`Scheduler.barrier`), every render, then every
  prediction, ... (the schedule before pipelining, kept for the benchmark and for comparison).

Two lanes: the device lane runs the predictor units (``DEVICE_STAGES``), ``DEVICE_SLOTS`` = 2 at once, so
that one unit reads its views or stores its prediction while the other's predictor call runs; the calls
themselves stay one at a time (``RunContext.predict_lock``: one GPU serialises them anyway). The CPU lane runs
up to ``cpu_workers`` other units at once. Each lane starts its ready units in submission order. Units are
started only from the thread that drives the scheduler (the one that calls ``submit`` / ``result``), so a
Prefect flow can submit its tasks from its own thread; a *launcher*
``launch(stage, fn, args) -> concurrent.futures.Future`` starts one unit or batch (threads here, Prefect tasks in
``flows/reconstruct.py``). Outputs do not depend on the schedule: each unit is a pure function of its inputs.

Batches (``batch`` > 1): a lane with room starts up to ``batch`` ready units of the per-chunk and per-block
stages (``BATCH_STAGES``) as one launch, run one after the other (:func:`run_batch`), so that the flow pays
Prefect's cost of a task run (20-35 ms of CPU, client and server, for trivial units on the 2-core VM) once
per batch instead of once per unit. A lane never batches more than its share of what is ready
(``ceil(ready / free slots)``), so a batch does not leave a slot idle; the whole-sequence units (retrieve,
graph, fuse, ...) always start alone. A batch that fails fails each of its units with the failing unit's
error (the run fails on it anyway); every unit that finished before it is in the store, so a retry or a
rerun reuses it.
"""
from __future__ import annotations

import heapq
import math
import queue
import re
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Callable

Launch = Callable[[str, Callable, tuple], Future]
DEVICE_STAGES = frozenset({"predict", "joint"})
DEVICE_SLOTS = 2
# per-chunk / per-block units, each a fraction of a second: started in batches (module docstring)
BATCH_STAGES = frozenset({"render", "describe", "predict", "normalise", "align", "repair", "joint", "verify"})


@dataclass(eq=False)
class Node:
    """One submitted unit: its inputs, and its result once done."""

    stage: str
    fn: Callable
    args: tuple
    seq: int
    deps: list["Node"] = field(default_factory=list)
    rank: tuple = ()  # the lane's order: (place, seq)
    missing: int = 0  # inputs not yet done
    dependents: list["Node"] = field(default_factory=list)  # units waiting for this one (once per argument)
    done: bool = False
    value: Any = None
    error: BaseException | None = None


def _deps_of(args) -> list[Node]:
    found: list[Node] = []
    for a in args:
        if isinstance(a, Node):
            found.append(a)
        elif isinstance(a, (list, tuple)):
            found += _deps_of(a)
        elif isinstance(a, dict):
            found += _deps_of(list(a.values()))
    return found


def _resolve(a):
    if isinstance(a, Node):
        return a.value
    if isinstance(a, list):
        return [_resolve(x) for x in a]
    if isinstance(a, tuple):
        return tuple(_resolve(x) for x in a)
    if isinstance(a, dict):
        return {k: _resolve(v) for k, v in a.items()}
    return a


def run_batch(units: list[tuple[Callable, tuple]]) -> list:
    """Run the units ``(fn, args)`` of one batch in order; their results (the first error is raised)."""
    return [fn(*args) for fn, args in units]


def batch_label(stages: list[str]) -> str:
    """A batch's name for the launcher (the task run's name in the flow): its stages in order, once each, and
    its number of units, ``align+repair[4]``."""
    return f"{'+'.join(dict.fromkeys(stages))}[{len(stages)}]"


def units_of_task_run(name: str) -> int:
    """The number of units a launch named ``name`` ran (a Prefect task run's name, ``align+repair[4]-7fa``, or
    a unit's stage, ``graph-77c``): what the flow's task runs add up to."""
    m = re.search(r"\[(\d+)\](-[0-9a-f]+)?$", name)
    return int(m.group(1)) if m else 1


def thread_launcher(workers: int) -> tuple[Launch, Callable[[], None]]:
    """A launcher on a pool of ``workers`` threads, and the function that shuts the pool down."""
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="rigor-unit")
    return (lambda stage, fn, args: pool.submit(fn, *args)), (lambda: pool.shutdown(wait=True))


class Scheduler:
    """Starts submitted units when their inputs exist (see the module docstring)."""

    def __init__(self, launch: Launch, cpu_workers: int, barrier: bool = False,
                 progress: Callable[[str, int, int], None] | None = None, batch: int = 1):
        self._launch, self._cpu_workers, self._barrier, self._progress = launch, max(1, cpu_workers), barrier, progress
        self._batch = max(1, batch)
        self._announced: set[str] = set()
        self._ready: dict[bool, list] = {True: [], False: []}  # device lane?, heap of (rank, node)
        self._running = {True: 0, False: 0}
        self._nodes: list[Node] = []
        self._finished: queue.SimpleQueue = queue.SimpleQueue()
        self._counts: dict[str, list[int]] = {}  # stage -> [done, submitted]
        self._in_flight = 0
        self._failed: Node | None = None
        self._seq = 0

    def submit(self, stage: str, fn: Callable, *args, after: Node | None = None) -> Node:
        """Submit unit ``fn(*args)`` of ``stage`` (Node arguments are replaced by their results). Its lane
        starts ready units in submission order, or, with ``after``, right after that unit's place."""
        rank = (after.rank[0] if after else self._seq, self._seq)
        node = Node(stage, fn, args, self._seq, _deps_of(args), rank=rank)
        self._seq += 1
        self._counts.setdefault(stage, [0, 0])[1] += 1
        for dep in node.deps:
            if not dep.done or dep.error is not None:
                node.missing += 1
                dep.dependents.append(node)
        self._nodes.append(node)
        if node.missing == 0:
            self._make_ready(node)
        self._pump()
        return node

    def result(self, node: Node):
        """Wait for ``node`` (starting units meanwhile) and return its result; the first failure of any unit
        is raised here, once the units already running have finished."""
        while not node.done and self._failed is None:
            self._step()
        if self._failed is not None:
            self._drain()
            raise self._failed.error
        return node.value

    def barrier(self) -> None:
        """In the barrier schedule, wait until every submitted unit is done; a no-op when pipelined."""
        if self._barrier:
            self.wait_all()

    def wait_all(self) -> None:
        """Wait until every submitted unit is done (raising the first failure)."""
        for node in list(self._nodes):
            self.result(node)

    # ------------------------------------------------------------------ internals (driving thread only)
    def _make_ready(self, node: Node) -> None:
        heapq.heappush(self._ready[node.stage in DEVICE_STAGES], (node.rank, node))

    def _pump(self) -> None:
        """Start ready units while their lane has room (each event costs its own edges, not every unit)."""
        if self._failed is not None:
            return
        for device, limit in ((True, DEVICE_SLOTS), (False, self._cpu_workers)):
            heap = self._ready[device]
            while heap and self._running[device] < limit:
                self._start(self._take(heap, limit - self._running[device]), device)

    def _take(self, heap: list, free: int) -> list[Node]:
        """The next launch of a lane with ``free`` slots: its first ready unit, and after it, up to the batch
        size and the lane's share of what is ready, the following ready units of batched stages."""
        _, node = heapq.heappop(heap)
        nodes = [node]
        if node.stage in BATCH_STAGES:
            size = min(self._batch, math.ceil((len(heap) + 1) / free))
            while len(nodes) < size and heap and heap[0][1].stage in BATCH_STAGES:
                nodes.append(heapq.heappop(heap)[1])
        return nodes

    def _start(self, nodes: list[Node], device: bool) -> None:
        self._running[device] += 1
        self._in_flight += 1
        for node in nodes:
            counts = self._counts[node.stage]
            if self._progress and counts[0] == 0 and node.stage not in self._announced:  # the stage's clock starts
                self._announced.add(node.stage)
                self._progress(node.stage, 0, counts[1])
        try:
            if len(nodes) == 1:
                fut = self._launch(nodes[0].stage, nodes[0].fn, tuple(_resolve(a) for a in nodes[0].args))
            else:
                units = [(n.fn, tuple(_resolve(a) for a in n.args)) for n in nodes]
                fut = self._launch(batch_label([n.stage for n in nodes]), partial(run_batch, units), ())
        except BaseException as exc:  # the launcher itself failed: the units failed
            fut = Future()
            fut.set_exception(exc)
        fut.add_done_callback(lambda f, ns=nodes, d=device: self._finished.put((ns, d, f)))

    def _step(self) -> None:
        """Take one finished launch (blocking), record its units, start what became ready."""
        nodes, device, fut = self._finished.get()
        self._running[device] -= 1
        self._in_flight -= 1
        try:
            values, error = fut.result(), None
        except BaseException as exc:
            values, error = [None] * len(nodes), exc
        if len(nodes) == 1 and error is None:
            values = [values]
        for node, value in zip(nodes, values):
            self._finish(node, value, error)
        self._pump()

    def _finish(self, node: Node, value, error: BaseException | None) -> None:
        node.done, node.value, node.error = True, value, error
        if error is not None:
            if self._failed is None:
                self._failed = node
        else:
            for child in node.dependents:
                child.missing -= 1
                if child.missing == 0:
                    self._make_ready(child)
        counts = self._counts[node.stage]
        counts[0] += 1
        if self._progress and error is None:
            self._progress(node.stage, counts[0], counts[1])

    def _drain(self) -> None:
        while self._in_flight:
            self._step()
