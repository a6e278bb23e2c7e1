import numpy as np
import pytest

from rigor.geometry.fisheye import FisheyeModel, project, unproject

EQUI = FisheyeModel("equidistant", (461.6, 459.7, 732.9, 720.5), (0.034, -0.0216, 0.0031, -0.00054), (1472, 1440))
EUCM = FisheyeModel("eucm", (0.69, 0.891, 465.3, 465.3, 730.0, 720.1), (), (1472, 1440))


@pytest.mark.parametrize("cam", [EQUI, EUCM], ids=["equidistant", "eucm"])
def test_unproject_inverts_project_up_to_97_deg(cam):
    rng = np.random.default_rng(0)
    theta = rng.uniform(0, np.radians(97.5), 500)
    phi = rng.uniform(-np.pi, np.pi, 500)
    rays = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], 1)
    u, v, th = project(cam, rays)
    np.testing.assert_allclose(th, theta, atol=1e-12)
    back, ok = unproject(cam, u, v)
    assert ok.all()
    np.testing.assert_allclose(back, rays, atol=1e-7)


def test_axis_lands_on_principal_point_and_scale_is_irrelevant():
    for cam in (EQUI, EUCM):
        u, v, _ = project(cam, np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 7.0]]))
        off = 0 if cam.model == "equidistant" else 2
        np.testing.assert_allclose(u, cam.intrinsics[off + 2])
        np.testing.assert_allclose(v, cam.intrinsics[off + 3])


def test_equidistant_without_distortion_is_f_theta():
    cam = FisheyeModel("equidistant", (100.0, 100.0, 50.0, 50.0), (0.0, 0.0, 0.0, 0.0), (101, 101))
    u, v, _ = project(cam, np.array([[1.0, 0.0, 0.0]]))  # 90° off axis, along +x
    np.testing.assert_allclose([u[0], v[0]], [50.0 + 100.0 * np.pi / 2, 50.0])


def test_scaled_lens_projects_to_scaled_pixels():
    half = EQUI.scaled(0.5)
    assert half.size == (736, 720)
    ray = np.array([[0.3, -0.2, 0.5]])
    u, v, _ = project(EQUI, ray)
    u2, v2, _ = project(half, ray)
    np.testing.assert_allclose([u2[0], v2[0]], [(u[0] + 0.5) * 0.5 - 0.5, (v[0] + 0.5) * 0.5 - 0.5], atol=1e-9)
