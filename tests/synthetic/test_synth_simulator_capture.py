"""The simulated predictor on a real (tiny) synthetic capture: ray-cast GT, joint true and false loops."""
from __future__ import annotations

import numpy as np
import pytest

from rigor.config.simulator import SimulatorConfig
from rigor.config.stages import RenderConfig
from rigor.core.prediction import ViewInput
from rigor.geometry.poses import invert_pose
from rigor.geometry.views import view_poses_from_pano
from rigor.io.tum import read_tum
from rigor.synthetic.sim_gt import CaptureGroundTruth, depth_from_range
from rigor.synthetic.simulator import SimulatedPredictor

pytestmark = pytest.mark.slow  # synthesising the capture takes ~10 s on 2 shared cores

RENDER = RenderConfig(width_px=48, height_px=32)
SIM = {"process_width_px": 24, "process_height_px": 16}


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    from rigor.synthetic.capture_writer import synthesize_capture

    return synthesize_capture(tmp_path_factory.mktemp("cap") / "c", world="loop", n_panoramas=120,
                              size=(128, 64), seed=0, gt_vis_width=64)


def _views(panos):
    img = np.zeros((32, 48, 3), np.uint8)
    return [ViewInput(img, p, v, 0.0) for p in panos for v in range(4)]


def test_perfect_on_capture_matches_trajectory_and_range_images(capture):
    pred = SimulatedPredictor(SimulatorConfig(noise="perfect", **SIM), capture, RENDER)
    out = pred.predict(_views(range(3, 11)))
    Tw = view_poses_from_pano(read_tum(capture.gt_path(capture.ground_truth.trajectory)).poses[3:11]).reshape(-1, 4, 4)
    np.testing.assert_allclose(out.T_block_cam, invert_pose(Tw[0]) @ Tw, atol=1e-9)
    # ray-cast z-depth agrees with the stored (mm, equirect, nearest) range images away from edges
    from rigor.io.capture import load_gt_range
    ref = depth_from_range(load_gt_range(capture, 3), 0, pred.K, 24, 16)
    rel = np.abs(out.depth[0] / ref - 1)
    assert np.nanmedian(rel) < 0.02
    assert CaptureGroundTruth(capture).source == "raycast"


def test_joint_prediction_true_and_false_loops_on_capture(capture):
    pred = SimulatedPredictor(SimulatorConfig(**SIM), capture, RENDER)
    pos = read_tum(capture.gt_path(capture.ground_truth.trajectory)).poses[:, :3, 3]
    # the walk closes its ring after 0.75 N = 90 panoramas: 92.. revisits the start in the same heading
    j = int(np.argmin(np.linalg.norm(pos[:20] - pos[94], axis=1)))
    true_loop = pred.predict(_views(range(j, j + 5))[:20] + _views(range(92, 97))[:20])
    assert true_loop.info["joint"][0]["shares_surfaces"], true_loop.info
    far = pred.predict(_views(range(0, 5))[:20] + _views(range(45, 50))[:20])  # the ring's far side
    assert not far.info["joint"][0]["shares_surfaces"], far.info
    true_d = np.linalg.norm(pos[45] - pos[0])
    pred_d = np.linalg.norm(far.T_block_cam[20, :3, 3] - far.T_block_cam[0, :3, 3])
    assert abs(pred_d - true_d) > 2.0  # the true relative pose is not revealed
