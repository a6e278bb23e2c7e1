"""Integration: a real `prefect server start` on its default SQLite database, a process work pool and
worker, a deployment of flows/reconstruct.py:reconstruct_sequence from this repo, two small captures
reconstructed concurrently through it into one shared artifact store; deploy/prefect.yaml registered against
the same server (prefect_stack.run_two_sequences; the PostgreSQL twin is test_flows_server_postgres.py).
"""
from __future__ import annotations

from pathlib import Path

import pytest
from prefect_stack import PREFECT, PrefectStack, run_two_sequences

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not Path(PREFECT).exists(), reason="no prefect CLI")]


@pytest.fixture
def stack(tmp_path):
    s = PrefectStack(tmp_path)
    try:
        yield s
    finally:
        s.close()


def test_deployment_runs_two_reconstructions_concurrently(stack, server_captures, tmp_path):
    run_two_sequences(stack, server_captures, tmp_path)
    assert (tmp_path / "server-home" / "prefect.db").stat().st_size > 0  # this one is the SQLite server
