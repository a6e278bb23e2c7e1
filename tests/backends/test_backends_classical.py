"""The weight-free classical descriptor: shapes, normalisation, determinism, same place > other place, and its
batched histograms equal to the per-image ones."""
from __future__ import annotations

import numpy as np
import pytest

from rigor.backends.classical import (ClassicalDescriptor, _mod_pi, colour_grid, colour_grids, orientation_grid,
                                      orientation_grids)
from rigor.backends.protocols import Descriptor
from rigor.config.backends import ClassicalDescriptorConfig
from rigor.errors import BackendError


@pytest.fixture(scope="module")
def desc():
    return ClassicalDescriptor(ClassicalDescriptorConfig())


def test_rows_unit_deterministic_and_batch_independent(desc):
    assert isinstance(desc, Descriptor)
    rng = np.random.default_rng(0)
    imgs = rng.integers(0, 256, (5, 40, 60, 3), dtype=np.uint8)
    z = desc.describe(imgs)
    assert z.shape == (5, desc.dim) and z.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(z, axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(z, desc.describe(imgs))
    np.testing.assert_array_equal(z[2:3], desc.describe(imgs[2:3]))
    assert desc.describe(np.zeros((0, 40, 60, 3), np.uint8)).shape == (0, desc.dim)


def test_bad_input_is_refused(desc):
    with pytest.raises(BackendError):
        desc.describe(np.zeros((2, 40, 60), np.uint8))
    with pytest.raises(BackendError):
        desc.describe(np.zeros((2, 40, 60, 3), np.float32))


def test_structure_matters_more_than_noise(desc):
    """A slightly shifted, noisier copy of a pattern scores higher than a different pattern."""
    rng = np.random.default_rng(1)
    y, x = np.mgrid[0:64, 0:96]
    a = np.stack([(x // 8 % 2) * 200, (y // 16 % 2) * 150, np.full_like(x, 80)], -1).astype(np.uint8)
    b = np.stack([((x + y) // 12 % 2) * 220, np.full_like(x, 60), (y // 6 % 2) * 180], -1).astype(np.uint8)
    a2 = np.clip(np.roll(a, 2, axis=1) + rng.normal(0, 8, a.shape), 0, 255).astype(np.uint8)
    z = desc.describe(np.stack([a, a2, b]))
    assert z[0] @ z[1] > 0.8 > z[0] @ z[2]


def test_same_place_beats_other_places_on_rendered_views(desc):
    """Loop world: the revisit of a place (same heading, ~0.3 m away) passes the cyclic retrieval
    thresholds; places elsewhere on the ring score lower."""
    from rigor.geometry.camera import intrinsics_from_hfov
    from rigor.geometry.views import view_poses_from_pano
    from rigor.synthetic.loopworld import loop_world_params
    from rigor.synthetic.raycast import Renderer
    from rigor.synthetic.trajectories import loop_walk
    from rigor.synthetic.worlds import world_from_params

    n = 120
    params = loop_world_params(n, 3.0, seed=0)
    renderer = Renderer(world_from_params(params))
    walk = loop_walk(params, n, 3.0)
    K = intrinsics_from_hfov(96, 64, 95.0)
    pos = walk.T_world_pano[:, :3, 3]
    revisit = 92
    first = int(np.argmin(np.linalg.norm(pos[:40] - pos[revisit], axis=1)))

    def pano_desc(p):
        T = view_poses_from_pano(walk.T_world_pano[p])
        return desc.describe(np.stack([renderer.render_pinhole(T[v], K, 96, 64, 0.0)[0] for v in range(4)]))

    z0, zr = pano_desc(first), pano_desc(revisit)
    same = np.diag(z0 @ zr.T)
    assert same.mean() > 0.65 and same.min() >= 0.5, same
    others = [np.diag(z0 @ pano_desc(p).T).mean() for p in (first + 20, first + 45, first + 65)]
    assert max(others) < same.mean() - 0.1, (same, others)


def test_batched_descriptor_histograms_equal_per_image_ones():
    rng = np.random.default_rng(4)
    gx, gy = rng.normal(size=(2, 3, 24, 24)).astype(np.float32)
    gy[:, :4] = 0.0
    gx[:, :2] = -1.0
    raw = np.arctan2(gy, gx)
    ang = _mod_pi(raw)
    assert ang.dtype == np.float32 and ang.min() >= 0 and ang.max() < np.pi
    np.testing.assert_allclose(ang, np.mod(raw, np.pi), atol=1e-6)
    mag = np.sqrt(gx * gx + gy * gy)
    fine, coarse = orientation_grids(mag, ang, (4, 2), 8)
    im = rng.random((3, 24, 24, 3)).astype(np.float32)
    col = colour_grids(im, 3, 4)
    for i in range(3):
        np.testing.assert_allclose(fine[i], orientation_grid(mag[i], ang[i], 4, 8), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(coarse[i], orientation_grid(mag[i], ang[i], 2, 8), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(col[i], colour_grid(im[i], 3, 4), rtol=1e-5, atol=1e-6)
    single = orientation_grid(mag[0], ang[0], 4, 8)  # the per-image oracle (loop of the old code)
    pos = ang[0] / np.pi * 8 - 0.5
    lo = np.floor(pos)
    cells = np.arange(24) * 4 // 24
    cell = (cells[:, None] * 4 + cells[None, :]).astype(np.int64)
    ref = np.bincount((cell * 8 + np.mod(lo, 8).astype(np.int64)).ravel(), (mag[0] * (1 - (pos - lo))).ravel(), 128)
    ref += np.bincount((cell * 8 + np.mod(lo + 1, 8).astype(np.int64)).ravel(), (mag[0] * (pos - lo)).ravel(), 128)
    np.testing.assert_allclose(single, ref, rtol=1e-5, atol=1e-5)
