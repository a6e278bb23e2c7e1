"""The ground plane and height in y-down and z-up frames: right-handed with up, gravity drops out."""
import numpy as np
import pytest

from rigor.geometry.gravity import points_to_plane, up_vector
from rigor.geometry.views import pano_rotation_from_heading


@pytest.mark.parametrize("frame", ["y-down", "z-up"])
def test_plane_basis_is_right_handed_with_up(frame):
    e = np.eye(3)
    uv = points_to_plane(e, frame)[0]  # row i: the plane coordinates of axis i
    ea, eb = e[np.argmax(uv[:, 0])], e[np.argmax(uv[:, 1])]
    assert np.allclose(np.cross(ea, eb), up_vector(frame))
    assert np.allclose(points_to_plane(up_vector(frame), frame)[1], 1.0)


def test_a_panorama_frame_seen_in_the_world_keeps_plane_and_height():
    """A point in a gravity-aligned panorama (y-down) and the same point in the z-up world (heading 0, the
    panorama at the origin) have the same height; the plane coordinates differ by the heading rotation only."""
    rng = np.random.default_rng(0)
    p_pano = rng.normal(size=(20, 3))
    R = pano_rotation_from_heading(0.7)
    uv_p, h_p = points_to_plane(p_pano, "y-down")
    uv_w, h_w = points_to_plane(p_pano @ R.T, "z-up")
    assert np.allclose(h_p, h_w, atol=1e-12)
    assert np.allclose(np.linalg.norm(uv_p, axis=1), np.linalg.norm(uv_w, axis=1), atol=1e-12)
    # the same turn, not a mirror: signed areas agree
    def area(uv):
        (ax, ay), (bx, by) = uv[1] - uv[0], uv[2] - uv[0]
        return ax * by - ay * bx

    assert np.sign(area(uv_p)) == np.sign(area(uv_w))


def test_unknown_frame_is_refused():
    with pytest.raises(ValueError, match="y-down"):
        points_to_plane(np.zeros(3), "x-left")
