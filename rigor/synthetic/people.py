"""People: moving obstacles (8-sided prisms, about 1.8 m tall) walking deterministic paths.

A person walks a 2D polyline (world x, y; metres) at constant speed: distance along the path at time t is
``phase_m + speed_mps * t`` (t = capture time in seconds), wrapped for a closed path and bounced back and
forth for an open one. People are never part of the static ground-truth cloud.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

_SIDES = 8


@dataclass(frozen=True)
class Person:
    """One walker. ``waypoints`` (K, 2) float64 world x, y; ``closed`` = the path loops back to its start."""

    waypoints: np.ndarray
    speed_mps: float
    phase_m: float
    closed: bool
    radius_m: float = 0.25
    height_m: float = 1.8

    def _arc(self) -> tuple[np.ndarray, np.ndarray]:
        pts = np.vstack([self.waypoints, self.waypoints[:1]]) if self.closed else self.waypoints
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        return pts, np.concatenate([[0.0], np.cumsum(seg)])

    def position(self, time_s: float) -> np.ndarray:
        """(2,) world x, y at capture time ``time_s``."""
        pts, s = self._arc()
        total = s[-1]
        if total <= 0:
            return pts[0].copy()
        d = self.phase_m + self.speed_mps * float(time_s)
        d = np.mod(d, total) if self.closed else total - abs(np.mod(d, 2 * total) - total)
        return np.array([np.interp(d, s, pts[:, 0]), np.interp(d, s, pts[:, 1])])

    def to_params(self) -> dict[str, Any]:
        return {"waypoints": np.round(self.waypoints, 6).tolist(), "speed_mps": self.speed_mps,
                "phase_m": self.phase_m, "closed": self.closed, "radius_m": self.radius_m,
                "height_m": self.height_m}

    @staticmethod
    def from_params(d: dict[str, Any]) -> "Person":
        return Person(np.asarray(d["waypoints"], dtype=np.float64).reshape(-1, 2), float(d["speed_mps"]),
                      float(d["phase_m"]), bool(d["closed"]), float(d.get("radius_m", 0.25)),
                      float(d.get("height_m", 1.8)))


def people_mesh(people: tuple[Person, ...], time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles of every person at ``time_s``: vertices (V, 3) f64, triangles (F, 3) i32, owner (F,) i32."""
    ang = 2 * np.pi * (np.arange(_SIDES) + 0.5) / _SIDES
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    side = [[i, (i + 1) % _SIDES, _SIDES + (i + 1) % _SIDES] for i in range(_SIDES)]
    side += [[i, _SIDES + (i + 1) % _SIDES, _SIDES + i] for i in range(_SIDES)]
    caps = [[0, i + 1, i] for i in range(1, _SIDES - 1)] + [[_SIDES, _SIDES + i, _SIDES + i + 1]
                                                            for i in range(1, _SIDES - 1)]
    tri = np.array(side + caps, dtype=np.int64)
    verts, tris, owner = [], [], []
    for k, p in enumerate(people):
        xy = p.position(time_s) + p.radius_m * ring
        v = np.concatenate([np.c_[xy, np.zeros(_SIDES)], np.c_[xy, np.full(_SIDES, p.height_m)]])
        tris.append(tri + k * 2 * _SIDES)
        verts.append(v)
        owner.append(np.full(len(tri), k, dtype=np.int32))
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32), np.zeros(0, np.int32)
    return np.concatenate(verts), np.concatenate(tris).astype(np.int32), np.concatenate(owner)


def person_colors(n: int) -> np.ndarray:
    """(n, 3) uint8 clothing colour of person k (fixed, so masks and colours are reproducible)."""
    k = np.arange(n)
    return (60 + 150 * (0.5 + 0.5 * np.cos(2 * np.pi * (0.37 * k[:, None] + np.array([0.0, 0.4, 0.7]))))
            ).astype(np.uint8)
