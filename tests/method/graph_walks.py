"""Synthetic pose-graph walks for the graph tests (no ray casting): ground-truth block poses along a walk,
sequential edges perturbed like the simulator's measured alignment errors, true and false loops, ATE."""
from __future__ import annotations

import numpy as np

from rigor.geometry.sim3 import Sim3, sim3_exp_approx, umeyama
from rigor.geometry.so3 import rot_z, so3_exp

# Per-edge errors of the simulator's sequential alignment (loop world, 1.5 m block steps; GraphInformationConfig)
ROT_DEG, TRANS_M, LOG_SCALE = 0.35, 0.011, 0.007
BIAS_YAW_DEG, BIAS_LOG_SCALE = 0.23, 0.004
LOOP_ROT_DEG, LOOP_TRANS_M, LOOP_LOG_SCALE = 0.6, 0.03, 0.008


def rectangle_walk(n_blocks: int, width_m: float = 14.0, height_m: float = 8.0, step_m: float = 1.5) -> list[Sim3]:
    """Ground-truth ``G_k`` (block -> world, block 0 = world) of blocks every ``step_m`` along a rectangle
    walked counter-clockwise (laps repeat), heading along the path, z up, scale 1."""
    perim = 2 * (width_m + height_m)
    corners = np.array([[0, 0], [width_m, 0], [width_m, height_m], [0, height_m], [0, 0]], dtype=float)
    seg = np.cumsum([0] + [np.linalg.norm(corners[k + 1] - corners[k]) for k in range(4)])
    G = []
    for k in range(n_blocks):
        s = (k * step_m) % perim
        e = min(int(np.searchsorted(seg, s, side="right")) - 1, 3)
        d = corners[e + 1] - corners[e]
        p = corners[e] + d * (s - seg[e]) / np.linalg.norm(d)
        G.append(Sim3(1.0, rot_z(np.arctan2(d[1], d[0])), np.array([p[0], p[1], 0.0])))
    return [G[0].inverse() @ g for g in G]


def relative(gt: list[Sim3], a: int, b: int) -> Sim3:
    """True ``G_a^{-1} G_b`` (maps block b into block a)."""
    return gt[a].inverse() @ gt[b]


def noisy_sequential(gt: list[Sim3], rng: np.random.Generator, bias_sign: float = 1.0,
                     noise: float = 1.0) -> list[Sim3]:
    """``S_{k-1,k}`` = truth times a right error: N(0, ROT/TRANS/LOG per axis) plus a yaw and a log-scale bias
    (the same on every edge, sign ``bias_sign``); ``noise`` scales everything."""
    out = []
    for k in range(1, len(gt)):
        xi = np.concatenate([np.radians(rng.normal(0, ROT_DEG, 3)), rng.normal(0, TRANS_M, 3),
                             [rng.normal(0, LOG_SCALE)]]) * noise
        xi[2] += bias_sign * np.radians(BIAS_YAW_DEG) * noise
        xi[6] += bias_sign * BIAS_LOG_SCALE * noise
        out.append(relative(gt, k - 1, k) @ sim3_exp_approx(xi))
    return out


def true_loop_Z(gt: list[Sim3], i: int, j: int, rng: np.random.Generator) -> Sim3:
    """A measured loop ``Z`` (block i -> block j) with the loop noise of the simulator's accepted loops."""
    xi = np.concatenate([np.radians(rng.normal(0, LOOP_ROT_DEG, 3)), rng.normal(0, LOOP_TRANS_M, 3),
                         [rng.normal(0, LOOP_LOG_SCALE)]])
    return relative(gt, j, i) @ sim3_exp_approx(xi)


def false_loop_Z(gt: list[Sim3], i: int, j: int, trans_m: float = 3.0, rot_deg: float = 20.0,
                 direction: float = 1.0) -> Sim3:
    """A wrong ``Z``: the truth moved by ``trans_m`` sideways and yawed by ``rot_deg`` (sign ``direction``)."""
    err = Sim3(1.0, so3_exp(np.array([0.0, 0.0, direction * np.radians(rot_deg)])),
               np.array([0.0, direction * trans_m, 0.0]))
    return relative(gt, j, i) @ err


def ate(G: list[Sim3], gt: list[Sim3], with_scale: bool = True) -> float:
    """RMS position error of the block origins after the best similarity (or rigid) alignment (m)."""
    est = np.array([g.t for g in G])
    ref = np.array([g.t for g in gt])
    S = umeyama(est, ref, with_scale=with_scale)
    return float(np.sqrt(np.mean(np.sum((S.apply(est) - ref) ** 2, axis=1))))


def tum_blocks(path, rate_hz: float = 3.0, panos_per_block_step: int = 4) -> list[Sim3]:
    """Ground-truth block poses of a real walk (e.g. a Hilti GT trajectory): panoramas at ``rate_hz``, one
    block every ``panos_per_block_step`` panoramas (blocks of 32 views overlapping by 16), heading about z."""
    from rigor.synthetic.trajectories import tum_walk

    T = tum_walk(path, rate_hz).T_world_pano[::panos_per_block_step]
    G = [Sim3(1.0, rot_z(np.arctan2(t[1, 2], t[0, 2])), t[:3, 3].copy()) for t in T]  # z axis = heading
    return [G[0].inverse() @ g for g in G]


def simulated_false_loop_Z(rng: np.random.Generator) -> Sim3:
    """A false loop as the simulator hallucinates one (docs/simulator.md, step 1) and the gate lets through:
    block i placed on block j, offset up to 2 m horizontally, yawed by q·90° + N(0, 15°), scale
    exp(N(0, 0.15)) clipped to the accepted [0.87, 1.21]."""
    s = float(np.clip(np.exp(rng.normal(0, 0.15)), 0.87, 1.21))
    yaw = np.radians(90 * rng.integers(4) + rng.normal(0, 15))
    return Sim3(s, rot_z(yaw), np.r_[rng.uniform(-2, 2, 2), 0.0])
