"""Prefect's environment for rigor, set before prefect is imported.

Two modes (docs/deployment.md):

* **embedded** (default, the CLI): ``PREFECT_API_URL`` unset. Prefect starts a temporary local server for
  the process (SQLite under ``PREFECT_HOME``) and stops it at exit. Nothing to install or start; schedules
  and workers do not exist in this mode. First start on a fresh ``PREFECT_HOME`` runs DB migrations (~10 s
  on 2 cores), hence the 90 s startup timeout.
* **dedicated server**: ``PREFECT_API_URL=http://host:4200/api`` set by the user (``prefect server start``
  or deploy/compose.yaml). Then every flow run, worker and task talks to that server; ``PREFECT_HOME``
  only holds the client's local files. Use it for anything multi-process.

This module does not import prefect.
"""
from __future__ import annotations

import logging
import os
import sys
from pathlib import Path
from typing import Literal

log = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[1]
QUIET_DEFAULTS = {
    "DO_NOT_TRACK": "1",                                   # client analytics off
    "PREFECT_SERVER_ANALYTICS_ENABLED": "false",           # server telemetry off (no network here)
    "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "90",
    # The embedded server's shutdown prints CancelledError tracebacks of its event services (harmless
    # noise, every run completes); keep its own log to real failures.
    "PREFECT_SERVER_LOGGING_LEVEL": "CRITICAL",
    # The embedded server's task run recorder inserts every task-run event in its own transaction by default
    # (batch size 1): a flow of thousands of units then keeps a quarter of a core busy in SQLite. In batches
    # of up to 200, flushed every second, the server's CPU per unit is about halved (docs/deployment.md).
    "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_BATCH_SIZE": "200",
    "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_READ_BATCH_SIZE": "200",
    "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_FLUSH_INTERVAL": "1",
    # The embedded server would also keep every event (2-3 a task run, each with its related resources and
    # eight indexes: two thirds of prefect.db, 20 of 30 MB per 1,000 task runs, written after the flow has
    # moved on). Task runs and their states are recorded by the service above either way; only the event
    # feed and automations read this table, and neither exists for a temporary server.
    "PREFECT_SERVER_SERVICES_EVENT_PERSISTER_ENABLED": "false",
}


def prefect_mode() -> Literal["embedded", "server"]:
    """``server`` when PREFECT_API_URL names a dedicated server, else ``embedded``."""
    return "server" if os.environ.get("PREFECT_API_URL") else "embedded"


def default_home() -> Path:
    """``<repo>/.prefect`` in a source checkout, else ``./.prefect`` (an installed package)."""
    if (REPO_ROOT / "pyproject.toml").exists() and os.access(REPO_ROOT, os.W_OK):
        return REPO_ROOT / ".prefect"
    return Path.cwd() / ".prefect"


def configure_prefect(home: Path | None = None, *, log_level: str = "INFO") -> dict[str, str]:
    """Set Prefect's environment for this process; call it before the first ``import prefect``.

    Args:
        home: PREFECT_HOME to use (e.g. ``OUT/.prefect``). None keeps an existing PREFECT_HOME, else
            uses :func:`default_home`. An explicit ``home`` always wins.
        log_level: PREFECT_LOGGING_LEVEL unless the user already set one.
    Returns:
        The Prefect-related variables now in effect, plus ``mode`` (embedded | server).
    """
    if "prefect" in sys.modules:
        log.warning("configure_prefect() called after prefect was imported; PREFECT_HOME and logging "
                    "settings may not apply to this process")
    if home is not None:
        os.environ["PREFECT_HOME"] = str(Path(home).expanduser().resolve())
    else:
        os.environ.setdefault("PREFECT_HOME", str(default_home()))
    Path(os.environ["PREFECT_HOME"]).mkdir(parents=True, exist_ok=True)
    for name, value in QUIET_DEFAULTS.items():
        os.environ.setdefault(name, value)
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", log_level)
    extra = [x for x in os.environ.get("PREFECT_LOGGING_EXTRA_LOGGERS", "").split(",") if x]
    if "rigor" not in extra:  # route the library's logging.getLogger(__name__) into flow-run logs
        os.environ["PREFECT_LOGGING_EXTRA_LOGGERS"] = ",".join([*extra, "rigor"])
    names = ["PREFECT_HOME", "PREFECT_API_URL", "PREFECT_LOGGING_LEVEL", "PREFECT_LOGGING_EXTRA_LOGGERS",
             *QUIET_DEFAULTS]
    out = {n: os.environ[n] for n in names if n in os.environ}
    out["mode"] = prefect_mode()
    return out
