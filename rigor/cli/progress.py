"""Progress of the commands a person waits for (``rigor synth/run/demo/ablate/eval``): the one owner.

Every long step reports ``(stage, done, total)`` (``done = 0`` when it starts). On a terminal
:class:`StageProgress` draws one rich bar per stage with its count, elapsed time and ETA (log lines scroll
above the bars); when stderr is not a terminal it writes a few plain lines per stage (the first unit, every
quarter, the last) with the same numbers. :func:`progress` opens one for a command and makes it the run's
hook (:func:`rigor.pipeline.prepare.set_progress_hook`), so the Prefect flow path reports like the direct one.
"""
from __future__ import annotations

import contextlib
import sys
import time
from typing import Iterator, TextIO

from rich.console import Console
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                           TimeRemainingColumn)

_CONSOLE: Console | None = None


def console() -> Console:
    """The shared stderr console of the bars and of the CLI's log handler on a terminal."""
    global _CONSOLE
    if _CONSOLE is None:
        _CONSOLE = Console(stderr=True)
    return _CONSOLE


def eta_s(elapsed_s: float, done: int, total: int) -> float | None:
    """Seconds left at the stage's mean rate so far (None before the first unit)."""
    return elapsed_s / done * (total - done) if done > 0 else None


class StageProgress:
    """Callable ``(stage, done, total)``: bars on a terminal (``rich``), plain lines on ``stream`` else."""

    def __init__(self, stream: TextIO | None = None, terminal: bool | None = None, label: str = "",
                 bars_console: Console | None = None):
        self.stream = stream or sys.stderr
        self.bars_console = bars_console
        self.terminal = self.stream.isatty() if terminal is None else terminal
        self.label = label
        self._bars: Progress | None = None
        self._tasks: dict[str, int] = {}
        self._started: dict[str, float] = {}

    def __enter__(self) -> "StageProgress":
        if self.terminal:
            self._bars = Progress(TextColumn("{task.description:<18}"), BarColumn(), MofNCompleteColumn(),
                                  TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                                  console=self.bars_console or console())
            self._bars.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._bars is not None:
            self._bars.stop()
            self._bars = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        name = f"{self.label}{stage}"
        now = time.perf_counter()
        first = name not in self._started
        t0 = self._started.setdefault(name, now)
        if self._bars is not None:
            if first:
                self._tasks[name] = self._bars.add_task(name, total=total)
            self._bars.update(self._tasks[name], completed=done, total=total)
            return
        if done > 0 and (done == total or done == 1 or done % max(1, total // 4) == 0):
            left = eta_s(now - t0, done, total)
            eta = f", ETA {left:.0f} s" if left is not None and done < total else ""
            self.stream.write(f"  {name:<18} {done}/{total}  {now - t0:.1f} s{eta}\n")
            self.stream.flush()


@contextlib.contextmanager
def progress(label: str = "", stream: TextIO | None = None) -> Iterator[StageProgress]:
    """A :class:`StageProgress` for one command, installed as the pipeline's progress hook meanwhile."""
    from rigor.pipeline.prepare import set_progress_hook

    with StageProgress(stream, label=label) as show:
        previous = set_progress_hook(show)
        try:
            yield show
        finally:
            set_progress_hook(previous)
