import json

import numpy as np
import pytest

from rigor.eval.cloud_metrics import cloud_metrics, fscore
from rigor.eval.config import EvalError


def test_identical_clouds(room):
    m = cloud_metrics(room, room)
    assert m.cd_m == 0.0 and m.fscore[0.25] == 1.0 and m.precision[0.05] == 1.0
    j = m.to_json()
    assert j["fscore_25"] == 1.0 and j["precision_05"] == 1.0 and j["recall_50"] == 1.0
    json.dumps(j)


def test_known_distances_and_strict_threshold():
    pred = np.array([[0.0, 0, 0], [0.25, 0, 0]])
    gt = np.array([[0.0, 0, 0], [0.0, 0, 2.0]])
    m = cloud_metrics(pred, gt)
    # d(pred->gt) = [0, 0.25]; d(gt->pred) = [0, 2]
    assert m.accuracy_m == pytest.approx(0.125) and m.completeness_m == pytest.approx(1.0)
    assert m.cd_m == pytest.approx(0.5625) and m.hausdorff_m == pytest.approx(2.0)
    assert m.precision[0.25] == 0.5          # 0.25 is not < 0.25
    assert m.precision[0.5] == 1.0 and m.recall[0.5] == 0.5
    assert m.fscore[0.5] == pytest.approx(2 * 1.0 * 0.5 / 1.5)


def test_fscore_zero_and_empty():
    assert fscore(0.0, 0.0) == 0.0
    with pytest.raises(EvalError):
        cloud_metrics(np.zeros((0, 3)), np.zeros((3, 3)))


def test_offset_cloud(room):
    m = cloud_metrics(room + np.array([0.0, 0.0, 0.3]), room)
    assert 0 < m.fscore[0.25] < 1 and m.cd_m > 0
