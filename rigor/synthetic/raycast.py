"""Ray-casting renderer of synthetic worlds (open3d ``RaycastingScene``, Embree BVH).

The static mesh goes into one scene, built once; the people of a given time go into a second, tiny scene
built per call, and the nearer hit wins. open3d casts in float32; every hit distance is then recomputed in
float64 against the hit triangle's plane, so ranges and depths are exact to ~1e-9 m, not ~1e-5 m.

Conventions: poses are camera/panorama-to-world 4x4 (``T_world_pano``, ``T_world_cam``); equirect
directions from :func:`rigor.geometry.equirect.equirect_dirs` (panorama frame x right, y down, z forward);
pinhole rays from :func:`rigor.geometry.camera.pixel_rays` (OpenCV); pinhole depth is z-depth; ranges are
metres along the unit ray; a miss is NaN (colour black, not a person).
"""
from __future__ import annotations

import functools

import numpy as np
import open3d as o3d

from rigor.geometry.camera import pixel_rays
from rigor.geometry.equirect import equirect_dirs
from rigor.synthetic.people import people_face_colors, people_mesh
from rigor.synthetic.textures import material_color, shade
from rigor.synthetic.worlds import World

_INVALID = np.uint32(0xFFFFFFFF)


def _scene(vertices: np.ndarray, triangles: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(triangles, dtype=np.uint32)))
    return scene


def _planes(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (F, 3) and plane offsets (F,) (n . x = c on triangle f), float64."""
    v = vertices[triangles]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return n, np.einsum("ij,ij->i", n, v[:, 0])


def _hits(scene, planes, origins, dirs) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,) float64 inf on miss, primitive id (N,) int64 -1 on miss), t refined in float64."""
    rays = np.empty((len(dirs), 6), dtype=np.float32)
    rays[:, :3] = origins
    rays[:, 3:] = dirs
    ans = scene.cast_rays(o3d.core.Tensor(rays))
    prim = ans["primitive_ids"].numpy()
    hit = prim != _INVALID
    idx = prim[hit].astype(np.int64)
    n, c = planes[0][idx], planes[1][idx]
    o, d = origins[hit], dirs[hit]
    t32 = ans["t_hit"].numpy()[hit].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t64 = (c - np.einsum("ij,ij->i", n, o)) / np.einsum("ij,ij->i", n, d)
    # grazing rays: keep open3d's value if the plane solve is ill-conditioned
    ok = np.isfinite(t64) & (np.abs(t64 - t32) < 1e-3 + 1e-4 * t32)
    t = np.full(len(origins), np.inf)
    t[hit] = np.where(ok, t64, t32)
    out = np.full(len(origins), -1, dtype=np.int64)
    out[hit] = idx
    return t, out


def rotate_dirs(d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``d @ R.T`` for (N, 3) d; written out because numpy's matmul with a 3-wide inner dimension is slow."""
    return d[:, 0:1] * R[:, 0] + d[:, 1:2] * R[:, 1] + d[:, 2:3] * R[:, 2]


@functools.lru_cache(maxsize=8)
def equirect_dirs_flat(width: int, height: int) -> np.ndarray:
    """Cached, read-only ``equirect_dirs(width, height)`` flattened to (H W, 3) (panorama frame)."""
    d = equirect_dirs(width, height).reshape(-1, 3)
    d.setflags(write=False)
    return d


class Renderer:
    """Renders colour, range/depth and person masks of a :class:`World` at any time."""

    def __init__(self, world: World) -> None:
        self.world = world
        self._scene = _scene(world.vertices, world.triangles)
        self._planes = _planes(world.vertices, world.triangles)
        self._normals = self._planes[0]
        self._cos = np.cos(world.tex_yaw)
        self._sin = np.sin(world.tex_yaw)
        self._person_rgb = people_face_colors(len(world.people))  # per person triangle

    def cast(self, origins: np.ndarray, dirs: np.ndarray, time_s: float,
             static_only: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cast rays: origins (N, 3), unit dirs (N, 3), world frame, at capture time ``time_s``.

        Returns range (N,) float32 metres (NaN on miss), rgb (N, 3) uint8, person (N,) bool. With
        ``static_only`` people are ignored (what the static ground truth sees).
        """
        rng, rgb, person = self._cast(origins, dirs, time_s, static_only)
        return rng.astype(np.float32), rgb, person

    def _cast(self, origins, dirs, time_s, static_only=False, shading=True):
        """As :meth:`cast` with float64 range; ``shading=False`` leaves rgb black (depth-only queries)."""
        o = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.ascontiguousarray(dirs, dtype=np.float64).reshape(-1, 3)
        t, prim = _hits(self._scene, self._planes, o, d)
        person = np.zeros(len(o), dtype=bool)
        face_hit = None
        if self.world.people and not static_only:
            pv, pf, _ = people_mesh(self.world.people, time_s)
            planes = _planes(pv, pf)
            tp, pp = _hits(_scene(pv, pf), planes, o, d)
            person = tp < t
            t = np.where(person, tp, t)
            face_hit, person_normals = pp[person], planes[0][pp[person]]
        rgb = np.zeros((len(o), 3), dtype=np.uint8)
        if not shading:
            return np.where(np.isfinite(t), t, np.nan), rgb, person
        stat = np.isfinite(t) & ~person
        rgb[stat] = self._shade_static(prim[stat], o[stat] + t[stat, None] * d[stat], d[stat])
        if face_hit is not None and person.any():
            lam = np.abs(np.einsum("ij,ij->i", person_normals, d[person]))
            rgb[person] = np.round(self._person_rgb[face_hit] * (0.6 + 0.4 * lam)[:, None]).astype(np.uint8)
        return np.where(np.isfinite(t), t, np.nan), rgb, person

    def static_range(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Range (N,) float32 (inf on miss) of rays (N, 3) + unit (N, 3) against the static mesh only: no
        people, no shading, no float64 refinement (the cheap query for visibility)."""
        rays = np.empty((len(dirs), 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = dirs
        return self._scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()

    def surface_colors(self, prim: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Shaded texture colour (N, 3) uint8 of points (N, 3) on static triangles ``prim`` (N,), seen
        head-on (the shading depends only on the normal, so any viewer gives the same colour)."""
        return self._shade_static(prim, points, -self._normals[prim])

    def _shade_static(self, prim: np.ndarray, p: np.ndarray, d: np.ndarray) -> np.ndarray:
        n = self._normals[prim]
        n = np.where((np.einsum("ij,ij->i", n, d) > 0)[:, None], -n, n)  # face the viewer
        c, s = self._cos[prim], self._sin[prim]
        q = p - self.world.tex_origin[prim]
        # texture frame: R_z(-yaw) applied to points and normals
        q_loc = np.stack([c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1], q[:, 2]], axis=1)
        n_loc = np.stack([c * n[:, 0] + s * n[:, 1], -s * n[:, 0] + c * n[:, 1], n[:, 2]], axis=1)
        albedo = material_color(self.world.material[prim], q_loc, n_loc, self.world.seed)
        return shade(albedo, n_loc)

    def render_equirect(self, T_world_pano: np.ndarray, width: int, height: int,
                        time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Equirect panorama: rgb (H, W, 3) uint8, range_m (H, W) float32 (NaN miss), person (H, W) bool."""
        T = np.asarray(T_world_pano, dtype=np.float64)
        d = rotate_dirs(equirect_dirs_flat(int(width), int(height)), T[:3, :3])
        o = np.broadcast_to(T[:3, 3], d.shape)
        rng, rgb, person = self.cast(o, d, time_s)
        return rgb.reshape(height, width, 3), rng.reshape(height, width), person.reshape(height, width)

    def depth_pinhole(self, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int,
                      time_s: float) -> np.ndarray:
        """Z-depth (H, W) float32 (NaN miss) of a pinhole view, people included, without shading (the
        simulated predictor's ground truth; same numbers as :meth:`render_pinhole`)."""
        return self.render_pinhole(T_world_cam, K, width, height, time_s, shading=False)[1]

    def render_pinhole(self, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int,
                       time_s: float, shading: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pinhole view (OpenCV): rgb (H, W, 3) uint8, zdepth_m (H, W) float32 (NaN miss), person (H, W)."""
        T = np.asarray(T_world_cam, dtype=np.float64)
        rays = pixel_rays(np.asarray(K, dtype=np.float64), height, width).reshape(-1, 3)
        norm = np.linalg.norm(rays, axis=1)
        d = rotate_dirs(rays / norm[:, None], T[:3, :3])
        o = np.broadcast_to(T[:3, 3], d.shape)
        rng, rgb, person = self._cast(o, d, time_s, shading=shading)
        zdepth = (rng / norm).astype(np.float32)  # rays have z = 1: z = range / |ray|
        return rgb.reshape(height, width, 3), zdepth.reshape(height, width), person.reshape(height, width)

