"""`rigor status DIR [--json]`: what a run did (or is doing), unit by unit, from its ``run.json``.

Works while the run is still going: ``run.json`` is replaced atomically as units progress (at most 0.5 s
behind; a record of thousands of units about 1 s per MB of it, about 2 s at 7,535 units), and units still
``pending`` or ``running`` are looked up in the artifact store, so work finished by another worker (or by a
run that was killed after writing) shows as ``in store``. Only this command's module
is imported (``rigor.cli.build_parser(only=...)``), the record is read as plain JSON
(``rigor.io.run_file``: no pydantic), and the pending units are looked up one store folder listing at a time
(``complete_keys``; on a local store without numpy or fsspec: ``rigor.io.store_layout``), not one failed read
each.
"""
from __future__ import annotations

import json
import os
import sys
from typing import Any

from rigor.cli.options import add_store_options_arg
from rigor.errors import RigorError
from rigor.io.run_file import read_run_json, status_totals
from rigor.io.store_layout import complete_keys, list_local, local_root


def add_parser(sub) -> None:
    p = sub.add_parser("status", help="show a run's stage units: executed / reused / pending / failed")
    p.add_argument("dir", help="run output directory (the one holding run.json)")
    p.add_argument("--json", action="store_true", help="machine-readable output with the same content")
    p.add_argument("--store", default=None, help="artifact store URL (default: the one run.json names)")
    add_store_options_arg(p)
    p.set_defaults(func=run)


def status_report(run_dir: str, store_url: str | None = None) -> dict[str, Any]:
    """The status of a run directory as a plain dict: run fields, units (with ``in_store``), totals."""
    record = read_run_json(run_dir)
    url = store_url or record.get("store")
    in_store = _in_store(url, [u for u in record["units"] if u["status"] in ("pending", "running") and u["key"]])
    units = []
    for unit in record["units"]:
        row = dict(unit)
        if (unit["kind"], unit["key"]) in in_store:
            row["in_store"] = in_store[unit["kind"], unit["key"]]
        units.append(row)
    totals = status_totals(u["status"] for u in units)
    totals["in_store"] = sum(1 for u in units if u.get("in_store"))
    return {"dir": run_dir, "status": record.get("status", "running"), "capture": record.get("capture", ""),
            "input_digest": record.get("input_digest", ""), "store": url, "started": record.get("started"),
            "finished": record.get("finished"), "error": record.get("error"),
            "versions": record.get("versions", {}), "units": units, "totals": totals}


def _in_store(url: str | None, units: list[dict]) -> dict[tuple[str, str], bool]:
    """(kind, key) -> complete in the store, for the units not finished in this record: one
    ``complete_keys`` per kind (a few hundred folder listings for thousands of pending units). No store or
    no such unit: empty; a store or kind that cannot answer: all False. A local store is listed without
    opening an ArtifactStore (rigor.io.store_layout: no numpy, pydantic or fsspec to import)."""
    if not url or not units:
        return {}
    by_kind: dict[str, set[str]] = {}
    for unit in units:
        by_kind.setdefault(unit["kind"], set()).add(unit["key"])
    complete = _complete_keys(url)
    out = {}
    for kind, keys in by_kind.items():
        try:
            done = complete(kind, keys) if complete else set()
        except RigorError:
            done = set()
        out.update({(kind, key): key in done for key in keys})
    return out


def _complete_keys(url: str):
    """``complete_keys(kind, keys)`` of the store at ``url``; None when it cannot be opened."""
    root = local_root(url)
    if root is not None:
        return lambda kind, keys: complete_keys(root, kind, keys, list_local, os.path.exists)
    from rigor.io.store import ArtifactStore  # zarr/fsspec only for a store that needs them

    try:
        return ArtifactStore(url).complete_keys
    except RigorError:
        return None


def format_table(report: dict[str, Any]) -> str:
    """Human table: unit, stage, status, seconds, key[:12], then the totals line."""
    rows = [("unit", "stage", "status", "seconds", "key")]
    for u in report["units"]:
        status = u["status"] + (" (in store)" if u.get("in_store") else "")
        secs = f"{u['seconds']:.2f}" if u.get("seconds") is not None else "-"
        rows.append((u["name"], u["stage"], status, secs, (u["key"] or "-")[:12]))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = [f"run {report['dir']}: {report['status']}  capture {report['capture'] or '-'}  "
             f"started {report['started']}" + (f"  finished {report['finished']}" if report["finished"] else "")]
    lines += ["  ".join(c.ljust(w) if i != 3 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
              for r in rows]
    t = report["totals"]
    lines.append(f"total {len(report['units'])}: executed {t['executed']}, reused {t['reused']}, "
                 f"running {t['running']}, pending {t['pending']} ({t['in_store']} in store), "
                 f"failed {t['failed']}")
    if report["error"]:
        lines.append(f"error: {report['error']}")
    return "\n".join(lines)


def run(args) -> int:
    report = status_report(args.dir, args.store)
    if args.json:
        json.dump(report, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_table(report))
    return 1 if report["status"] == "failed" or report["totals"]["failed"] else 0
