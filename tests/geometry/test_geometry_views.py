"""The virtual rig: Q_v, the reference invariant, and gravity-aligned panorama poses in a z-up world."""
import numpy as np
import pytest

from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import rot_y, rotation_angle_deg
from rigor.geometry.views import (N_VIEWS, VIEW_YAWS_DEG, pano_rotation_from_heading, view_poses_from_pano,
                                  view_rotation, view_rotations)

EX, EY, EZ = np.eye(3)


def test_view_rotations_are_rotations_sharing_down():
    Q = view_rotations()
    assert Q.shape == (4, 3, 3)
    for q in Q:
        np.testing.assert_allclose(q.T @ q, np.eye(3), atol=1e-15)
        assert np.linalg.det(q) == pytest.approx(1.0)
        np.testing.assert_allclose(q @ EY, EY, atol=1e-15)  # every view is upright (gravity = +y)


def test_reference_invariant():
    Q0 = view_rotation(0)
    np.testing.assert_allclose(Q0, np.eye(3), atol=1e-15)
    for v in range(N_VIEWS):
        np.testing.assert_allclose(Q0.T @ view_rotation(v), rot_y(np.radians(-90.0 * v)), atol=1e-15)


def test_view_order_front_left_back_right():
    axes = [view_rotation(v) @ EZ for v in range(4)]
    for got, want in zip(axes, (EZ, -EX, -EZ, EX)):
        np.testing.assert_allclose(got, want, atol=1e-15)
    assert VIEW_YAWS_DEG == (0.0, 90.0, 180.0, 270.0)
    for v in range(4):
        assert rotation_angle_deg(view_rotation(v), view_rotation((v + 1) % 4)) == pytest.approx(90.0)


def test_view_index_out_of_range():
    with pytest.raises(ValueError):
        view_rotation(4)
    with pytest.raises(ValueError):
        view_rotation(-1)


@pytest.mark.parametrize("heading_deg", [0.0, 30.0, 90.0, 200.0])
def test_pano_rotation_from_heading(heading_deg):
    psi = np.radians(heading_deg)
    R = pano_rotation_from_heading(psi)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0)  # right-handed
    np.testing.assert_allclose(R @ EZ, [np.cos(psi), np.sin(psi), 0], atol=1e-15)  # forward along heading
    np.testing.assert_allclose(R @ EY, [0, 0, -1], atol=1e-15)  # pano down = world -z
    np.testing.assert_allclose(R @ EX, np.cross(R @ EZ, [0, 0, 1]), atol=1e-15)  # right = forward x up


def test_view_poses_turn_counter_clockwise():
    psi = np.radians(20.0)
    T = pose_from_rt(pano_rotation_from_heading(psi), [1.0, 2.0, 1.5])
    V = view_poses_from_pano(T)
    assert V.shape == (4, 4, 4)
    for v in range(4):
        h = psi + np.radians(90.0 * v)  # view v looks 90°·v to the left (counter-clockwise from above)
        np.testing.assert_allclose(V[v, :3, :3] @ EZ, [np.cos(h), np.sin(h), 0], atol=1e-12)
        np.testing.assert_allclose(V[v, :3, 3], [1.0, 2.0, 1.5])
    assert view_poses_from_pano(np.stack([T, T])).shape == (2, 4, 4, 4)
