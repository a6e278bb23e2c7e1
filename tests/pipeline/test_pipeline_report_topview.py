"""The report's top view plots the plane orthogonal to gravity (rigor.geometry.gravity): a square walk in the
x-z plane of the run's y-down world, or in the x-y plane of the z-up ground truth, comes out as a square."""
import cv2
import numpy as np
import pytest

from rigor.pipeline.export.report_figures import ESTIMATE, nice_length, top_view


def _square(n=80, side=10.0):
    s = np.linspace(0, 4, n, endpoint=False)
    a = np.interp(s % 4, [0, 1, 2, 3, 4], [0, side, side, 0, 0])
    b = np.interp(s % 4, [0, 1, 2, 3, 4], [0, 0, side, side, 0])
    return a, b


def _trace_box(png: bytes, rgb_hex: str, tol: int = 40) -> tuple[int, int]:
    """Width and height (px) of the pixels of one colour in a PNG."""
    rgb = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[..., ::-1].astype(int)
    want = np.array([int(rgb_hex[i:i + 2], 16) for i in (1, 3, 5)])
    ys, xs = np.nonzero(np.abs(rgb - want).max(axis=2) < tol)
    return xs.max() - xs.min(), ys.max() - ys.min()


@pytest.mark.parametrize("frame", ["y-down", "z-up"])
def test_a_square_walk_on_the_ground_plane_is_a_square(frame):
    a, b = _square()
    sway = 0.05 * np.sin(np.arange(len(a)))  # height sway must not show
    walk = np.stack([a, sway, b] if frame == "y-down" else [a, b, sway], axis=1)
    w, h = _trace_box(top_view(walk, frame, []), ESTIMATE)
    assert w > 200 and abs(w / h - 1) < 0.08


def test_a_two_by_one_rectangle_keeps_its_aspect_and_height_does_not_show():
    a, b = _square()
    walk = np.stack([2 * a, 3.0 * np.sin(np.arange(len(a))), b], axis=1)  # 3 m height jitter, y-down
    w, h = _trace_box(top_view(walk, "y-down", []), ESTIMATE)
    assert abs(w / h - 2) < 0.15


def test_scale_bar_lengths_are_round_and_about_a_fifth():
    assert nice_length(12.0) == 2.0 and nice_length(0.4) == pytest.approx(0.05) and nice_length(100) == 20


def test_a_large_plan_is_drawn_min_pooled_with_its_walls_in_place():
    from rigor.pipeline.export.report_figures import plan_min_pooled

    plan = np.full((4206, 7351), 255, np.uint8)
    plan[1000, 3000:3500] = 0                      # a 1-pixel wall, 5 m long at 0.01 m/px
    plan[2000:2600, 7350] = 0                      # a wall on the last column (the padded edge block)
    small, k = plan_min_pooled(plan, max_px=2000)
    assert k == 4 and small.shape == (1052, 1838) and max(small.shape) <= 2000
    rows, cols = np.nonzero(small == 0)
    assert set(rows[cols < 1800]) == {1000 // k}                     # the thin wall survives, on its row
    assert cols[cols < 1800].min() == 3000 // k and cols[cols < 1800].max() == 3499 // k
    assert set(cols[cols >= 1800]) == {7350 // k} and small.min() == 0
    same, k1 = plan_min_pooled(plan[:500, :500], max_px=2000)
    assert k1 == 1 and same.shape == (500, 500)
