"""The ``rigor`` command line. Each subcommand lives in its own module ``rigor/cli/<name>.py`` exposing
``add_parser(subparsers)``; handlers return an exit code. A :class:`RigorError` becomes one line on stderr
and exit code 2."""
from __future__ import annotations

import argparse
import importlib
import logging
import sys

from rigor.errors import RigorError

COMMANDS = ("synth", "render", "run", "localize", "demo", "ablate", "eval", "status", "doctor")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rigor", description="Globally consistent reconstruction from 360° walks")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"rigor.cli.{name}")
        module.add_parser(sub)
    return parser


RUN_LOGGERS = ("prefect.task_runs", "prefect.flow_runs")


def quiet_run_records(record: logging.LogRecord) -> bool:
    """Terminal filter: drop Prefect's per-task/flow-run INFO lines ("Finished in state Completed()", one
    per stage unit); the progress bars say the same. Prefect's own API handler still records them for the
    UI, and ``--verbose`` shows them."""
    return record.levelno >= logging.WARNING or not record.name.startswith(RUN_LOGGERS)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    for noisy in ("httpx", "httpcore"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    if not args.verbose:
        for handler in logging.getLogger().handlers:
            handler.addFilter(quiet_run_records)
    try:
        return int(args.func(args) or 0)
    except RigorError as exc:
        print(f"rigor: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rigor: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
