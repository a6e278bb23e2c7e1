"""The run record ``OUT/run.json``: provenance of a run and, per stage unit, executed / reused / failed.

The file is rewritten atomically (temporary file + ``os.replace``), so ``rigor status`` can read it at any
moment of a running flow: at once when the run starts, ends or a unit fails, otherwise at most every
``write_interval_s`` (0.5 s; a timer writes the last change), and for a large record at most at
``WRITE_BYTES_PER_S`` (a 7,535-unit record is about 2 MB: every 2 s), so that a run of thousands of units neither
serialises the whole record twice per unit nor rewrites megabytes twice a second (issue 13). Each unit is one line
of JSON, serialised again only when it changed (:class:`_UnitLines`): a write joins the cached lines. One process
owns a RunLog (the flow process); it is safe for the threads of a ``ThreadPoolTaskRunner``. Workers in other
processes report back to that process instead of writing the file themselves.

Unit statuses: ``pending`` (planned), ``running`` (started), ``executed`` (computed now), ``reused`` (found
complete in the artifact store or Prefect's cache), ``failed`` (raised; ``error`` says why).
"""
from __future__ import annotations

import contextlib
import json
import os
import platform
import threading
import time
from collections.abc import Iterable, Iterator
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from rigor.io.run_file import not_a_record, not_found, run_json_path, status_totals

RUN_FORMAT = "rigor.run/1"
Status = Literal["pending", "running", "executed", "reused", "failed"]


def utc_now() -> str:
    """Current time as an ISO-8601 UTC string (second resolution is not enough for units: keep ms)."""
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def installed_versions(names: Iterable[str] = ("rigor", "numpy", "torch", "zarr", "prefect")) -> dict[str, str]:
    """Versions of installed distributions from their metadata (imports nothing), plus Python's."""
    out = {"python": platform.python_version()}
    for name in names:
        with contextlib.suppress(metadata.PackageNotFoundError):
            out[name] = metadata.version(name)
    return out


class UnitRecord(BaseModel):
    """One stage unit of a run, e.g. ``predict/block-0003``."""

    model_config = ConfigDict(extra="forbid")
    name: str = Field(description="unit name: '<stage>/<item>' or just '<stage>'")
    stage: str = Field(description="stage name (the part of name before '/')")
    key: str = Field(description="content key of the unit's output artifact")
    kind: str = Field(description="artifact kind in the store (usually the stage name)")
    status: Status = Field(default="pending", description="pending | running | executed | reused | failed")
    seconds: float | None = Field(default=None, description="wall time of the unit, s")
    started: str | None = Field(default=None, description="ISO UTC time the unit started")
    finished: str | None = Field(default=None, description="ISO UTC time the unit finished")
    error: str | None = Field(default=None, description="one-line error when failed")


class RunRecord(BaseModel):
    """The whole ``run.json``."""

    model_config = ConfigDict(extra="forbid")
    format: str = Field(default=RUN_FORMAT, description="file format id")
    capture: str = Field(default="", description="capture path or URL as given")
    input_digest: str = Field(default="", description="content digest of the capture")
    config: dict[str, Any] = Field(default_factory=dict, description="effective config (model_dump)")
    versions: dict[str, str] = Field(default_factory=dict, description="package versions")
    backends: dict[str, Any] = Field(default_factory=dict, description="backend identity dicts by role")
    store: str | None = Field(default=None, description="artifact store URL")
    status: Literal["running", "completed", "failed"] = Field(default="running", description="run status")
    started: str = Field(default_factory=utc_now, description="ISO UTC start")
    finished: str | None = Field(default=None, description="ISO UTC end")
    error: str | None = Field(default=None, description="why the run failed")
    units: list[UnitRecord] = Field(default_factory=list, description="stage units in plan order")

    def totals(self) -> dict[str, int]:
        """Count of units per status (every status present, zero if none)."""
        return status_totals(unit.status for unit in self.units)


def load(path: str | os.PathLike) -> RunRecord:
    """Read and validate a ``run.json`` (or the one inside a run directory)."""
    p = run_json_path(path)
    try:
        return RunRecord.model_validate_json(p.read_text())
    except FileNotFoundError:
        raise not_found(p) from None
    except ValueError as exc:
        raise not_a_record(p, exc.__class__.__name__) from exc


class _UnitHandle:
    """Yielded by :meth:`RunLog.track`; set ``executed`` to False when the unit was reused."""

    def __init__(self) -> None:
        self.executed = True


WRITE_INTERVAL_S = 0.5
WRITE_BYTES_PER_S = 1_000_000  # progress writes of a large record: at most this many bytes a second


class _UnitLines:
    """Each unit's line of ``run.json`` (its JSON object), serialised again only when the unit changed: a write
    of a 7,535-unit record joins cached lines (a few ms) instead of dumping every unit (~90 ms)."""

    def __init__(self) -> None:
        self._lines: dict[str, str] = {}
        self._dirty: set[str] = set()

    def changed(self, name: str) -> None:
        self._dirty.add(name)

    def text(self, record: RunRecord) -> str:
        """The whole file: the record's fields one per line (indent 1), then ``units``, one unit per line."""
        for unit in record.units:
            if unit.name in self._dirty or unit.name not in self._lines:
                self._lines[unit.name] = json.dumps(unit.model_dump(mode="json"))
        self._dirty.clear()
        head = json.dumps(record.model_dump(mode="json", exclude={"units"}), indent=1)
        if not record.units:
            return head[:-2] + ',\n "units": []\n}'
        body = ",\n  ".join(self._lines[u.name] for u in record.units)
        return f'{head[:-2]},\n "units": [\n  {body}\n ]\n}}'


class RunLog:
    """Writes ``run.json`` for one run. Construct it with the run's provenance; it writes at once.

    ``write_interval_s``: the shortest time between two writes of unit progress (0 = after every change).
    """

    def __init__(self, path: str | os.PathLike, write_interval_s: float = WRITE_INTERVAL_S, **fields: Any) -> None:
        p = Path(path)
        self.path = p / "run.json" if p.suffix != ".json" else p
        self.record = RunRecord(**fields)
        self.write_interval_s = float(write_interval_s)
        self._lock = threading.RLock()
        self._t0: dict[str, float] = {}
        self._by_name: dict[str, UnitRecord] = {}
        self._timer: threading.Timer | None = None
        self._last_write = 0.0
        self._last_size = 0
        self._lines = _UnitLines()
        self._write()

    def _write(self) -> None:
        with self._lock:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
            text = self._lines.text(self.record)
            tmp.write_text(text)
            os.replace(tmp, self.path)
            self._last_write, self._last_size = time.monotonic(), len(text)

    def _changed(self) -> None:
        """Write now when the last write is older than the interval (longer for a large record:
        ``WRITE_BYTES_PER_S``), else once it is (one timer at a time). A unit's change is marked with
        ``self._lines.changed(name)`` first."""
        interval = 0.0 if self.write_interval_s <= 0 else max(self.write_interval_s,
                                                             self._last_size / WRITE_BYTES_PER_S)
        wait = self._last_write + interval - time.monotonic()
        if wait <= 0:
            self._write()
        elif self._timer is None:
            self._timer = threading.Timer(wait, self._write)
            self._timer.daemon = True
            self._timer.start()

    def _unit(self, name: str, key: str | None = None, kind: str | None = None) -> UnitRecord:
        unit = self._by_name.get(name)
        if unit is not None:
            if key:
                unit.key = key
                self._lines.changed(name)
            return unit
        stage = name.split("/", 1)[0]
        unit = UnitRecord(name=name, stage=stage, key=key or "", kind=kind or stage)
        self.record.units.append(unit)
        self._by_name[name] = unit
        return unit

    def set_backends(self, backends: dict[str, Any]) -> None:
        """Record the identity dicts of the backends the run uses."""
        with self._lock:
            self.record.backends = dict(backends)
            self._write()

    def stage_timings(self) -> list[dict]:
        """Per stage: units executed / reused and the seconds spent (for reports)."""
        rows: dict[str, dict] = {}
        with self._lock:
            for u in self.record.units:
                r = rows.setdefault(u.stage, {"stage": u.stage, "executed": 0, "reused": 0, "seconds": 0.0})
                if u.status in ("executed", "reused"):
                    r[u.status] += 1
                r["seconds"] += u.seconds or 0.0
        return list(rows.values())

    def set_pending(self, units: Iterable[tuple[str, str] | tuple[str, str, str]]) -> None:
        """Declare the planned units ``(name, key[, kind])`` in order; finished ones keep their status."""
        with self._lock:
            for item in units:
                name, key, kind = (*item, None)[:3]
                unit = self._unit(name, key, kind)
                if unit.status in ("failed", "running"):
                    unit.status = "pending"
                    self._lines.changed(name)
            self._changed()

    def start_unit(self, name: str, key: str, kind: str | None = None) -> None:
        """Mark ``name`` running (creates it if it was not planned)."""
        with self._lock:
            unit = self._unit(name, key, kind)
            unit.status, unit.started, unit.finished, unit.error = "running", utc_now(), None, None
            self._t0[name] = time.perf_counter()
            self._lines.changed(name)
            self._changed()

    def finish_unit(self, name: str, status: Status = "executed", seconds: float | None = None,
                    error: str | None = None) -> None:
        """Record the end of ``name``: executed | reused | failed; ``seconds`` defaults to since start."""
        with self._lock:
            unit = self._unit(name)
            t0 = self._t0.pop(name, None)
            unit.status, unit.finished, unit.error = status, utc_now(), error
            unit.seconds = seconds if seconds is not None else (
                round(time.perf_counter() - t0, 4) if t0 is not None else None)
            self._lines.changed(name)
            if status == "failed":
                self._write()
            else:
                self._changed()

    @contextlib.contextmanager
    def track(self, name: str, key: str, kind: str | None = None) -> Iterator[_UnitHandle]:
        """``with log.track(name, key) as u: ref, u.executed = store.compute_or_reuse(...)``."""
        handle = _UnitHandle()
        self.start_unit(name, key, kind)
        try:
            yield handle
        except BaseException as exc:
            self.finish_unit(name, "failed", error=f"{type(exc).__name__}: {exc}"[:500])
            raise
        self.finish_unit(name, "executed" if handle.executed else "reused")

    def finish_run(self, status: Literal["completed", "failed"] = "completed", error: str | None = None) -> None:
        """Close the record."""
        with self._lock:
            self.record.status, self.record.finished, self.record.error = status, utc_now(), error
            self._write()
