import numpy as np
import pytest

from rigor.config.capture_in import StitchConfig
from rigor.core.rig import RigCalibration
from rigor.method.stitch import R_S_CAM0, build_maps, equirect_size, stitch
from tests.bag_helpers import toy_rig


def test_size_rule():
    rig = toy_rig()
    assert equirect_size(rig, StitchConfig()) == (1024, 512)  # small cameras: the 1024 floor
    assert equirect_size(rig.scaled(20.0), StitchConfig()) == (2960, 1480)  # 2 x the narrower width
    assert equirect_size(rig, StitchConfig(width_px=201)) == (202, 101)


def test_maps_cover_the_sphere_and_weights_sum_to_one():
    maps = build_maps(toy_rig(), StitchConfig(width_px=128))
    assert maps.coverage.mean() > 0.99
    both = (maps.w0 > 0) & (maps.w1 > 0)
    np.testing.assert_allclose((maps.w0 + maps.w1)[maps.coverage], 1.0, atol=1e-6)
    assert 0.02 < both.mean() < 0.3  # the overlap band of two 195° lenses
    mask = np.zeros((72, 74), np.uint8)
    mask[:, :37] = 255  # half of cam0 is device
    masked = build_maps(toy_rig(), StitchConfig(width_px=128), (mask, None))
    assert (masked.w0 > 0).mean() < 0.7 * (maps.w0 > 0).mean()


@pytest.fixture(scope="module")
def world():
    from rigor.synthetic.loopworld import loop_world_params
    from rigor.synthetic.raycast import Renderer
    from rigor.synthetic.worlds import world_from_params

    return Renderer(world_from_params(loop_world_params(40, 3.0, 0, 0)))


def _stitched_vs_direct(renderer, rig_images: RigCalibration, rig_stitch: RigCalibration) -> float:
    from rigor.synthetic.bag_writer import fisheye_rays, render_fisheye

    T_world_S = np.eye(4)
    T_world_S[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # S: y down, z = +x
    T_world_S[:3, 3] = renderer.world.vertices.mean(axis=0) * [1, 1, 0] + [0, 0, 1.6]
    T_world_cam0 = T_world_S.copy()
    T_world_cam0[:3, :3] = T_world_S[:3, :3] @ R_S_CAM0
    T_world_cam1 = T_world_cam0 @ np.linalg.inv(rig_images.T_cam1_cam0)
    imgs = [render_fisheye(renderer, T, *fisheye_rays(rig_images, c), getattr(rig_images, c).lens.size, None, 0.0)
            for c, T in (("cam0", T_world_cam0), ("cam1", T_world_cam1))]
    maps = build_maps(rig_stitch, StitchConfig(width_px=128))
    eq = stitch(maps, *imgs).astype(np.float32)
    direct, _, _ = renderer.render_equirect(T_world_S, 128, 64, 0.0)
    return float(np.abs(eq - direct)[maps.coverage].mean())


def test_stitch_agrees_with_the_direct_equirect(world):
    rig = toy_rig(148, 144)
    good = _stitched_vs_direct(world, rig, rig)
    assert good < 12.0
    # stitching with cam1 where cam0 is (no back-to-back extrinsics) must be much worse
    wrong = RigCalibration(rig.cam0, type(rig.cam1)(rig.cam1.lens, rig.cam0.T_cam_imu_flat), rig.imu)
    assert _stitched_vs_direct(world, rig, wrong) > 2 * good
