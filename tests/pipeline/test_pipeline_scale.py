"""--camera-height-m: a non-metric predictor's walk gets its metric scale from the floor before fusion (the
scale unit between graph and fuse); unset, no scale unit runs."""
import json

import numpy as np
from pipeline_fixtures import TINY

from rigor.cli import main
from rigor.io.store import ArtifactStore


def _run(capture, out, *extra):
    assert main(["run", str(capture), "--out", str(out), "--no-flow", *TINY, *extra]) == 0
    metrics = json.loads((out / "eval" / "metrics.json").read_text())
    units = {u["name"]: u for u in json.loads((out / "run.json").read_text())["units"]}
    return metrics, units


def test_camera_height_scales_a_nonmetric_walk_like_a_metric_one(small_capture, tmp_path):
    metric, units = _run(small_capture, tmp_path / "metric")
    assert "scale" not in units
    scaled, units_h = _run(small_capture, tmp_path / "height", "--set", "predictor.simulated.metric=false",
                           "--camera-height-m", "1.6")                    # the loop world's camera height
    assert units_h["scale"]["status"] == "executed" and units_h["fuse"]["key"] != units["fuse"]["key"]
    store = ArtifactStore(str(tmp_path / "height" / "artifacts"))
    factor = store.get("graph", units_h["scale"]["key"]).summary["scale"]
    assert abs(np.log(factor)) > 0.2                                     # block 0's scale was arbitrary
    assert abs(scaled["scale"] - 1.0) < 0.05                             # GT = scale x estimate (Sim(3) fit)
    assert scaled["ate_rmse_m"] <= 1.05 * metric["ate_rmse_m"]
