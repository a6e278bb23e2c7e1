"""The ``Capture`` model: the one description of an input sequence that every later stage reads.

No stage parses file names: readers (``rigor.io.readers``) build a ``Capture`` once. A synthetic capture
(written by ``rigor synth``) is a folder with ``capture.json``::

    {"format": "rigor.capture/1",
     "equirect_size": [W, H],
     "panoramas": [{"index": 0, "timestamp_s": 10000.0, "file": "panoramas/000000_10000.000000.png"}, ...],
     "ground_truth": {                        # only for synthetic captures
        "trajectory": "gt/trajectory.tum",    # T_world_pano per panorama (TUM, z-up world)
        "cloud": "gt/cloud.ply",
        "depth_dir": "gt/depth",              # {index:06d}.png, uint16 millimetres of ray *range*, 0 = no hit
        "mask_dir": "gt/masks",               # {index:06d}.png, uint8, 255 = person (suppress)
        "world": {...}}}                      # parameters that rebuild the world (rigor.synthetic)
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

CAPTURE_FORMAT = "rigor.capture/1"
DEPTH_UNIT_M = 0.001
_LATER_CAPTURE_FIELDS = ("frame_timestamps_s", "body_frame")


class Panorama(BaseModel):
    """One equirect panorama of a capture."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    index: int = Field(description="0-based position in the capture, strictly increasing")
    timestamp_s: float = Field(description="capture time in seconds (float64)")
    file: str = Field(description="image path relative to the capture root (or absolute)")
    frame_index: int | None = Field(default=None, description="frame number in a video source, if any")
    R_pano_body: tuple[float, ...] | None = Field(
        default=None, description="row-major 3x3 rotation from the capture's body frame (Capture.body_frame) into "
        "this panorama's gravity-aligned frame (levelling and stitch rotation); None = the panorama frame itself")


class GroundTruth(BaseModel):
    """Where a synthetic capture keeps its ground truth (paths relative to the capture root)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    trajectory: str = Field(description="TUM file of T_world_pano per panorama")
    cloud: str = Field(description="PLY of the static surfaces seen from the trajectory")
    depth_dir: str = Field(description="folder of uint16 mm range images, {index:06d}.png")
    mask_dir: str = Field(description="folder of uint8 person masks, {index:06d}.png, 255 = person")
    world: dict[str, Any] = Field(default_factory=dict, description="parameters that rebuild the world")


class Capture(BaseModel):
    """A sequence of gravity-aligned equirect panoramas with timestamps."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    root: str = Field(description="folder the relative paths are resolved against")
    source: str = Field(default="folder", description="folder | video | synthetic | bag (stitched from a ROS 2 bag)")
    video: str | None = Field(default=None, description="video file, when source == 'video'")
    equirect_size: tuple[int, int] = Field(description="(width, height) of every panorama, width = 2 height")
    panoramas: tuple[Panorama, ...] = Field(description="panoramas in time order")
    ground_truth: GroundTruth | None = Field(default=None, description="present for synthetic captures")
    frame_timestamps_s: tuple[float, ...] | None = Field(
        default=None, description="time of every source frame (video or camera frame), strictly increasing; "
        "None = only the panoramas' own timestamps")
    body_frame: str | None = Field(
        default=None, description="name of the rig's body frame the per-panorama R_pano_body refer to (e.g. "
        "'cam0' for a dual-fisheye bag); None = the panorama frame is the body frame")

    @property
    def n_panoramas(self) -> int:
        return len(self.panoramas)

    def path_of(self, pano: Panorama) -> Path:
        p = Path(pano.file)
        return p if p.is_absolute() else Path(self.root) / p

    def gt_path(self, rel: str) -> Path:
        return Path(self.root) / rel

    def timestamps(self) -> np.ndarray:
        return np.array([p.timestamp_s for p in self.panoramas], dtype=np.float64)

    def digest(self) -> str:
        """Content key of the capture: sha256 over the manifest and every image's bytes."""
        h = hashlib.sha256()
        h.update(json.dumps(self._manifest_for_digest(), sort_keys=True).encode())
        for pano in self.panoramas:
            if self.source != "video":
                h.update(self.path_of(pano).read_bytes())
        if self.video:
            h.update(Path(self.video).read_bytes())
        return h.hexdigest()

    def _manifest_for_digest(self) -> dict:
        """The manifest as hashed: optional fields added later are left out while unset, so the keys of
        captures that do not use them stay what they were."""
        doc = self.model_dump(exclude={"root"})
        for key in _LATER_CAPTURE_FIELDS:
            if doc.get(key) is None:
                doc.pop(key, None)
        for pano in doc["panoramas"]:
            if pano.get("R_pano_body") is None:
                pano.pop("R_pano_body", None)
        return doc

    def save(self, path: Path) -> None:
        """Write ``capture.json`` (paths stay relative to ``root``)."""
        doc = {"format": CAPTURE_FORMAT, **self.model_dump(exclude={"root"}, exclude_none=True)}
        Path(path).write_text(json.dumps(doc, indent=1))


def load_gt_range(capture: Capture, index: int) -> np.ndarray:
    """Ground-truth range (metres along the ray) of panorama ``index``: (H, W) float32, NaN where no hit."""
    gt = _require_gt(capture)
    raw = cv2.imread(str(capture.gt_path(gt.depth_dir) / f"{index:06d}.png"), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise FileNotFoundError(f"missing ground-truth depth for panorama {index}")
    rng = raw.astype(np.float32) * DEPTH_UNIT_M
    rng[raw == 0] = np.nan
    return rng


def load_gt_mask(capture: Capture, index: int) -> np.ndarray:
    """Ground-truth person mask of panorama ``index``: (H, W) bool, True = person."""
    gt = _require_gt(capture)
    raw = cv2.imread(str(capture.gt_path(gt.mask_dir) / f"{index:06d}.png"), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise FileNotFoundError(f"missing ground-truth mask for panorama {index}")
    return raw > 127


def _require_gt(capture: Capture) -> GroundTruth:
    if capture.ground_truth is None:
        from rigor.errors import CaptureError

        raise CaptureError(f"capture at {capture.root} carries no ground truth (not a synthetic capture)")
    return capture.ground_truth
