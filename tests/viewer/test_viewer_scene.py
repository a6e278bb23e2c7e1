"""What `rigor view` shows of a run directory: the cloud within its budget, every camera, the verified loop
edges; the ground truth's frame after an evaluation, and a plan only where it can be placed."""
import numpy as np
import pytest
from viewer_fixtures import N_PANOS, N_POINTS, make_run

from rigor.viewer.scene import ViewerError, load_scene


def test_scene_of_a_run(tmp_path):
    s = load_scene(make_run(tmp_path / "run"), max_points=1000)
    assert s.points.shape == (1000, 3) and s.colors.shape == (1000, 3) and s.frame == "y-down"
    assert s.T_world_cam.shape == (N_PANOS, 4, 4)
    assert s.loops.shape == (2, 2, 3) and s.accepted.tolist() == [True, False]  # the unverified row is left out
    assert np.allclose(s.loops[0], s.T_world_cam[[0, 29], :3, 3])
    assert len(load_scene(tmp_path / "run", max_points=10 ** 6).points) == N_POINTS


def test_an_evaluated_run_is_shown_in_the_ground_truths_frame_and_takes_a_plan(tmp_path):
    plan = tmp_path / "plan.png"
    import cv2

    cv2.imwrite(str(plan), np.full((50, 80), 255, np.uint8))
    s = load_scene(make_run(tmp_path / "run", evaluated=True), plan=plan, plan_resolution_m=0.2)
    assert s.frame == "z-up" and s.plan.shape == (50, 80)
    assert np.allclose(s.T_world_cam[:, 2, 3], 0.0)  # the y-down ring lies flat in z-up
    with pytest.raises(ViewerError, match="rigor eval"):
        load_scene(make_run(tmp_path / "bare"), plan=plan)


def test_not_a_run_directory_says_so(tmp_path):
    with pytest.raises(ViewerError, match="finished run directory"):
        load_scene(tmp_path)
