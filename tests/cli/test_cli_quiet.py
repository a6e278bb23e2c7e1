"""The CLI's terminal keeps rigor's own lines and Prefect's warnings, not one INFO line per task run."""
from __future__ import annotations

import logging

from rigor.cli import quiet_run_records


def _record(name: str, level: int) -> logging.LogRecord:
    return logging.LogRecord(name, level, __file__, 1, "Finished in state Completed()", None, None)


def test_task_run_info_is_dropped_warnings_and_rigor_lines_kept():
    assert not quiet_run_records(_record("prefect.task_runs", logging.INFO))
    assert not quiet_run_records(_record("prefect.flow_runs", logging.INFO))
    assert quiet_run_records(_record("prefect.task_runs", logging.WARNING))
    assert quiet_run_records(_record("prefect.flow_runs", logging.ERROR))
    assert quiet_run_records(_record("rigor.method.fuse.fusion", logging.INFO))
    assert quiet_run_records(_record("prefect", logging.INFO))  # e.g. "Starting temporary server"
