"""deploy/prefect.yaml, deploy/compose.yaml and the Dockerfile agree with the code (Docker cannot run here;
the slow test in tests/flows/test_flows_server.py registers prefect.yaml against a real server)."""
from __future__ import annotations

import ast
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]


def _load(name: str) -> dict:
    return yaml.safe_load((REPO / "deploy" / name).read_text())


def _flow_args(entrypoint: str) -> list[str] | None:
    """Argument names of the function an entrypoint names (parsed, not imported); None if the file is absent."""
    path, func = entrypoint.split(":")
    if not (REPO / path).exists():
        return None
    tree = ast.parse((REPO / path).read_text())
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == func)
    return [a.arg for a in fn.args.args + fn.args.kwonlyargs]


def test_prefect_yaml_deployments_match_the_flows():
    doc = _load("prefect.yaml")
    deps = {d["name"]: d for d in doc["deployments"]}
    assert {"reconstruct-sequence", "reconstruct-batch", "watch-drop-folder"} <= set(deps)
    step = doc["pull"][0]["prefect.deployments.steps.set_working_directory"]
    assert step["directory"] == "{{ $RIGOR_SRC }}"
    assert deps["watch-drop-folder"]["schedules"][0]["cron"] == "*/15 * * * *"
    assert {d["work_pool"]["name"] for d in deps.values()} == {"rigor-cpu", "rigor-gpu"}
    for dep in deps.values():
        args = _flow_args(dep["entrypoint"])
        if args is not None:  # flows/reconstruct.py may not exist yet
            assert set(dep["parameters"]) <= set(args), (dep["name"], args)
    assert _flow_args(deps["watch-drop-folder"]["entrypoint"]) is not None


def test_compose_has_server_workers_gpu_and_shared_store():
    doc = _load("compose.yaml")
    services = doc["services"]
    assert {"postgres", "server", "worker-cpu", "worker-gpu"} <= set(services)
    assert "postgresql+asyncpg://" in services["server"]["environment"]["PREFECT_API_DATABASE_CONNECTION_URL"]
    devices = services["worker-gpu"]["deploy"]["resources"]["reservations"]["devices"]
    assert devices[0]["driver"] == "nvidia" and "gpu" in devices[0]["capabilities"]
    for name in ("worker-cpu", "worker-gpu"):
        assert "rigor-data:/data" in services[name]["volumes"]
        assert services[name]["environment"]["PREFECT_API_URL"] == "http://server:4200/api"
    pools = {d["work_pool"]["name"] for d in _load("prefect.yaml")["deployments"]}
    assert {services[n]["command"].split("--pool ")[1].split()[0] for n in ("worker-cpu", "worker-gpu")} == pools
    assert "rigor-data" in doc["volumes"]


def test_compose_server_batches_task_run_events_as_the_embedded_server_does():
    from flows.settings import QUIET_DEFAULTS

    batching = {k: v for k, v in QUIET_DEFAULTS.items() if k.startswith("PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER")}
    assert len(batching) == 3 and int(batching["PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_BATCH_SIZE"]) > 1
    env = _load("compose.yaml")["services"]["server"]["environment"]
    assert {k: env.get(k) for k in batching} == batching


def test_dockerfile_is_slim_non_root_with_libusb_and_torch_variant():
    text = (REPO / "Dockerfile").read_text()
    assert text.count("FROM python:3.11-slim") == 1 and "libusb-1.0-0" in text
    assert "ARG TORCH_VARIANT=cpu" in text and "--no-deps depth-anything-3==0.1.1" in text
    users = [ln.split()[1] for ln in text.splitlines() if ln.startswith("USER ")]
    assert users and users[-1] != "root"
    ignored = (REPO / ".dockerignore").read_text().split()
    assert {".git", ".venv", ".prefect"} <= set(ignored)
