"""Predictor failures give a clear error or a logged, reported skip, never a silent wrong result
(docs/architecture.md §9); earlier results are never overwritten by a failed run."""
import json

import numpy as np
import pytest
from pipeline_fixtures import TINY

import rigor.backends.registry as registry
from rigor.cli import main
from rigor.core.prediction import BlockPrediction


class Faulty:
    """Wraps the real (simulated) predictor and damages the prediction of the block starting at ``start``."""

    def __init__(self, inner, mode: str, start: int):
        self.inner, self.mode, self.start = inner, mode, start

    @property
    def identity(self):
        return {**self.inner.identity, "faulty": self.mode}

    def predict(self, views, masks=None):
        p = self.inner.predict(views)
        first = 4 * views[0].pano_index + views[0].view_index
        if first != self.start:
            return p
        depth, conf = p.depth.copy(), p.conf.copy()
        if self.mode == "nan":
            depth[:] = np.nan
        elif self.mode == "empty":
            conf[:] = 0
        elif self.mode == "no_overlap":
            conf[:16] = 0  # the views shared with the previous block carry no usable pixel
        return BlockPrediction(depth, conf, p.K, p.T_block_cam, p.images, p.info)


@pytest.fixture
def faulty(monkeypatch):
    def install(mode: str, start: int = 32):
        real = registry.make_predictor
        monkeypatch.setattr(registry, "make_predictor", lambda cfg, cap: Faulty(real(cfg, cap), mode, start))
    return install


@pytest.mark.parametrize("mode,words", [("nan", "NaN"), ("empty", "confidence")])
def test_unusable_prediction_is_a_clear_error_and_keeps_earlier_results(small_capture, tmp_path, capsys,
                                                                        faulty, mode, words):
    out = tmp_path / "run"
    assert main(["run", str(small_capture), "--out", str(out), "--no-flow", *TINY]) == 0
    good = (out / "reconstruction" / "reconstruction.ply").read_bytes()
    faulty(mode)
    capsys.readouterr()
    assert main(["run", str(small_capture), "--out", str(out), "--no-flow", *TINY]) == 2
    err = capsys.readouterr().err
    assert words in err
    assert (out / "reconstruction" / "reconstruction.ply").read_bytes() == good
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "failed"
    assert any(u["status"] == "failed" and u["stage"] == "predict" for u in run["units"])


def test_block_without_valid_overlap_is_bridged_and_reported(small_capture, tmp_path, faulty, caplog):
    faulty("no_overlap")
    out = tmp_path / "run"
    assert main(["run", str(small_capture), "--out", str(out), "--no-flow", *TINY]) == 0
    summary = json.loads((out / "reconstruction" / "summary.json").read_text())
    assert summary["sequential_edges_bridged"] == 1
    assert "bridged" in caplog.text
    # the bridge uses the shared views' poses: the trajectory stays continuous and finite
    poses = np.loadtxt(out / "reconstruction" / "camera_poses.txt")
    assert np.all(np.isfinite(poses))
    metrics = json.loads((out / "eval" / "metrics.json").read_text())
    assert metrics["ate_rmse_m"] < 1.0
