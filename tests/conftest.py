"""Shared pytest setup: a private, quiet, offline Prefect for the whole session.

The environment is set at import time, before any test module imports prefect, so no test ever touches
the developer's ~/.prefect or a server named by PREFECT_API_URL.
"""
from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import pytest

_PREFECT_HOME = tempfile.mkdtemp(prefix="rigor-test-prefect-")
atexit.register(shutil.rmtree, _PREFECT_HOME, ignore_errors=True)
os.environ["PREFECT_HOME"] = _PREFECT_HOME
os.environ.pop("PREFECT_API_URL", None)  # tests are hermetic: embedded server or the harness only
os.environ["DO_NOT_TRACK"] = "1"
os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
os.environ["PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS"] = "90"
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def prefect_harness():
    """One temporary Prefect database + server for every flow test of the session (request it by name)."""
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=90):
        yield


@pytest.fixture(scope="session")
def moto_s3():
    """One moto S3 server in its own process (tests/s3_helpers.py) for the session's object-store tests."""
    from s3_helpers import SpawnedMotoS3

    server = SpawnedMotoS3()
    yield server
    server.stop()


@pytest.fixture
def s3_bucket(moto_s3, monkeypatch) -> str:
    """A fresh bucket on the session's moto server, with the AWS_* variables pointing at it."""
    for name, value in moto_s3.env().items():
        monkeypatch.setenv(name, value)
    monkeypatch.setenv("RIGOR_STORE_OPTIONS", "")  # restored at teardown, also when a command sets it
    return moto_s3.bucket()
