"""The ``rigor`` command line. Each subcommand lives in its own module ``rigor/cli/<name>.py`` exposing
``add_parser(subparsers)``; handlers return an exit code. A :class:`RigorError` becomes one line on stderr
and exit code 2."""
from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys

from rigor.errors import RigorError

COMMANDS = ("synth", "render", "stitch", "run", "localize", "demo", "ablate", "eval", "export", "status", "doctor",
            "view", "weights")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole parser, or with ``only`` that one subcommand's (its module alone is imported: ``rigor status``
    during a run must not pay for the imports of ``rigor run``)."""
    parser = argparse.ArgumentParser(prog="rigor", description="Globally consistent reconstruction from 360° walks")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS if only is None else (only,):
        module = importlib.import_module(f"rigor.cli.{name}")
        module.add_parser(sub)
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The subcommand named by ``argv`` (the first word that is not an option), if it is one of ours."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in COMMANDS else None


RUN_LOGGERS = ("prefect.task_runs", "prefect.flow_runs")


def quiet_run_records(record: logging.LogRecord) -> bool:
    """Terminal filter: drop Prefect's per-task/flow-run INFO lines ("Finished in state Completed()", one
    per stage unit); the progress bars say the same. Prefect's own API handler still records them for the
    UI, and ``--verbose`` shows them. A task or flow run that failed on a :class:`RigorError` (bad input,
    missing weights) is not shown either: the error reaches the terminal as its one line."""
    if not record.name.startswith(RUN_LOGGERS):
        return True
    if record.exc_info and isinstance(record.exc_info[1], RigorError):
        return False  # bad input: main() prints its one line; the traceback stays in Prefect's log
    if record.levelno >= logging.ERROR and _failed_on_rigor_error(record.getMessage()):
        return False  # "Finished in state Failed('... encountered an exception CaptureError: ...')"
    return record.levelno >= logging.WARNING


def _rigor_error_names(cls: type = RigorError) -> set[str]:
    return {cls.__name__}.union(*(_rigor_error_names(c) for c in cls.__subclasses__()))


def _failed_on_rigor_error(message: str) -> bool:
    """A run's final state names the exception that failed it (``exception CaptureError: ...``)."""
    if not message.startswith("Finished in state Failed"):
        return False
    names = _rigor_error_names()
    return any(f"exception {n}:" in message or f"exception: {n}:" in message for n in names)


def log_handler() -> logging.Handler:
    """stderr log lines; on a terminal through the progress console, so they scroll above the bars."""
    if sys.stderr.isatty():
        from rich.logging import RichHandler

        from rigor.cli.progress import console

        return RichHandler(console=console(), show_path=False, log_time_format="%H:%M:%S")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    return handler


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_of(argv))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, handlers=[log_handler()])
    for noisy in ("httpx", "httpcore"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    if not args.verbose:
        for handler in logging.getLogger().handlers:
            handler.addFilter(quiet_run_records)
    try:
        if getattr(args, "store_options", None):
            from rigor.io.store_fs import STORE_OPTIONS_ENV, parse_store_options

            parse_store_options(args.store_options, "--store-options")
            os.environ[STORE_OPTIONS_ENV] = args.store_options  # every store of this command and its children
        return int(args.func(args) or 0)
    except RigorError as exc:
        print(f"rigor: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rigor: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
