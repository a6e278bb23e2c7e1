import numpy as np
import pytest

from rigor.geometry.interpolate import interpolate_poses
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import rot_z, rotation_angle_deg


def _two_poses():
    T = pose_from_rt(np.stack([np.eye(3), rot_z(np.deg2rad(90.0))]), np.array([[0.0, 0, 0], [2.0, 0, 0]]))
    return np.array([10.0, 11.0]), T


def test_midpoint_is_half_the_rotation_and_half_the_way():
    t, T = _two_poses()
    out, valid = interpolate_poses(t, T, np.array([10.5]))
    assert valid.all()
    assert np.allclose(out[0, :3, 3], [1.0, 0, 0])
    assert rotation_angle_deg(out[0, :3, :3], rot_z(np.deg2rad(45.0))) < 1e-9


def test_samples_are_reproduced_and_ends_held_within_the_tolerance_only():
    t, T = _two_poses()
    out, valid = interpolate_poses(t, T, np.array([10.0, 11.0, 11.2, 11.4, 9.6]), max_extrapolation_s=0.3)
    assert valid.tolist() == [True, True, True, False, False]
    assert np.allclose(out[0], T[0]) and np.allclose(out[1], T[1]) and np.allclose(out[2], T[1])
    assert np.isnan(out[3]).all()


def test_unordered_samples_are_refused():
    t, T = _two_poses()
    with pytest.raises(ValueError):
        interpolate_poses(t[::-1], T, np.array([10.5]))
