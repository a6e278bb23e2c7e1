"""Worlds: deterministic rebuild, repeated bays look alike, floor-plan extrusion, textures."""
from __future__ import annotations

import numpy as np

from rigor.geometry.camera import intrinsics_from_hfov
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.views import pano_rotation_from_heading
from rigor.synthetic import textures as tx
from rigor.synthetic.floorplan import wall_rectangles
from rigor.synthetic.loopworld import loop_world_params
from rigor.synthetic.mesh import rot_z2
from rigor.synthetic.raycast import Renderer
from rigor.synthetic.worlds import world_from_params


def test_loop_world_rebuilds_identically_and_has_what_it_should():
    params = loop_world_params(120, 3.0, people=2, seed=4)
    a, b = world_from_params(params), world_from_params(dict(params))
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.material, b.material)
    assert len(a.people) == 2 and a.people[0].position(5.0).tolist() == b.people[0].position(5.0).tolist()
    mats = set(a.material.tolist())
    assert {tx.WALL_PLAIN, tx.PILLAR, tx.BAY_WALL, tx.BAY_FLOOR, tx.FLOOR, tx.CEILING} <= mats
    assert (a.material == tx.BAY_PILLAR).sum() == 3 * 2 * 8  # 3 bays x 2 pillars x 8 side triangles


def _bay_view(renderer, params, centre, yaw):
    """Camera 0.4 m right of a bay's centre, 1.5 m high, looking at the bay's inner wall (local +y)."""
    R_local = pano_rotation_from_heading(np.pi / 2)  # heading local +y
    c_local = np.array([0.0, -0.4, 1.5])
    T = pose_from_rt(rot_z2(yaw) @ R_local, np.array([centre[0], centre[1], 0.0]) + rot_z2(yaw) @ c_local)
    K = intrinsics_from_hfov(96, 72, 80.0)
    return renderer.render_pinhole(T, K, 96, 72, 0.0)


def test_repeated_bays_look_alike_elsewhere_differs():
    params = loop_world_params(120, 3.0, seed=0)
    r = Renderer(world_from_params(params))
    lx, ly = params["ring_x_m"], params["ring_y_m"]
    east, _, _ = _bay_view(r, params, (lx, ly / 2), np.pi / 2)
    west, _, _ = _bay_view(r, params, (0.0, ly / 2), -np.pi / 2)
    south, _, _ = _bay_view(r, params, (lx / 2 + 2.0, 0.0), 0.0)
    same = np.abs(east.astype(int) - west.astype(int)).max(axis=2) <= 2
    assert same.mean() > 0.98
    assert np.abs(east.astype(int) - south.astype(int)).mean() > 15


def test_wall_rectangles_cover_the_grid_exactly():
    grid = np.random.default_rng(0).random((40, 60)) < 0.3
    grid[5:20, 10:30] = True
    rects = wall_rectangles(grid)
    rebuilt = np.zeros_like(grid, dtype=int)
    for c0, c1, r0, r1 in rects:
        rebuilt[r0:r1, c0:c1] += 1
    np.testing.assert_array_equal(rebuilt, grid.astype(int))  # covered once, nothing extra
    assert len(rects) < grid.sum() / 2


def test_textures_are_deterministic_and_weak_where_intended():
    rng = np.random.default_rng(1)
    p = np.c_[rng.uniform(0, 5, 5000), np.zeros(5000), rng.uniform(0, 3, 5000)]
    n = np.tile([0.0, 1.0, 0.0], (5000, 1))
    plain = tx.material_color(np.full(5000, tx.WALL_PLAIN), p, n, 0)
    noisy = tx.material_color(np.full(5000, tx.WALL_NOISE), p, n, 0)
    np.testing.assert_array_equal(noisy, tx.material_color(np.full(5000, tx.WALL_NOISE), p, n, 0))
    assert plain.std(axis=0).max() < 0.02 < 0.08 < noisy.std(axis=0).max()
    assert np.abs(noisy - tx.material_color(np.full(5000, tx.WALL_NOISE), p, n, 1)).mean() > 0.05
