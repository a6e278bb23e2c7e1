"""Stitch stage, folded path (``stitch.levelling_remap`` "folded"; the default "regions" path,
``rigor.method.stitch_regions``, runs it only where each camera is needed): one remap per camera straight
from the fisheye into the *levelled* equirect (frame P), instead of stitching in the rig frame S and rotating
the equirect (``rigor.method.stitch`` + ``rigor.method.level.rotate_equirect``, kept as "two_pass").

The maps change with every frame's levelling rotation ``R_S_P``, so they are computed per frame on a coarse
grid (every ``s``-th pixel centre, ``s = floor(W stitch.coarse_step_deg / 360)``: full-size coordinate
``(j + 0.5) s - 0.5``, with one more sample on each side, wrapped in longitude and continued over the poles)
and upsampled with ``cv2.resize`` (bilinear, whose pixel-centre rule puts the coarse samples exactly there,
``cv2.convertMaps`` to fixed point for the remap); the padding is
cropped, so the ±180° seam and the poles interpolate like any other pixel. The maps are smooth inside a
lens's field; near and beyond its edge they are not (the projection's polynomial bends, and around the
camera's antipode neighbouring rays land on opposite sides of the image). Hence:

- the *edge of the field and the device masks* are not taken from the map but from a weight image in the
  fisheye (built once per calibration, :func:`build_folded`): the inverse-distance blend weight
  ``1 / max(rho, 1)`` where the pixel is within ``fov_deg / 2`` and not masked (255), else 0, stored as an
  extra uint8 channel (``255 min(1, rho_ref / rho)``, ``rho_ref`` the radius 25° inside the field edge, so
  the overlap, where the weights matter, is not clipped). It is remapped with the image: the weight is
  sampled exactly where the pixel is, with the same bilinear taps, and a tap on a device pixel brings in
  its weight 0;
- a coarse *trust* flag per camera: 1 where the ray is within ``fov_deg / 2 + TRUST_MARGIN_DEG`` of the
  axis, eroded by one coarse sample (so a coarse cell touching an untrusted sample has trust 0 at its
  corners), upsampled like the maps and multiplied into the weight: cells whose corners might be bent or
  wrapped never contribute.

Where both weights are 0 the pixel is black, as in the two-pass path. The result differs from the two-pass
path by one bilinear interpolation less (sharper) and by the coarse maps' error (measured in docs/bags.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rigor.config.capture_in import StitchConfig
from rigor.core.rig import RigCalibration
from rigor.geometry.equirect import equirect_pixels_to_dirs
from rigor.geometry.fisheye import FisheyeModel, project, unproject
from rigor.method.stitch import R_S_CAM0, equirect_size

TRUST_MARGIN_DEG = 3.0
REF_INSIDE_DEG = 25.0


@dataclass(frozen=True)
class FoldedStitch:
    """Per calibration: lenses, ``T_cam1_cam0`` (4, 4), sphere radius (m), weight images ``q`` (h, w) uint8 per
    camera and their scale ``c`` (weight = q c), the coarse grid's P-frame directions ``d_P`` (hc+2, wc+2, 3),
    ``size`` (W, H), ``step`` (px) and the FoV (deg)."""

    lenses: tuple[FisheyeModel, FisheyeModel]
    T_cam1_cam0: np.ndarray
    radius_m: float
    q: tuple[np.ndarray, np.ndarray]
    c: tuple[float, float]
    d_P: np.ndarray
    size: tuple[int, int]
    step: int
    fov_deg: float


def _weight_image(lens: FisheyeModel, mask: np.ndarray | None, fov_deg: float) -> tuple[np.ndarray, float]:
    """uint8 (h, w) blend weight of every fisheye pixel and its scale (module docstring)."""
    w, h = lens.size
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays, ok = unproject(lens, u, v)
    theta = np.arccos(np.clip(np.nan_to_num(rays[..., 2], nan=-1.0), -1, 1))
    ok &= theta <= np.radians(fov_deg) / 2
    if mask is not None:
        ok &= mask != 255
    off = 0 if lens.model == "equidistant" else 2
    rho = np.maximum(np.hypot(u - lens.intrinsics[off + 2], v - lens.intrinsics[off + 3]), 1.0)
    ring = ok & (theta >= np.radians(fov_deg / 2 - REF_INSIDE_DEG))
    rho_ref = float(rho[ring].min()) if ring.any() else 1.0
    q = np.where(ok, np.round(255 * np.minimum(1.0, rho_ref / rho)), 0).astype(np.uint8)
    # the blend is scale-free, but cv2.blendLinear divides by w0 + w1 + 1e-5: weights of order 1 (not 1 / rho,
    # ~0.002, which darkened every pixel by ~0.5 %)
    return q, 1.0 / 255.0


def coarse_step_px(width_px: int, cfg: StitchConfig) -> int:
    """The coarse grid's spacing in pixels of an equirect ``width_px`` wide: floor(W deg / 360), at least 1."""
    return max(1, int(width_px * cfg.coarse_step_deg / 360.0))


def build_folded(calib: RigCalibration, cfg: StitchConfig, masks: tuple = (None, None)) -> FoldedStitch:
    """The per-calibration part of the folded path; ``masks`` (h, w) uint8, 255 = not image, or None."""
    for lens, m in zip((calib.cam0.lens, calib.cam1.lens), masks):
        if m is not None and (m.shape[1], m.shape[0]) != tuple(lens.size):
            raise ValueError(f"device mask {m.shape[1]}x{m.shape[0]} does not match the camera {lens.size}")
    W, H = equirect_size(calib, cfg)
    s = coarse_step_px(W, cfg)
    wc, hc = -(-W // s), -(-H // s)
    j, i = np.meshgrid(np.arange(-1, wc + 1), np.arange(-1, hc + 1))
    d_P = equirect_pixels_to_dirs((j + 0.5) * s - 0.5, (i + 0.5) * s - 0.5, W, H)
    q0, c0 = _weight_image(calib.cam0.lens, masks[0], cfg.fov_deg)
    q1, c1 = _weight_image(calib.cam1.lens, masks[1], cfg.fov_deg)
    return FoldedStitch((calib.cam0.lens, calib.cam1.lens), calib.T_cam1_cam0, cfg.sphere_radius_m, (q0, q1),
                        (c0, c1), d_P, (W, H), s, cfg.fov_deg)


def _upsample(fs: FoldedStitch, a: np.ndarray) -> np.ndarray:
    """A coarse (hc+2, wc+2, ...) float32 array -> (H, W, ...) by bilinear resize and cropping the padding."""
    W, H = fs.size
    s = fs.step
    big = cv2.resize(a, (a.shape[1] * s, a.shape[0] * s), interpolation=cv2.INTER_LINEAR)
    return big[s:s + H, s:s + W]


def coarse_maps(fs: FoldedStitch, R_S_P: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per camera the coarse map (hc+2, wc+2, 2) float32 (fisheye u, v; -10 where untrusted) and its trust
    times the weight scale (hc+2, wc+2) float32 in {0, c}, for the levelling rotation ``R_S_P`` (3, 3)
    (P -> S)."""
    R_cam0_P = R_S_CAM0 @ np.asarray(R_S_P, dtype=np.float64)  # R_cam0_S = R_S_cam0
    d_cam0 = cv2.transform(fs.d_P, R_cam0_P)  # one SIMD pass over the 3-channel grid
    T = fs.T_cam1_cam0
    X1 = cv2.transform(d_cam0, np.hstack([fs.radius_m * T[:3, :3], T[:3, 3:]]))  # T_cam1_cam0 (r d_cam0)
    out = []
    kernel = np.ones((3, 3), np.uint8)
    for lens, X, c in zip(fs.lenses, (d_cam0, X1), fs.c):
        u, v, theta = project(lens, X)
        good = np.isfinite(u) & np.isfinite(v) & (theta <= np.radians(fs.fov_deg / 2 + TRUST_MARGIN_DEG))
        trust = cv2.erode(good.view(np.uint8), kernel, borderType=cv2.BORDER_REPLICATE).astype(np.float32)
        uv = cv2.merge([u.astype(np.float32), v.astype(np.float32)])
        uv[~good] = -10.0
        out.append((uv, trust * np.float32(c)))
    return out


def stitch_levelled(fs: FoldedStitch, img0: np.ndarray, img1: np.ndarray, R_S_P: np.ndarray,
                    out: np.ndarray | None = None) -> np.ndarray:
    """The levelled equirect (H, W, 3) uint8 in frame P from raw cam0 / cam1 images (h, w, 3) uint8, for
    ``R_S_P`` (3, 3) (P -> S: ``R_S_CAM0 R_P_cam0^T``), written into ``out`` (H, W, 3) uint8 contiguous when
    given (the stage's chunk array: no further copy)."""
    rs, ws = [], []
    for img, q, (uv, trust) in zip((img0, img1), fs.q, coarse_maps(fs, R_S_P)):
        m1, m2 = cv2.convertMaps(_upsample(fs, uv), None, cv2.CV_16SC2)
        src = cv2.cvtColor(img, cv2.COLOR_BGR2BGRA)
        src[..., 3] = q
        r = cv2.remap(src, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        w = cv2.extractChannel(r, 3).astype(np.float32)
        w *= _upsample(fs, trust)
        rs.append(r)
        ws.append(w)
    blended = cv2.blendLinear(rs[0], rs[1], ws[0], ws[1])
    return cv2.cvtColor(blended, cv2.COLOR_BGRA2BGR, dst=out)  # drops the weight channel, no reordering
