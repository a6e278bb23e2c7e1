"""Human-shaped synthetic people: size, facing, the leg gap a people detector keys on, per-part colours."""
from __future__ import annotations

import numpy as np
import pytest

from rigor.synthetic.people import Person, body_parts, people_face_colors, people_mesh


def _walker(heading: float, speed: float = 0.0, height: float = 1.75) -> Person:
    way = np.array([[0.0, 0.0], [np.cos(heading), np.sin(heading)]])
    return Person(way, speed, 0.0, False, height_m=height)


def test_size_and_facing():
    v, f, owner = people_mesh((_walker(0.0), _walker(np.pi / 2, height=1.6)), 0.0)
    assert len(f) == 2 * 12 * len(body_parts()) and (owner[: len(f) // 2] == 0).all()
    a, b = v[: len(v) // 2], v[len(v) // 2:]
    assert a[:, 2].min() == pytest.approx(0.0) and a[:, 2].max() == pytest.approx(1.75)
    assert b[:, 2].max() == pytest.approx(1.6)
    # facing +x: shoulders span y (about half a metre), the body is shallow along x
    span = a.max(axis=0) - a.min(axis=0)
    assert 0.45 < span[1] < 0.7 and span[0] < 0.3
    span_b = b.max(axis=0) - b.min(axis=0)  # facing +y: the same body turned
    assert 0.4 < span_b[0] < 0.7 and span_b[1] < 0.3


def test_heading_follows_the_path_and_bounces():
    p = Person(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]), 1.0, 0.0, False)
    assert p.heading(0.5) == pytest.approx(0.0)
    assert p.heading(3.0) == pytest.approx(np.pi / 2)
    assert p.heading(4.5) == pytest.approx(-np.pi / 2)  # walking back down the second segment


def test_legs_are_apart_and_swing_when_walking():
    v, _, _ = people_mesh((_walker(0.0),), 0.0)
    legs = v[: 2 * 8]  # the first two parts are the legs
    left, right = legs[:8], legs[8:]
    assert left[:4, 1].min() - right[:4, 1].max() > 0.1  # feet apart: a gap between the legs (A stance)
    assert left[4:, 1].min() > right[4:, 1].max()  # still apart at the hips
    stride, _, _ = people_mesh((_walker(0.0, speed=1.0),), 0.35)  # a quarter gait cycle: full swing
    feet_x = np.concatenate([stride[0:4, 0], stride[8:12, 0]])  # the bottom corners of both legs
    assert feet_x.max() - feet_x.min() > 0.4
    assert np.ptp(np.concatenate([v[0:4, 0], v[8:12, 0]])) < 0.2  # standing still: no stride


def test_face_colours_contrast_shirt_trousers_skin():
    c = people_face_colors(2).reshape(2, len(body_parts()), 12, 3)[:, :, 0].astype(int)
    parts = body_parts()
    torso, leg, head = c[0, parts.index("torso")], c[0, parts.index("leg_l")], c[0, parts.index("head")]
    assert np.abs(torso - leg).sum() > 120 and np.abs(head - leg).sum() > 120
    assert not np.array_equal(c[0, parts.index("torso")], c[1, parts.index("torso")])  # shirts differ
