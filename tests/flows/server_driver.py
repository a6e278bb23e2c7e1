"""Client side of tests/flows/test_flows_server.py, run as a subprocess whose PREFECT_API_URL names the
test server (so the pytest process keeps its own Prefect settings). Prints one JSON line.

    python tests/flows/server_driver.py deploy SOURCE ENTRYPOINT NAME POOL
    python tests/flows/server_driver.py run DEPLOYMENT TIMEOUT_S PARAMS_JSON [PARAMS_JSON ...]
    python tests/flows/server_driver.py inspect DEPLOYMENT
"""
from __future__ import annotations

import json
import sys
import time


def deploy(source: str, entrypoint: str, name: str, pool: str) -> dict:
    from prefect import flow

    dep_id = flow.from_source(source=source, entrypoint=entrypoint).deploy(
        name=name, work_pool_name=pool, print_next_steps=False)
    return {"deployment_id": str(dep_id)}


def run(deployment: str, timeout_s: float, params: list[dict]) -> dict:
    from prefect import get_client
    from prefect.deployments import run_deployment

    runs = [run_deployment(deployment, parameters=p, timeout=0) for p in params]  # all queued at once
    deadline = time.monotonic() + timeout_s
    with get_client(sync_client=True) as client:
        while True:
            flow_runs = [client.read_flow_run(r.id) for r in runs]
            if all(fr.state and fr.state.is_final() for fr in flow_runs) or time.monotonic() > deadline:
                break
            time.sleep(1.0)
    return {"runs": [{"id": str(fr.id), "state": fr.state.name if fr.state else None,
                      "start": fr.start_time.isoformat() if fr.start_time else None,
                      "end": fr.end_time.isoformat() if fr.end_time else None} for fr in flow_runs]}


def inspect(deployment: str) -> dict:
    from prefect import get_client

    with get_client(sync_client=True) as client:
        dep = client.read_deployment_by_name(deployment)
        return {"name": dep.name, "pool": dep.work_pool_name, "entrypoint": dep.entrypoint,
                "parameters": dep.parameters, "pull_steps": dep.pull_steps,
                "schedules": [str(getattr(s.schedule, "cron", None) or s.schedule) for s in dep.schedules]}


if __name__ == "__main__":
    cmd, *rest = sys.argv[1:]
    if cmd == "deploy":
        out = deploy(*rest)
    elif cmd == "run":
        out = run(rest[0], float(rest[1]), [json.loads(p) for p in rest[2:]])
    else:
        out = inspect(rest[0])
    print("RESULT " + json.dumps(out))
