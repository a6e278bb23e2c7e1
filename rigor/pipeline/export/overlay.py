"""overlay.png of ``rigor localize``: the plan, the registered wall slice, the trajectory and the start pose
in the map frame, so a person sees at a glance whether the walk fits the building."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def write_overlay(path: Path, walls: np.ndarray, resolution_m: float, slice_xy: np.ndarray, traj_xy: np.ndarray,
                  start_xy: np.ndarray, start_yaw_rad: float, title: str, init_xy: np.ndarray | None = None,
                  max_px: int = 1600) -> None:
    """Plan walls (rows from the bottom) in grey, slice points red, trajectory blue (initial alignment dashed
    grey when given), start pose as a green arrow; cropped to the walk + 3 m."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = np.vstack([slice_xy, traj_xy])
    lo = np.maximum(pts.min(0) - 3.0, 0.0)
    hi = np.minimum(pts.max(0) + 3.0, np.array(walls.shape[::-1]) * resolution_m)
    c0, r0 = (lo / resolution_m).astype(int)
    c1, r1 = np.ceil(hi / resolution_m).astype(int)
    crop = walls[r0:r1, c0:c1]
    f = max(1, int(np.ceil(max(crop.shape) / max_px)))
    h, w = crop.shape[0] // f * f, crop.shape[1] // f * f
    small = crop[:h, :w].reshape(h // f, f, w // f, f).any(axis=(1, 3))
    fig, ax = plt.subplots(figsize=(12, 12 * max(small.shape[0], 1) / max(small.shape[1], 1) + 0.8), dpi=110)
    ax.imshow(np.where(small, 0.35, 1.0), cmap="gray", vmin=0, vmax=1, origin="lower", interpolation="nearest",
              extent=(c0 * resolution_m, (c0 + w) * resolution_m, r0 * resolution_m, (r0 + h) * resolution_m))
    ax.scatter(slice_xy[:, 0], slice_xy[:, 1], s=0.6, c="tab:red", alpha=0.6, label="wall slice (registered)")
    if init_xy is not None:
        ax.plot(init_xy[:, 0], init_xy[:, 1], "--", c="0.55", lw=1.0, label="trajectory, initial pose only")
    ax.plot(traj_xy[:, 0], traj_xy[:, 1], "-", c="tab:blue", lw=1.5, label="trajectory")
    ax.annotate("", xy=start_xy + 1.5 * np.array([np.cos(start_yaw_rad), np.sin(start_yaw_rad)]), xytext=start_xy,
                arrowprops={"arrowstyle": "->", "color": "tab:green", "lw": 2.5})
    ax.plot(*start_xy, "o", c="tab:green", ms=7, label="initial pose")
    ax.set_xlabel("x (m, plan frame)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
