"""Synthetic worlds: static triangle meshes with per-triangle materials, plus moving people.

A world is rebuilt deterministically from a JSON-able ``params`` dict (stored in capture.json as
``ground_truth.world``): ``world_from_params(capture.ground_truth.world)`` gives back the same triangles.
World frame: z up, metres, floor at z = 0.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rigor.errors import RigorError
from rigor.synthetic.people import Person


class WorldError(RigorError):
    """World parameters are invalid (unknown kind, missing floor plan, changed floor-plan file)."""


@dataclass(frozen=True)
class World:
    """A static mesh and its people.

    vertices (V, 3) float64 world metres; triangles (F, 3) int32; material (F,) int32
    (``rigor.synthetic.textures`` ids); tex_origin (F, 3) float64 and tex_yaw (F,) float64: each triangle's
    texture frame (texture point = R_z(-yaw) (p - origin)); people: moving obstacles, not static surfaces;
    params: the dict that rebuilds this world; seed: texture seed.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    material: np.ndarray
    tex_origin: np.ndarray
    tex_yaw: np.ndarray
    people: tuple[Person, ...] = ()
    params: dict[str, Any] = field(default_factory=dict)
    seed: int = 0

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo (3,), hi (3,)) of the static mesh."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def face_normals(self) -> np.ndarray:
        """Unit normals (F, 3) float64 (orientation arbitrary: shading flips them toward the ray)."""
        v = self.vertices[self.triangles]
        n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def face_areas(self) -> np.ndarray:
        v = self.vertices[self.triangles]
        return 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)


def world_from_params(params: dict[str, Any]) -> World:
    """Rebuild a world from its parameter dict (``params["kind"]`` in {"loop", "floorplan"})."""
    kind = params.get("kind") if isinstance(params, dict) else None
    if kind == "loop":
        from rigor.synthetic.loopworld import build_loop_world

        return build_loop_world(params)
    if kind == "floorplan":
        from rigor.synthetic.floorplan import build_floorplan_world

        return build_floorplan_world(params)
    raise WorldError(f"unknown world kind {kind!r} in world parameters; expected 'loop' or 'floorplan'")


def people_from_params(params: dict[str, Any]) -> tuple[Person, ...]:
    """The explicit list of people stored in ``params["people"]`` (an int there means none yet)."""
    spec = params.get("people", [])
    if isinstance(spec, int):
        return ()
    return tuple(Person.from_params(p) for p in spec)
