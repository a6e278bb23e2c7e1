"""Dominant planes of one side's points (issue 15 item 4): floor, ceiling, large walls, by sequential RANSAC.

A plane is ``{x : n . x + d = 0}`` with ``|n| = 1`` (``n`` (3,) float64, ``d`` float, the point set's units).
Hypotheses are local planes (principal axes of the ``neighbours`` nearest points of a random seed point), so a
plane holding a few percent of the points is hypothesised about as often as its share, where three random
points would almost never all fall on it. The plane with the most inliers (distance <= ``distance_m``; counted on an even subsample) is
refined by least squares on its inliers, its inliers are removed, and the search repeats while a plane holds
at least ``min_fraction`` of the *original* points. Deterministic for a given ``seed``.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

_REFINE_ROUNDS = 3
_SCORE_POINTS = 4000  # hypotheses are ranked on this many evenly spaced points (ranking, not the inliers)


def plane_from_points(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane ``(n, d)`` of ``points`` (M >= 3, 3): ``n`` the direction of least spread."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    n = vt[-1]
    return n, float(-n @ c)


def _hypotheses(P: np.ndarray, n_hyp: int, neighbours: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n_hyp`` local planes: normals (H, 3) and offsets (H,) from the neighbourhoods of random seeds."""
    k = min(neighbours, len(P))
    seeds = rng.integers(0, len(P), n_hyp)
    _, nn = cKDTree(P).query(P[seeds], k=k)
    nb = P[nn.reshape(n_hyp, k)]
    c = nb.mean(axis=1)
    cov = np.einsum("hki,hkj->hij", nb - c[:, None], nb - c[:, None])
    _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues: column 0 is the normal
    n = vecs[:, :, 0]
    return n, -np.einsum("hi,hi->h", n, c)


def dominant_planes(points: np.ndarray, max_planes: int, min_fraction: float, distance_m: float,
                    hypotheses: int = 200, neighbours: int = 24, seed: int = 0) -> tuple[np.ndarray, int]:
    """Which of ``points`` (N, 3) float lie on a dominant plane: ``(planar (N,) bool, planes found)``.

    At most ``max_planes`` planes, each with >= ``ceil(min_fraction N)`` (and >= 3) inliers within
    ``distance_m``; ``max_planes`` 0 finds none."""
    P_all = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    planar = np.zeros(len(P_all), dtype=bool)
    need = max(3, math.ceil(min_fraction * len(P_all)))
    rng = np.random.default_rng(seed)
    remaining = np.arange(len(P_all))
    found = 0
    while found < max_planes and len(remaining) >= need:
        P = P_all[remaining]
        n, d = _hypotheses(P, hypotheses, neighbours, rng)
        sub = P[np.linspace(0, len(P) - 1, min(len(P), _SCORE_POINTS)).astype(np.int64)]
        best = int(np.argmax((np.abs(sub @ n.T + d) <= distance_m).sum(axis=0)))
        inl = np.abs(P @ n[best] + d[best]) <= distance_m
        for _ in range(_REFINE_ROUNDS):  # least squares on the inliers, then the inliers of the refined plane
            nr, dr = plane_from_points(P[inl])
            inl = np.abs(P @ nr + dr) <= distance_m
            if inl.sum() < 3:
                break
        if inl.sum() < need:
            break
        planar[remaining[inl]] = True
        remaining = remaining[~inl]
        found += 1
    return planar, found
