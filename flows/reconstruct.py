"""Prefect flows over rigor's stage units (docs/architecture.md §6). Thin: every launch of the scheduler (a
unit, or a batch of up to ``schedule.batch_units`` ready per-block units) becomes one task run; reuse,
locking and corruption checks live in the artifact store (content keys, never the run id), so Prefect's own
result cache is not used for artifacts (NO_CACHE; results are small JSON references)."""
from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from flows.settings import configure_prefect

configure_prefect()

from prefect import flow, task  # noqa: E402
from prefect.cache_policies import NO_CACHE  # noqa: E402
from prefect.task_runners import ThreadPoolTaskRunner  # noqa: E402

from rigor.config import RigorConfig, preset_config  # noqa: E402
from rigor.errors import RigorError  # noqa: E402
from rigor.pipeline.prepare import prepare_run  # noqa: E402
from rigor.pipeline.run import run_recipe  # noqa: E402
from rigor.pipeline.schedule import DEVICE_SLOTS  # noqa: E402

WORKERS = int(os.environ.get("RIGOR_WORKERS", "2"))  # CPU units at once; the task runner adds the device lane's


def _retry_unless_user_error(task, task_run, state) -> bool:
    """Retry I/O and backend failures, never bad input (a RigorError says what to fix)."""
    try:
        state.result()
    except RigorError:
        return False
    except Exception:
        return True
    return False


def prefect_launcher(stage: str, fn, args: tuple) -> Future:
    """The scheduler's launcher (rigor/pipeline/schedule.py): one Prefect task run per launch (a unit or a
    batch of units, named by its stages), started now (the scheduler calls it from the flow's thread once the
    inputs exist); its result as a plain Future."""
    t = task(fn, name=stage, cache_policy=NO_CACHE, persist_result=False, retries=2,
             retry_delay_seconds=1, retry_condition_fn=_retry_unless_user_error)
    out: Future = Future()

    def done(pf) -> None:
        try:
            out.set_result(pf.result())
        except BaseException as exc:
            out.set_exception(exc)

    t.submit(*args).add_done_callback(done)
    return out


# ``config`` is typed RigorConfig: Prefect validates flow parameters with pydantic, so an in-process caller's
# RigorConfig arrives as the same object (no dict round trip), and a deployment's or manifest's JSON mapping
# (deploy/prefect.yaml: ``config: {}``) is validated into one before the run starts, against the JSON
# schema Prefect derives from the model. A mapping is taken as it is: its missing fields are the defaults
# (= paper); ``preset`` applies only when ``config`` is None.
@flow(name="reconstruct-sequence", task_runner=ThreadPoolTaskRunner(max_workers=WORKERS + DEVICE_SLOTS), log_prints=True)
def reconstruct_sequence(capture: str, out: str, config: RigorConfig | None = None, store: str | None = None,
                         preset: str = "paper", force: bool = False, plan: dict | None = None) -> dict:
    """Reconstruct one capture into ``out`` with ``config`` (else the named ``preset``); ``plan`` (a
    ``PlanSpec`` as JSON) also localizes it in the floor plan (docs/localization.md)."""
    from rigor.core.records import from_json
    from rigor.pipeline.units_plan import PlanSpec

    cfg = config if config is not None else preset_config(preset)
    ctx = prepare_run(capture, out, cfg, store, force)
    result = run_recipe(ctx, prefect_launcher, from_json(PlanSpec, plan) if plan else None)
    return {"out": str(Path(out).resolve()), **result}


@flow(name="reconstruct-batch", log_prints=True)
def reconstruct_batch(manifest: str) -> list[dict]:
    """Many sequences in parallel, each its own flow run. ``manifest``: a JSON/YAML list of
    ``{capture, out, preset?, config?, store?}``."""
    import yaml

    items = yaml.safe_load(Path(manifest).read_text())
    if not isinstance(items, list) or not items:
        raise RigorError(f"{manifest}: expected a non-empty list of {{capture, out}} entries")
    with ThreadPoolExecutor(max_workers=min(len(items), WORKERS)) as pool:
        futures = [pool.submit(reconstruct_sequence, it["capture"], it["out"], it.get("config"), it.get("store"),
                               it.get("preset", "paper")) for it in items]
        return [f.result() for f in futures]
