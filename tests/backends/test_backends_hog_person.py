"""The weight-free person masker (OpenCV HOG) on rendered synthetic people (issue "Real backends": the
maskers run on a synthetic person, fallback). One person about 3 m in front of the camera in a small room
with a textured back wall, rendered at the paper's view size (768 x 512, 95 deg)."""
from __future__ import annotations

import numpy as np
import pytest

from rigor.backends.maskers import HogPersonMasker, hog_available
from rigor.config.stages import RenderConfig
from rigor.core.prediction import ViewInput
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.views import pano_rotation_from_heading
from rigor.method.render import view_intrinsics
from rigor.synthetic import textures as tx
from rigor.synthetic.mesh import MeshBuilder
from rigor.synthetic.people import Person
from rigor.synthetic.raycast import Renderer
from rigor.synthetic.worlds import World

pytestmark = pytest.mark.skipif(not hog_available(), reason="this OpenCV build has no HOG people detector")

CFG = RenderConfig()  # 768 x 512, the paper's views
CAMERA = pose_from_rt(pano_rotation_from_heading(0.0), np.array([0.0, 0.0, 1.6]))  # looks along +x


def room(people: tuple[Person, ...]) -> World:
    """Floor and ceiling (3 m) with a textured wall 8 m ahead of the camera."""
    b = MeshBuilder()
    b.add_floor_and_ceiling(-2, 10, -4, 4, 3.0, tx.FLOOR, tx.CEILING)
    b.add_box((8.0, -4, 0), (8.2, 4, 3.0), tx.WALL_NOISE)
    v, f, m, o, y = b.arrays()
    return World(v, f, m, o, y, people, {}, 0)


def walker(distance_m: float, heading_rad: float, speed_mps: float) -> Person:
    """A 1.75 m person ``distance_m`` ahead (0.3 m to the side) walking toward ``heading_rad``."""
    xy = np.array([distance_m, 0.3])
    way = np.stack([xy, xy + [np.cos(heading_rad), np.sin(heading_rad)]])
    return Person(way, speed_mps, 0.0, False)


def render(people: tuple[Person, ...], time_s: float = 0.0):
    rgb, _, person = Renderer(room(people)).render_pinhole(CAMERA, view_intrinsics(CFG), CFG.width_px,
                                                           CFG.height_px, time_s)
    return rgb, person


@pytest.fixture(scope="module")
def masker() -> HogPersonMasker:
    return HogPersonMasker()


@pytest.mark.parametrize("heading, speed, time_s", [(np.pi, 0.0, 0.0), (0.0, 1.1, 0.3)],
                         ids=["standing-facing-camera", "walking-away-mid-stride"])
def test_hog_covers_a_rendered_person_at_3m(masker, heading, speed, time_s):
    rgb, person = render((walker(3.0, heading, speed),), time_s)
    assert person.sum() > 3000  # the person is in view (about 200 px tall)
    mask = masker.mask([ViewInput(rgb, 0, 0, 0.0)])[0]
    recall = (mask & person).sum() / person.sum()
    assert recall >= 0.6, f"HOG covers only {recall:.0%} of the person"
    # Not much background: outside the person's box widened by its own width and height/4 almost nothing is
    # masked, and the mask (filled, dilated detector boxes around a thin silhouette) is a few times the person.
    rows, cols = np.flatnonzero(person.any(1)), np.flatnonzero(person.any(0))
    h, w = rows[-1] - rows[0], cols[-1] - cols[0]
    near = np.zeros_like(person)
    near[max(0, rows[0] - h // 4):rows[-1] + h // 4 + 1, max(0, cols[0] - w):cols[-1] + w + 1] = True
    assert (mask & ~near).sum() <= 0.01 * mask.size
    assert mask.sum() <= 6 * person.sum() and mask.mean() < 0.15


def test_hog_masks_nothing_in_an_empty_view(masker):
    rgb, person = render(())
    assert not person.any()
    assert not masker.mask([ViewInput(rgb, 0, 0, 0.0)]).any()
