"""The deployment the server tests run (tests/flows/test_flows_server.py on SQLite,
tests/flows/test_flows_server_postgres.py on PostgreSQL): a real `prefect server start`, a process work pool
and worker, a deployment of flows/reconstruct.py:reconstruct_sequence from this repo, two small captures
reconstructed concurrently through it into one shared artifact store; deploy/prefect.yaml registered against
the same server. The client side runs in server_driver.py subprocesses.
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
from datetime import datetime
from pathlib import Path

from flows_cases import OUTPUTS, small_config

from rigor.io import runlog
from rigor.io.store import ArtifactStore

REPO = Path(__file__).resolve().parents[2]
PREFECT = str(Path(sys.executable).parent / "prefect")
DRIVER = str(Path(__file__).with_name("server_driver.py"))
ENTRYPOINT = "flows/reconstruct.py:reconstruct_sequence"
DEPLOYMENT = "reconstruct-sequence/flows-test"
POOL = "test-pool"
HEALTH_TIMEOUT_S, RUNS_TIMEOUT_S = 120, 420
SEQUENCES = [(16, 1), (16, 2)]  # (panoramas, seed) of the two captures


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PrefectStack:
    """Server + workers as process groups, all stopped in ``close()`` (TERM, then KILL). ``server_env``
    adds settings to the server's environment (e.g. PREFECT_API_DATABASE_CONNECTION_URL)."""

    def __init__(self, root: Path, server_env: dict[str, str] | None = None) -> None:
        self.root, self.port, self.procs = root, _free_port(), []
        self.url = f"http://127.0.0.1:{self.port}/api"
        base = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
        base.update(DO_NOT_TRACK="1", PREFECT_SERVER_ANALYTICS_ENABLED="false", PREFECT_UI_ENABLED="false",
                    PREFECT_LOGGING_LEVEL="WARNING", PYTHONPATH=str(REPO), RIGOR_SRC=str(REPO))
        self.server_env = {**base, "PREFECT_HOME": str(root / "server-home"), **(server_env or {})}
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


def make_captures(root: Path) -> list[Path]:
    """The two small loop-world captures of SEQUENCES under ``root``."""
    from rigor.synthetic.capture_writer import synthesize_capture

    for n, seed in SEQUENCES:
        synthesize_capture(root / f"seed-{seed}", world="loop", n_panoramas=n, size=(256, 128), seed=seed,
                           gt_vis_width=64)
    return [root / f"seed-{seed}" for _, seed in SEQUENCES]


def _flow_params(tmp: Path, captures: list[Path]) -> list[dict]:
    config = small_config().model_dump(mode="json")
    return [{"capture": str(c), "out": str(tmp / f"run-{i}"), "config": config, "store": str(tmp / "store")}
            for i, c in enumerate(captures)]


def _register(stack: PrefectStack) -> None:
    """The test's pool and deployment, then deploy/prefect.yaml as the compose file's deployer does."""
    for pool in (POOL, "rigor-cpu", "rigor-gpu"):
        stack.cli("work-pool", "create", pool, "--type", "process")
    stack.driver("deploy", str(REPO), ENTRYPOINT, DEPLOYMENT.split("/")[1], POOL)
    stack.cli("--no-prompt", "deploy", "--all", "--prefect-file", "deploy/prefect.yaml")
    watch = stack.driver("inspect", "watch-drop-folder/watch-drop-folder")
    assert watch["pool"] == "rigor-gpu" and watch["entrypoint"] == "flows/watch.py:watch_drop_folder"
    assert any("*/15 * * * *" in s for s in watch["schedules"])
    assert watch["pull_steps"][0]["prefect.deployments.steps.set_working_directory"]["directory"] == str(REPO)
    cpu = stack.driver("inspect", "reconstruct-sequence/reconstruct-sequence-cpu")
    assert cpu["pool"] == "rigor-cpu" and cpu["entrypoint"] == ENTRYPOINT


def run_two_sequences(stack: PrefectStack, captures: list[Path], tmp: Path) -> dict:
    """Start the server, register, run both captures through the deployment at once and check the flow
    runs and every output. Returns the driver's flow runs, the number of units of each (by flow run id)
    and the timings (seconds)."""
    t_server = stack.start_server()
    t0 = time.monotonic()
    _register(stack)
    t_register = time.monotonic() - t0
    stack.spawn("worker", [PREFECT, "worker", "start", "--pool", POOL, "--type", "process", "--limit", "2"],
                {**stack.client_env, "PREFECT_WORKER_QUERY_SECONDS": "2"})
    params = _flow_params(tmp, captures)
    t0 = time.monotonic()
    result = stack.driver("run", DEPLOYMENT, str(RUNS_TIMEOUT_S), *[json.dumps(p) for p in params])
    t_runs = time.monotonic() - t0
    print(f"\nserver start {t_server:.1f} s, pools and deployments {t_register:.1f} s, "
          f"two concurrent reconstructions {t_runs:.1f} s")
    states = [r["state"] for r in result["runs"]]
    assert states == ["Completed", "Completed"], f"{states}\n{stack.log('worker')}"
    starts = [datetime.fromisoformat(r["start"]) for r in result["runs"]]
    ends = [datetime.fromisoformat(r["end"]) for r in result["runs"]]
    assert max(starts) < min(ends), f"the two flow runs did not overlap: {result['runs']}"

    store = ArtifactStore(str(tmp / "store"))
    units = {}
    for p, run in zip(params, result["runs"]):
        out = Path(p["out"])
        record = runlog.load(out)
        assert record.status == "completed" and record.store == store.url
        assert record.units and {u.status for u in record.units} == {"executed"}, record.totals()
        assert all(store.is_valid(u.kind, u.key) for u in record.units)
        for f in (*OUTPUTS, "report.html", "summary.json"):
            assert (out / "reconstruction" / f).stat().st_size > 0, f
        assert (out / "eval" / "metrics.json").exists()
        units[run["id"]] = len(record.units)
    shutil.rmtree(tmp / "store", ignore_errors=True)
    return {"runs": result["runs"], "units": units, "server_start_s": t_server, "register_s": t_register,
            "runs_s": t_runs}
