"""Level stage, ``level.method: smoother``: an offline batch smoother of attitude and gyroscope bias (gtsam).

Nodes every ``smoother_node_dt_s`` (0.5 s) of the IMU stream, each an attitude ``R_nav_imu`` (Rot3, nav z up);
the gyroscope bias is piecewise constant over segments of ``smoother_bias_segment_s`` (5 s), a Vector3 per
segment. Factors:

- ``AHRSFactor`` between consecutive nodes: the gyro preintegrated over the interval (white noise: Kalibr's
  continuous-time ``gyroscope_noise_density``, rad/s/sqrt(Hz), as the covariance density), bias of the
  segment the interval starts in;
- ``BetweenFactorVector`` between consecutive bias segments, sigma ``gyroscope_random_walk sqrt(T_seg)``
  (the random walk's spread over a segment) times ``smoother_gyro_walk_scale`` (5: with the calibration's
  value the bias cannot follow its walk over minutes, docs/bags.md); a prior on the first, zero mean, sigma
  ``smoother_initial_gyro_bias_sigma_radps`` (the turn-on bias is unknown);
- ``AttitudeFactorRot3`` per node: the mean specific force over the node's interval, brought into the node's
  frame with the gyro, is the up direction (it is ``R^T (a - g)``, up at rest). Its error is what the
  person's own acceleration adds, so its sigma (rad) is ``sqrt(s_a^2 + rms^2 + (|f| - g0)^2 + (v_turn
  |omega|)^2) / g0`` with ``s_a`` = ``smoother_accel_sigma_mps2`` (a floor: a rig at rest), ``rms`` the
  specific force's spread about the interval's mean less the white noise's (steps, the hand), ``|f| - g0`` the
  mean's deviation from gravity and ``v_turn |omega|`` (``smoother_turn_speed_mps`` times the interval's
  mean rate) the centripetal acceleration of a turn; under a robust loss (``smoother_robust``, Cauchy);
- a weak prior (1 rad) on the first attitude: the heading is not observable (gauge).

Solved by Levenberg-Marquardt from the gyro integrated once and turned so that the stream's mean specific
force is up; then once more with the measurements' in-interval rotations from the bias-corrected gyro (with
the raw gyro a constant bias b tilts each interval's mean by ~ b T_node / 2). A frame's ``g_lp`` (what the
other methods return: specific-force direction times g0 in the IMU frame) is the node before it carried to
the frame's sample by the bias-corrected gyro. Measured in docs/bags.md (step 4, "Level"): on 30 s walks the
walk's own accelerations, not the IMU's noise, set the floor.
"""
from __future__ import annotations

import logging

import numpy as np

from rigor.config.capture_in import LevelConfig
from rigor.core.rig import ImuNoise
from rigor.errors import CaptureError
from rigor.geometry.so3 import so3_exp, so3_exp_batch

log = logging.getLogger(__name__)
# the Hilti rig's kalibr_imu_chain.yaml, used when the calibration comes without the IMU's noise
DEFAULT_NOISE = ImuNoise(accelerometer_noise_density=2.86e-3, accelerometer_random_walk=1.30e-3,
                         gyroscope_noise_density=4.70e-4, gyroscope_random_walk=3.64e-4, update_rate_hz=1000.0)
MIN_NODES = 3
PASSES = 2


def smoother_nodes(t_s: np.ndarray, node_dt_s: float) -> np.ndarray:
    """Sample indices (N,) of the nodes: the first sample at or after every ``node_dt_s`` step, and the last."""
    t = np.asarray(t_s, dtype=np.float64)
    steps = np.arange(t[0], t[-1], node_dt_s)
    return np.unique(np.r_[np.searchsorted(t, steps), len(t) - 1])


def check_stream(t: np.ndarray, cfg: LevelConfig, method: str = "smoother") -> np.ndarray:
    """The node sample indices (:func:`smoother_nodes`); CaptureError for a stream of fewer than ``MIN_NODES``
    nodes (``method`` names the level.method in the message)."""
    span = float(t[-1] - t[0]) if len(t) else 0.0
    if len(t) < MIN_NODES or span < (MIN_NODES - 1) * cfg.smoother_node_dt_s:
        raise CaptureError(f"the IMU stream spans {span:.3f} s ({len(t)} samples): level.method {method} needs "
                           f"at least {(MIN_NODES - 1) * cfg.smoother_node_dt_s:g} s ({MIN_NODES} nodes of "
                           f"level.smoother_node_dt_s = {cfg.smoother_node_dt_s:g} s); record longer or use "
                           "level.method window or complementary")
    return smoother_nodes(t, cfg.smoother_node_dt_s)


def initial_rotations(t: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """``R_W_imu`` (M, 3, 3): the gyro integrated once from the identity (increment k over [t_k, t_k+1] at
    omega_k, as the preintegration does)."""
    inc = so3_exp_batch(gyro[:-1] * np.diff(t)[:, None])
    R = np.empty((len(t), 3, 3))
    R[0] = np.eye(3)
    for k in range(len(inc)):
        R[k + 1] = R[k] @ inc[k]
    return R


def _align_up(up: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the unit vector ``up`` to e_z."""
    ax = np.cross(up, [0.0, 0.0, 1.0])
    s = float(np.linalg.norm(ax))
    return so3_exp(ax / s * np.arctan2(s, up[2])) if s > 1e-12 else np.eye(3)


def robust_model(sigma: float, kind: str):
    import gtsam

    base = gtsam.noiseModel.Isotropic.Sigma(2, sigma)
    if kind == "none":
        return base
    est = (gtsam.noiseModel.mEstimator.Cauchy.Create(1.0) if kind == "cauchy"
           else gtsam.noiseModel.mEstimator.Huber.Create(1.345))
    return gtsam.noiseModel.Robust.Create(est, base)


def white_accel_var(t: np.ndarray, noise: ImuNoise) -> float:
    """The accelerometer's white-noise variance per sample over its 3 axes (m^2/s^4)."""
    return 3 * noise.accelerometer_noise_density ** 2 / float(np.median(np.diff(t)))


def interval_up(acc, gyro, R0, k: int, k1: int, g0: float, cfg: LevelConfig, white_var: float):
    """The gravity-direction measurement of samples ``k:k1`` (module docstring): the mean specific force (3,)
    in node k's frame (``R0`` (M, 3, 3) the gyro-integrated rotations) and its sigma (rad)."""
    fk = np.einsum("ij,njk,nk->ni", R0[k].T, R0[k:k1], acc[k:k1])  # in node k's frame
    f = fk.mean(axis=0)
    w = float(np.linalg.norm(gyro[k:k1].mean(axis=0)))
    # the interval's own motion (a step, the hand): its spread less the sensor's white noise
    rms = max(float(np.mean(np.sum((fk - f) ** 2, axis=1))) - white_var, 0.0)
    sig = np.sqrt(cfg.smoother_accel_sigma_mps2 ** 2 + rms + (np.linalg.norm(f) - g0) ** 2
                  + (cfg.smoother_turn_speed_mps * w) ** 2) / g0
    return f, sig


def _build(t, acc, gyro, nodes, R0, g0, cfg: LevelConfig, noise: ImuNoise):
    """The factor graph and the initial values (module docstring)."""
    import gtsam
    from gtsam.symbol_shorthand import B, R as RK

    graph, init = gtsam.NonlinearFactorGraph(), gtsam.Values()
    seg = ((t[nodes] - t[0]) // cfg.smoother_bias_segment_s).astype(int)  # bias segment of each node
    for b in range(int(seg.max()) + 1):
        init.insert(B(b), np.zeros(3))
        if b:
            sig = noise.gyroscope_random_walk * cfg.smoother_gyro_walk_scale * np.sqrt(cfg.smoother_bias_segment_s)
            graph.add(gtsam.BetweenFactorVector(B(b - 1), B(b), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, sig)))
    graph.add(gtsam.PriorFactorVector(B(0), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(
        3, cfg.smoother_initial_gyro_bias_sigma_radps)))
    p = gtsam.PreintegrationParams.MakeSharedU(g0)
    p.setGyroscopeCovariance(np.eye(3) * noise.gyroscope_noise_density ** 2)
    up = gtsam.Unit3(np.array([0.0, 0.0, 1.0]))
    dt = np.diff(t)
    white_var = white_accel_var(t, noise)
    for n, k in enumerate(nodes):
        init.insert(RK(n), gtsam.Rot3(R0[k]))
        if n == len(nodes) - 1:
            break
        k1 = nodes[n + 1]
        f, sig = interval_up(acc, gyro, R0, k, k1, g0, cfg, white_var)
        graph.add(gtsam.AttitudeFactorRot3(RK(n), up, robust_model(sig, cfg.smoother_robust), gtsam.Unit3(f)))
        pim = gtsam.PreintegratedAhrsMeasurements(p, np.zeros(3))
        for j in range(k, k1):
            pim.integrateMeasurement(gyro[j], dt[j])
        graph.add(gtsam.AHRSFactor(RK(n), RK(n + 1), B(int(seg[n])), pim))
    graph.add(gtsam.PriorFactorRot3(RK(0), gtsam.Rot3(R0[nodes[0]]), gtsam.noiseModel.Isotropic.Sigma(3, 1.0)))
    return graph, init, seg


def smooth_attitude(t_s: np.ndarray, accel: np.ndarray, gyro: np.ndarray, cfg: LevelConfig,
                    noise: ImuNoise | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The smoother's solution: node sample indices (N,), ``R_nav_imu`` (N, 3, 3) at the nodes (nav z up,
    heading arbitrary) and the gyro bias (N, 3) rad/s in force at each node. Inputs as
    :func:`rigor.method.level.complementary_gravity`; ``noise`` None = the Hilti rig's (``DEFAULT_NOISE``).
    Raises CaptureError for a stream shorter than ``MIN_NODES`` nodes."""
    import gtsam
    from gtsam.symbol_shorthand import B, R as RK

    t = np.asarray(t_s, dtype=np.float64)
    acc, w = np.asarray(accel, dtype=np.float64), np.asarray(gyro, dtype=np.float64)
    nodes = check_stream(t, cfg)
    if noise is None:
        log.info("level smoother: no IMU noise in the calibration; using the Hilti rig's kalibr_imu_chain values")
        noise = DEFAULT_NOISE
    g0 = float(np.median(np.linalg.norm(acc, axis=1)))
    bias = np.zeros((len(nodes), 3))
    for _ in range(PASSES):  # pass 2: the in-interval rotations of the measurements with the bias removed
        per_sample = bias[np.clip(np.searchsorted(nodes, np.arange(len(t)), side="right") - 1, 0, None)]
        R0 = initial_rotations(t, w - per_sample)
        mean_f = np.einsum("nij,nj->i", R0, acc)
        R0 = _align_up(mean_f / np.linalg.norm(mean_f)) @ R0
        graph, init, seg = _build(t, acc, w, nodes, R0, g0, cfg, noise)
        res = gtsam.LevenbergMarquardtOptimizer(graph, init, gtsam.LevenbergMarquardtParams()).optimize()
        bias = np.stack([res.atVector(B(int(s))) for s in seg])
    R = np.stack([res.atRot3(RK(n)).matrix() for n in range(len(nodes))])
    return nodes, R, bias


def smoother_gravity(t_s: np.ndarray, accel: np.ndarray, gyro: np.ndarray, sample_idx: np.ndarray,
                     cfg: LevelConfig, noise: ImuNoise | None = None) -> np.ndarray:
    """``g_lp`` (Q, 3) float64 (IMU frame, m/s^2, up) at the IMU samples ``sample_idx`` (Q,) by the smoother
    (module docstring); inputs as :func:`smooth_attitude`."""
    t = np.asarray(t_s, dtype=np.float64)
    w = np.asarray(gyro, dtype=np.float64)
    nodes, R, bias = smooth_attitude(t, accel, w, cfg, noise)
    g0 = float(np.median(np.linalg.norm(np.asarray(accel, dtype=np.float64), axis=1)))
    return gravity_from_nodes(t, w, nodes, R, bias, sample_idx) * g0


def gravity_from_nodes(t: np.ndarray, gyro: np.ndarray, nodes: np.ndarray, R_nav_imu: np.ndarray,
                       bias: np.ndarray, sample_idx: np.ndarray) -> np.ndarray:
    """Unit up (Q, 3) in the IMU frame at the samples ``sample_idx``: the node at or before each, ``R_nav_imu``
    (N, 3, 3) at ``nodes`` (N,), carried to the sample by the gyro (M, 3) rad/s less the node's ``bias`` (N, 3)."""
    out = np.empty((len(sample_idx), 3))
    for q, i in enumerate(np.asarray(sample_idx, dtype=np.int64)):
        n = max(0, int(np.searchsorted(nodes, i, side="right")) - 1)
        Rn = R_nav_imu[n]
        if i > nodes[n]:
            inc = so3_exp_batch((gyro[nodes[n]:i] - bias[n]) * np.diff(t[nodes[n]:i + 1])[:, None])
            for r in inc:
                Rn = Rn @ r
        out[q] = Rn[2]  # R_nav_imu^T e_z: up in the IMU frame
    return out
