"""level.method velocity (rigor.method.level_velocity) on IMU streams only: a rig at rest, the Hilti floor-1
walk of the README's bag (its sustained accelerations bias the attitude-only smoother), a too-short stream."""
from dataclasses import replace

import numpy as np
import pytest
from level_helpers import angle_deg, handheld_walk  # tests/level_helpers.py

from rigor.config.capture_in import LevelConfig
from rigor.errors import CaptureError
from rigor.geometry.so3 import rot_x, rot_z
from rigor.method.level import gravity_at
from rigor.method.level_smoother import DEFAULT_NOISE
from rigor.method.level_velocity import smooth_velocity, velocity_gravity, velocity_nodes
from rigor.synthetic.handheld import synthesize_imu

G = 9.81
RATE_HZ = 200.0
NOISE = replace(DEFAULT_NOISE, update_rate_hz=RATE_HZ)
CFG = LevelConfig(method="velocity")


def test_velocity_smoother_levels_a_resting_rig_and_finds_it_still():
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 12.0, 1.0 / RATE_HZ)
    R_nav_imu = rot_x(np.radians(-9.0)) @ rot_z(np.radians(20.0))
    up = R_nav_imu.T @ np.array([0.0, 0.0, 1.0])
    acc = up * G + rng.normal(size=(len(t), 3)) * NOISE.accelerometer_noise_density * np.sqrt(RATE_HZ)
    white = NOISE.gyroscope_noise_density * np.sqrt(RATE_HZ)
    gyro = np.array([2e-3, -1e-3, 0.0]) + rng.normal(size=(len(t), 3)) * white
    sol = smooth_velocity(t, acc, gyro, CFG, NOISE)
    assert np.max(angle_deg(sol["R_nav_imu"][:, 2], up)) < 0.1
    assert np.max(np.linalg.norm(sol["v_nav"], axis=1)) < 0.05  # m/s: at rest
    assert abs(float(sol["g0"][0]) - G) < 0.01
    g = velocity_gravity(t, acc, gyro, np.array([0, len(t) // 2, len(t) - 1]), CFG, NOISE)
    assert np.max(angle_deg(g, up)) < 0.1


@pytest.fixture(scope="module")
def floor1_walk():
    """The README bag's motion: the floor-1 GT walk's first 30 s with the hand of seed 0, the IMU at 200 Hz."""
    return handheld_walk(RATE_HZ, 31.0)


def _medians(floor1_walk, noise_seed):
    motion, t, idx, up = floor1_walk
    acc, gyro = synthesize_imu(motion, np.eye(4), t, None if noise_seed is None else NOISE, seed=noise_seed or 0)
    return tuple(float(np.median(angle_deg(gravity_at(t, acc, gyro, idx, LevelConfig(method=m), NOISE), up)))
                 for m in ("velocity", "smoother"))


def test_velocity_states_absorb_the_walks_sustained_accelerations(floor1_walk):
    """The attitude-only smoother reads the walk's speed changes and its U-turn as tilt, also with an exact
    IMU; velocity states with the speed prior much less (measured with the drifting pace: exact IMU 0.26 deg
    against 0.39 deg median; Kalibr noise seeds 0-3: 0.41 / 0.28 / 0.24 / 0.26 against 0.37 / 0.48 / 0.57 /
    0.40: not on every noise draw; one speed for the stream gave 0.27 and 0.46 / 0.27 / 0.31 / 0.28)."""
    vel, old = _medians(floor1_walk, None)
    assert old > 0.38 and vel < 0.75 * old
    noisy = np.array([_medians(floor1_walk, s) for s in range(4)])
    assert np.sum(noisy[:, 0] < noisy[:, 1]) >= 3
    assert noisy[:, 0].mean() < 0.75 * noisy[:, 1].mean() and noisy[:, 0].mean() < 0.36


def test_velocity_nodes_merge_a_short_last_interval():
    t = np.arange(0.0, 2.05, 0.01)  # nodes every 0.5 s and a 0.05 s tail
    nodes = velocity_nodes(t, 0.5)
    assert nodes[-1] == len(t) - 1
    assert np.min(np.diff(t[nodes])) >= 0.25


def test_velocity_refuses_a_too_short_imu_stream_with_what_to_do():
    t = np.arange(0.0, 0.7, 1.0 / RATE_HZ)
    acc = np.tile([0.0, 0.0, G], (len(t), 1))
    with pytest.raises(CaptureError, match=r"spans 0\.69\d s .*level\.method velocity needs at least 1 s.*"
                                           r"level\.method window or complementary"):
        velocity_gravity(t, acc, 0 * acc, np.array([0]), CFG)


def test_gravity_at_dispatches_to_the_velocity_smoother():
    t = np.arange(0.0, 3.0, 1.0 / RATE_HZ)
    up = rot_x(np.radians(5.0)).T @ np.array([0.0, 0.0, 1.0])
    acc = np.tile(up * G, (len(t), 1))
    i = np.array([0, len(t) - 1])
    np.testing.assert_allclose(gravity_at(t, acc, 0 * acc, i, LevelConfig(method="velocity"), NOISE),
                               velocity_gravity(t, acc, 0 * acc, i, CFG, NOISE))
    assert LevelConfig().method == "velocity"  # the default (docs/bags.md, step 4)


def test_a_drifting_walking_pace_levels_a_whole_walk_within_the_aim():
    """The whole floor-1 GT walk (126 s) with the hand of seed 0 and Kalibr's noise (IMU at 200 Hz): the
    default (a walking speed per node, linked by a random walk) against one speed for the whole walk and
    the attitude-only smoother. Measured, noise seeds 0-3, median / p95 (deg): default 0.32 / 0.61, 0.30 /
    0.83, 0.27 / 0.64, 0.25 / 0.43; one speed 0.30 / 0.57, 0.40 / 0.88, 0.22 / 0.63, 0.45 / 1.34; smoother
    0.48 / 0.84, 0.48 / 1.01, 0.55 / 1.01, 0.47 / 0.85 (bench/level_walks.py: both GT walks at 1 kHz)."""
    motion, t, idx, up = handheld_walk(RATE_HZ)
    assert t[-1] > 120 and LevelConfig().velocity_speed_walk_mps > 0
    cfgs = (LevelConfig(), LevelConfig(velocity_speed_walk_mps=0.0), LevelConfig(method="smoother"))
    med, p95 = np.zeros((4, 3)), np.zeros((4, 3))
    for s in range(4):
        acc, gyro = synthesize_imu(motion, np.eye(4), t, NOISE, seed=s)
        for j, cfg in enumerate(cfgs):
            err = angle_deg(gravity_at(t, acc, gyro, idx, cfg, NOISE), up)
            med[s, j], p95[s, j] = np.median(err), np.percentile(err, 95)
    assert np.all(med[:, 0] < med[:, 2]) and np.all(p95[:, 0] < p95[:, 2])  # better than the smoother
    assert med[:, 0].mean() < 0.7 * med[:, 2].mean() and np.max(p95[:, 0]) < 0.9
    assert med[:, 0].mean() < 0.9 * med[:, 1].mean() and np.max(p95[:, 0]) < 0.8 * np.max(p95[:, 1])
