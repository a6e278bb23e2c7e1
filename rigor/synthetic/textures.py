"""Procedural textures: colour as a pure function of (material, surface point, normal, seed).

No image textures and no random state: every value comes from an integer hash of lattice coordinates, so
the colour of a point never depends on the order in which pixels are shaded (renders are byte-identical for
a seed). Points are given in the triangle's *texture frame* (``World.tex_origin`` / ``tex_yaw``), which is
how the repeated bays of the loop world look exactly alike at different places.

Surface coordinates (u, v) in metres: the two world axes orthogonal to the dominant axis of the normal
(floors/ceilings: (x, y); walls facing x: (y, z); walls facing y: (x, z)).
"""
from __future__ import annotations

import numpy as np

# Material ids (World.material). Stable: they are part of a world's definition.
FLOOR, CEILING, WALL_PLAIN, WALL_NOISE, WALL_STRIPES, WALL_POSTERS, PILLAR = 0, 1, 2, 3, 4, 5, 6
BAY_WALL, BAY_WALL_OUTER, BAY_FLOOR, BAY_PILLAR, ROOM_WALL = 7, 8, 9, 10, 11
MATERIAL_NAMES = ("floor", "ceiling", "wall_plain", "wall_noise", "wall_stripes", "wall_posters", "pillar",
                  "bay_wall", "bay_wall_outer", "bay_floor", "bay_pillar", "room_wall")
_LIGHT = np.array([0.35, 0.55, 0.76])  # fixed light direction (texture frame) for Lambert shading
_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def hash01(ix: np.ndarray, iy: np.ndarray, salt: int) -> np.ndarray:
    """Integer lattice (ix, iy) int64 + salt -> uniform floats in [0, 1) (splitmix64 finaliser)."""
    with np.errstate(over="ignore"):
        h = (ix.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
             ^ iy.astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)
             ^ np.uint64((salt * 0x165667B19E3779F9) & 0xFFFFFFFFFFFFFFFF))
        h ^= h >> np.uint64(30)
        h *= np.uint64(0xBF58476D1CE4E5B9)
        h ^= h >> np.uint64(27)
        h *= np.uint64(0x94D049BB133111EB)
        h ^= h >> np.uint64(31)
    return (h >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def value_noise(u: np.ndarray, v: np.ndarray, cell_m: float, salt: int) -> np.ndarray:
    """Smooth value noise in [0, 1) with lattice spacing ``cell_m`` (bilinear with smoothstep)."""
    x, y = u / cell_m, v / cell_m
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    fx, fy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
    ix, iy = x0.astype(np.int64), y0.astype(np.int64)
    a, b = hash01(ix, iy, salt), hash01(ix + 1, iy, salt)
    c, d = hash01(ix, iy + 1, salt), hash01(ix + 1, iy + 1, salt)
    return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy


def fbm(u: np.ndarray, v: np.ndarray, cell_m: float, salt: int, octaves: int = 3) -> np.ndarray:
    """Sum of value-noise octaves (halving cell size, halving amplitude), normalised to [0, 1)."""
    out, amp, total = np.zeros_like(u), 1.0, 0.0
    for o in range(octaves):
        out += amp * value_noise(u, v, cell_m / 2 ** o, salt + 7919 * o)
        total += amp
        amp *= 0.5
    return out / total


def surface_uv(p: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) points and normals (texture frame) -> (u, v) (N,) metres on the surface."""
    axis = np.argmax(np.abs(n), axis=1)
    u = np.where(axis == 0, p[:, 1], p[:, 0])
    v = np.where(axis == 2, p[:, 1], p[:, 2])
    return u, v


def _palette(k: np.ndarray, salt: int) -> np.ndarray:
    """Saturated colours (N, 3) in [0, 1] chosen by integer key k (a cosine palette over a hashed hue)."""
    h = hash01(k, np.zeros_like(k), salt)
    return 0.5 + 0.45 * np.cos(2.0 * np.pi * (h[:, None] + np.array([0.0, 0.33, 0.67])))


def _tiles(u, v, size_m, grout_m, salt, base, spread):
    iu, iv = np.floor(u / size_m).astype(np.int64), np.floor(v / size_m).astype(np.int64)
    tone = base + spread * (hash01(iu, iv, salt)[:, None] - 0.5)
    fu, fv = np.mod(u, size_m), np.mod(v, size_m)
    grout = (np.minimum(fu, size_m - fu) < grout_m / 2) | (np.minimum(fv, size_m - fv) < grout_m / 2)
    tone = tone * (0.9 + 0.2 * fbm(u, v, 0.2, salt + 1, 2))[:, None]
    tone[grout] = base * 0.45
    return tone


def _posters(u, v, salt, wall_rgb):
    """Posters on a grid of 1.6 m x 1.4 m cells; each poster shows a 3 x 2 grid of coloured blocks."""
    iu, iv = np.floor(u / 1.6).astype(np.int64), np.floor((v - 0.3) / 1.4).astype(np.int64)
    fu, fv = u / 1.6 - iu, (v - 0.3) / 1.4 - iv
    has = (hash01(iu, iv, salt) < 0.6) & (iv == 0)
    inside = has & (fu > 0.15) & (fu < 0.85) & (fv > 0.12) & (fv < 0.9)
    bu, bv = np.floor((fu - 0.15) / 0.7 * 3).astype(np.int64), np.floor((fv - 0.12) / 0.78 * 2).astype(np.int64)
    key = (iu * 131 + iv * 17 + bu * 5 + bv).astype(np.int64)
    out = wall_rgb.copy()
    out[inside] = _palette(key[inside], salt + 3)
    return out


def material_color(mat: np.ndarray, p: np.ndarray, n: np.ndarray, seed: int) -> np.ndarray:
    """Albedo (N, 3) float in [0, 1] of points ``p`` (N, 3) with normals ``n`` (N, 3), texture frame."""
    u, v = surface_uv(p, n)
    rgb = np.zeros((len(mat), 3))
    s = int(seed) * 1000
    for m in np.unique(mat):
        i = mat == m
        rgb[i] = _albedo(int(m), u[i], v[i], s)
    return np.clip(rgb, 0.0, 1.0)


def _albedo(m: int, u: np.ndarray, v: np.ndarray, s: int) -> np.ndarray:
    grey = lambda t: np.repeat(t[:, None], 3, axis=1)  # noqa: E731
    if m == FLOOR:
        return _tiles(u, v, 0.6, 0.02, s + 11, np.array([0.62, 0.58, 0.52]), 0.35)
    if m == CEILING:
        return _tiles(u, v, 1.2, 0.03, s + 12, np.array([0.85, 0.85, 0.82]), 0.1)
    if m == WALL_PLAIN:  # weak texture on purpose: almost uniform paint
        return np.array([0.80, 0.78, 0.72]) * (0.985 + 0.03 * value_noise(u, v, 1.0, s + 13))[:, None]
    if m == WALL_NOISE:
        t = fbm(u, v, 0.5, s + 14, 4)
        return np.array([0.35, 0.45, 0.60]) + np.outer(t - 0.5, [0.9, 0.7, 0.5])
    if m == WALL_STRIPES:
        band = np.floor(u / 0.35).astype(np.int64)
        t = hash01(band, np.zeros_like(band), s + 15)
        return grey(0.3 + 0.6 * t) * np.array([0.9, 0.8, 0.7]) * (0.85 + 0.3 * fbm(u, v, 0.25, s + 16, 2))[:, None]
    if m in (WALL_POSTERS, ROOM_WALL):
        base = np.array([0.72, 0.70, 0.62]) if m == WALL_POSTERS else np.array([0.60, 0.72, 0.66])
        wall = base * (0.8 + 0.4 * fbm(u, v, 0.6, s + 17 + m, 3))[:, None]
        return _posters(u, v, s + 18 + m, wall)
    if m in (PILLAR, BAY_PILLAR):
        t = fbm(u, v, 0.3, s + 19 + m, 3)
        lines = np.mod(v, 0.5) < 0.02
        out = grey(0.45 + 0.35 * t) * (np.array([1.0, 0.55, 0.2]) if m == BAY_PILLAR else 1.0)
        out[lines] *= 0.5
        return out
    if m in (BAY_WALL, BAY_WALL_OUTER):
        wall = np.array([0.5, 0.6, 0.75]) * (0.75 + 0.5 * fbm(u, v, 0.4, s + 20 + m, 3))[:, None]
        return _posters(u + 0.8, v, s + 21 + m, wall)
    if m == BAY_FLOOR:
        return _tiles(u, v, 0.4, 0.02, s + 22, np.array([0.75, 0.6, 0.2]), 0.6)
    return grey(np.full(len(u), 0.5))


def shade(albedo: np.ndarray, n_tex: np.ndarray) -> np.ndarray:
    """Lambert + ambient shading of albedo (N, 3) by texture-frame normals (N, 3) -> (N, 3) uint8."""
    lam = np.abs(n_tex[:, 0] * _LIGHT[0] + n_tex[:, 1] * _LIGHT[1] + n_tex[:, 2] * _LIGHT[2])
    return np.clip(np.round(255.0 * albedo * (0.55 + 0.45 * lam)[:, None]), 0, 255).astype(np.uint8)
