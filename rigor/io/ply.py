"""Binary little-endian PLY point clouds: float32 x y z + uchar red green blue (the output contract).

Written with numpy directly (deterministic bytes for the same input; no open3d needed).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from rigor.errors import RigorError

_VERTEX = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])


def write_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None) -> None:
    """Write (N, 3) points and optional (N, 3) uint8 colours; atomic replace of ``path``."""
    path = Path(path)
    points = np.asarray(points)
    n = len(points)
    v = np.zeros(n, dtype=_VERTEX)
    v["x"], v["y"], v["z"] = points[:, 0], points[:, 1], points[:, 2]
    if colors is not None:
        c = np.asarray(colors, dtype=np.uint8)
        v["red"], v["green"], v["blue"] = c[:, 0], c[:, 1], c[:, 2]
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {n}\n"
              "property float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n")
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(v.tobytes())
    tmp.replace(path)


def read_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a PLY written by :func:`write_ply` (or any float xyz [+ uchar rgb] vertex PLY, binary LE or
    ASCII, via open3d as a fallback). Returns (N, 3) float64 points and (N, 3) uint8 colours or None."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RigorError(f"{path}: cannot read point cloud ({exc.strerror})") from exc
    end = data.find(b"end_header\n")
    header = data[: end].decode("ascii", errors="replace") if end > 0 else ""
    expected = ("format binary_little_endian 1.0" in header and "property float x" in header
                and "property uchar red" in header and header.count("property") == 6)
    if expected:
        n = int(header.split("element vertex")[1].split()[0])
        body = data[end + len(b"end_header\n"):]
        if len(body) < n * _VERTEX.itemsize:
            raise RigorError(f"{path}: truncated point cloud ({len(body)} bytes for {n} points)")
        v = np.frombuffer(body, dtype=_VERTEX, count=n)
        pts = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
        return pts, np.stack([v["red"], v["green"], v["blue"]], axis=1)
    import open3d as o3d

    pcd = o3d.io.read_point_cloud(str(path))
    if len(pcd.points) == 0:
        raise RigorError(f"{path}: no points could be read")
    cols = (np.asarray(pcd.colors) * 255).round().astype(np.uint8) if pcd.has_colors() else None
    return np.asarray(pcd.points), cols
