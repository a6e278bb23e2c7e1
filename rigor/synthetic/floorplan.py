"""Floor-plan worlds: walls extruded from a binary plan image, with floor and ceiling.

Plan convention (the Hilti plans): uint8 image, 0 = wall, 255 = free; the bottom-left pixel is world
(0, 0), x grows with columns, y grows upwards (rows counted from the bottom); pixel (column c, row r from
the bottom) covers x in [c res, (c+1) res), y in [r res, (r+1) res). Walls are grown to ``cell_m`` cells
(a cell is wall if any of its pixels is), merged into rectangles (runs per row, stacked over rows) and
extruded to boxes from z = 0 to ``height_m``. The world is cropped to ``crop_m`` (the walk's bounding box
plus a margin) and closed by boundary walls, so every ray hits something.
"""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from rigor.synthetic import textures as tx
from rigor.synthetic.mesh import MeshBuilder
from rigor.synthetic.people import Person
from rigor.synthetic.textures import hash01
from rigor.synthetic.worlds import World, WorldError, people_from_params

_WALL_MATS = np.array([tx.WALL_NOISE, tx.WALL_POSTERS, tx.WALL_PLAIN, tx.WALL_STRIPES])
_WALL_CDF = np.cumsum([0.35, 0.35, 0.15, 0.15])


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_plan(path: str | Path) -> np.ndarray:
    """Wall mask (rows from the *bottom*, columns) bool of a plan PNG; raises WorldError if unreadable."""
    path = Path(path)
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if path.is_file() else None
    if img is None:
        raise WorldError(f"{path}: floor plan missing or not a readable image (expected a binary PNG)")
    return (img < 128)[::-1]


def floorplan_world_params(plan: str | Path, resolution_m: float, positions: np.ndarray | None = None,
                           margin_m: float = 8.0, people: int = 0, seed: int = 0) -> dict[str, Any]:
    """Parameters of a floor-plan world; cropped to the bounding box of ``positions`` (N, 3) + margin."""
    if not resolution_m > 0:
        raise WorldError(f"floor-plan resolution must be > 0 m/px, got {resolution_m}")
    plan = Path(plan).resolve()
    walls = read_plan(plan)
    extent = (walls.shape[1] * resolution_m, walls.shape[0] * resolution_m)
    crop = [0.0, 0.0, extent[0], extent[1]]
    if positions is not None and len(positions):
        lo, hi = positions[:, :2].min(0) - margin_m, positions[:, :2].max(0) + margin_m
        crop = [max(0.0, lo[0]), max(0.0, lo[1]), min(extent[0], hi[0]), min(extent[1], hi[1])]
    params: dict[str, Any] = {
        "kind": "floorplan", "plan": str(plan), "plan_sha256": file_sha256(plan),
        "resolution_m": float(resolution_m), "cell_m": 0.05, "height_m": 3.0, "wall_m": 0.2,
        "crop_m": [round(float(c), 4) for c in crop], "seed": int(seed)}
    walkers = _make_people(positions, people, seed) if positions is not None else []
    params["people"] = [p.to_params() for p in walkers]
    return params


def _make_people(positions: np.ndarray, n: int, seed: int) -> list[Person]:
    """People walk the capture's own path back and forth, 0.8 m to one side, at their own pace."""
    rng = np.random.default_rng([seed, 5])
    xy = positions[::3, :2]
    if len(xy) < 2:
        return []
    tan = np.gradient(xy, axis=0)
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-9)
    left = np.stack([-tan[:, 1], tan[:, 0]], axis=1)
    return [Person(xy + (0.8 if k % 2 == 0 else -0.8) * left, float(rng.uniform(0.9, 1.3)),
                   float(rng.uniform(0, 200)), False) for k in range(int(n))]


def wall_rectangles(walls: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Merge a bool grid (rows, cols) into rectangles (col0, col1, row0, row1), half-open, covering it."""
    padded = np.zeros((walls.shape[0], walls.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = walls
    edges = np.diff(padded, axis=1)
    open_rects: dict[tuple[int, int], int] = {}
    rects = []
    for i in range(walls.shape[0] + 1):
        if i < walls.shape[0]:
            starts, ends = np.flatnonzero(edges[i] == 1), np.flatnonzero(edges[i] == -1)
            runs = set(zip(starts.tolist(), ends.tolist()))
        else:
            runs = set()
        for key in [k for k in open_rects if k not in runs]:
            rects.append((key[0], key[1], open_rects.pop(key), i))
        for key in runs:
            open_rects.setdefault(key, i)
    return sorted(rects)


def build_floorplan_world(params: dict[str, Any]) -> World:
    """Build the floor-plan world from its parameters (see module docstring)."""
    try:
        plan, res = Path(params["plan"]), float(params["resolution_m"])
        cell, hgt, t = float(params["cell_m"]), float(params["height_m"]), float(params["wall_m"])
        x0, y0, x1, y1 = (float(c) for c in params["crop_m"])
        seed = int(params["seed"])
    except (KeyError, TypeError, ValueError) as exc:
        raise WorldError(f"floor-plan world parameters are incomplete or invalid ({exc})") from exc
    walls = read_plan(plan)
    if params.get("plan_sha256") and file_sha256(plan) != params["plan_sha256"]:
        raise WorldError(f"{plan}: floor plan changed since the capture was made (sha256 differs)")
    f = max(1, int(round(cell / res)))
    c0, r0 = int(np.floor(x0 / res)) // f * f, int(np.floor(y0 / res)) // f * f
    c1, r1 = int(np.ceil(x1 / res)), int(np.ceil(y1 / res))
    sub = walls[r0:r1, c0:c1]
    h, w = -(-sub.shape[0] // f), -(-sub.shape[1] // f)
    grid = np.zeros((h * f, w * f), dtype=bool)
    grid[: sub.shape[0], : sub.shape[1]] = sub
    cells = grid.reshape(h, f, w, f).any(axis=(1, 3))
    b = MeshBuilder()
    step = f * res
    for cc0, cc1, rr0, rr1 in wall_rectangles(cells):
        lo = (c0 * res + cc0 * step, r0 * res + rr0 * step)
        hi = (c0 * res + cc1 * step, r0 * res + rr1 * step)
        b.add_box((lo[0], lo[1], 0.0), (hi[0], hi[1], hgt), _wall_material(lo, hi, seed), caps=False)
    for axis, a0, a1, c in ((0, x0 - t, x1 + t, y0 - t / 2), (0, x0 - t, x1 + t, y1 + t / 2),
                            (1, y0 - t, y1 + t, x0 - t / 2), (1, y0 - t, y1 + t, x1 + t / 2)):
        b.add_wall(axis, a0, a1, c, t, hgt, [], [tx.WALL_PLAIN])
    b.add_floor_and_ceiling(x0 - t, x1 + t, y0 - t, y1 + t, hgt, tx.FLOOR, tx.CEILING)
    v, fa, m, o, y = b.arrays()
    return World(v, fa, m, o, y, people_from_params(params), dict(params), seed)


def _wall_material(lo, hi, seed: int) -> int:
    """Small rectangles (< 1.2 m both ways) are pillars; others draw a wall material from their position."""
    if hi[0] - lo[0] < 1.2 and hi[1] - lo[1] < 1.2:
        return tx.PILLAR
    key = np.array([int(round(lo[0] * 100)) * 7919 + int(round(lo[1] * 100))], dtype=np.int64)
    u = hash01(key, np.array([seed], dtype=np.int64), 99)[0]
    return int(_WALL_MATS[np.searchsorted(_WALL_CDF, u)])
