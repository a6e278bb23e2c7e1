"""Sim(3): composition, inverse, apply, matrix round trips, and Umeyama against a known transform."""
import numpy as np
import pytest

from rigor.geometry.poses import pose_from_rt
from rigor.geometry.sim3 import Sim3, sim3_exp_approx, sim3_from_matrix, sim3_log, umeyama
from rigor.geometry.so3 import so3_exp


def _sim3(seed, s=None):
    rng = np.random.default_rng(seed)
    return Sim3(float(s if s is not None else np.exp(rng.normal(0, 0.5))), so3_exp(rng.normal(size=3)),
                rng.normal(size=3) * 3)


def _assert_sim3_close(a, b, tol=1e-10):
    assert a.s == pytest.approx(b.s, abs=tol)
    np.testing.assert_allclose(a.R, b.R, atol=tol)
    np.testing.assert_allclose(a.t, b.t, atol=tol)


def test_compose_matches_applying_in_turn_and_matrix_product():
    a, b = _sim3(1), _sim3(2)
    x = np.random.default_rng(3).normal(size=(10, 3))
    np.testing.assert_allclose((a @ b).apply(x), a.apply(b.apply(x)), atol=1e-12)
    np.testing.assert_allclose((a @ b).matrix(), a.matrix() @ b.matrix(), atol=1e-12)


def test_compose_is_associative_and_identity_neutral():
    a, b, c = _sim3(1), _sim3(2), _sim3(4)
    _assert_sim3_close((a @ b) @ c, a @ (b @ c))
    _assert_sim3_close(Sim3.identity() @ a, a)


def test_inverse():
    a = _sim3(7)
    _assert_sim3_close(a @ a.inverse(), Sim3.identity())
    _assert_sim3_close(a.inverse() @ a, Sim3.identity())
    np.testing.assert_allclose(a.inverse().matrix(), np.linalg.inv(a.matrix()), atol=1e-12)


def test_apply_matches_homogeneous_matrix():
    a = _sim3(8)
    x = np.random.default_rng(9).normal(size=(5, 3))
    xh = np.c_[x, np.ones(5)] @ a.matrix().T
    np.testing.assert_allclose(a.apply(x), xh[:, :3], atol=1e-12)


def test_matrix_round_trip_and_json():
    a = _sim3(10)
    _assert_sim3_close(sim3_from_matrix(a.matrix()), a, 1e-12)
    _assert_sim3_close(Sim3.from_json(a.to_json()), a, 0.0)


def test_log_exp_round_trip():
    a = _sim3(11)
    _assert_sim3_close(sim3_exp_approx(sim3_log(a)), a, 1e-12)


def test_apply_pose_keeps_rigid_and_moves_centre():
    a = _sim3(12, s=2.5)
    T = pose_from_rt(so3_exp([0.1, 0.2, 0.3]), [1.0, -2.0, 0.5])
    T2 = a.apply_pose(T)
    np.testing.assert_allclose(T2[:3, :3], a.R @ T[:3, :3], atol=1e-12)
    np.testing.assert_allclose(T2[:3, 3], a.apply(T[:3, 3]), atol=1e-12)
    np.testing.assert_allclose(T2[:3, :3].T @ T2[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [1.0, -2.0, 0.5])  # input untouched


def test_umeyama_recovers_known_sim3():
    truth = _sim3(13, s=1.7)
    src = np.random.default_rng(14).normal(size=(50, 3)) * 4
    _assert_sim3_close(umeyama(src, truth.apply(src)), truth, 1e-10)


def test_umeyama_rigid_mode():
    truth = _sim3(15, s=1.0)
    src = np.random.default_rng(16).normal(size=(30, 3))
    fit = umeyama(src, truth.apply(src), with_scale=False)
    _assert_sim3_close(fit, truth, 1e-10)
    scaled = Sim3(3.0, truth.R, truth.t)
    fit = umeyama(src, scaled.apply(src), with_scale=False)
    assert fit.s == 1.0
    np.testing.assert_allclose(fit.R, truth.R, atol=1e-10)  # rotation unaffected by the scale


def test_umeyama_weights_ignore_zero_weight_outliers():
    truth = _sim3(17)
    rng = np.random.default_rng(18)
    src = rng.normal(size=(40, 3))
    dst = truth.apply(src)
    dst[:5] += rng.normal(size=(5, 3)) * 10
    w = np.ones(40)
    w[:5] = 0.0
    _assert_sim3_close(umeyama(src, dst, weights=w), truth, 1e-10)
    assert abs(umeyama(src, dst).s - truth.s) > 1e-3  # the outliers do matter without weights


def test_umeyama_reflection_guard_on_planar_points():
    truth = _sim3(19)
    src = np.random.default_rng(20).normal(size=(20, 3))
    src[:, 2] = 0.0
    fit = umeyama(src, truth.apply(src))
    assert np.linalg.det(fit.R) > 0
    _assert_sim3_close(fit, truth, 1e-9)


def test_umeyama_rejects_bad_input():
    x = np.zeros((2, 3))
    with pytest.raises(ValueError):
        umeyama(x, x)
    with pytest.raises(ValueError):
        umeyama(np.ones((5, 3)), np.ones((5, 3)), weights=np.zeros(5))
    with pytest.raises(ValueError):
        umeyama(np.ones((5, 3)), np.ones((4, 3)))
