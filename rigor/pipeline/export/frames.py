"""``frames.tum``: a pose for every source frame (the benchmark wants one per camera frame, ~30 Hz), not
only per panorama (``trajectory.tum``, ~3 Hz).

Frames are the capture's ``frame_timestamps_s`` (every image of a video or bag, or the TUM times a synthetic
capture lists), else the panoramas themselves. Each row is ``T_world_body`` by SE(3) interpolation between
the panorama poses (:func:`rigor.geometry.interpolate.interpolate_poses`: slerp + linear), with the body frame
the capture names (``Capture.body_frame``, ``T_pano_body`` from each panorama's ``R_pano_body``) or else the
panorama frame. Beyond the first and last panorama a frame is answered only within half a panorama interval
(that end's pose held); frames further out get no row, and the header says how many.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rigor.geometry.interpolate import interpolate_poses
from rigor.io.capture import Capture
from rigor.io.tum import Trajectory, write_tum


@dataclass(frozen=True)
class FramePoses:
    """``times_s`` (F,) float64 and ``T_world_body`` (F, 4, 4) float64 of the frames that got a pose;
    ``frame`` names the body frame; ``n_dropped`` frames lay beyond the panoramas' span."""

    times_s: np.ndarray
    T_world_body: np.ndarray
    frame: str
    n_dropped: int


def body_poses(capture: Capture, T_world_pano: np.ndarray) -> np.ndarray:
    """``T_world_body`` (P, 4, 4) = ``T_world_pano @ T_pano_body`` per panorama (``T_world_pano`` (P, 4, 4));
    a panorama without ``R_pano_body`` (or a capture without ``body_frame``) keeps its panorama pose."""
    out = np.array(T_world_pano, dtype=np.float64, copy=True)
    if capture.body_frame is None:
        return out
    for i, pano in enumerate(capture.panoramas):
        if pano.R_pano_body is not None:
            out[i, :3, :3] = out[i, :3, :3] @ np.asarray(pano.R_pano_body, dtype=np.float64).reshape(3, 3)
    return out


def frame_poses(capture: Capture, T_world_pano: np.ndarray) -> FramePoses:
    """The pose of every source frame of ``capture`` from the panorama poses ``T_world_pano`` (P, 4, 4)."""
    ts = capture.timestamps()
    query = ts if capture.frame_timestamps_s is None else np.asarray(capture.frame_timestamps_s, np.float64)
    half = 0.5 * float(np.median(np.diff(ts))) if len(ts) > 1 else 0.0
    T, valid = interpolate_poses(ts, body_poses(capture, T_world_pano), query, max_extrapolation_s=half)
    frame = capture.body_frame or "pano"
    return FramePoses(query[valid].copy(), T[valid], frame, int(np.count_nonzero(~valid)))


def write_frames_tum(path: Path, capture: Capture, T_world_pano: np.ndarray) -> FramePoses:
    """Write ``frames.tum`` (header: the body frame, the frame source, frames without a pose)."""
    fp = frame_poses(capture, T_world_pano)
    source = "panoramas" if capture.frame_timestamps_s is None else "frame_timestamps_s"
    what = "panorama frame (y down)" if fp.frame == "pano" else f"body frame {fp.frame}"
    header = (f"timestamp tx ty tz qx qy qz qw  (T_world_body, {what}; one row per source frame from the "
              f"capture's {source}; SE(3)-interpolated between panoramas; {fp.n_dropped} frames beyond the "
              "panoramas' span by more than half an interval have no row)")
    write_tum(path, Trajectory(fp.times_s, fp.T_world_body), header=header)
    return fp
