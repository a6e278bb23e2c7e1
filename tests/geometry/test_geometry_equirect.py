"""Equirect maps: pixel-centre convention, axis directions, round trips."""
import numpy as np
import pytest

from rigor.geometry.equirect import dirs_to_equirect_pixels, equirect_dirs, equirect_pixels_to_dirs

W, H = 64, 32


def test_axes_closed_form():
    cases = {  # direction in the panorama frame -> continuous (u, v)
        (0, 0, 1): (W / 2 - 0.5, H / 2 - 0.5),   # forward: lon = 0 between the two middle columns
        (1, 0, 0): (3 * W / 4 - 0.5, H / 2 - 0.5),  # right: lon = +90°
        (-1, 0, 0): (W / 4 - 0.5, H / 2 - 0.5),  # left: lon = -90°
        (0, -1, 0): (None, -0.5),                # up (y is down): top edge
        (0, 1, 0): (None, H - 0.5),              # down: bottom edge
    }
    for d, (ue, ve) in cases.items():
        u, v = dirs_to_equirect_pixels(np.array(d, float), W, H)
        if ue is not None:
            assert float(u) == pytest.approx(ue, abs=1e-12)
        assert float(v) == pytest.approx(ve, abs=1e-12)


def test_back_is_at_the_seam():
    u, _ = dirs_to_equirect_pixels(np.array([-1e-9, 0, -1.0]), W, H)
    assert float(u) == pytest.approx(-0.5, abs=1e-6)
    u, _ = dirs_to_equirect_pixels(np.array([1e-9, 0, -1.0]), W, H)
    assert float(u) == pytest.approx(W - 0.5, abs=1e-6)


def test_pixel_dir_pixel_round_trip_tenth_of_a_pixel():
    rng = np.random.default_rng(0)
    u = rng.uniform(-0.49, W - 0.51, 1000)
    v = rng.uniform(-0.49, H - 0.51, 1000)
    d = equirect_pixels_to_dirs(u, v, W, H)
    u2, v2 = dirs_to_equirect_pixels(d * 3.7, W, H)  # any positive norm
    assert np.max(np.abs(u2 - u)) < 1e-9 and np.max(np.abs(v2 - v)) < 1e-9


def test_equirect_dirs_unit_and_symmetric():
    d = equirect_dirs(W, H)
    assert d.shape == (H, W, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    # column i and W-1-i are mirror images in x; row j and H-1-j in y
    np.testing.assert_allclose(d[:, ::-1, 0], -d[..., 0], atol=1e-12)
    np.testing.assert_allclose(d[::-1, :, 1], -d[..., 1], atol=1e-12)
    assert np.all(d[0, :, 1] < -0.99)  # row 0 looks up (-y)
