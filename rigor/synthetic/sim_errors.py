"""The simulator's error model as small pure functions (docs/simulator.md).

Frames: poses are (N, 4, 4) float64 camera-to-frame, OpenCV cameras; ``up`` (3,) is the unit gravity-up
direction in that frame. Depth is z-depth (h, w). Randomness comes only from :func:`stream`, keyed by the
config seed, a purpose name and integers (view ids), so a prediction is a pure function of its inputs.
"""
from __future__ import annotations

import hashlib
from typing import Sequence

import cv2
import numpy as np
from scipy.special import ndtr

from rigor.config.simulator import SimulatorConfig
from rigor.geometry.so3 import so3_exp
from rigor.geometry.views import view_rotation

# E[((1-a)^2 + a^2)] over a ~ U(0, 1) is 2/3 per axis: bilinear upsampling of unit-variance knots keeps
# on average (2/3)^2 of the variance, so divide the field by 2/3 to restore unit std.
_BILINEAR_STD = 2.0 / 3.0


def stream(seed: int, purpose: str, ids: Sequence[int] = ()) -> np.random.Generator:
    """A numpy Generator that depends only on ``(seed, purpose, ids)`` (sha256 of their text)."""
    text = f"{int(seed)}|{purpose}|{','.join(str(int(i)) for i in ids)}"
    return np.random.default_rng(int.from_bytes(hashlib.sha256(text.encode()).digest()[:16], "little"))


def rot_about(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """(3, 3) rotation by ``angle_rad`` about the unit ``axis`` (right-handed)."""
    return so3_exp(np.asarray(axis, dtype=np.float64) * float(angle_rad))


def random_rotation(rng: np.random.Generator, angle_rad: float) -> np.ndarray:
    """(3, 3) rotation by exactly ``angle_rad`` about a uniformly random axis."""
    axis = rng.normal(size=3)
    return rot_about(axis / np.linalg.norm(axis), angle_rad)


def heading_rad(R_frame_cam: np.ndarray, view_index: int, up: np.ndarray) -> float:
    """Yaw of the panorama of a view about ``up``: angle of its forward axis in the horizontal plane."""
    fwd = (R_frame_cam @ view_rotation(view_index).T)[:, 2]
    e1 = np.cross(up, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 1e-6:
        e1 = np.cross(up, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    return float(np.arctan2(fwd @ e2, fwd @ e1))


def capture_bias(cfg: SimulatorConfig) -> tuple[float, float]:
    """Capture-wide drift biases ``(scale log/m, yaw rad/m)``: fixed magnitudes, signs drawn from the seed."""
    signs = np.where(stream(cfg.seed, "drift-bias").random(2) < 0.5, -1.0, 1.0)
    return (float(signs[0] * cfg.drift_bias_scale_per_m),
            float(signs[1] * np.radians(cfg.drift_bias_yaw_deg_per_m)))


def drift_run(T: np.ndarray, panos: np.ndarray, views: np.ndarray, up: np.ndarray, cfg: SimulatorConfig,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Apply a run's slow scale and yaw drift, accumulated along its path.

    ``T`` (n, 4, 4) poses of one contiguous run in the prediction frame, ``panos``/``views`` (n,) ints.
    The drift is anchored at the run's first panorama (no change there). At panorama k with path length
    s_k (m) and turned yaw psi_k (rad): yaw theta_k = w s_k + g psi_k and scale sigma_k = exp(rho s_k),
    with per-run rates rho, w ~ bias + N(0, sigma) and gain g ~ N(0, sigma_g). Centres integrate the GT
    increments rotated by R_up(theta) and scaled by sigma at mid-step; rotations become R_up(theta_k) R.
    All views of a panorama share its drift, so the rig stays intact. Returns (poses, depth factors (n,)).
    """
    bias_s, bias_w = capture_bias(cfg)
    rho = bias_s + rng.normal(0.0, cfg.drift_scale_sigma_per_m)
    w = bias_w + rng.normal(0.0, np.radians(cfg.drift_yaw_sigma_deg_per_m))
    g = rng.normal(0.0, cfg.drift_turn_gain_sigma)
    order = [int(p) for p in dict.fromkeys(panos.tolist())]
    first = {p: int(np.flatnonzero(panos == p)[0]) for p in order}
    centres = np.stack([T[first[p], :3, 3] for p in order])
    heads = np.array([heading_rad(T[first[p], :3, :3], int(views[first[p]]), up) for p in order])
    steps = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    psi = np.concatenate([[0.0], np.cumsum(np.angle(np.exp(1j * np.diff(heads))))])
    theta = w * s + g * psi
    sigma = np.exp(rho * s)
    new_c = centres.copy()
    for k in range(1, len(order)):
        mid_t, mid_s = 0.5 * (theta[k] + theta[k - 1]), 0.5 * (s[k] + s[k - 1])
        new_c[k] = new_c[k - 1] + np.exp(rho * mid_s) * rot_about(up, mid_t) @ (centres[k] - centres[k - 1])
    out = T.copy()
    factors = np.ones(len(T))
    for k, p in enumerate(order):
        idx = panos == p
        out[idx, :3, :3] = rot_about(up, theta[k]) @ T[idx, :3, :3]
        out[idx, :3, 3] = new_c[k]
        factors[idx] = sigma[k]
    return out, factors


def pose_noise(T: np.ndarray, cfg: SimulatorConfig, rng: np.random.Generator, skip_first: bool = True) -> np.ndarray:
    """Small independent per-view rotation (deg per axis) and centre (m per axis) noise; view 0 kept."""
    out = T.copy()
    for i in range(1 if skip_first else 0, len(T)):
        omega = rng.normal(0.0, np.radians(cfg.pose_noise_rot_deg), 3)
        out[i, :3, :3] = so3_exp(omega) @ T[i, :3, :3]
        out[i, :3, 3] = T[i, :3, 3] + rng.normal(0.0, cfg.pose_noise_center_m, 3)
    return out


def pano_propensity(cfg: SimulatorConfig, pano: int) -> float:
    """Per-panorama break propensity z ~ N(0, 1), smooth along the capture (value noise, knots every
    ``rig_break_length_panos``); the same in every prediction that contains the panorama."""
    x = pano / cfg.rig_break_length_panos
    k = int(np.floor(x))
    a = x - k
    n0, n1 = (stream(cfg.seed, "rig-knot", (k + j,)).normal() for j in (0, 1))
    return float(((1 - a) * n0 + a * n1) / np.sqrt((1 - a) ** 2 + a ** 2))


def break_count(cfg: SimulatorConfig, pano: int, rng: np.random.Generator) -> int:
    """How many views of ``pano`` a prediction breaks: 0, 1, 2 or 3 with the configured marginal rates.

    z = sqrt(c) z_pano + sqrt(1-c) z_pred keeps N(0, 1), so u = Phi(z) is uniform: the marginal rates are
    exact while a share c of the variance is fixed per panorama (hard places break in every prediction).
    """
    c = cfg.rig_break_correlation
    z = np.sqrt(c) * pano_propensity(cfg, pano) + np.sqrt(1.0 - c) * rng.normal()
    u = float(ndtr(z))
    extra = rng.random()
    if u < 1.0 - cfg.rig_p_one_outlier - cfg.rig_p_multi_outlier:
        return 0
    if u < 1.0 - cfg.rig_p_multi_outlier:
        return 1
    return 3 if extra < cfg.rig_p_three_given_multi else 2


def break_view(T: np.ndarray, median_depth_m: float, cfg: SimulatorConfig, rng: np.random.Generator) -> np.ndarray:
    """One broken view's pose (4, 4): rotation error U(min, max) deg about a random axis, centre offset
    max(U(min, max) x median depth, floor) in a random direction (frame units = metres before scaling)."""
    out = T.copy()
    angle = np.radians(rng.uniform(cfg.outlier_rot_min_deg, cfg.outlier_rot_max_deg))
    out[:3, :3] = random_rotation(rng, angle) @ T[:3, :3]
    d = rng.normal(size=3)
    mag = max(rng.uniform(cfg.outlier_offset_min_frac, cfg.outlier_offset_max_frac) * median_depth_m,
              cfg.outlier_offset_floor_m)
    out[:3, 3] = T[:3, 3] + mag * d / np.linalg.norm(d)
    return out


def smooth_field(rng: np.random.Generator, h: int, w: int, cell_px: int) -> np.ndarray:
    """Unit-std smooth Gaussian field (h, w) float64: knots every ``cell_px`` pixels, bilinear between."""
    gh, gw = h // cell_px + 2, w // cell_px + 2
    knots = rng.normal(size=(gh, gw)).astype(np.float32)
    field = cv2.resize(knots, (w, h), interpolation=cv2.INTER_LINEAR).astype(np.float64)
    return field / _BILINEAR_STD


def mixed_normal(view_rng: np.random.Generator, pred_rng: np.random.Generator, share: float,
                 draw) -> np.ndarray:
    """``sqrt(share) x draw(view_rng) + sqrt(1 - share) x draw(pred_rng)``: unit variance kept, a ``share``
    of it fixed by the view's own stream (the same in every prediction), the rest drawn per prediction."""
    a, b = np.sqrt(share), np.sqrt(1.0 - share)
    return a * draw(view_rng) + b * draw(pred_rng)


def depth_log_error(depth_m: np.ndarray, cfg: SimulatorConfig, rng: np.random.Generator,
                    view_rng: np.random.Generator) -> np.ndarray:
    """Log multiplicative depth error (h, w): smooth + white parts, stds grown by (1 + growth x depth).

    Each part mixes the view's own stream ``view_rng`` (share ``cfg.depth_view_share`` of the variance,
    identical whenever the view is predicted) with the prediction's ``rng``: two predictions of one view
    disagree by ``sqrt(2 (1 - share))`` x the std, as DA3's depth of one image barely changes with context."""
    h, w = depth_m.shape
    grow = 1.0 + cfg.depth_noise_growth_per_m * np.nan_to_num(depth_m, nan=0.0)
    err = np.zeros((h, w))
    share = cfg.depth_view_share
    if cfg.depth_noise_sigma_log > 0:
        err += cfg.depth_noise_sigma_log * mixed_normal(
            view_rng, rng, share, lambda g: smooth_field(g, h, w, cfg.depth_noise_cell_px))
    if cfg.depth_pixel_noise_sigma_log > 0:
        err += cfg.depth_pixel_noise_sigma_log * mixed_normal(view_rng, rng, share, lambda g: g.normal(size=(h, w)))
    return err * grow


def confidence(depth_m: np.ndarray, log_err: np.ndarray, cfg: SimulatorConfig) -> np.ndarray:
    """Confidence (h, w) float32 >= 0: ``scale x exp(-|e| / e_ref) / (1 + d / d_ref)``, 0 where no depth."""
    conf = np.full(depth_m.shape, cfg.conf_scale)
    if cfg.conf_error_ref_log > 0:
        conf *= np.exp(-np.abs(log_err) / cfg.conf_error_ref_log)
    if cfg.conf_depth_ref_m > 0:
        conf /= 1.0 + np.nan_to_num(depth_m, nan=0.0) / cfg.conf_depth_ref_m
    conf[~np.isfinite(depth_m)] = 0.0
    return conf.astype(np.float32)
