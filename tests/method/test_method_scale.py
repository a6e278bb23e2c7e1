"""The floor-height scale (rigor.method.scale): a level floor under the cameras gives their height in world
units despite walls and noise; no floor is a clear error; the scale moves every block about the origin."""
import numpy as np
import pytest

from rigor.config.stages import ScaleConfig
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import rot_x, so3_exp
from rigor.method.scale import FloorNotFoundError, block_floor, floor_scale, scaled


def _scene(height, tilt_deg=0.0, floor=True, seed=0):
    """Cameras along x at y = 0 (world y down), a floor ``height`` below (tilted about x by ``tilt_deg``),
    a wall at z = 3; points seen from the nearest camera."""
    rng = np.random.default_rng(seed)
    cams = np.stack([np.linspace(0, 6, 8), np.zeros(8), np.zeros(8)], 1)
    parts = []
    if floor:
        xz = rng.uniform([-2, -4], [8, 4], (3000, 2))
        f = np.stack([xz[:, 0], np.full(3000, height), xz[:, 1]], 1) + rng.normal(0, 0.01 * height, (3000, 3))
        parts.append(f @ rot_x(np.radians(tilt_deg)).T)
    xy = rng.uniform([-2, -1.0], [8, height], (2000, 2))
    parts.append(np.stack([xy[:, 0], xy[:, 1], np.full(2000, 3.0)], 1))          # wall, down to the floor
    X = np.concatenate(parts)
    centres = cams[np.argmin(np.abs(X[:, :1] - cams[:, 0][None]), axis=1)]
    return X, centres, cams


@pytest.mark.parametrize("height,tilt", [(1.6, 0.0), (4.4, 0.0), (0.7, 2.0)])
def test_block_floor_recovers_the_camera_height(height, tilt):
    X, c, cams = _scene(height, tilt)
    f = block_floor(3, X, c, cams, ScaleConfig())
    assert f.height == pytest.approx(height, rel=0.02) and f.tilt_deg == pytest.approx(tilt, abs=0.5)
    fs = floor_scale([f], ScaleConfig(camera_height_m=1.6))
    assert fs.scale == pytest.approx(1.6 / height, rel=0.02)


def test_no_floor_is_a_clear_error():
    X, c, cams = _scene(1.6, floor=False)
    f = block_floor(0, X, c, cams, ScaleConfig())
    assert np.isnan(f.height)
    with pytest.raises(FloorNotFoundError, match=r"floor was found below the cameras in 0 of 1 blocks.*"
                                                  r"--camera-height-m"):
        floor_scale([f], ScaleConfig(camera_height_m=1.6))


def test_scaled_moves_every_block_about_the_world_origin():
    G = [Sim3.identity(), Sim3(0.5, so3_exp(np.array([0.0, 0.3, 0.0])), np.array([1.0, 0.0, 2.0]))]
    x = np.array([[0.3, -1.0, 2.0]])
    for g, gs in zip(G, scaled(G, 2.5)):
        np.testing.assert_allclose(gs.apply(x), 2.5 * g.apply(x), atol=1e-12)


def test_floor_priors_and_the_one_factor_from_block_heights():
    from rigor.method.scale import BlockFloor, floor_priors

    floors = [BlockFloor(0, 0.8, 500, 400, 1.0), BlockFloor(1, float("nan"), 10, 0, float("nan")),
              BlockFloor(2, 3.2, 500, 400, 1.0)]
    cfg = ScaleConfig(camera_height_m=1.6, block_sigma_log=0.04)
    p = floor_priors(floors, cfg)
    assert p.sigma_log == 0.04 and np.isnan(p.log_scale[1])
    np.testing.assert_allclose([p.log_scale[0], p.log_scale[2]], np.log([2.0, 0.5]), atol=1e-12)
    fs = floor_scale(floors, cfg, scales=[2.0, 1.0, 0.5])        # world heights 1.6 and 1.6: nothing to do
    assert fs.scale == pytest.approx(1.0) and fs.height_world == pytest.approx(1.6)
    with pytest.raises(FloorNotFoundError, match="in 2 of 3 blocks"):
        floor_priors(floors, cfg.model_copy(update={"min_blocks": 3}))
