"""Renderer: closed-form depths, and agreement of equirect->views (rigor.method.render) with direct pinhole renders."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import maximum_filter, minimum_filter

from rigor.config.stages import RenderConfig
from rigor.geometry.camera import intrinsics_from_hfov, pixel_rays
from rigor.geometry.equirect import equirect_dirs
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.views import pano_rotation_from_heading, view_rotation
from rigor.synthetic.loopworld import loop_world_params
from rigor.synthetic.raycast import Renderer
from rigor.synthetic.worlds import world_from_params


@pytest.fixture(scope="module")
def setup():
    params = loop_world_params(120, 3.0, people=0, seed=0)
    return params, Renderer(world_from_params(params))


def test_pinhole_depth_of_a_wall_is_exact(setup):
    """South corridor, looking north at the central block's face 1.3 m away: z-depth is 1.3 everywhere."""
    params, r = setup
    T = pose_from_rt(pano_rotation_from_heading(np.pi / 2), np.array([params["ring_x_m"] / 2, 0.0, 1.6]))
    rgb, z, person = r.render_pinhole(T, intrinsics_from_hfov(64, 48, 60.0), 64, 48, 0.0)
    np.testing.assert_allclose(z, 1.3, atol=1e-9)
    assert not person.any() and rgb.shape == (48, 64, 3)


def test_equirect_range_closed_form(setup):
    """Floor and ceiling rays: range = height / |d_z| with the panorama frame's y pointing down."""
    params, r = setup
    T = pose_from_rt(pano_rotation_from_heading(0.3), np.array([params["ring_x_m"] / 2 + 1.0, 0.1, 1.6]))
    _, rng, _ = r.render_equirect(T, 128, 64, 0.0)
    dz = (equirect_dirs(128, 64) @ T[:3, :3].T)[..., 2]
    np.testing.assert_allclose(rng[-4:], (1.6 / -dz[-4:]), rtol=1e-6)   # bottom rows look at the floor
    np.testing.assert_allclose(rng[:4], (1.4 / dz[:4]), rtol=1e-6)      # top rows: ceiling at 3 m


def test_cast_matches_render_and_people_are_flagged():
    params = loop_world_params(120, 3.0, people=1, seed=0)
    w = world_from_params(params)
    r = Renderer(w)
    p = w.people[0].position(2.0)
    o = np.array([[p[0], p[1], 2.5]])  # above the walker's head, looking down
    down = np.array([[0.0, 0.0, -1.0]])
    rng, rgb, person = r.cast(o, down, 2.0)
    assert person[0] and rng[0] == pytest.approx(2.5 - w.people[0].height_m, abs=1e-6)
    rng2, _, person2 = r.cast(o, down, 2.0, static_only=True)
    assert not person2[0] and rng2[0] == pytest.approx(2.5, abs=0.004)  # the floor (a bay floor is 3 mm up)
    rng3, _, person3 = r.cast(o, down, 2.0 + 5.0)  # five seconds later the walker is gone
    assert not person3[0] and rng3[0] == pytest.approx(2.5, abs=0.004)


def test_views_from_equirect_agree_with_pinhole_renders(setup):
    from rigor.method.render import equirect_to_views

    params, r = setup
    cfg = RenderConfig(width_px=96, height_px=64, fov_deg=95.0)
    T = pose_from_rt(pano_rotation_from_heading(0.0), np.array([params["ring_x_m"] / 2 - 1.0, 0.2, 1.6]))
    rgb_eq, rng_eq, _ = r.render_equirect(T, 1024, 512, 0.0)
    K = intrinsics_from_hfov(cfg.width_px, cfg.height_px, cfg.fov_deg)
    views_rgb = equirect_to_views(rgb_eq, cfg)
    views_rng = equirect_to_views(rng_eq.astype(np.float32), cfg)
    ray_norm = np.linalg.norm(pixel_rays(K, cfg.height_px, cfg.width_px), axis=-1)
    for v in range(4):
        Tv = T.copy()
        Tv[:3, :3] = T[:3, :3] @ view_rotation(v)
        rgb, z, _ = r.render_pinhole(Tv, K, cfg.width_px, cfg.height_px, 0.0)
        z_from_eq = views_rng[v] / ray_norm
        edge = (maximum_filter(z, 3) / minimum_filter(z, 3)) > 1.03
        interior = ~edge & np.isfinite(z)
        interior[:2], interior[-2:], interior[:, :2], interior[:, -2:] = False, False, False, False
        rel = np.abs(z_from_eq[interior] / z[interior] - 1)
        assert np.mean(rel < 0.01) > 0.95, v
        diff = np.abs(views_rgb[v].astype(int) - rgb.astype(int)).max(axis=2)
        assert np.median(diff[interior]) <= 6, v
        assert np.mean(diff[interior] > 40) < 0.1, v
