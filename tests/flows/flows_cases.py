"""Shared, expensive inputs of the pipeline-level flow tests (test_flows_reconstruct.py, test_flows_resume.py).

The loop capture (120 panoramas, enough for loop candidates) and one uninterrupted direct run of it are made
once per pytest process (``functools.cache``) under a private temporary directory, whichever test module asks
first; test modules copy the reference run before changing anything. Sizes are the smallest that still give
loop candidates: 256x128 panoramas, 128x96 views, 84x56 predictions, a coarse GT cloud (gt_vis_width=64).
"""
from __future__ import annotations

import atexit
import collections
import contextlib
import functools
import shutil
import tempfile
from pathlib import Path

from rigor.config import RigorConfig, load_config
from rigor.io import runlog

SMALL = {"render.width_px": 128, "render.height_px": 96, "predictor.simulated.process_width_px": 84,
         "predictor.simulated.process_height_px": 56}
# What `rigor run` adds on a synthetic capture (rigor/cli/options.py), so CLI runs match in-process runs.
SYNTHETIC = {"predictor.kind": "simulated", "masker.kind": "oracle"}
CLI_SMALL = ["--preset", "fast", *[a for k, v in SMALL.items() for a in ("--set", f"{k}={v}")]]
OUTPUTS = ("reconstruction.ply", "trajectory.tum", "views.tum", "camera_poses.txt")
LOOP_PANORAMAS = 120

_ROOT = Path(tempfile.mkdtemp(prefix="rigor-flows-cases-"))
atexit.register(shutil.rmtree, _ROOT, ignore_errors=True)


def small_config(**overrides) -> RigorConfig:
    """The fast preset at test sizes; ``overrides`` are dotted keys (``verify.max_alignment_error_m``)."""
    return load_config("fast", None, {**SMALL, **SYNTHETIC, **overrides})


def synthesize(name: str, n_panoramas: int, seed: int = 0) -> Path:
    """A small loop-world capture under the private root (callers cache it)."""
    from rigor.synthetic.capture_writer import synthesize_capture

    out = _ROOT / name
    synthesize_capture(out, world="loop", n_panoramas=n_panoramas, size=(256, 128), seed=seed, gt_vis_width=64)
    return out


@functools.cache
def loop_capture() -> Path:
    """120 panoramas of the loop world (seed 0): two loop candidates, one accepted at the test sizes."""
    return synthesize("loop120", LOOP_PANORAMAS)


def run_direct(capture: Path, out: Path, cfg: RigorConfig | None = None) -> dict:
    """One run without Prefect (serial mapper), store under ``out/artifacts``."""
    from rigor.pipeline.prepare import prepare_run
    from rigor.pipeline.run import run_recipe

    return run_recipe(prepare_run(capture, out, cfg or small_config()))


@functools.cache
def reference_run() -> Path:
    """The uninterrupted direct run of :func:`loop_capture` (do not modify: copy it)."""
    out = _ROOT / "reference"
    run_direct(loop_capture(), out)
    return out


def copy_run(src: Path, dst: Path) -> Path:
    """A private copy of a run directory, its artifact store included."""
    shutil.copytree(src, dst)
    return dst


def statuses(out: Path) -> dict[str, collections.Counter]:
    """Per stage: Counter of unit statuses in ``out/run.json``."""
    by_stage: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for unit in runlog.load(out).units:
        by_stage[unit.stage][unit.status] += 1
    return dict(by_stage)


def units(out: Path) -> dict[str, runlog.UnitRecord]:
    return {u.name: u for u in runlog.load(out).units}


def only(out: Path, status: str, stages) -> None:
    """Assert that every unit of ``stages`` has ``status`` (and that each stage has units)."""
    by_stage = statuses(out)
    for stage in stages:
        assert by_stage.get(stage), f"no {stage} units in {out}/run.json"
        assert set(by_stage[stage]) == {status}, f"{stage}: {dict(by_stage[stage])}, expected all {status}"


def output_bytes(out: Path) -> dict[str, bytes]:
    return {name: (out / "reconstruction" / name).read_bytes() for name in OUTPUTS}


def assert_same_outputs(a: Path, b: Path) -> None:
    """reconstruction.ply and the trajectories of two runs are byte-identical."""
    ba, bb = output_bytes(a), output_bytes(b)
    for name in OUTPUTS:
        assert ba[name] == bb[name], f"{name} differs between {a} and {b}"


@contextlib.contextmanager
def counting_predictions():
    """Count SimulatedPredictor.predict calls in this process (every thread): yields a one-item list."""
    import pytest

    from rigor.synthetic.simulator import SimulatedPredictor

    calls = [0]
    original = SimulatedPredictor.predict

    def counted(self, views):
        calls[0] += 1
        return original(self, views)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(SimulatedPredictor, "predict", counted)
        yield calls
