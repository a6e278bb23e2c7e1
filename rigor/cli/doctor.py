"""`rigor doctor`: not built yet (placeholder until its issue lands)."""
from __future__ import annotations

from rigor.errors import RigorError


def add_parser(sub) -> None:
    p = sub.add_parser("doctor", help="(not built yet)")
    p.set_defaults(func=run)


def run(args) -> int:
    raise RigorError("'rigor doctor' is not built yet")
