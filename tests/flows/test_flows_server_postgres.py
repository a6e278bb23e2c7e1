"""The deployment's real database: the two-sequence deployment of test_flows_server.py run against a Prefect
server on PostgreSQL, set up with deploy/compose.yaml's own settings (read from the file): its POSTGRES_USER,
POSTGRES_PASSWORD and POSTGRES_DB, and the server service's environment, with the connection URL's host
`postgres:5432` pointed at a throwaway cluster on 127.0.0.1 (postgres_cluster.py). The database is then read
back directly with asyncpg to show that the flow runs, deployments and task runs live in PostgreSQL.
"""
from __future__ import annotations

import asyncio
import importlib.metadata
import socket
import time
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

import asyncpg
import pytest
import yaml
import postgres_cluster as pgc
from postgres_cluster import postgres_cluster
from prefect_stack import DEPLOYMENT, REPO, PrefectStack, run_two_sequences

from rigor.pipeline.schedule import units_of_task_run

COMPOSE = REPO / "deploy" / "compose.yaml"
URL_KEY = "PREFECT_API_DATABASE_CONNECTION_URL"


def _services() -> dict:
    return yaml.safe_load(COMPOSE.read_text())["services"]


def _server_env(cluster) -> dict[str, str]:
    """The compose server's environment, its database URL moved from `postgres:5432` to the cluster."""
    env = {k: str(v) for k, v in _services()["server"]["environment"].items()}
    url = urlsplit(env[URL_KEY])
    assert url.scheme == "postgresql+asyncpg" and url.hostname == "postgres", env[URL_KEY]
    assert (url.username, url.password, url.path.lstrip("/")) == (cluster.user, cluster.password,
                                                                   cluster.database), "compose disagrees"
    netloc = f"{url.username}:{url.password}@127.0.0.1:{cluster.port}"
    return {**env, URL_KEY: urlunsplit(url._replace(netloc=netloc))}


@pytest.fixture
def cluster():
    pg = _services()["postgres"]["environment"]
    with postgres_cluster(pg["POSTGRES_USER"], pg["POSTGRES_PASSWORD"], pg["POSTGRES_DB"]) as c:
        yield c


@pytest.fixture
def stack(tmp_path, cluster):  # torn down before the cluster: the server goes first
    s = PrefectStack(tmp_path, server_env=_server_env(cluster))
    try:
        yield s
    finally:
        s.close()


async def _fetch(url: str, sql: str, *args) -> list[dict]:
    conn = await asyncpg.connect(url)
    try:
        return [dict(r) for r in await conn.fetch(sql, *args)]
    finally:
        await conn.close()


def _query(cluster, sql: str, *args) -> list[dict]:
    """One query over TCP with the compose credentials (scram-sha-256), as the Prefect server connects."""
    return asyncio.run(_fetch(cluster.url(), sql, *args))


def _flow_runs(cluster, units: dict[str, int], wait_s: float = 30.0) -> list[dict]:
    """The flow runs' rows with their deployment, the names of their task runs and the units those ran
    (``units_of_task_run``: a batch's name says how many). The server records task runs from the workers'
    events, after the flow run's own final state: wait until every unit has its task run."""
    sql = ("SELECT f.id::text AS id, f.state_type::text AS state, d.name AS deployment, "
           "ARRAY(SELECT t.name FROM task_run t WHERE t.flow_run_id = f.id) AS tasks FROM flow_run f "
           "JOIN deployment d ON d.id = f.deployment_id WHERE f.id = ANY($1::uuid[]) ORDER BY f.id")
    deadline = time.monotonic() + wait_s
    while True:
        rows = _query(cluster, sql, list(units))
        for r in rows:
            r["units"] = sum(units_of_task_run(name) for name in r["tasks"])
        if all(r["units"] >= units.get(r["id"], 0) for r in rows) or time.monotonic() > deadline:
            return rows
        time.sleep(1.0)


@pytest.mark.slow
def test_deployment_runs_two_reconstructions_on_postgres(cluster, stack, server_captures, tmp_path):
    image = _services()["server"]["image"]  # prefecthq/prefect:3.9.4-python3.11
    assert image.split(":")[1].split("-")[0] == importlib.metadata.version("prefect"), image

    done = run_two_sequences(stack, server_captures, tmp_path)

    assert not (tmp_path / "server-home" / "prefect.db").exists(), "the server made a SQLite database"
    version = _query(cluster, "SELECT version() AS v")[0]["v"]
    assert version.startswith("PostgreSQL "), version
    assert _query(cluster, "SELECT version_num FROM alembic_version"), "Prefect's migrations did not run here"
    rows = _flow_runs(cluster, done["units"])
    assert sorted(r["id"] for r in rows) == sorted(done["units"]), rows
    assert {r["state"] for r in rows} == {"COMPLETED"}, rows
    assert {r["deployment"] for r in rows} == {DEPLOYMENT.split("/")[1]}, rows
    assert {r["id"]: r["units"] for r in rows} == done["units"], [sorted(r["tasks"]) for r in rows]
    assert any("[" in name for r in rows for name in r["tasks"]), "no batch of units ran as one task run"
    names = {r["name"] for r in _query(cluster, "SELECT name FROM deployment")}
    assert {"reconstruct-sequence", "reconstruct-sequence-cpu", "reconstruct-batch", "watch-drop-folder",
            "flows-test"} <= names, names
    print(f"{version.split(' on ')[0]}: cluster start {cluster.start_s:.1f} s, flow runs "
          f"{[(r['id'], r['state'], len(r['tasks']), r['units']) for r in rows]}")


def _is_running(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    try:
        state = next(ln for ln in status.read_text().splitlines() if ln.startswith("State:"))
    except FileNotFoundError:
        return False
    return "zombie" not in state


def test_the_cluster_is_stopped_and_removed_also_when_the_test_fails():
    with pytest.raises(RuntimeError, match="the test failed"):
        with postgres_cluster("prefect", "prefect", "prefect") as c:
            assert c.psql("prefect", "SELECT current_user") == "prefect\n"
            assert _query(c, "SELECT current_database() AS d")[0]["d"] == "prefect"
            pid = int((c.data / "postmaster.pid").read_text().split()[0])
            assert _is_running(pid)
            raise RuntimeError("the test failed")
    assert not _is_running(pid) and not c.root.exists()
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", c.port), timeout=2):
        pass


def test_a_missing_server_fails_with_what_to_do(monkeypatch):
    monkeypatch.setattr(pgc, "INITDB_GLOB", "/nonexistent/postgresql/*/bin/initdb")
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(AssertionError, match="run scripts/setup-env.sh"):
        pgc.bindir()


def test_a_failed_pg_ctl_stop_still_ends_the_postmaster(monkeypatch):
    with postgres_cluster("prefect", "prefect", "prefect") as c:
        pid = int((c.data / "postmaster.pid").read_text().split()[0])
        run = c._run

        def pg_ctl_stop_fails(tool: str, *args: str, **kwargs) -> str:
            if tool == "pg_ctl" and "stop" in args:
                raise RuntimeError("pg_ctl stop failed (the test says so)")
            return run(tool, *args, **kwargs)

        monkeypatch.setattr(c, "_run", pg_ctl_stop_fails)
    assert not _is_running(pid) and not c.root.exists()
