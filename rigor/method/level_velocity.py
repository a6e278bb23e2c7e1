"""Level stage, ``level.method: velocity``: an offline smoother of attitude, velocity and IMU bias (gtsam) with
a walking-speed prior.

Why: an attitude-only model (``level.method: smoother``) reads a walk's sustained horizontal accelerations
(speed changes, a U-turn's reversal) as tilt; here the preintegrated specific force changes a velocity
(``v_j = v_i + g dt + R_i dV``), so a real acceleration is absorbed by the velocity while a tilt error
``d`` makes the velocity drift by ``g d`` per second, which the prior on the person's speed rejects.

Nodes as the smoother's (every ``smoother_node_dt_s``; a last interval shorter than half of it is merged
into the one before), each a pose ``X`` (attitude ``R_nav_imu``, nav z up; position loose) and a velocity
``V`` (nav frame, m/s); the IMU bias (accelerometer and gyro, ``imuBias.ConstantBias``) is constant over
``smoother_bias_segment_s``. Factors:

- ``ImuFactor`` between consecutive nodes: accelerometer and gyro preintegrated (Kalibr's continuous-time
  noise densities as the covariance densities; gravity ``g0`` = the norm of the stream's mean specific
  force in the nav frame of the attitude smoother), the position integration noise
  ``velocity_position_noise_mps`` (positions are not used: loose, which also keeps the system well
  conditioned);
- ``BetweenFactorConstantBias`` between bias segments (Kalibr's random walks times sqrt(T_seg)); a prior on
  the first: zero, ``velocity_initial_accel_bias_sigma_mps2`` and ``smoother_initial_gyro_bias_sigma_radps``;
- per node a weak zero-mean velocity prior, ``velocity_horizontal_sigma_mps`` across and
  ``velocity_vertical_sigma_mps`` up (weak too: the walking bob sampled every 0.5 s aliases into a slow
  wave of vertical velocity that a tight prior reads as tilt);
- per interval the smoother's gravity-direction factor (``velocity_gravity_factors``): a prior that the
  interval's mean acceleration is small, which keeps a smooth motion as precise as with the smoother;
- per node the walking-speed factor ``sqrt(vx^2 + vy^2 + eps^2) - s`` (eps = ``SPEED_EPS_MPS``), sigma
  ``velocity_speed_sigma_mps + velocity_speed_turn_sigma_m |omega|`` (``|omega|`` the interval's mean gyro
  rate: people slow down in a turn) under a Huber loss (``velocity_speed_robust``; a stop), ``s`` the node's
  unknown walking speed, consecutive speeds linked by a random walk of ``velocity_speed_walk_mps`` per sqrt(s)
  (a person's pace drifts over minutes: one speed for a whole walk of minutes reads the drift as tilt);
  ``velocity_speed_walk_mps`` 0 = one speed for the whole stream;
- a prior on the first pose: position zero (the gauge), attitude the smoother's with 1 rad (heading).

Solved in three steps: the attitude smoother (:mod:`rigor.method.level_smoother`) for the attitudes and the
gyro bias; Levenberg-Marquardt with those attitudes held (velocities and positions from them); then
everything with the speed factors added. A frame's ``g_lp`` is its node's attitude carried by the
bias-corrected gyro, times ``g0``. Measured in docs/bags.md (step 4, "Level").
"""
from __future__ import annotations

import numpy as np

from rigor.config.capture_in import LevelConfig
from rigor.core.rig import ImuNoise
from rigor.method.level_smoother import (DEFAULT_NOISE, check_stream, gravity_from_nodes, initial_rotations,
                                         interval_up, robust_model, smooth_attitude, smoother_nodes,
                                         white_accel_var)

SPEED_EPS_MPS = 0.05  # keeps the speed factor smooth at rest (its gradient has no direction at v = 0)
HELD_ATTITUDE_SIGMA_RAD = 1e-5


def velocity_nodes(t: np.ndarray, node_dt_s: float) -> np.ndarray:
    """The smoother's nodes (:func:`smoother_nodes`) with a last interval shorter than ``node_dt_s / 2`` merged
    into the one before (a near-empty preintegration is an ill-conditioned factor)."""
    nodes = smoother_nodes(t, node_dt_s)
    if len(nodes) > 3 and t[nodes[-1]] - t[nodes[-2]] < node_dt_s / 2:
        nodes = np.r_[nodes[:-2], nodes[-1]]
    return nodes


def _per_sample(nodes: np.ndarray, m: int) -> np.ndarray:
    """The node (index into ``nodes``) each of ``m`` samples belongs to (the one at or before it)."""
    return np.clip(np.searchsorted(nodes, np.arange(m), side="right") - 1, 0, len(nodes) - 1)


def nav_gravity(acc: np.ndarray, R_W: np.ndarray, nodes: np.ndarray, R: np.ndarray) -> float:
    """``g0`` (m/s^2): the norm of the mean specific force over the nodes' span in the nav frame of the
    attitudes ``R`` (N, 3, 3) at ``nodes``, carried within an interval by ``R_W`` (M, 3, 3), the bias-corrected
    gyro integrated."""
    own = _per_sample(nodes, len(acc))
    k0 = nodes[own]
    R_nav = R[own] @ np.swapaxes(R_W[k0], 1, 2) @ R_W  # R_nav_imu at node n, then the gyro from node to sample
    span = slice(int(nodes[0]), int(nodes[-1]))
    return float(np.linalg.norm(np.einsum("nij,nj->i", R_nav[span], acc[span])) / (nodes[-1] - nodes[0]))


def _turn_rate(gyro: np.ndarray, nodes: np.ndarray, n: int) -> float:
    """|mean gyro| (rad/s) over node n's interval (the interval before it for the last node)."""
    lo, hi = (nodes[n], nodes[n + 1]) if n + 1 < len(nodes) else (nodes[n - 1], nodes[n])
    return float(np.linalg.norm(gyro[lo:hi].mean(axis=0)))


def _speed_factor(model, v_key: int, s_key: int):
    import gtsam

    def error(this, values, H):
        v = values.atVector(this.keys()[0])
        s = values.atVector(this.keys()[1])[0]
        h = float(np.sqrt(v[0] ** 2 + v[1] ** 2 + SPEED_EPS_MPS ** 2))
        if H is not None:
            H[0] = np.array([[v[0] / h, v[1] / h, 0.0]])
            H[1] = np.array([[-1.0]])
        return np.array([h - s])

    return gtsam.CustomFactor(model, [v_key, s_key], error)


def _build(t, acc, gyro, nodes, R, bias_g, g0, cfg: LevelConfig, noise: ImuNoise):
    """The factor graph without the speed factors, and the initial values (module docstring)."""
    import gtsam
    from gtsam.symbol_shorthand import B, V, X

    graph, init = gtsam.NonlinearFactorGraph(), gtsam.Values()
    T_seg = cfg.smoother_bias_segment_s
    seg = ((t[nodes] - t[0]) // T_seg).astype(int)
    for b in range(int(seg.max()) + 1):
        first = np.flatnonzero(seg == b)
        init.insert(B(b), gtsam.imuBias.ConstantBias(np.zeros(3), bias_g[first[0]] if len(first) else np.zeros(3)))
        if b:
            sig = np.sqrt(T_seg) * np.r_[[noise.accelerometer_random_walk] * 3, [noise.gyroscope_random_walk] * 3]
            graph.add(gtsam.BetweenFactorConstantBias(B(b - 1), B(b), gtsam.imuBias.ConstantBias(),
                                                      gtsam.noiseModel.Diagonal.Sigmas(sig)))
    graph.add(gtsam.PriorFactorConstantBias(B(0), gtsam.imuBias.ConstantBias(), gtsam.noiseModel.Diagonal.Sigmas(
        np.r_[[cfg.velocity_initial_accel_bias_sigma_mps2] * 3, [cfg.smoother_initial_gyro_bias_sigma_radps] * 3])))
    p = gtsam.PreintegrationParams.MakeSharedU(g0)
    p.setGyroscopeCovariance(np.eye(3) * noise.gyroscope_noise_density ** 2)
    p.setAccelerometerCovariance(np.eye(3) * noise.accelerometer_noise_density ** 2)
    p.setIntegrationCovariance(np.eye(3) * cfg.velocity_position_noise_mps ** 2)
    h, z = cfg.velocity_horizontal_sigma_mps, cfg.velocity_vertical_sigma_mps
    v_prior = gtsam.noiseModel.Diagonal.Sigmas(np.array([h, h, z]))
    dt = np.diff(t)
    for n, k in enumerate(nodes):
        init.insert(X(n), gtsam.Pose3(gtsam.Rot3(R[n]), np.zeros(3)))
        init.insert(V(n), np.zeros(3))
        graph.add(gtsam.PriorFactorVector(V(n), np.zeros(3), v_prior))
        if n == len(nodes) - 1:
            break
        pim = gtsam.PreintegratedImuMeasurements(p, gtsam.imuBias.ConstantBias())
        for j in range(k, nodes[n + 1]):
            pim.integrateMeasurement(acc[j], gyro[j], dt[j])
        graph.add(gtsam.ImuFactor(X(n), V(n), X(n + 1), V(n + 1), B(int(seg[n])), pim))
    graph.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(gtsam.Rot3(R[0]), np.zeros(3)),
                                     gtsam.noiseModel.Diagonal.Sigmas(np.r_[[1.0] * 3, [1e-3] * 3])))
    return graph, init, seg


def _add_speeds(graph, values, t: np.ndarray, gyro: np.ndarray, nodes: np.ndarray, cfg: LevelConfig) -> np.ndarray:
    """Add the walking-speed factors to ``graph`` and the speeds' initial values (each node's horizontal speed
    in ``values``, the held-attitude solution; their mean for one speed) to ``values``; returns the speed key
    index of each node. With ``velocity_speed_walk_mps`` > 0 every node has its own speed, consecutive ones
    linked by a random walk of that density (a person's pace drifts over minutes); 0 = one speed."""
    import gtsam
    from gtsam.symbol_shorthand import S, V

    speeds = np.array([np.hypot(*values.atVector(V(n))[:2]) for n in range(len(nodes))])
    walk = cfg.velocity_speed_walk_mps
    if walk <= 0:
        speeds = speeds.mean(keepdims=True)  # one speed for the stream
    for k, s in enumerate(speeds):
        values.insert(S(k), np.array([float(s)]))
        if k:
            sig = walk * np.sqrt(t[nodes[k]] - t[nodes[k - 1]])
            graph.add(gtsam.BetweenFactorVector(S(k - 1), S(k), np.zeros(1), gtsam.noiseModel.Isotropic.Sigma(1, sig)))
    speed_of = np.arange(len(nodes)) if walk > 0 else np.zeros(len(nodes), dtype=int)
    est = (gtsam.noiseModel.mEstimator.Huber.Create(1.345) if cfg.velocity_speed_robust == "huber"
           else gtsam.noiseModel.mEstimator.Cauchy.Create(1.0))
    for n in range(len(nodes)):  # people slow down in a turn: the sigma grows with the turn rate
        sig = cfg.velocity_speed_sigma_mps + cfg.velocity_speed_turn_sigma_m * _turn_rate(gyro, nodes, n)
        model = gtsam.noiseModel.Robust.Create(est, gtsam.noiseModel.Isotropic.Sigma(1, sig))
        graph.add(_speed_factor(model, V(n), S(int(speed_of[n]))))
    return speed_of


def smooth_velocity(t_s: np.ndarray, accel: np.ndarray, gyro: np.ndarray, cfg: LevelConfig,
                    noise: ImuNoise | None = None) -> dict[str, np.ndarray]:
    """The solution (module docstring): ``nodes`` (N,) sample indices, ``R_nav_imu`` (N, 3, 3), ``v_nav``
    (N, 3) m/s, ``gyro_bias`` (N, 3) rad/s and ``accel_bias`` (N, 3) m/s^2 in force at each node, ``speed``
    (N,) m/s the walking speed at each node and ``g0`` (1,) m/s^2. Inputs as
    :func:`rigor.method.level.complementary_gravity`; ``noise`` None = the Hilti rig's. Raises CaptureError
    for a stream shorter than the smoother's 3 nodes."""
    import gtsam
    from gtsam.symbol_shorthand import B, S, V, X

    t = np.asarray(t_s, dtype=np.float64)
    acc, w = np.asarray(accel, dtype=np.float64), np.asarray(gyro, dtype=np.float64)
    check_stream(t, cfg, "velocity")
    noise = DEFAULT_NOISE if noise is None else noise
    n0, R0, b0 = smooth_attitude(t, acc, w, cfg, noise)
    nodes = velocity_nodes(t, cfg.smoother_node_dt_s)
    keep = np.searchsorted(n0, nodes)
    R0, b0 = R0[keep], b0[keep]
    R_W = initial_rotations(t, w - b0[_per_sample(nodes, len(t))])
    g0 = nav_gravity(acc, R_W, nodes, R0)
    graph, init, seg = _build(t, acc, w, nodes, R0, b0, g0, cfg, noise)
    if cfg.velocity_gravity_factors:
        up, white = gtsam.Unit3(np.array([0.0, 0.0, 1.0])), white_accel_var(t, noise)
        for n in range(len(nodes) - 1):
            f, sig = interval_up(acc, w, R_W, nodes[n], nodes[n + 1], g0, cfg, white)
            graph.add(gtsam.AttitudeFactorPose3(X(n), up, robust_model(sig, cfg.smoother_robust), gtsam.Unit3(f)))
    lm = gtsam.LevenbergMarquardtParams()
    held = gtsam.NonlinearFactorGraph(graph)
    pin = gtsam.noiseModel.Diagonal.Sigmas(np.r_[[HELD_ATTITUDE_SIGMA_RAD] * 3, [1e4] * 3])
    for n in range(len(nodes)):
        held.add(gtsam.PriorFactorPose3(X(n), gtsam.Pose3(gtsam.Rot3(R0[n]), np.zeros(3)), pin))
    res = gtsam.LevenbergMarquardtOptimizer(held, init, lm).optimize()
    speed_of = _add_speeds(graph, res, t, w, nodes, cfg)
    res = gtsam.LevenbergMarquardtOptimizer(graph, res, lm).optimize()
    biases = [res.atConstantBias(B(int(s))) for s in seg]
    return {"nodes": nodes, "R_nav_imu": np.stack([res.atPose3(X(n)).rotation().matrix() for n in range(len(nodes))]),
            "v_nav": np.stack([res.atVector(V(n)) for n in range(len(nodes))]),
            "gyro_bias": np.stack([b.gyroscope() for b in biases]),
            "accel_bias": np.stack([b.accelerometer() for b in biases]),
            "speed": np.array([res.atVector(S(int(k)))[0] for k in speed_of]), "g0": np.array([g0])}


def velocity_gravity(t_s: np.ndarray, accel: np.ndarray, gyro: np.ndarray, sample_idx: np.ndarray,
                     cfg: LevelConfig, noise: ImuNoise | None = None) -> np.ndarray:
    """``g_lp`` (Q, 3) float64 (IMU frame, m/s^2, up) at the IMU samples ``sample_idx`` (Q,) by the velocity
    smoother (module docstring); inputs as :func:`smooth_velocity`."""
    t = np.asarray(t_s, dtype=np.float64)
    w = np.asarray(gyro, dtype=np.float64)
    sol = smooth_velocity(t, accel, w, cfg, noise)
    up = gravity_from_nodes(t, w, sol["nodes"], sol["R_nav_imu"], sol["gyro_bias"], sample_idx)
    return up * float(sol["g0"][0])
