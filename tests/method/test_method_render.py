"""rigor.method.render: sampling maps against closed forms, pixel-centre round trips, colour-coded directions,
seam wrap, pole clamp, nearest sampling and dtype handling."""
import numpy as np
import pytest

from rigor.config.stages import RenderConfig
from rigor.errors import CaptureError
from rigor.geometry.camera import intrinsics_from_hfov, project_points
from rigor.geometry.equirect import equirect_dirs, equirect_pixels_to_dirs
from rigor.geometry.views import view_rotation
from rigor.method.render import equirect_mask_to_views, equirect_to_views, view_intrinsics, view_maps

ODD = RenderConfig(fov_deg=95.0, width_px=33, height_px=17)  # odd sizes: a pixel sits on the optical axis
SMALL = RenderConfig(fov_deg=95.0, width_px=48, height_px=32)
EW, EH = 256, 128


def test_view_intrinsics_is_hfov_camera():
    np.testing.assert_array_equal(view_intrinsics(SMALL), intrinsics_from_hfov(48, 32, 95.0))


def test_maps_shape_dtype_cached_readonly():
    mx, my = view_maps(EW, EH, SMALL)
    assert mx.shape == my.shape == (4, 32, 48) and mx.dtype == my.dtype == np.float32
    assert view_maps(EW, EH, SMALL)[0] is mx
    with pytest.raises(ValueError):
        mx[0, 0, 0] = 1.0


@pytest.mark.parametrize("v,lon_deg", [(0, 0.0), (1, -90.0), (2, 180.0), (3, 90.0)])
def test_centre_pixel_direction(v, lon_deg):
    """View 0 looks along +z of the panorama, view 1 along -x (left), view 2 back, view 3 right."""
    mx, my = view_maps(EW, EH, ODD)
    u, r = float(mx[v, 8, 16]), float(my[v, 8, 16])
    u_expect = (np.radians(lon_deg) + np.pi) / (2 * np.pi) * EW - 0.5
    assert r == pytest.approx(EH / 2 - 0.5, abs=1e-4)
    assert (u - u_expect + 0.5 * EW) % EW - 0.5 * EW == pytest.approx(0.0, abs=1e-4)  # modulo the seam


def test_maps_closed_form_longitude_shift():
    """An independent formula: view v sees camera longitude atan2(x, z) shifted by -90°·v, same latitude."""
    cfg = SMALL
    K = view_intrinsics(cfg)
    mx, my = view_maps(EW, EH, cfg)
    u, r = np.meshgrid(np.arange(48.0), np.arange(32.0))
    x, y = (u - K[0, 2]) / K[0, 0], (r - K[1, 2]) / K[1, 1]
    lat = np.arctan2(y, np.hypot(x, 1.0))
    for v in range(4):
        lon = np.arctan2(x, 1.0) - np.pi / 2 * v
        lon = (lon + np.pi) % (2 * np.pi) - np.pi
        ue = (lon + np.pi) / (2 * np.pi) * EW - 0.5
        re = (lat + np.pi / 2) / np.pi * EH - 0.5
        du = (mx[v] - ue + EW / 2) % EW - EW / 2
        assert np.max(np.abs(du)) < 2e-3 and np.max(np.abs(my[v] - re)) < 2e-3


def test_view_pixel_equirect_round_trip_tenth_of_a_pixel():
    """view pixel -> ray -> equirect coordinate -> direction -> back into the view: < 0.1 px."""
    cfg = SMALL
    K = view_intrinsics(cfg)
    mx, my = view_maps(EW, EH, cfg)
    u, r = np.meshgrid(np.arange(48.0), np.arange(32.0))
    for v in range(4):
        d_pano = equirect_pixels_to_dirs(mx[v].astype(np.float64), my[v].astype(np.float64), EW, EH)
        d_cam = d_pano @ view_rotation(v)  # Q_v^T d
        uv = project_points(d_cam, K)
        err = np.hypot(uv[..., 0] - u, uv[..., 1] - r)
        assert err.max() < 0.1


def _direction_pano(w=512, dtype=np.float32):
    return equirect_dirs(w, w // 2).astype(dtype)  # colour = unit direction of the pixel centre


def _analytic_view_dirs(cfg):
    K = view_intrinsics(cfg)
    u, r = np.meshgrid(np.arange(cfg.width_px, dtype=float), np.arange(cfg.height_px, dtype=float))
    rays = np.stack([u, r, np.ones_like(u)], -1) @ np.linalg.inv(K).T
    out = np.stack([rays @ view_rotation(v).T for v in range(4)])
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def test_colour_encoded_directions_float():
    """Rendering a panorama whose colour is its direction reproduces the analytic view rays (seam included)."""
    views = equirect_to_views(_direction_pano(), SMALL)
    assert views.shape == (4, 32, 48, 3) and views.dtype == np.float32
    err = np.abs(views - _analytic_view_dirs(SMALL))
    assert err.max() < 2e-3


def test_colour_encoded_directions_uint8():
    pano = np.rint((_direction_pano(dtype=np.float64) + 1.0) * 127.5).astype(np.uint8)
    views = equirect_to_views(pano, SMALL)
    assert views.dtype == np.uint8
    expect = (_analytic_view_dirs(SMALL) + 1.0) * 127.5
    assert np.abs(views.astype(float) - expect).max() < 1.6


def test_seam_wraps_horizontally():
    """Pixels of the back view that sample across the ±180° seam blend the last and first columns."""
    pano = np.zeros((EH, EW), np.uint8)
    pano[:, -1], pano[:, 0] = 100, 200
    views = equirect_to_views(pano, ODD)  # ODD: the centre column looks exactly at the seam
    mx, _ = view_maps(EW, EH, ODD)
    u = mx[2].astype(float)
    across = (u < 0) | (u > EW - 1)
    assert across.sum() >= 17
    t = np.where(u < 0, u + 1.0, u - (EW - 1))[across]  # 0 at the last column's centre, 1 at the first's
    expect = 100.0 + 100.0 * t  # a replicate or reflect border would give 200, a constant border 100 t
    assert np.abs(views[2][across] - expect).max() <= 4
    assert views[0].max() == 0  # the front view is far from the seam


def test_rows_clamp_at_the_poles():
    """A tall narrow view reaches beyond the centre of row 0: it must replicate row 0, not wrap to row H-1."""
    cfg = RenderConfig(fov_deg=95.0, width_px=16, height_px=256)
    pano = np.zeros((8, 16), np.uint8)
    pano[0] = 100
    pano[-1] = 50
    _, my = view_maps(16, 8, cfg)
    above = my[0] < 0
    assert above.any()
    views = equirect_to_views(pano, cfg)
    assert np.all(views[0][above] == 100)


def test_mask_nearest_matches_index_lookup():
    rng = np.random.default_rng(0)
    mask = rng.random((EH, EW)) < 0.3
    views = equirect_mask_to_views(mask, SMALL)
    assert views.shape == (4, 32, 48) and views.dtype == np.bool_
    mx, my = view_maps(EW, EH, SMALL)
    ix = np.mod(np.floor(mx.astype(float) + 0.5), EW).astype(int)
    iy = np.clip(np.floor(my.astype(float) + 0.5), 0, EH - 1).astype(int)
    np.testing.assert_array_equal(views, mask[iy, ix])
    np.testing.assert_array_equal(equirect_mask_to_views(mask.astype(np.uint8) * 255, SMALL), views)


@pytest.mark.parametrize("dtype", [np.uint16, np.float32, np.int64, np.bool_])
def test_nearest_never_blends(dtype):
    rng = np.random.default_rng(1)
    labels = rng.integers(0, 2, (EH, EW)).astype(dtype) * (1 if dtype == np.bool_ else 1000)
    views = equirect_to_views(labels, SMALL, interpolation="nearest")
    assert views.dtype == labels.dtype
    assert set(np.unique(views)) <= set(np.unique(labels))


@pytest.mark.parametrize("shape,dtype", [((EH, EW), np.uint8), ((EH, EW, 1), np.float64),
                                         ((EH, EW, 3), np.uint16), ((EH, EW, 6), np.float32),
                                         ((EH, EW, 3), np.int32), ((EH, EW), np.float16)])
def test_linear_keeps_shape_and_dtype(shape, dtype):
    pano = np.full(shape, 7, dtype=dtype)
    views = equirect_to_views(pano, SMALL)
    assert views.shape == (4, 32, 48) + shape[2:] and views.dtype == np.dtype(dtype)
    assert np.all(views == 7)


def test_six_channels_match_two_halves():
    rng = np.random.default_rng(2)
    pano = rng.random((EH, EW, 6)).astype(np.float32)
    full = equirect_to_views(pano, SMALL)
    np.testing.assert_array_equal(full[..., 3:], equirect_to_views(pano[..., 3:], SMALL))


@pytest.mark.parametrize("shape", [(128, 200, 3), (100, 100), (128,), (2, 128, 256, 3)])
def test_not_two_to_one_is_a_capture_error(shape):
    with pytest.raises(CaptureError, match=r"\(" + ", ".join(str(s) for s in shape)):
        equirect_to_views(np.zeros(shape, np.uint8), SMALL)


def test_bad_interpolation_name():
    with pytest.raises(ValueError):
        equirect_to_views(np.zeros((EH, EW), np.uint8), SMALL, interpolation="cubic")


def test_non_contiguous_input():
    pano = np.random.default_rng(3).integers(0, 256, (EH, EW, 3), dtype=np.uint8)
    np.testing.assert_array_equal(equirect_to_views(pano[..., ::-1], SMALL),
                                  equirect_to_views(pano, SMALL)[..., ::-1])
