"""`rigor status`: not built yet (placeholder until its issue lands)."""
from __future__ import annotations

from rigor.errors import RigorError


def add_parser(sub) -> None:
    p = sub.add_parser("status", help="(not built yet)")
    p.set_defaults(func=run)


def run(args) -> int:
    raise RigorError("'rigor status' is not built yet")
