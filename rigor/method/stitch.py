"""Stitch stage: one equirect from the two fisheye images of the rig (reference stage A).

Frames: the equirect is first made in the rig's *stitch frame* S, the nominal upright frame of the rig:
cam0's sensor is mounted upside down, so ``R_S_cam0 = diag(-1, -1, 1)`` (the 180° sensor rotation about
the optical axis); S has the panorama axes of ``rigor.geometry.equirect`` (x right, y down, z forward =
cam0's optical axis) when the rig is held upright. Levelling (``rigor.method.level``) then rotates S into the
gravity-aligned panorama frame P.

Maps (built once per calibration, :func:`build_maps`): every equirect pixel's direction d_S goes to cam0 as
``R_cam0_S d_S`` and to cam1 through the point on a ``sphere_radius_m`` sphere about cam0,
``T_cam1_cam0 (r d_cam0)``, with ``T_cam1_cam0 = T_cam1_imu T_cam0_imu^-1``. A camera covers a pixel when the
ray is within half its ``fov_deg`` of the optical axis, lands inside the image and not on its device mask
(255 = not image, looked up at the nearest pixel; the lens edge is the mask's edge, so a bilinear tap
there may take in a device pixel — the blend weights are smallest there). Where both cover a pixel
they are blended with inverse-distance weights ``1 / max(rho, 1)``, ``rho`` the pixel's distance from
that camera's principal point (the centre of a fisheye is its sharpest part); uncovered pixels are black.
Equirect size: ``W = max(1024, 2 min(w0, w1))``, ``H = W / 2`` unless ``stitch.width_px`` is set.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rigor.config.capture_in import StitchConfig
from rigor.core.rig import RigCalibration
from rigor.geometry.equirect import equirect_dirs
from rigor.geometry.fisheye import FisheyeModel, project

VERSION = "2"  # 2: the regions path is the default; the folded blend no longer darkens by 0.5 %
CONFIG_SECTIONS = ("stitch",)
R_S_CAM0 = np.diag([-1.0, -1.0, 1.0])  # cam0 sensor -> stitch frame: the 180° mount rotation
MIN_WIDTH_PX = 1024


@dataclass(frozen=True)
class StitchMaps:
    """Remap tables of one calibration: fixed-point maps per camera (cv2.convertMaps of float maps (H, W)),
    blend weights ``w0``, ``w1`` (H, W) float32 summing to 1 where covered (0 elsewhere), ``size`` (W, H)."""

    size: tuple[int, int]
    maps0: tuple[np.ndarray, np.ndarray]
    maps1: tuple[np.ndarray, np.ndarray]
    w0: np.ndarray
    w1: np.ndarray

    @property
    def coverage(self) -> np.ndarray:
        """(H, W) bool: pixels seen by at least one camera."""
        return (self.w0 + self.w1) > 0


def equirect_size(calib: RigCalibration, cfg: StitchConfig) -> tuple[int, int]:
    """(W, H) of the stitched equirect (module docstring)."""
    w = cfg.width_px or max(MIN_WIDTH_PX, 2 * min(calib.cam0.lens.size[0], calib.cam1.lens.size[0]))
    w += w % 2
    return w, w // 2


def _camera_map(lens: FisheyeModel, X: np.ndarray, mask: np.ndarray | None, fov_deg: float):
    """Float maps (H, W) of points/rays X (H, W, 3) in this camera's frame, and inverse-distance weights
    (0 where the camera does not see the ray)."""
    u, v, theta = project(lens, X)
    w, h = lens.size
    ok = np.isfinite(u) & (theta <= np.radians(fov_deg) / 2) & (u >= 0) & (v >= 0) & (u <= w - 1) & (v <= h - 1)
    if mask is not None:
        good = mask != 255
        iu = np.clip(np.round(np.nan_to_num(u)), 0, w - 1).astype(np.int64)
        iv = np.clip(np.round(np.nan_to_num(v)), 0, h - 1).astype(np.int64)
        ok &= good[iv, iu]
    off = 0 if lens.model == "equidistant" else 2
    cx, cy = lens.intrinsics[off + 2], lens.intrinsics[off + 3]
    rho = np.hypot(np.nan_to_num(u) - cx, np.nan_to_num(v) - cy)
    weight = np.where(ok, 1.0 / np.maximum(rho, 1.0), 0.0)
    mx = np.where(ok, u, -10.0).astype(np.float32)
    my = np.where(ok, v, -10.0).astype(np.float32)
    return cv2.convertMaps(mx, my, cv2.CV_16SC2), weight


def build_maps(calib: RigCalibration, cfg: StitchConfig, masks: tuple[np.ndarray | None, np.ndarray | None]
               = (None, None)) -> StitchMaps:
    """The remap tables and blend weights of ``calib`` (module docstring); ``masks`` (h, w) uint8 per camera,
    255 = not image, at the calibration's resolution (None = every pixel is image)."""
    for lens, m in zip((calib.cam0.lens, calib.cam1.lens), masks):
        if m is not None and (m.shape[1], m.shape[0]) != tuple(lens.size):
            raise ValueError(f"device mask {m.shape[1]}x{m.shape[0]} does not match the camera {lens.size}")
    W, H = equirect_size(calib, cfg)
    d_S = equirect_dirs(W, H)
    d_cam0 = d_S @ R_S_CAM0  # R_cam0_S = R_S_cam0^T = R_S_cam0
    T = calib.T_cam1_cam0
    X1 = (cfg.sphere_radius_m * d_cam0) @ T[:3, :3].T + T[:3, 3]
    maps0, w0 = _camera_map(calib.cam0.lens, d_cam0, masks[0], cfg.fov_deg)
    maps1, w1 = _camera_map(calib.cam1.lens, X1, masks[1], cfg.fov_deg)
    total = w0 + w1
    with np.errstate(invalid="ignore", divide="ignore"):
        a0 = np.where(total > 0, w0 / total, 0.0).astype(np.float32)
        a1 = np.where(total > 0, w1 / total, 0.0).astype(np.float32)
    return StitchMaps((W, H), maps0, maps1, a0, a1)


def remap_pair(maps: StitchMaps, img0: np.ndarray, img1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two fisheye images (h, w, 3) uint8 remapped to the equirect (H, W, 3) uint8 (bilinear)."""
    r0 = cv2.remap(img0, *maps.maps0, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    r1 = cv2.remap(img1, *maps.maps1, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    return r0, r1


def stitch(maps: StitchMaps, img0: np.ndarray, img1: np.ndarray) -> np.ndarray:
    """The stitched equirect (H, W, 3) uint8 in the stitch frame S from raw cam0 / cam1 images."""
    r0, r1 = remap_pair(maps, img0, img1)
    return cv2.blendLinear(r0, r1, maps.w0, maps.w1)
