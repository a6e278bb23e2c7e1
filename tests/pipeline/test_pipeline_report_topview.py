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
