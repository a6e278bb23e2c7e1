"""Pinhole cameras: hfov closed form, pixel-centre convention, back-projection vs projection."""
import numpy as np
import pytest

from rigor.geometry.camera import backproject_depth, intrinsics_from_hfov, pixel_rays, project_points, scale_intrinsics
from rigor.geometry.poses import invert_pose, pose_from_rt
from rigor.geometry.so3 import so3_exp


def test_hfov_closed_form_edges():
    W, H, fov = 768, 512, 95.0
    K = intrinsics_from_hfov(W, H, fov)
    assert K[0, 0] == pytest.approx(351.9, abs=0.05) and K[0, 0] == K[1, 1]
    assert (K[0, 2], K[1, 2]) == (383.5, 255.5)
    # the outer edges of the outer pixels (u = -0.5, W - 0.5) are at ±hfov/2
    for u, sign in ((-0.5, -1), (W - 0.5, 1)):
        assert np.degrees(np.arctan((u - K[0, 2]) / K[0, 0])) == pytest.approx(sign * fov / 2, abs=1e-12)


def test_pixel_rays_invert_k():
    K = intrinsics_from_hfov(20, 10, 80.0)
    rays = pixel_rays(K, 10, 20)
    assert rays.shape == (10, 20, 3)
    np.testing.assert_allclose(rays[..., 2], 1.0)
    pix = rays @ K.T
    np.testing.assert_allclose(pix[3, 7], [7, 3, 1], atol=1e-12)


def test_scale_intrinsics_matches_hfov_and_pixel_centres():
    K = intrinsics_from_hfov(64, 48, 90.0)
    np.testing.assert_allclose(scale_intrinsics(K, 2.0, 2.0), intrinsics_from_hfov(128, 96, 90.0), atol=1e-12)
    # a point seen at continuous pixel p lands at (p + 0.5) s - 0.5 after resizing by s
    X = np.array([[0.3, -0.2, 2.0], [-1.0, 0.5, 3.0]])
    s = (0.5, 0.25)
    p = project_points(X, K)
    p2 = project_points(X, scale_intrinsics(K, *s))
    np.testing.assert_allclose(p2, (p + 0.5) * np.array(s) - 0.5, atol=1e-12)


def test_backproject_then_project_round_trip():
    H, W = 12, 16
    K = intrinsics_from_hfov(W, H, 70.0)
    T = pose_from_rt(so3_exp([0.2, -0.4, 0.1]), [1.0, 2.0, -0.5])
    depth = np.random.default_rng(0).uniform(0.5, 5.0, size=(H, W))
    X_world = backproject_depth(depth, K, T)
    assert X_world.shape == (H, W, 3)
    Tinv = invert_pose(T)
    X_cam = X_world @ Tinv[:3, :3].T + Tinv[:3, 3]
    np.testing.assert_allclose(X_cam[..., 2], depth, atol=1e-12)  # z-depth, not range
    uv = project_points(X_cam, K)
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    np.testing.assert_allclose(uv, np.stack([u, v], -1), atol=1e-9)
