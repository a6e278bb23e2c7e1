"""A small flow that the server integration test deploys from this repo (stands in for reconstruct)."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from prefect import flow, task

from rigor.io.runlog import RunLog
from rigor.io.store import ArtifactRef, ArtifactStore, make_key


@task
def make_block(store: str, seed: int) -> tuple[ArtifactRef, bool]:
    key = make_key("fixture", "1", {"seed": seed}, None, [])
    fn = lambda: ({"depth": np.random.default_rng(seed).random((4, 16, 32), dtype=np.float32)}, {}, None)  # noqa: E731
    return ArtifactStore(store).compute_or_reuse("fixture", key, fn)


def meet(barrier: Path, name: str, parties: int, timeout_s: float) -> bool:
    """Rendezvous of ``parties`` flow runs: True only if all of them were running at the same time."""
    barrier.mkdir(parents=True, exist_ok=True)
    (barrier / name).touch()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if len(list(barrier.iterdir())) >= parties:
            return True
        time.sleep(0.2)
    return False


@flow(name="store-fixture")
def store_fixture(store: str, out: str, seed: int = 0, barrier: str | None = None, parties: int = 2) -> dict:
    """Write one artifact through ArtifactStore and a run.json under ``out``; optionally wait at a barrier."""
    met = meet(Path(barrier), f"seed-{seed}", parties, 120.0) if barrier else None
    Path(out).mkdir(parents=True, exist_ok=True)
    (Path(out) / "barrier.json").write_text(json.dumps({"met": met}))
    log = RunLog(Path(out), capture=f"seed-{seed}", store=store)
    key = make_key("fixture", "1", {"seed": seed}, None, [])
    with log.track("fixture/block-0000", key) as unit:
        ref, unit.executed = make_block(store, seed)
    log.finish_run("completed")
    return {"key": ref.key, "executed": unit.executed}
