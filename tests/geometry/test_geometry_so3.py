"""SO(3) helpers: exp/log and quaternion round trips, projection, closed forms."""
import numpy as np
import pytest

from rigor.geometry.so3 import (matrix_from_quat_xyzw, proj_so3, quat_xyzw_from_matrix, rot_x, rot_y, rot_z,
                                rotation_angle_deg, so3_exp, so3_exp_batch, so3_log)


def _random_axes(n, seed=0):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _is_rotation(R, tol=1e-12):
    return np.allclose(R.T @ R, np.eye(3), atol=tol) and abs(np.linalg.det(R) - 1) < tol


def test_elementary_rotations_closed_form():
    e = np.eye(3)
    np.testing.assert_allclose(rot_y(np.pi / 2) @ e[2], e[0], atol=1e-15)  # +z -> +x
    np.testing.assert_allclose(rot_z(np.pi / 2) @ e[0], e[1], atol=1e-15)  # +x -> +y
    np.testing.assert_allclose(rot_x(np.pi / 2) @ e[1], e[2], atol=1e-15)  # +y -> +z
    for f in (rot_x, rot_y, rot_z):
        assert _is_rotation(f(0.7))


@pytest.mark.parametrize("theta", [0.0, 1e-12, 1e-7, 1e-3, 0.5, 2.0, 3.0, np.pi - 1e-4, np.pi - 2e-6,
                                   np.pi - 1e-7, np.pi - 1e-9])
def test_exp_log_round_trip(theta):
    for n in _random_axes(50, seed=int(theta * 1e3) % 97):
        omega = theta * n
        R = so3_exp(omega)
        assert _is_rotation(R, 1e-9)
        np.testing.assert_allclose(so3_log(R), omega, atol=1e-9)


def test_log_at_pi_gives_a_valid_axis():
    for n in _random_axes(20, seed=3):
        R = so3_exp(np.pi * n)
        w = so3_log(R)
        assert abs(np.linalg.norm(w) - np.pi) < 1e-9
        np.testing.assert_allclose(so3_exp(w), R, atol=1e-9)


def test_exp_closed_form_about_z():
    np.testing.assert_allclose(so3_exp([0, 0, 0.3]), rot_z(0.3), atol=1e-15)


def test_quaternion_round_trip_and_sign():
    Rs = np.stack([so3_exp(w) for w in _random_axes(100, 1) * np.linspace(0, np.pi, 100)[:, None]])
    q = quat_xyzw_from_matrix(Rs)
    assert q.shape == (100, 4)
    assert np.all(q[:, 3] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(matrix_from_quat_xyzw(q), Rs, atol=1e-12)


def test_quaternion_closed_form():
    # 90° about +z: q = (0, 0, sin 45°, cos 45°) in (x, y, z, w) order
    q = quat_xyzw_from_matrix(rot_z(np.pi / 2))
    np.testing.assert_allclose(q, [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-15)
    np.testing.assert_allclose(matrix_from_quat_xyzw([0, 0, 2.0, 2.0]), rot_z(np.pi / 2), atol=1e-15)


def test_proj_so3_is_nearest_and_fixes_reflection():
    rng = np.random.default_rng(5)
    R = so3_exp([0.3, -0.2, 0.9])
    noisy = R + 1e-3 * rng.normal(size=(3, 3))
    P = proj_so3(noisy)
    assert _is_rotation(P)
    assert np.linalg.norm(P - R) < 5e-3
    np.testing.assert_allclose(proj_so3(R), R, atol=1e-12)
    assert np.linalg.det(proj_so3(np.diag([1.0, 1.0, -1.0]))) > 0
    batch = proj_so3(np.stack([noisy, 2 * noisy]))
    assert batch.shape == (2, 3, 3)
    np.testing.assert_allclose(batch[0], batch[1], atol=1e-12)


def test_rotation_angle_deg():
    assert rotation_angle_deg(np.eye(3), rot_y(np.radians(30))) == pytest.approx(30.0)
    a = rotation_angle_deg(np.stack([np.eye(3)] * 2), np.stack([rot_x(0.1), rot_z(-0.2)]))
    np.testing.assert_allclose(a, np.degrees([0.1, 0.2]))


def test_exp_batch_matches_exp_including_tiny_angles():
    rng = np.random.default_rng(3)
    w = np.concatenate([rng.normal(size=(20, 3)), 1e-10 * rng.normal(size=(3, 3)), np.zeros((1, 3))])
    np.testing.assert_allclose(so3_exp_batch(w), np.stack([so3_exp(x) for x in w]), atol=1e-12)
