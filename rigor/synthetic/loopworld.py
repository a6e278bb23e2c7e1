"""The "loop" world: a procedural building with a ring corridor around a central block.

Plan (z up, metres): the corridor centreline is a rounded rectangle from (0, 0) to (ring_x_m, ring_y_m)
(corner radius ``CORNER_RADIUS_M``), walked counter-clockwise from the middle of the south side, so the
central block is always on the walker's left. Rooms with door openings line the south and north sides,
with a pillar in each; pillars stand in the four corners of the ring. Stretches of wall are plain (weak
texture) on purpose. ``n_bays`` (2-3) identical bays (same geometry and texture in local coordinates:
poster walls, an orange-tiled floor and two orange pillars) sit in the middle of the east, west and north
corridors: perceptual aliasing for loop retrieval (seen rotated by 180° between east and west).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from rigor.synthetic import textures as tx
from rigor.synthetic.mesh import MeshBuilder
from rigor.synthetic.people import Person
from rigor.synthetic.worlds import World, WorldError, people_from_params

CORNER_RADIUS_M = 1.0
MIN_RING_X_M, MIN_RING_Y_M = 11.0, 7.0
WALK_SPEED_MPS = 1.15
_STRETCH_MATS = (tx.WALL_NOISE, tx.WALL_POSTERS, tx.WALL_STRIPES, tx.WALL_PLAIN)
_STRETCH_P = (0.3, 0.3, 0.15, 0.25)


def loop_world_params(n_panoramas: int, rate_hz: float, people: int = 0, seed: int = 0) -> dict[str, Any]:
    """Parameters of a loop world sized so that the ring is walked once in about 0.75 N panoramas at
    ~1.15 m/s (never smaller than 11 m x 7 m on the centreline)."""
    perim = 0.75 * n_panoramas * WALK_SPEED_MPS / rate_hz + (8 - 2 * np.pi) * CORNER_RADIUS_M
    params: dict[str, Any] = {
        "kind": "loop", "ring_x_m": round(max(MIN_RING_X_M, 0.3 * perim), 3),
        "ring_y_m": round(max(MIN_RING_Y_M, 0.2 * perim), 3), "corridor_m": 2.6, "height_m": 3.0,
        "room_depth_m": 4.0, "wall_m": 0.2, "n_bays": 3, "seed": int(seed)}
    params["people"] = [p.to_params() for p in _make_people(params, people, seed)]
    return params


def ring_polyline(params: dict[str, Any], step_m: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Corridor centreline: (M, 2) points (closed: last = first) and cumulative arc length (M,)."""
    lx, ly, r = float(params["ring_x_m"]), float(params["ring_y_m"]), CORNER_RADIUS_M
    parts = [_line((lx / 2, 0), (lx - r, 0), step_m), _arc((lx - r, r), -np.pi / 2, 0, r, step_m),
             _line((lx, r), (lx, ly - r), step_m), _arc((lx - r, ly - r), 0, np.pi / 2, r, step_m),
             _line((lx - r, ly), (r, ly), step_m), _arc((r, ly - r), np.pi / 2, np.pi, r, step_m),
             _line((0, ly - r), (0, r), step_m), _arc((r, r), np.pi, 1.5 * np.pi, r, step_m),
             _line((r, 0), (lx / 2, 0), step_m)]
    pts = np.concatenate([p[:-1] for p in parts] + [parts[-1][-1:]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return pts, s


def _line(a, b, step):
    n = max(2, int(np.ceil(np.hypot(b[0] - a[0], b[1] - a[1]) / step)) + 1)
    return np.linspace(a, b, n)


def _arc(c, a0, a1, r, step):
    n = max(2, int(np.ceil(abs(a1 - a0) * r / step)) + 1)
    a = np.linspace(a0, a1, n)
    return np.stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)], axis=1)


def _make_people(params, n: int, seed: int) -> list[Person]:
    pts, _ = ring_polyline(params, step_m=0.5)
    rng = np.random.default_rng([seed, 7])
    tangent = np.gradient(pts[:-1], axis=0)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    out = []
    for k in range(int(n)):
        side = 0.85 if k % 2 == 0 else -0.85
        way = pts[:-1] + side * normal
        way = way if k % 2 == 0 else way[::-1]
        out.append(Person(way, float(rng.uniform(0.9, 1.3)), float(rng.uniform(0, 100)), True))
    return out


def build_loop_world(params: dict[str, Any]) -> World:
    """Build the loop world's mesh from its parameters (see module docstring)."""
    try:
        lx, ly = float(params["ring_x_m"]), float(params["ring_y_m"])
        w, hgt, depth, t = (float(params[k]) for k in ("corridor_m", "height_m", "room_depth_m", "wall_m"))
        seed, n_bays = int(params["seed"]), int(params["n_bays"])
    except (KeyError, TypeError, ValueError) as exc:
        raise WorldError(f"loop world parameters are incomplete or invalid ({exc}); rebuild with rigor synth") from exc
    if lx < w + 2 or ly < w + 2 or not 0 <= n_bays <= 3:
        raise WorldError(f"loop world too small ({lx} x {ly} m for a {w} m corridor) or n_bays not in 0..3")
    rng = np.random.default_rng([seed, 1])
    b = MeshBuilder()
    h = w / 2
    bay_len = min(3.6, ly - w - 0.4, lx - w - 0.4)
    _central_block(b, lx, ly, h, hgt, rng)
    _walls_and_rooms(b, lx, ly, h, hgt, depth, t, bay_len if n_bays >= 3 else 0.0, rng)
    for cx, cy in ((-h + 0.45, -h + 0.45), (lx + h - 0.45, -h + 0.45), (lx + h - 0.45, ly + h - 0.45),
                   (-h + 0.45, ly + h - 0.45)):
        b.add_box((cx - 0.2, cy - 0.2, 0), (cx + 0.2, cy + 0.2, hgt), tx.PILLAR, caps=False)
    bays = [((lx, ly / 2), np.pi / 2), ((0.0, ly / 2), -np.pi / 2), ((lx / 2, ly), np.pi)][:n_bays]
    for (cx, cy), yaw in bays:
        b.place((cx, cy, 0.0), yaw)
        _bay(b, bay_len / 2, h, hgt)
    b.place(np.zeros(3), 0.0)
    x0, x1 = -h - t, lx + h + t
    y0, y1 = -h - 2 * t - depth, ly + h + 2 * t + depth
    b.add_floor_and_ceiling(x0, x1, y0, y1, hgt, tx.FLOOR, tx.CEILING)
    v, f, m, o, y = b.arrays()
    return World(v, f, m, o, y, people_from_params(params), dict(params), seed)


def _central_block(b: MeshBuilder, lx, ly, h, hgt, rng) -> None:
    """Four faces of the central block, split into stretches of about 3.5 m with drawn materials."""
    faces = [((h, h), (lx - h, h)), ((lx - h, h), (lx - h, ly - h)), ((lx - h, ly - h), (h, ly - h)),
             ((h, ly - h), (h, h))]
    for k, (a, c) in enumerate(faces):
        a, c = np.array(a), np.array(c)
        n = max(1, int(round(np.linalg.norm(c - a) / 3.5)))
        for i in range(n):
            mat = int(rng.choice(_STRETCH_MATS, p=_STRETCH_P))
            if k == 0 and i == n // 2:
                mat = tx.WALL_PLAIN  # at least one weak-texture stretch on every loop
            p0, p1 = a + (c - a) * i / n, a + (c - a) * (i + 1) / n
            b.add_quad((*p0, 0.0), (*(p1 - p0), 0.0), (0, 0, hgt), mat)


def _walls_and_rooms(b: MeshBuilder, lx, ly, h, hgt, depth, t, bay_len, rng) -> None:
    ys1, yn1 = -h - t / 2, ly + h + t / 2
    ys2, yn2 = ys1 - t - depth, yn1 + t + depth
    xw, xe = -h - t / 2, lx + h + t / 2
    inner0, inner1 = xw + t / 2, xe - t / 2
    n_rooms = max(1, int(round((inner1 - inner0) / 4.5)))
    edges = np.linspace(inner0, inner1, n_rooms + 1)
    keep_out = (lx / 2 - bay_len / 2 - 0.6, lx / 2 + bay_len / 2 + 0.6) if bay_len > 0 else (0.0, 0.0)
    for y_corr, y_back, north in ((ys1, ys2, False), (yn1, yn2, True)):
        doors = []
        for r0, r1 in zip(edges[:-1], edges[1:]):
            for dc in (r0 + 1.0, r1 - 1.0):
                clash = north and keep_out[0] < dc < keep_out[1]
                if r1 - r0 > 2.4 and not clash:
                    doors.append((dc, 1.0))
                    break
            b.add_box(((r0 + r1) / 2 - 0.18, (y_corr + y_back) / 2 - 0.18, 0),
                      ((r0 + r1) / 2 + 0.18, (y_corr + y_back) / 2 + 0.18, hgt), tx.PILLAR, caps=False)
        mats = [int(rng.choice(_STRETCH_MATS, p=_STRETCH_P)) for _ in range(len(doors) + 1)]
        b.add_wall(0, xw, xe, y_corr, t, hgt, doors, mats)
        b.add_wall(0, xw, xe, y_back, t, hgt, [], [tx.ROOM_WALL])
        for xp in edges[1:-1]:
            b.add_wall(1, min(y_corr, y_back), max(y_corr, y_back), xp, t, hgt, [], [tx.ROOM_WALL])
    for xc in (xw, xe):
        b.add_wall(1, ys2, yn2, xc, t, hgt, [], [int(rng.choice(_STRETCH_MATS[:3]))])


def _bay(b: MeshBuilder, a: float, h: float, hgt: float) -> None:
    """One repeated bay in local coordinates (x along the corridor, y toward the block, z up)."""
    y = h - 0.02
    b.add_quad((-a, y, 0), (2 * a, 0, 0), (0, 0, hgt), tx.BAY_WALL)
    b.add_quad((-a, -y, 0), (2 * a, 0, 0), (0, 0, hgt), tx.BAY_WALL_OUTER)
    b.add_quad((-a, -y, 0.003), (2 * a, 0, 0), (0, 2 * y, 0), tx.BAY_FLOOR)
    for px in (-(a - 0.5), a - 0.5):
        b.add_box((px - 0.2, -y, 0), (px + 0.2, -y + 0.3, hgt), tx.BAY_PILLAR, caps=False)
