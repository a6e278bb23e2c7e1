"""Walks: revisit gaps of the loop walk, speed, gravity alignment; TUM resampling."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import rot_z
from rigor.io.tum import Trajectory, read_tum, write_tum
from rigor.synthetic.loopworld import loop_world_params
from rigor.synthetic.trajectories import loop_walk, tum_walk

HILTI = Path(__file__).resolve().parents[3] / "shared/data/hilti"


def _first_visit_gaps(P: np.ndarray, radius_m: float = 1.0, same_pass: int = 6) -> list[tuple[int, int]]:
    """(i, j) for every panorama i that revisits a place first seen at j (within radius, not just before)."""
    D = cdist(P[:, :2], P[:, :2])
    out = []
    for i in range(len(P)):
        near = np.flatnonzero(D[i, :i] < radius_m)
        near = near[near < i - same_pass]
        if len(near):
            out.append((i, int(near.min())))
    return out


def test_loop_walk_revisits_only_after_the_retrieval_gap():
    params = loop_world_params(120, 3.0)
    walk = loop_walk(params, 120, 3.0)
    P, F = walk.T_world_pano[:, :3, 3], walk.T_world_pano[:, :3, 2]
    pairs = _first_visit_gaps(P)
    assert len(pairs) >= 20
    assert min(i - j for i, j in pairs) > 80
    cos = np.array([F[i] @ F[j] for i, j in pairs])
    assert (cos > 0.9).sum() >= 5 and (cos < -0.9).sum() >= 5  # same- and opposite-heading revisits


def test_loop_walk_speed_gravity_and_heading():
    params = loop_world_params(120, 3.0)
    walk = loop_walk(params, 120, 3.0)
    T = walk.T_world_pano
    speed = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1) * 3.0
    assert 1.0 <= np.median(speed) <= 1.3 and speed.max() < 1.6
    np.testing.assert_allclose(T[:, :3, 1], np.tile([0, 0, -1.0], (120, 1)), atol=1e-12)  # y = down
    np.testing.assert_allclose(T[:, 2, 3], 1.6)
    vel = np.gradient(T[:, :3, 3], axis=0)
    assert np.mean(np.einsum("ij,ij->i", vel, T[:, :3, 2]) > 0) > 0.95  # looks where it walks
    np.testing.assert_allclose(np.diff(walk.timestamps_s), 1 / 3.0)


def test_tum_walk_resamples_by_time_and_follows_motion(tmp_path):
    t = 100.0 + np.arange(0, 20, 1 / 30.0)
    pos = np.c_[np.cos(t / 3.0) * 5, np.sin(t / 3.0) * 5, 1.2 + 0.01 * np.sin(t)]
    write_tum(tmp_path / "gt.txt", Trajectory(t, pose_from_rt(np.stack([rot_z(0.3)] * len(t)), pos)))
    walk = tum_walk(tmp_path / "gt.txt", 3.0, n_panoramas=40)
    assert len(walk) == 40 and walk.timestamps_s[0] == pytest.approx(105.0)
    np.testing.assert_allclose(np.diff(walk.timestamps_s), 1 / 3.0, atol=1e-9)
    P = walk.T_world_pano[:, :3, 3]
    expect = np.c_[np.cos(walk.timestamps_s / 3.0) * 5, np.sin(walk.timestamps_s / 3.0) * 5]
    np.testing.assert_allclose(P[:, :2], expect, atol=2e-3)
    np.testing.assert_allclose(P[:, 2], 1.2 + 0.01 * np.sin(walk.timestamps_s), atol=1e-3)
    tangent = np.c_[-np.sin(walk.timestamps_s / 3.0), np.cos(walk.timestamps_s / 3.0), 0 * P[:, 0]]
    assert np.all(np.einsum("ij,ij->i", tangent[2:-2], walk.T_world_pano[2:-2, :3, 2]) > 0.99)


@pytest.mark.skipif(not HILTI.is_dir(), reason="shared Hilti data not found beside the checkout")
def test_tum_walk_of_hilti_floor_1():
    path = HILTI / "groundtruth/floor_1_2025-05-05_run_1.txt"
    walk = tum_walk(path, 3.0)
    gt = read_tum(path)
    assert walk.timestamps_s[0] == pytest.approx(gt.timestamps_s[0] + 5.0)
    assert abs(len(walk) - (gt.timestamps_s[-1] - gt.timestamps_s[0] - 5.0) * 3.0) <= 1
    assert 0.5 < np.median(walk.T_world_pano[:, 2, 3]) < 1.5  # camera height from the GT z
