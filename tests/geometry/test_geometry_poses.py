"""Rigid poses: inverse, world-to-camera conversion."""
import numpy as np

from rigor.geometry.poses import invert_pose, pose_from_rt, w2c_to_c2w
from rigor.geometry.so3 import so3_exp


def _poses(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.stack([pose_from_rt(so3_exp(rng.normal(size=3)), rng.normal(size=3)) for _ in range(n)])


def test_pose_from_rt_layout():
    T = pose_from_rt(np.eye(3), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(T[:3, 3], [1, 2, 3])


def test_invert_pose_single_and_batch():
    T = _poses(6)
    Ti = invert_pose(T)
    assert Ti.shape == (6, 4, 4)
    np.testing.assert_allclose(Ti @ T, np.broadcast_to(np.eye(4), (6, 4, 4)), atol=1e-12)
    np.testing.assert_allclose(invert_pose(T[0]), np.linalg.inv(T[0]), atol=1e-12)


def test_camera_centre_is_translation_of_c2w():
    T = _poses(1, seed=2)[0]
    # the camera centre (origin of the camera frame) maps to T[:3, 3]; invert_pose maps it back to 0
    np.testing.assert_allclose(invert_pose(T) @ np.r_[T[:3, 3], 1.0], [0, 0, 0, 1], atol=1e-12)


def test_w2c_to_c2w_from_3x4_and_4x4():
    T_world_cam = _poses(4, seed=3)
    w2c = invert_pose(T_world_cam)
    np.testing.assert_allclose(w2c_to_c2w(w2c[:, :3, :]), T_world_cam, atol=1e-12)
    np.testing.assert_allclose(w2c_to_c2w(w2c), T_world_cam, atol=1e-12)
