"""``run.json`` read as plain JSON, in the standard library only: what ``rigor status`` needs of a run record,
without importing pydantic and building the record's models (a fifth of a second at every call; issue 13).

The record's schema is :class:`rigor.io.runlog.RunRecord`'s, which writes every field of every unit. This
module owns where the file lies in a run directory, the unit statuses and their totals, and the errors for a
missing or unreadable record; :mod:`rigor.io.runlog` uses them too.
"""
from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from rigor.errors import OutputDirError

STATUSES: tuple[str, ...] = ("executed", "reused", "running", "pending", "failed")
UNIT_FIELDS = ("name", "stage", "key", "kind", "status")  # what a reader of the units relies on


def run_json_path(path: str | os.PathLike) -> Path:
    """``path`` itself when it names a ``.json`` file, else the ``run.json`` inside the directory ``path``."""
    p = Path(path)
    return p if p.suffix == ".json" else p / "run.json"


def not_found(p: Path) -> OutputDirError:
    return OutputDirError(f"{p} not found: is {p.parent} a rigor run directory?")


def not_a_record(p: Path, why: str) -> OutputDirError:
    return OutputDirError(f"{p} is not a valid run record ({why}); was it written by rigor?")


def status_totals(statuses: Iterable[str]) -> dict[str, int]:
    """Count of units per status (every status present, zero if none)."""
    counts = dict.fromkeys(STATUSES, 0)
    for status in statuses:
        counts[status] += 1
    return counts


def read_run_json(path: str | os.PathLike) -> dict[str, Any]:
    """The record of ``path`` (a run directory or its ``run.json``) as written: a dict whose ``units`` is a
    list of dicts. Raises OutputDirError when the file is missing, is not JSON, or a unit lacks one of
    :data:`UNIT_FIELDS` or has an unknown status (the full validation is :func:`rigor.io.runlog.load`)."""
    p = run_json_path(path)
    try:
        record = json.loads(p.read_text())
    except FileNotFoundError:
        raise not_found(p) from None
    except ValueError as exc:
        raise not_a_record(p, exc.__class__.__name__) from exc
    units = record.get("units") if isinstance(record, dict) else None
    if not isinstance(units, list):
        raise not_a_record(p, "no list of units")
    for i, unit in enumerate(units):
        if not isinstance(unit, dict) or any(f not in unit for f in UNIT_FIELDS):
            raise not_a_record(p, f"unit {i} lacks one of {', '.join(UNIT_FIELDS)}")
        if unit["status"] not in STATUSES:
            raise not_a_record(p, f"unit {i} has the status {unit['status']!r}")
    return record
