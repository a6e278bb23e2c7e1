"""`rigor run`: not built yet (placeholder until its issue lands)."""
from __future__ import annotations

from rigor.errors import RigorError


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="(not built yet)")
    p.set_defaults(func=run)


def run(args) -> int:
    raise RigorError("'rigor run' is not built yet")
