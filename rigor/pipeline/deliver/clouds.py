"""``rigor export --format las|laz|e57``: the fused cloud (``reconstruction.ply``) for CloudCompare and BIM
tools, in the run's frame and units (metres when the predictor is metric or the scale was set from the camera
height).

LAS/LAZ (laspy; LAZ compressed by lazrs): point format 2 (x, y, z + 16-bit RGB = 8-bit colour x 257),
scale 1 mm on every axis, offsets = the cloud's minimum floored to whole metres, so the int32 coordinates
stay small and exact to the millimetre. E57 (pye57): one scan of cartesian float64 coordinates and 8-bit
colours.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from rigor.io.ply import read_ply
from rigor.pipeline.deliver.run_data import ExportError

LAS_SCALE_M = 0.001
LAS_POINT_FORMAT = 2


def las_offsets(points: np.ndarray) -> np.ndarray:
    """(3,) offsets of a LAS header: the minimum of ``points`` (M, 3) floored to whole metres."""
    return np.floor(np.min(points, axis=0))


def write_las(path: Path, points: np.ndarray, colors: np.ndarray) -> None:
    """LAS or LAZ (by the suffix) of ``points`` (M, 3) metres and ``colors`` (M, 3) uint8."""
    import laspy

    if len(points) == 0:
        raise ExportError(f"{path}: the run's cloud is empty; nothing to export")
    header = laspy.LasHeader(point_format=LAS_POINT_FORMAT, version="1.2")
    header.scales = np.full(3, LAS_SCALE_M)
    header.offsets = las_offsets(points)
    las = laspy.LasData(header)
    las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
    rgb = colors.astype(np.uint16) * 257
    las.red, las.green, las.blue = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    if path.suffix.lower() == ".laz":
        las.write(str(path), laz_backend=laspy.LazBackend.Lazrs)
    else:
        las.write(str(path))


def write_e57(path: Path, points: np.ndarray, colors: np.ndarray) -> None:
    """E57 with one scan named ``rigor`` of ``points`` (M, 3) metres and ``colors`` (M, 3) uint8."""
    import pye57

    if len(points) == 0:
        raise ExportError(f"{path}: the run's cloud is empty; nothing to export")
    path.unlink(missing_ok=True)
    e57 = pye57.E57(str(path), mode="w")
    try:
        e57.write_scan_raw({"cartesianX": points[:, 0].astype(np.float64), "cartesianY": points[:, 1].astype(np.float64),
                            "cartesianZ": points[:, 2].astype(np.float64), "colorRed": colors[:, 0].astype(np.uint8),
                            "colorGreen": colors[:, 1].astype(np.uint8), "colorBlue": colors[:, 2].astype(np.uint8)},
                           name="rigor")
    finally:
        e57.close()


def export_cloud(run_dir: Path, out: Path, fmt: str) -> dict:
    """Write ``out/reconstruction.<fmt>`` (fmt las, laz or e57) from ``run_dir/reconstruction/reconstruction.ply``;
    returns what was written."""
    ply = Path(run_dir) / "reconstruction" / "reconstruction.ply"
    if not ply.is_file():
        raise ExportError(f"{ply}: not found; is {run_dir} a finished run directory (rigor run ... --out)?")
    points, colors = read_ply(ply)
    colors = np.zeros((len(points), 3), np.uint8) if colors is None else np.asarray(colors, np.uint8)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"reconstruction.{fmt}"
    (write_e57 if fmt == "e57" else write_las)(path, np.asarray(points, np.float64), colors)
    return {"file": str(path), "points": int(len(points))}
