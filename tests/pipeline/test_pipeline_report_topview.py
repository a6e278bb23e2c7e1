"""The report's trajectory top view plots the ground plane (x, z of the world = block 0's camera frame, y down)."""
import re

import numpy as np

from rigor.pipeline.export.report import trajectory_svg


def _polyline_extent(svg: str) -> np.ndarray:
    pts = re.search(r'<polyline points="([^"]+)"', svg).group(1)
    xy = np.array([[float(v) for v in p.split(",")] for p in pts.split()])
    return xy.max(0) - xy.min(0)


def test_a_loop_on_the_ground_plane_fills_both_axes_and_height_does_not_show():
    t = np.linspace(0, 2 * np.pi, 60)
    walk = np.stack([10 * np.cos(t), 0.05 * np.sin(7 * t), 7 * np.sin(t)], axis=1)  # x, y (height sway), z
    w, h = _polyline_extent(trajectory_svg(walk, [(0, 30, True)]))
    assert w > 500 and 0.6 * w < h < 0.8 * w  # the 20 m x 14 m ring, not its 0.1 m height sway
    assert "ground truth" not in trajectory_svg(walk, [])
    assert "ground truth" in trajectory_svg(walk, [], gt=walk)
