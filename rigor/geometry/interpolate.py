"""SE(3) interpolation of a pose sequence at other times: slerp of the rotation, linear in the centre.

The one owner of "a pose between two samples" (``frames.tum``, the map-frame frames, the benchmark's
per-frame rows). Poses are camera-to-world ``T_world_x`` (N, 4, 4) float64; times float64 seconds, strictly
increasing. A query time outside the samples' span is answered only within ``max_extrapolation_s`` of the
nearest end, by holding that end's pose (no motion is invented).
"""
from __future__ import annotations

import numpy as np

from rigor.geometry.so3 import so3_exp, so3_log


def interpolate_poses(times_s: np.ndarray, poses: np.ndarray, query_s: np.ndarray, *,
                      max_extrapolation_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Poses at ``query_s`` (Q,): returns ``(T (Q, 4, 4), valid (Q,) bool)``; invalid rows hold NaN.

    Inside ``[times_s[0], times_s[-1]]``: ``R = R_a exp(f log(R_a^T R_b))`` and ``c = (1 - f) c_a + f c_b``
    with ``f = (t - t_a) / (t_b - t_a)``. Beyond an end by at most ``max_extrapolation_s``: that end's pose.
    """
    t = np.asarray(times_s, dtype=np.float64)
    T = np.asarray(poses, dtype=np.float64)
    q = np.asarray(query_s, dtype=np.float64)
    if t.ndim != 1 or T.shape != (len(t), 4, 4) or len(t) == 0:
        raise ValueError(f"interpolate_poses: times (N,) and poses (N, 4, 4) with N >= 1, got {t.shape}, {T.shape}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("interpolate_poses: sample times must be strictly increasing")
    out = np.full((len(q), 4, 4), np.nan)
    valid = (q >= t[0] - max_extrapolation_s) & (q <= t[-1] + max_extrapolation_s)
    hi = np.clip(np.searchsorted(t, q, side="right"), 1, max(len(t) - 1, 1))
    lo = hi - 1
    for k in np.flatnonzero(valid):
        a, b = lo[k], min(hi[k], len(t) - 1)
        if q[k] <= t[0] or a == b:
            out[k] = T[0] if q[k] <= t[0] else T[-1]
            continue
        if q[k] >= t[-1]:
            out[k] = T[-1]
            continue
        f = (q[k] - t[a]) / (t[b] - t[a])
        R_a, R_b = T[a, :3, :3], T[b, :3, :3]
        out[k] = np.eye(4)
        out[k, :3, :3] = R_a @ so3_exp(f * so3_log(R_a.T @ R_b))
        out[k, :3, 3] = (1.0 - f) * T[a, :3, 3] + f * T[b, :3, 3]
    return out, valid
