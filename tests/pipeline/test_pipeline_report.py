"""report.html is a pure function of its inputs, every picture in it is a PNG, and it is fast to write."""
import base64
import re

import cv2
import numpy as np

from rigor.eval.trajectory import PoseErrors
from rigor.pipeline.export.report import EvalOverlay, LoopCard, ReportInputs, write_report

SUMMARY = {"panoramas": 40, "views": 160, "blocks": 9, "points": 500, "loop_candidates": 2, "loops_verified": 2,
           "loops_accepted": 1, "loops_in_graph": 1, "repairs_applied": 3, "rig_eligible": 30, "rig_accepted": 25}


def _inputs():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 2 * np.pi, 40)
    centres = np.stack([5 * np.cos(t), np.zeros_like(t), 3 * np.sin(t)], 1)  # y-down world
    views = rng.integers(0, 255, (4, 24, 32, 3), dtype=np.uint8)
    rows = [{"pano_a": 1, "pano_b": 38, "shift": 0, "score": 0.9, "accepted": True, "reasons": ""},
            {"pano_a": 2, "pano_b": 20, "shift": 1, "score": 0.5, "accepted": False, "reasons": "scale_ratio;rig"}]
    cards = [LoopCard(1, 38, 0.9, 0, True, "kept", views, views), LoopCard(2, 20, 0.5, 1, False, "rig", views, views)]
    report = ReportInputs("run", ["SIMULATED"], SUMMARY, centres, [(1, 38, True), (2, 20, False)],
                          rng.normal(size=(500, 3)), [{"rig_eligible": 30}], rows, cards)
    gt = np.stack([5 * np.cos(t), 3 * np.sin(t), np.zeros_like(t)], 1)  # z-up
    errors = PoseErrors(np.arange(40.0), gt + 0.1, gt, np.full(40, 0.17), np.arange(30.0), np.full(30, 0.2))
    plan = np.full((120, 160), 255, np.uint8)
    plan[10, :] = 0
    overlay = EvalOverlay(errors, gt + 0.1, rng.normal(size=(500, 3)), (plan, 0.1))
    timings = [{"stage": "render", "executed": 10, "reused": 0, "seconds": 1.5}]
    return report, overlay, timings


def test_same_inputs_same_page_and_every_image_is_a_png(tmp_path):
    report, overlay, timings = _inputs()
    write_report(tmp_path / "a.html", report, timings=timings, metrics={"ate_rmse_m": 0.17}, overlay=overlay)
    write_report(tmp_path / "b.html", report, timings=timings, metrics={"ate_rmse_m": 0.17}, overlay=overlay)
    page = (tmp_path / "a.html").read_text()
    assert page == (tmp_path / "b.html").read_text()
    srcs = re.findall(r"src='data:image/png;base64,([^']+)'", page)
    # top view, cloud, errors, statistics, timings + 2 cards x 2 strips
    assert len(srcs) == 9 and page.count("<img") == 9
    for s in srcs:
        assert cv2.imdecode(np.frombuffer(base64.b64decode(s), np.uint8), cv2.IMREAD_COLOR) is not None
    assert page.index("SIMULATED") < page.index("<h1>")
    assert "panorama 1 ↔ 38: accepted" in page and "panorama 2 ↔ 20: rejected" in page


def test_without_evaluation_there_is_no_error_plot(tmp_path):
    report, _, timings = _inputs()
    write_report(tmp_path / "r.html", report, timings=timings, metrics=None)
    page = (tmp_path / "r.html").read_text()
    assert "Error along the walk" not in page and "Trajectory (top view)" in page and "Point cloud" in page
