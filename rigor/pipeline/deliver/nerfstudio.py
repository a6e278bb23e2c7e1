"""``rigor export --format nerfstudio``: ``transforms.json`` + ``images/`` (+ ``masks/``) + ``sparse_pc.ply`` in
nerfstudio's dataset convention, four views per panorama.

nerfstudio's cameras use OpenGL axes (x right, y up, z backwards: the camera looks along -z) and
``transform_matrix`` is camera-to-world, so each view's ``T_world_cam`` (OpenCV: y down, z forward) is
right-multiplied by ``diag(1, -1, -1, 1)``. Intrinsics are shared (``fl_x, fl_y, cx, cy, w, h``, PINHOLE =
``camera_model: OPENCV`` with zero distortion); ``mask_path`` images are 255 where a pixel is static;
``ply_file_path`` seeds splatfacto with the fused cloud (same world frame as the poses).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rigor.io.ply import write_ply
from rigor.pipeline.deliver.colmap import subsample
from rigor.pipeline.deliver.images import write_view_images
from rigor.pipeline.deliver.run_data import RunData

OPENCV_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])  # camera axes: (x, y, z)_cv = (x, -y, -z)_gl


def opencv_to_nerfstudio(T_world_cam: np.ndarray) -> np.ndarray:
    """(…, 4, 4) camera-to-world with OpenCV camera axes -> nerfstudio's OpenGL camera axes (same world)."""
    return np.asarray(T_world_cam, dtype=np.float64) @ OPENCV_TO_OPENGL


def nerfstudio_to_opencv(transform_matrix: np.ndarray) -> np.ndarray:
    """Inverse of :func:`opencv_to_nerfstudio` (the diagonal flip is its own inverse)."""
    return np.asarray(transform_matrix, dtype=np.float64) @ OPENCV_TO_OPENGL


def transforms_doc(run: RunData, with_masks: bool) -> dict:
    """The transforms.json document (see the module doc)."""
    w, h = run.size
    K = run.K
    frames = []
    for g, T in enumerate(run.T_world_view):
        name = RunData.view_name(g)
        f = {"file_path": f"images/{name}", "transform_matrix": opencv_to_nerfstudio(T).tolist(),
             "timestamp_s": float(run.times_s[g])}
        if with_masks:
            f["mask_path"] = f"masks/{name}"
        frames.append(f)
    return {"camera_model": "OPENCV", "fl_x": float(K[0, 0]), "fl_y": float(K[1, 1]), "cx": float(K[0, 2]),
            "cy": float(K[1, 2]), "w": int(w), "h": int(h), "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
            "ply_file_path": "sparse_pc.ply", "frames": frames}


def export_nerfstudio(run: RunData, out: Path, max_points: int = 500_000) -> dict:
    """Write ``out/transforms.json``, ``out/images/``, ``out/masks/`` (when the run has masks) and
    ``out/sparse_pc.ply``; returns counts for the CLI."""
    out.mkdir(parents=True, exist_ok=True)
    n_masks = write_view_images(run, out / "images", out / "masks")
    doc = transforms_doc(run, with_masks=n_masks == len(run.T_world_view))
    idx = subsample(len(run.points), max_points)
    write_ply(out / "sparse_pc.ply", run.points[idx].astype(np.float32), run.colors[idx])
    (out / "transforms.json").write_text(json.dumps(doc, indent=1))
    return {"frames": len(doc["frames"]), "masks": n_masks, "points": int(len(idx))}
