"""People: moving obstacles shaped like pedestrians (head, neck, torso, two arms, two legs; 1.75 m tall by
default), walking deterministic paths.

A person walks a 2D polyline (world x, y; metres) at constant speed: distance along the path at time t is
``phase_m + speed_mps * t`` (t = capture time in seconds), wrapped for a closed path and bounced back and
forth for an open one. The body faces the walking direction and its legs and arms swing with the distance
walked (a stride of ``STRIDE_M``), so side views show the open-leg silhouette a people detector expects.
Body proportions are fractions of ``height_m`` (head ~1/8 of the height, legs ~0.48, shoulders ~0.26 wide);
``radius_m`` is the person's footprint radius used by callers for clearance. Colours: skin head and neck,
a per-person shirt (torso and sleeves) and dark trousers, so the figure contrasts with typical walls.
People are never part of the static ground-truth cloud.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

STRIDE_M = 1.4  # distance of one full gait cycle (two steps)
_SWING_RAD = 0.32  # peak leg swing angle about the hip
_ARM_SWING_RAD = 0.25  # peak arm swing angle about the shoulder
SKIN_RGB = np.array([205, 160, 130], np.uint8)
TROUSERS_RGB = np.array([40, 42, 60], np.uint8)

# Body parts in the person's local frame (x forward, y left, z up) for a 1.75 m person, metres: name,
# (y centre bottom, y centre top, half width bottom, half width top, half depth, z bottom, z top,
#  swing pivot z or None, swing sign). Parts are frustums: legs and arms splay a little, the torso narrows
# from the shoulders to the hips.
_PARTS = (
    ("leg_l", (0.115, 0.090, 0.055, 0.072, 0.075, 0.00, 0.88, 0.88, +1)),
    ("leg_r", (-0.115, -0.090, 0.055, 0.072, 0.075, 0.00, 0.88, 0.88, -1)),
    ("torso", (0.000, 0.000, 0.165, 0.195, 0.110, 0.86, 1.45, None, 0)),
    ("arm_l", (0.275, 0.235, 0.040, 0.048, 0.048, 0.72, 1.44, 1.42, -1)),
    ("arm_r", (-0.275, -0.235, 0.040, 0.048, 0.048, 0.72, 1.44, 1.42, +1)),
    ("neck", (0.000, 0.000, 0.055, 0.055, 0.055, 1.43, 1.53, None, 0)),
    ("head", (0.000, 0.000, 0.080, 0.080, 0.100, 1.52, 1.75, None, 0)),
)
_BOX_TRIS = np.array([[0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7],
                      [0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]], dtype=np.int64)
_REF_HEIGHT_M = 1.75


@dataclass(frozen=True)
class Person:
    """One walker. ``waypoints`` (K, 2) float64 world x, y; ``closed`` = the path loops back to its start."""

    waypoints: np.ndarray
    speed_mps: float
    phase_m: float
    closed: bool
    radius_m: float = 0.25
    height_m: float = _REF_HEIGHT_M

    def _arc(self) -> tuple[np.ndarray, np.ndarray]:
        pts = np.vstack([self.waypoints, self.waypoints[:1]]) if self.closed else self.waypoints
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        return pts, np.concatenate([[0.0], np.cumsum(seg)])

    def _walked(self, time_s: float) -> float:
        return self.phase_m + self.speed_mps * float(time_s)

    def _along(self, time_s: float) -> tuple[float, float, np.ndarray, np.ndarray]:
        """(distance along the polyline, direction sign +1/-1, points, cumulative arc length)."""
        pts, s = self._arc()
        total, d = s[-1], self._walked(time_s)
        if total <= 0:
            return 0.0, 1.0, pts, s
        if self.closed:
            return float(np.mod(d, total)), 1.0, pts, s
        m = np.mod(d, 2 * total)
        return float(total - abs(m - total)), (1.0 if m < total else -1.0), pts, s

    def position(self, time_s: float) -> np.ndarray:
        """(2,) world x, y at capture time ``time_s``."""
        d, _, pts, s = self._along(time_s)
        if s[-1] <= 0:
            return pts[0].copy()
        return np.array([np.interp(d, s, pts[:, 0]), np.interp(d, s, pts[:, 1])])

    def heading(self, time_s: float) -> float:
        """Yaw (radians, about +z from world +x) of the walking direction at ``time_s`` (0 if standing on a
        single point)."""
        d, sign, pts, s = self._along(time_s)
        if s[-1] <= 0:
            return 0.0
        k = int(np.clip(np.searchsorted(s, d, side="right") - 1, 0, len(s) - 2))
        step = sign * (pts[k + 1] - pts[k])
        return float(np.arctan2(step[1], step[0]))

    def gait_phase(self, time_s: float) -> float:
        """Gait angle (radians) of the swing: ``2 pi walked / STRIDE_M`` (0 for a person standing still)."""
        return 0.0 if self.speed_mps == 0 else float(2 * np.pi * self._walked(time_s) / STRIDE_M)

    def to_params(self) -> dict[str, Any]:
        return {"waypoints": np.round(self.waypoints, 6).tolist(), "speed_mps": self.speed_mps,
                "phase_m": self.phase_m, "closed": self.closed, "radius_m": self.radius_m,
                "height_m": self.height_m}

    @staticmethod
    def from_params(d: dict[str, Any]) -> "Person":
        return Person(np.asarray(d["waypoints"], dtype=np.float64).reshape(-1, 2), float(d["speed_mps"]),
                      float(d["phase_m"]), bool(d["closed"]), float(d.get("radius_m", 0.25)),
                      float(d.get("height_m", _REF_HEIGHT_M)))


def _part_box(spec, scale: float, swing: float) -> np.ndarray:
    """(8, 3) local corners of one part; limbs rotate by ``swing`` radians about a lateral axis at the pivot."""
    y0, y1, w0, w1, hd, z0, z1, pivot, _ = spec
    x = np.array([-hd, hd, hd, -hd, -hd, hd, hd, -hd])
    y = np.concatenate([y0 + np.array([-w0, -w0, w0, w0]), y1 + np.array([-w1, -w1, w1, w1])])
    z = np.array([z0, z0, z0, z0, z1, z1, z1, z1])
    if pivot is not None and swing != 0.0:
        c, s = np.cos(swing), np.sin(swing)
        x, z = c * x - s * (z - pivot), pivot + s * x + c * (z - pivot)  # swing > 0 moves the foot forward
    return np.stack([x, y, z], axis=1) * scale


def body_parts() -> tuple[str, ...]:
    """Names of the body parts, in the order their triangles appear for each person."""
    return tuple(name for name, _ in _PARTS)


def person_vertices(p: Person, time_s: float) -> np.ndarray:
    """(len(parts) * 8, 3) world vertices of person ``p`` at ``time_s`` (12 triangles per part)."""
    scale = p.height_m / _REF_HEIGHT_M
    g = np.sin(p.gait_phase(time_s))
    yaw = p.heading(time_s)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    boxes = []
    for name, spec in _PARTS:
        amp = _SWING_RAD if name.startswith("leg") else _ARM_SWING_RAD if name.startswith("arm") else 0.0
        boxes.append(_part_box(spec, scale, -amp * g * spec[-1]))
    v = np.concatenate(boxes) @ R.T
    v[:, :2] += p.position(time_s)
    return v


def people_mesh(people: tuple[Person, ...], time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles of every person at ``time_s``: vertices (V, 3) f64, triangles (F, 3) i32, owner (F,) i32.
    Each person has ``12 * len(body_parts())`` triangles, part by part (see :func:`people_face_colors`)."""
    n_parts = len(_PARTS)
    tri = np.concatenate([_BOX_TRIS + 8 * k for k in range(n_parts)])
    verts, tris, owner = [], [], []
    for k, p in enumerate(people):
        verts.append(person_vertices(p, time_s))
        tris.append(tri + k * 8 * n_parts)
        owner.append(np.full(len(tri), k, dtype=np.int32))
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32), np.zeros(0, np.int32)
    return np.concatenate(verts), np.concatenate(tris).astype(np.int32), np.concatenate(owner)


def person_colors(n: int) -> np.ndarray:
    """(n, 3) uint8 shirt colour of person k (fixed, so masks and colours are reproducible)."""
    k = np.arange(n)
    return (60 + 150 * (0.5 + 0.5 * np.cos(2 * np.pi * (0.37 * k[:, None] + np.array([0.0, 0.4, 0.7]))))
            ).astype(np.uint8)


def people_face_colors(n: int) -> np.ndarray:
    """(n * 12 * len(body_parts()), 3) uint8 albedo of every triangle of :func:`people_mesh` for n people:
    skin head and neck, shirt torso and sleeves (:func:`person_colors`), dark trousers."""
    shirts = person_colors(n)
    out = []
    for k in range(n):
        for name, _ in _PARTS:
            rgb = SKIN_RGB if name in ("head", "neck") else TROUSERS_RGB if name.startswith("leg") else shirts[k]
            out.append(np.broadcast_to(rgb, (12, 3)))
    return np.concatenate(out).astype(np.uint8) if out else np.zeros((0, 3), np.uint8)
