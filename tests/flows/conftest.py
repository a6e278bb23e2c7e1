"""Fixtures of the flow tests shared by more than one module."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def server_captures(tmp_path_factory):
    """The two small captures the server tests reconstruct (made once per session)."""
    from prefect_stack import make_captures

    return make_captures(tmp_path_factory.mktemp("server-captures"))
