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


def _failure(name: str, exc: BaseException, msg: str = "Encountered exception during execution") -> logging.LogRecord:
    try:
        raise exc
    except BaseException:
        import sys

        return logging.LogRecord(name, logging.ERROR, __file__, 1, msg, None, sys.exc_info())


def test_a_run_failed_on_a_rigor_error_is_left_to_its_one_line():
    from rigor.errors import CaptureError, WeightsMissingError

    assert not quiet_run_records(_failure("prefect.task_runs", CaptureError("x.png: truncated PNG")))
    assert not quiet_run_records(_failure("prefect.flow_runs", WeightsMissingError("weights missing")))
    final = "Finished in state Failed('Task run encountered an exception CaptureError: x.png: truncated PNG')"
    assert not quiet_run_records(_record_msg("prefect.task_runs", final))
    flow_final = "Finished in state Failed('Flow run encountered an exception: WeightsMissingError: missing')"
    assert not quiet_run_records(_record_msg("prefect.flow_runs", flow_final))
    # anything else still reaches the terminal, traceback and all
    assert quiet_run_records(_failure("prefect.task_runs", ValueError("a bug")))
    assert quiet_run_records(_record_msg("prefect.flow_runs", "Finished in state Failed('... exception ValueError: x')"))


def _record_msg(name: str, msg: str) -> logging.LogRecord:
    return logging.LogRecord(name, logging.ERROR, __file__, 1, msg, None, None)
