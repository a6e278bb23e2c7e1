"""Integration: a real `prefect server start`, a process work pool and worker, a deployment from this
repo, two concurrent flow runs through it; deploy/prefect.yaml registered against the same server.

To run the real pipeline instead of the fixture flow, point ENTRYPOINT/DEPLOYMENT at
flows/reconstruct.py:reconstruct_sequence and make ``_flow_params`` return two small captures.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from rigor.io import runlog
from rigor.io.store import ArtifactStore

REPO = Path(__file__).resolve().parents[2]
PREFECT = str(Path(sys.executable).parent / "prefect")
DRIVER = str(Path(__file__).with_name("server_driver.py"))
ENTRYPOINT = "tests/flows/flow_fixture.py:store_fixture"
DEPLOYMENT = "store-fixture/fixture-test"
POOL = "test-pool"
HEALTH_TIMEOUT_S, RUNS_TIMEOUT_S = 120, 300

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not Path(PREFECT).exists(), reason="no prefect CLI")]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PrefectStack:
    """Server + workers as process groups, all stopped in ``close()`` (TERM, then KILL)."""

    def __init__(self, root: Path) -> None:
        self.root, self.port, self.procs = root, _free_port(), []
        self.url = f"http://127.0.0.1:{self.port}/api"
        base = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
        base.update(DO_NOT_TRACK="1", PREFECT_SERVER_ANALYTICS_ENABLED="false", PREFECT_UI_ENABLED="false",
                    PREFECT_LOGGING_LEVEL="WARNING", PYTHONPATH=str(REPO), RIGOR_SRC=str(REPO))
        self.server_env = {**base, "PREFECT_HOME": str(root / "server-home")}
        self.client_env = {**base, "PREFECT_HOME": str(root / "client-home"), "PREFECT_API_URL": self.url}

    def spawn(self, name: str, args: list[str], env: dict) -> subprocess.Popen:
        log = open(self.root / f"{name}.log", "w")
        proc = subprocess.Popen(args, env=env, cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        self.procs.append(proc)
        return proc

    def start_server(self) -> float:
        t0 = time.monotonic()
        server = self.spawn("server", [PREFECT, "server", "start", "--host", "127.0.0.1",
                                       "--port", str(self.port)], self.server_env)
        while time.monotonic() - t0 < HEALTH_TIMEOUT_S:
            if server.poll() is not None:
                raise RuntimeError(f"server exited: {self.log('server')}")
            try:
                with urllib.request.urlopen(f"{self.url}/health", timeout=2) as r:
                    if r.read().strip() == b"true":
                        return time.monotonic() - t0
            except OSError:
                time.sleep(0.5)
        raise TimeoutError(f"no /api/health after {HEALTH_TIMEOUT_S} s: {self.log('server')}")

    def cli(self, *args: str, timeout: float = 180) -> str:
        done = subprocess.run([PREFECT, *args], env=self.client_env, cwd=REPO, capture_output=True,
                              text=True, timeout=timeout)
        assert done.returncode == 0, f"prefect {' '.join(args)}:\n{done.stdout}\n{done.stderr}"
        return done.stdout

    def driver(self, *args: str, timeout: float = RUNS_TIMEOUT_S + 60) -> dict:
        done = subprocess.run([sys.executable, DRIVER, *args], env=self.client_env, cwd=REPO,
                              capture_output=True, text=True, timeout=timeout)
        lines = [ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")]
        assert done.returncode == 0 and lines, f"driver {args[0]}:\n{done.stdout}\n{done.stderr}"
        return json.loads(lines[-1][len("RESULT "):])

    def log(self, name: str) -> str:
        return (self.root / f"{name}.log").read_text()[-3000:]

    def close(self) -> None:
        for proc in reversed(self.procs):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in reversed(self.procs):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)


@pytest.fixture
def stack(tmp_path):
    s = PrefectStack(tmp_path)
    try:
        yield s
    finally:
        s.close()


def _flow_params(tmp: Path) -> list[dict]:
    return [{"store": str(tmp / "store"), "out": str(tmp / f"run-{i}"), "seed": i,
             "barrier": str(tmp / "barrier"), "parties": 2} for i in range(2)]


def test_deployment_runs_two_flow_runs_concurrently(stack, tmp_path):
    t_server = stack.start_server()
    for pool in (POOL, "rigor-cpu", "rigor-gpu"):
        stack.cli("work-pool", "create", pool, "--type", "process")
    name = DEPLOYMENT.split("/")[1]
    stack.driver("deploy", str(REPO), ENTRYPOINT, name, POOL)

    yaml_targets = ["--all"] if (REPO / "flows" / "reconstruct.py").exists() else ["-n", "watch-drop-folder"]
    stack.cli("--no-prompt", "deploy", *yaml_targets, "--prefect-file", "deploy/prefect.yaml")
    watch = stack.driver("inspect", "watch-drop-folder/watch-drop-folder")
    assert watch["pool"] == "rigor-gpu" and watch["entrypoint"] == "flows/watch.py:watch_drop_folder"
    assert any("*/15 * * * *" in s for s in watch["schedules"])
    assert watch["pull_steps"][0]["prefect.deployments.steps.set_working_directory"]["directory"] == str(REPO)

    stack.spawn("worker", [PREFECT, "worker", "start", "--pool", POOL, "--type", "process", "--limit", "2"],
                stack.client_env)
    t0 = time.monotonic()
    result = stack.driver("run", DEPLOYMENT, str(RUNS_TIMEOUT_S),
                          *[json.dumps(p) for p in _flow_params(tmp_path)])
    t_runs = time.monotonic() - t0
    print(f"\nserver start {t_server:.1f} s, two concurrent flow runs {t_runs:.1f} s")
    states = [r["state"] for r in result["runs"]]
    assert states == ["Completed", "Completed"], f"{states}\n{stack.log('worker')}"

    store = ArtifactStore(str(tmp_path / "store"))
    for p in _flow_params(tmp_path):
        record = runlog.load(p["out"])
        assert record.status == "completed" and record.units[0].status == "executed"
        assert store.is_valid("fixture", record.units[0].key)
        met = json.loads((Path(p["out"]) / "barrier.json").read_text())["met"]
        assert met, "the two flow runs never ran at the same time"
    shutil.rmtree(tmp_path / "store", ignore_errors=True)
