"""The reconstruction flow end to end on a small loop capture: determinism across output directories and
stores, reuse of every unit on a second identical run, and which units a config change re-executes
(docs/architecture.md §6: a unit's key = stage, version, its own config section, backend identity, input keys)."""
from __future__ import annotations

import csv

import pytest

from flows_cases import (assert_same_outputs, copy_run, counting_predictions, loop_capture, only,
                         output_bytes, reference_run, run_direct, small_config, statuses, units)
from rigor.io import runlog
from rigor.pipeline.units_eval import RUN_FILES

pytestmark = pytest.mark.slow
UPSTREAM = ("render", "predict", "align", "repair")


@pytest.fixture(scope="module")
def reference():
    out = reference_run()
    assert runlog.load(out).status == "completed"
    return out


@pytest.fixture(scope="module")
def flow_run(prefect_harness, reference, tmp_path_factory):
    """The same capture and config through the Prefect flow, in another directory with its own store."""
    from flows.reconstruct import reconstruct_sequence

    out = tmp_path_factory.mktemp("flow") / "run"
    result = reconstruct_sequence(str(loop_capture()), str(out), small_config().model_dump(mode="json"))
    assert result["summary"]["panoramas"] == 120
    return out


def test_same_seed_and_config_in_two_dirs_are_byte_identical(reference, flow_run):
    a, b = runlog.load(reference), runlog.load(flow_run)
    assert a.store != b.store and str(flow_run) in b.store, "the runs must not share a store"
    assert b.totals()["executed"] == len(b.units) > 0, "the flow run must compute everything itself"
    assert {u.name: u.key for u in a.units} == {u.name: u.key for u in b.units}
    assert_same_outputs(reference, flow_run)


def test_second_identical_flow_run_executes_no_unit_and_no_prediction(flow_run):
    from flows.reconstruct import reconstruct_sequence

    before = output_bytes(flow_run)
    with counting_predictions() as calls:
        reconstruct_sequence(str(loop_capture()), str(flow_run), small_config().model_dump(mode="json"))
    record = runlog.load(flow_run)
    assert record.status == "completed"
    assert {u.status for u in record.units} == {"reused"}, record.totals()
    assert calls[0] == 0, f"{calls[0]} predictor calls on a fully cached run"
    assert output_bytes(flow_run) == before


def test_verify_threshold_change_reruns_verification_and_after(reference, tmp_path):
    assert any(u.stage == "verify" for u in runlog.load(reference).units), "the capture must have loop candidates"
    out = copy_run(reference, tmp_path / "run")
    with counting_predictions() as calls:
        summary = run_direct(loop_capture(), out, small_config(**{"verify.max_alignment_error_m": 1e-4}))["summary"]
    assert calls[0] == 0
    assert summary["loops_accepted"] == 0 < ref_loops_accepted(reference)
    only(out, "reused", (*UPSTREAM, "describe", "retrieve", "joint"))
    only(out, "executed", ("verify", "graph", "fuse", "evaluate"))


def test_threshold_change_that_flips_no_loop_reuses_the_cloud(reference, tmp_path):
    """verify and graph re-run, but the graph comes out the same, so fuse and evaluate are reused."""
    old = small_config().verify.max_alignment_error_m
    new = old * 1.02
    errors = [float(x) for row in csv.DictReader(open(reference / "reconstruction" / "loops.csv"))
              for x in (row["err_a_m"], row["err_b_m"]) if x]
    assert errors and not any(old <= e <= new for e in errors), f"pick another threshold: errors {errors}"
    out = copy_run(reference, tmp_path / "run")
    run_direct(loop_capture(), out, small_config(**{"verify.max_alignment_error_m": new}))
    only(out, "reused", (*UPSTREAM, "describe", "retrieve", "joint", "fuse", "evaluate"))
    only(out, "executed", ("verify", "graph"))
    assert_same_outputs(reference, out)


def test_descriptor_change_reruns_describe_and_after(reference, tmp_path):
    out = copy_run(reference, tmp_path / "run")
    with counting_predictions() as calls:
        run_direct(loop_capture(), out, small_config(**{"descriptor.classical.grid": 3}))
    only(out, "reused", UPSTREAM)
    only(out, "executed", ("describe", "retrieve"))
    old, new = units(reference), units(out)
    # Loop jobs (joint, verify) are keyed by their view windows and inputs, not by the candidate's scores
    # or panoramas: a job whose windows the store already has is reused, any other is computed.
    for stage in ("joint", "verify"):
        known = {u.key for u in old.values() if u.stage == stage}
        for name, unit in new.items():
            if unit.stage == stage:
                assert unit.status == ("reused" if unit.key in known else "executed"), f"{name}: {unit.status}"
    assert calls[0] == statuses(out).get("joint", {}).get("executed", 0)
    jobs_changed = [u.key for u in new.values() if u.stage == "verify"] != \
                   [u.key for u in old.values() if u.stage == "verify"]  # in plan order: the graph's inputs
    assert new["graph"].status == ("executed" if jobs_changed else "reused")
    # fuse is keyed by G's content: it re-runs iff the graph moved a block (the robust graph may reject a
    # new loop and leave G as it was); with repair reused, G moved iff the trajectory file changed
    traj_changed = ((out / "reconstruction" / "trajectory.tum").read_bytes()
                    != (reference / "reconstruction" / "trajectory.tum").read_bytes())
    assert new["fuse"].status == ("executed" if traj_changed else "reused")
    # evaluate is keyed by the run's files (loops.csv holds the retrieval scores): re-run iff one changed
    files_changed = any((out / "reconstruction" / f).read_bytes() != (reference / "reconstruction" / f).read_bytes()
                        for f in RUN_FILES)
    assert new["evaluate"].status == ("executed" if files_changed else "reused")
    print(f"descriptor change: {({k: dict(v) for k, v in statuses(out).items()})}")


def ref_loops_accepted(out) -> int:
    import json

    return json.loads((out / "reconstruction" / "summary.json").read_text())["loops_accepted"]


def test_barrier_schedule_writes_the_same_bytes_as_the_pipelined_one(reference, tmp_path):
    """The reference run is pipelined (the default); the loop capture verifies loops (joint + verify units)."""
    out = tmp_path / "barrier"
    run_direct(loop_capture(), out, small_config(**{"schedule.mode": "barrier"}))
    assert_same_outputs(reference, out)
    for name in ("loops.csv", "rig_repair.csv", "summary.json"):
        assert (out / "reconstruction" / name).read_bytes() == (reference / "reconstruction" / name).read_bytes()
    assert any(u.stage == "verify" for u in runlog.load(out).units)
