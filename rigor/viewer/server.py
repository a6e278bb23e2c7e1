"""Serve a :class:`ViewerScene` with viser (a local web server; the browser renders with three.js).

Scene nodes (queried by name in the tests): ``/cloud``, ``/cameras/NNNNN`` (at most ``max_cameras``, evenly
spaced), ``/loops/accepted`` and ``/loops/rejected`` (line segments), ``/plan`` (an image on the floor).
"""
from __future__ import annotations

import numpy as np

from rigor.geometry.gravity import points_to_plane, up_vector
from rigor.geometry.so3 import quat_xyzw_from_matrix
from rigor.viewer.scene import ViewerScene

FOV_RAD = np.radians(72.1)   # view 0's vertical field of view at 95° horizontal, 3:2 (docs/conventions.md)
ASPECT = 1.5


def _wxyz(R: np.ndarray) -> np.ndarray:
    x, y, z, w = quat_xyzw_from_matrix(R)
    return np.array([w, x, y, z])


def build_scene(server, scene: ViewerScene, max_cameras: int = 300, point_size_m: float = 0.05) -> None:
    """Add ``scene``'s nodes to a ``viser.ViserServer``."""
    api = server.scene
    up = up_vector(scene.frame)
    api.set_up_direction(tuple(float(v) for v in up))
    api.add_point_cloud("/cloud", scene.points, scene.colors, point_size=point_size_m, point_shape="rounded")
    T = scene.T_world_cam
    span = float(np.ptp(points_to_plane(T[:, :3, 3], scene.frame)[0], axis=0).max()) if len(T) else 1.0
    step = max(1, -(-len(T) // max_cameras))
    for i in range(0, len(T), step):
        api.add_camera_frustum(f"/cameras/{i:05d}", fov=float(FOV_RAD), aspect=ASPECT, scale=max(span / 60, 0.05),
                               color=(31, 119, 180), wxyz=_wxyz(T[i, :3, :3]), position=T[i, :3, 3])
    edges = (("accepted", scene.accepted, (44, 160, 44)), ("rejected", ~scene.accepted, (214, 39, 40)))
    for name, sel, colour in edges:
        if sel.any():
            api.add_line_segments(f"/loops/{name}", scene.loops[sel], colour, thickness=4, thickness_units="screen")
    if scene.plan is not None:
        add_plan(api, scene)
    look_from_above(server, scene, up, span)


def look_from_above(server, scene: ViewerScene, up: np.ndarray, span_m: float) -> None:
    """The browser's first camera: over the trajectory's middle, looking down on it at about 55°."""
    if not len(scene.T_world_cam):
        return
    centre = np.median(scene.T_world_cam[:, :3, 3], axis=0)
    side = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    eye = centre + up * 0.9 * span_m + side / np.linalg.norm(side) * 0.6 * span_m
    server.initial_camera.position = tuple(float(v) for v in eye)
    server.initial_camera.look_at = tuple(float(v) for v in centre)
    server.initial_camera.up = tuple(float(v) for v in up)


def add_plan(api, scene: ViewerScene) -> None:
    """The floor plan as an image lying on the floor (z-up frame, bottom-left pixel at world (0, 0)), just
    under the lowest camera's floor."""
    H, W = scene.plan.shape
    r = scene.plan_resolution_m
    rgb = np.repeat(scene.plan[..., None], 3, axis=2)
    floor = float(np.percentile(scene.points[:, 2], 2)) if len(scene.points) else 0.0
    api.add_image("/plan", rgb, render_width=W * r, render_height=H * r,
                  position=((W - 1) * r / 2, (H - 1) * r / 2, floor - 0.02))


def serve(scene: ViewerScene, host: str = "127.0.0.1", port: int = 8080, **kw):
    """Start a viser server holding ``scene``; returns it (``server.stop()`` ends it)."""
    import viser

    server = viser.ViserServer(host=host, port=port, verbose=False)
    build_scene(server, scene, **kw)
    return server
