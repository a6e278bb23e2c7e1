"""Resume and self-repair: a run killed with SIGKILL during the block predictions resumes from the blocks it
finished, and a corrupted artifact is detected and recomputed; in both cases the outputs are byte-identical
to an uninterrupted run in another directory (docs/architecture.md §6)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flows_cases import (CLI_SMALL, assert_same_outputs, copy_run, counting_predictions, loop_capture, only,
                         reference_run, run_direct, statuses, units)
from rigor.io import runlog

pytestmark = pytest.mark.slow
RIGOR = str(Path(sys.executable).parent / "rigor")
KILL_AFTER_BLOCKS = 3
KILL_TIMEOUT_S, RUN_TIMEOUT_S = 300, 600


def rigor_run(capture: Path, out: Path, *extra: str) -> list[str]:
    return [RIGOR, "run", str(capture), "--out", str(out), *CLI_SMALL, *extra]


def executed_predictions(out: Path) -> set[str]:
    """Names of the predict units run.json calls executed (None-safe while the file is being replaced)."""
    try:
        doc = json.loads((out / "run.json").read_text())
    except (FileNotFoundError, ValueError):
        return set()
    return {u["name"] for u in doc["units"] if u["stage"] == "predict" and u["status"] == "executed"}


def kill_during_predictions(cmd: list[str], out: Path, env: dict) -> set[str]:
    """Start ``cmd`` in its own process group, SIGKILL the group once a few blocks are predicted."""
    log = open(out.parent / f"{out.name}-killed.log", "w")
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + KILL_TIMEOUT_S
        while len(executed_predictions(out)) < KILL_AFTER_BLOCKS:
            assert proc.poll() is None, f"run ended before the kill: {(out.parent / log.name).read_text()[-2000:]}"
            assert time.monotonic() < deadline, "no predictions within the time limit"
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the embedded Prefect server is in the same group
        proc.wait(timeout=30)
        log.close()
    assert proc.returncode == -signal.SIGKILL
    return executed_predictions(out)


def check_resumed(out: Path, done_before: set[str]) -> None:
    record = runlog.load(out)
    assert record.status == "completed"
    by_name = units(out)
    assert all(by_name[n].status == "reused" for n in done_before), \
        {n: by_name[n].status for n in done_before}
    n_blocks = sum(1 for u in record.units if u.stage == "predict")
    # a block published in the instant before the kill may be reused without being in done_before
    assert 0 < statuses(out)["predict"]["executed"] <= n_blocks - len(done_before)
    assert_same_outputs(reference_run(), out)


@pytest.fixture(scope="module")
def reference():
    return reference_run()


def test_kill_9_during_predictions_then_rerun_resumes(reference, tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "RIGOR_WORKERS": "1"}
    done = kill_during_predictions(rigor_run(loop_capture(), out, "--no-flow"), out, env)
    killed = runlog.load(out)
    assert killed.status == "running" and not (out / "reconstruction").exists()
    assert KILL_AFTER_BLOCKS <= len(done) < sum(1 for u in runlog.load(reference).units if u.stage == "predict")
    rerun = subprocess.run(rigor_run(loop_capture(), out, "--no-flow"), env=env, capture_output=True,
                           text=True, timeout=RUN_TIMEOUT_S)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    assert killed.config == runlog.load(reference).config, "the CLI run must use the reference's config"
    check_resumed(out, done)


def test_kill_9_during_flow_predictions_then_rerun_resumes(reference, tmp_path):
    """The same through the Prefect flow (embedded server in the killed process group)."""
    out = tmp_path / "run"
    env = {**os.environ, "PREFECT_HOME": str(tmp_path / "prefect-home")}
    done = kill_during_predictions(rigor_run(loop_capture(), out), out, env)
    assert runlog.load(out).status == "running"
    rerun = subprocess.run(rigor_run(loop_capture(), out), env=env, capture_output=True, text=True,
                           timeout=RUN_TIMEOUT_S)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    check_resumed(out, done)


def test_truncated_chunk_of_a_prediction_is_detected_and_recomputed(reference, tmp_path):
    out = copy_run(reference, tmp_path / "run")
    victim = units(out)["predict/block-0003"]
    group = out / "artifacts" / victim.kind / victim.key[:2] / f"{victim.key}.zarr"
    chunk = max((p for p in (group / "depth").rglob("*") if p.is_file() and p.name != "zarr.json"),
                key=lambda p: p.stat().st_size)
    chunk.write_bytes(chunk.read_bytes()[: chunk.stat().st_size // 2])
    with counting_predictions() as calls:
        run_direct(loop_capture(), out)
    after = units(out)
    assert after[victim.name].status == "executed" and after[victim.name].key == victim.key
    assert calls[0] == 1
    assert all(u.status == "reused" for n, u in after.items() if n != victim.name), statuses(out)
    assert any((out / "artifacts" / ".quarantine").iterdir()), "the bad artifact is kept aside"
    assert_same_outputs(reference, out)
    only(out, "reused", ("render", "align", "fuse", "evaluate"))


def test_three_kills_at_random_points_of_the_flow_then_rerun(reference, tmp_path):
    """bench/resume_scale.py (issue 13 part 7) at test size: SIGKILL at three seeded random points of the
    publishing (any stage, not only predictions), then the run to the end: every output but the report
    byte-identical, every completion marker seen at a kill unchanged, every such unit reused."""
    bench = Path(__file__).resolve().parents[2] / "bench" / "resume_scale.py"
    env = {**os.environ, "PREFECT_HOME": str(tmp_path / "prefect-home")}
    done = subprocess.run([sys.executable, str(bench), "--capture", str(loop_capture()), "--reference",
                           str(reference), "--work", str(tmp_path / "work"), "--kills", "3", "--seed", "1"],
                          env=env, capture_output=True, text=True, timeout=3 * RUN_TIMEOUT_S)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    result = json.loads((tmp_path / "work" / "resume.json").read_text())
    assert [a["killed"] for a in result["attempts"]] == [True, True, True, False]
    kills = [a["kill_at"] for a in result["attempts"][:3]]
    assert kills == sorted(kills) and kills[0] < result["artifacts_total"]
    assert result["markers_rewritten"] == [] and result["units_recomputed"] == []
    assert result["outputs_differ"] == [] and "reconstruction.ply" in result["outputs_compared"]
    assert 0 < result["final_units"]["reused"] and result["published_at_last_kill"] >= kills[-1]
