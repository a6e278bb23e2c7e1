"""``rigor export --format colmap``: a COLMAP model (``sparse/0``: cameras, images, points3D, rigs, frames) of
the run's four rendered views per panorama, written with pycolmap, plus the view images (``images/``).

One PINHOLE camera (every view shares the render geometry: square pixels, ``render.fov_deg``); image
``<pano>_v<view>.png`` with ``cam_from_world`` = the inverse of the run's ``T_world_cam`` (COLMAP's camera
axes are OpenCV's, as ours); points3D = the fused cloud (subsampled to ``max_points``, no tracks: the model
seeds Gaussian splatting or a later triangulation, it is not a bundle-adjusted model).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from rigor.geometry.poses import invert_pose
from rigor.pipeline.deliver.images import write_view_images
from rigor.pipeline.deliver.run_data import RunData

CAMERA_ID = 1


def subsample(n: int, max_points: int) -> np.ndarray:
    """Evenly spaced indices of at most ``max_points`` of ``n`` points (deterministic)."""
    if n <= max_points:
        return np.arange(n)
    return np.linspace(0, n - 1, max_points).round().astype(np.int64)


def build_model(run: RunData, max_points: int):
    """A ``pycolmap.Reconstruction`` of the run's views and cloud (see the module doc)."""
    import pycolmap

    rec = pycolmap.Reconstruction()
    w, h = run.size
    K = run.K
    cam = pycolmap.Camera(model="PINHOLE", width=w, height=h, params=[K[0, 0], K[1, 1], K[0, 2], K[1, 2]],
                          camera_id=CAMERA_ID)
    rec.add_camera_with_trivial_rig(cam)
    for g, T in enumerate(run.T_world_view):
        T_cam_world = invert_pose(T)
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(T_cam_world[:3, :3]), T_cam_world[:3, 3])
        rec.add_image_with_trivial_frame(pycolmap.Image(name=RunData.view_name(g), camera_id=CAMERA_ID,
                                                        image_id=g + 1), pose)
    for i in subsample(len(run.points), max_points):
        rec.add_point3D(run.points[i], pycolmap.Track(), run.colors[i].astype(np.uint8))
    return rec


def export_colmap(run: RunData, out: Path, max_points: int = 500_000, images: bool = True) -> dict:
    """Write ``out/sparse/0`` (binary model) and ``out/images/``; returns counts for the CLI."""
    rec = build_model(run, max_points)
    model = out / "sparse" / "0"
    model.mkdir(parents=True, exist_ok=True)
    rec.write(str(model))
    if images:
        write_view_images(run, out / "images")
    return {"images": rec.num_images(), "points3D": rec.num_points3D(), "model": str(model)}
