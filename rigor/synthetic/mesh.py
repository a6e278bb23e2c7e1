"""A tiny triangle-mesh builder for the procedural worlds (boxes, quads, walls with door openings).

Every triangle carries a material id and a texture frame (origin (3,) and yaw about +z, radians): texture
coordinates are taken in ``R_z(-yaw) (p - origin)``, so a group of triangles built in local coordinates and
placed with (origin, yaw) looks exactly the same wherever it is placed. World frame: z up, metres.
"""
from __future__ import annotations

import numpy as np

DOOR_HEIGHT_M = 2.1


def rot_z2(yaw: float) -> np.ndarray:
    """(3, 3) rotation about +z by ``yaw`` radians (counter-clockwise seen from above)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class MeshBuilder:
    """Accumulates triangles; ``place(origin, yaw)`` sets the rigid placement (and texture frame) of what
    is added next, so local geometry can be instanced."""

    def __init__(self) -> None:
        self._v: list[np.ndarray] = []
        self._f: list[np.ndarray] = []
        self._m: list[np.ndarray] = []
        self._o: list[np.ndarray] = []
        self._y: list[np.ndarray] = []
        self._n = 0
        self.place(np.zeros(3), 0.0)

    def place(self, origin, yaw: float) -> None:
        self._origin = np.asarray(origin, dtype=np.float64).reshape(3)
        self._yaw = float(yaw)
        self._R = rot_z2(self._yaw)

    def add(self, verts: np.ndarray, tris: np.ndarray, material: int) -> None:
        """Add local-frame vertices (V, 3) and triangles (F, 3) (indices into ``verts``)."""
        verts = np.asarray(verts, dtype=np.float64) @ self._R.T + self._origin
        tris = np.asarray(tris, dtype=np.int64) + self._n
        self._v.append(verts)
        self._f.append(tris)
        self._m.append(np.full(len(tris), material, dtype=np.int32))
        self._o.append(np.broadcast_to(self._origin, (len(tris), 3)))
        self._y.append(np.full(len(tris), self._yaw))
        self._n += len(verts)

    def add_quad(self, corner, du, dv, material: int) -> None:
        """Rectangle ``corner + a du + b dv`` for a, b in [0, 1] (two triangles)."""
        c, du, dv = (np.asarray(x, dtype=np.float64) for x in (corner, du, dv))
        self.add(np.stack([c, c + du, c + du + dv, c + dv]), np.array([[0, 1, 2], [0, 2, 3]]), material)

    def add_box(self, lo, hi, material: int, caps: bool = True) -> None:
        """Axis-aligned (local frame) box from ``lo`` to ``hi`` (3,): 4 sides, plus top and bottom if caps."""
        (x0, y0, z0), (x1, y1, z1) = lo, hi
        if x1 - x0 <= 0 or y1 - y0 <= 0 or z1 - z0 <= 0:
            return
        v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                      [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=np.float64)
        sides = [[0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]]
        if caps:
            sides += [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]]
        self.add(v, np.array(sides), material)

    def add_wall(self, axis: int, a0: float, a1: float, c: float, thick_m: float, height_m: float,
                 doors: list[tuple[float, float]], materials: list[int]) -> None:
        """A straight wall along ``axis`` (0: x, 1: y) from a0 to a1 at cross coordinate c, with door
        openings ``(centre, width)`` (DOOR_HEIGHT_M high). Piece k between openings gets materials[k % len]."""
        cuts = sorted((dc - dw / 2, dc + dw / 2) for dc, dw in doors)
        edges, start = [], a0
        for d0, d1 in cuts:
            edges.append((start, d0))
            start = d1
        edges.append((start, a1))
        for k, (s0, s1) in enumerate(edges):
            self._wall_box(axis, s0, s1, c, thick_m, 0.0, height_m, materials[k % len(materials)])
        for d0, d1 in cuts:
            self._wall_box(axis, d0, d1, c, thick_m, DOOR_HEIGHT_M, height_m, materials[0])

    def _wall_box(self, axis, s0, s1, c, t, z0, z1, material) -> None:
        if axis == 0:
            self.add_box((s0, c - t / 2, z0), (s1, c + t / 2, z1), material, caps=z0 > 0)
        else:
            self.add_box((c - t / 2, s0, z0), (c + t / 2, s1, z1), material, caps=z0 > 0)

    def add_floor_and_ceiling(self, x0, x1, y0, y1, height_m, floor_mat: int, ceiling_mat: int,
                              tile_m: float = 4.0) -> None:
        """Floor (z = 0) and ceiling (z = height_m) over [x0, x1] x [y0, y1] in tiles of about ``tile_m``
        (small triangles keep ground-truth sampling local)."""
        xs = np.linspace(x0, x1, max(2, int(np.ceil((x1 - x0) / tile_m)) + 1))
        ys = np.linspace(y0, y1, max(2, int(np.ceil((y1 - y0) / tile_m)) + 1))
        for xa, xb in zip(xs[:-1], xs[1:]):
            for ya, yb in zip(ys[:-1], ys[1:]):
                self.add_quad((xa, ya, 0.0), (xb - xa, 0, 0), (0, yb - ya, 0), floor_mat)
                self.add_quad((xa, ya, height_m), (xb - xa, 0, 0), (0, yb - ya, 0), ceiling_mat)

    def arrays(self) -> tuple[np.ndarray, ...]:
        """(vertices (V, 3) f64, triangles (F, 3) i32, material (F,) i32, tex_origin (F, 3), tex_yaw (F,))."""
        if not self._f:
            raise ValueError("empty mesh")
        return (np.concatenate(self._v), np.concatenate(self._f).astype(np.int32), np.concatenate(self._m),
                np.ascontiguousarray(np.concatenate(self._o)), np.concatenate(self._y))
