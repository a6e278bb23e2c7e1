"""--camera-height-m: a non-metric predictor's walk gets its metric scale from the floor: every prediction is
scaled by its own floor first (normalise units), then each repaired block's floor gives its log-scale a prior
in the pose graph (default); or, the first cut, one factor after the graph (``scale.block_sigma_log=0``,
``scale.normalise_predictions=false``); unset, none of these units runs."""
import json

import numpy as np
import pytest
from pipeline_fixtures import TINY

from rigor.cli import main
from rigor.io.store import ArtifactStore


def _run(capture, out, *extra):
    assert main(["run", str(capture), "--out", str(out), "--no-flow", *TINY, *extra]) == 0
    metrics = json.loads((out / "eval" / "metrics.json").read_text())
    units = {u["name"]: u for u in json.loads((out / "run.json").read_text())["units"]}
    return metrics, units


@pytest.fixture(scope="module")
def metric_run(small_capture, tmp_path_factory):
    return _run(small_capture, tmp_path_factory.mktemp("metric") / "run")


NONMETRIC = ("--set", "predictor.simulated.metric=false", "--camera-height-m", "1.6")  # the loop world's height


def test_floor_priors_scale_a_nonmetric_walk_like_a_metric_one(small_capture, tmp_path, metric_run):
    metric, units = metric_run
    assert "floors" not in units and "scale" not in units
    scaled, units_h = _run(small_capture, tmp_path / "height", *NONMETRIC)
    assert units_h["floors"]["status"] == "executed" and "scale" not in units_h
    assert units_h["graph"]["key"] != units["graph"]["key"]             # the floors are graph inputs
    assert not any(n.startswith("normalise") for n in units)
    store = ArtifactStore(str(tmp_path / "height" / "artifacts"))
    norm = [store.get("prediction", u["key"]).summary for n, u in units_h.items() if n.startswith("normalise/")]
    assert len(norm) == sum(n.startswith("predict/") or n.startswith("joint/") for n in units_h)
    assert max(abs(np.log(s["factor"])) for s in norm) > 0.2            # the predictions' own scale was arbitrary
    floors = store.get("floors", units_h["floors"]["key"]).summary
    assert floors["blocks_with_floor"] >= 2
    assert abs(np.log(1.6 / floors["median_height"])) < 0.05            # normalised: about metric already
    assert abs(scaled["scale"] - 1.0) < 0.05                             # GT = scale x estimate (Sim(3) fit)
    assert scaled["ate_rmse_m"] <= 1.05 * metric["ate_rmse_m"]


def test_one_factor_after_the_graph_with_block_sigma_zero(small_capture, tmp_path, metric_run):
    metric, _ = metric_run
    scaled, units_h = _run(small_capture, tmp_path / "height0", *NONMETRIC, "--set", "scale.block_sigma_log=0",
                           "--set", "scale.normalise_predictions=false")
    assert not any(n.startswith("normalise") for n in units_h)
    assert units_h["floors"]["status"] == "executed" and units_h["scale"]["status"] == "executed"
    store = ArtifactStore(str(tmp_path / "height0" / "artifacts"))
    factor = store.get("graph", units_h["scale"]["key"]).summary["scale"]
    assert abs(np.log(factor)) > 0.2                                     # block 0's scale was arbitrary
    assert abs(scaled["scale"] - 1.0) < 0.05
    assert scaled["ate_rmse_m"] <= 1.05 * metric["ate_rmse_m"]
