"""level.method smoother (rigor.method.level_smoother) on IMU streams: a resting rig's bias and tilt, a sustained
turn, a too-short stream, dispatch, and the whole Hilti floor-1 walk against the calibration's bias walk."""
from dataclasses import replace

import numpy as np
import pytest
from level_helpers import angle_deg, handheld_walk  # tests/level_helpers.py

from rigor.config.capture_in import LevelConfig
from rigor.errors import CaptureError
from rigor.geometry.so3 import rot_x, rot_z
from rigor.method.level import complementary_gravity, gravity_at
from rigor.method.level_smoother import DEFAULT_NOISE, smooth_attitude, smoother_gravity
from rigor.synthetic.handheld import synthesize_imu

G = 9.81
RATE_HZ = 200.0
CFG = LevelConfig(method="smoother")


def _white(rng, shape, density):
    return rng.normal(size=shape) * density * np.sqrt(RATE_HZ)  # Kalibr's discrete white noise


def test_smoother_recovers_a_constant_gyro_bias_and_the_tilt_of_a_resting_rig():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 20.0, 1.0 / RATE_HZ)
    R_nav_imu = rot_x(np.radians(12.0)) @ rot_z(np.radians(-7.0))
    up_imu = R_nav_imu.T @ np.array([0.0, 0.0, 1.0])
    bias = np.array([4e-3, -3e-3, 2e-3])  # rad/s, well above the white noise's 20 s average
    acc = up_imu * G + _white(rng, (len(t), 3), DEFAULT_NOISE.accelerometer_noise_density)
    gyro = bias + _white(rng, (len(t), 3), DEFAULT_NOISE.gyroscope_noise_density)
    nodes, R, b = smooth_attitude(t, acc, gyro, CFG, DEFAULT_NOISE)
    err = angle_deg(R[:, 2], up_imu)  # R_nav_imu^T e_z = up at every node
    assert np.median(err) < 0.05 and np.max(err) < 0.1
    # at rest only the bias across gravity is observable (about the vertical it only turns the heading)
    across = (np.eye(3) - np.outer(up_imu, up_imu)) @ (b - bias).T
    assert np.max(np.linalg.norm(across, axis=0)) < 3e-4
    g = smoother_gravity(t, acc, gyro, np.array([0, len(t) // 3, len(t) - 1]), CFG, DEFAULT_NOISE)
    assert np.max(angle_deg(g, up_imu)) < 0.1
    # without the bias estimate the gyro alone drifts: 20 s x 4e-3 rad/s across gravity is degrees
    assert np.degrees(np.linalg.norm(np.cross(bias, up_imu)) * 20.0) > 4.0


def _circle(tilt_deg: float, radius_m: float, speed_mps: float, duration_s: float):
    """A rig carried at constant speed around a circle, tilted by ``tilt_deg`` about its x: exact IMU."""
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    w = speed_mps / radius_m
    R_tilt = rot_x(np.radians(tilt_deg))
    R = np.stack([rot_z(w * tt) @ R_tilt for tt in t])  # R_nav_imu
    a_nav = -w * w * radius_m * np.stack([np.cos(w * t), np.sin(w * t), 0 * t], axis=1)  # centripetal
    acc = np.einsum("nji,nj->ni", R, a_nav + [0.0, 0.0, G])
    gyro = np.tile(R_tilt.T @ np.array([0.0, 0.0, w]), (len(t), 1))
    return t, acc, gyro, R[:, 2]


def test_smoother_is_not_fooled_by_a_sustained_centripetal_acceleration():
    t, acc, gyro, up = _circle(tilt_deg=10.0, radius_m=2.0, speed_mps=1.2, duration_s=30.0)  # 0.72 m/s^2
    rng = np.random.default_rng(5)
    acc = acc + _white(rng, acc.shape, DEFAULT_NOISE.accelerometer_noise_density)
    gyro = gyro + _white(rng, gyro.shape, DEFAULT_NOISE.gyroscope_noise_density)
    idx = np.arange(0, len(t), int(RATE_HZ / 3))
    err = angle_deg(smoother_gravity(t, acc, gyro, idx, CFG, DEFAULT_NOISE), up[idx])
    naive = angle_deg(acc[idx], up[idx])  # the accelerometer alone reads the turn as ~4 deg of tilt
    ref = angle_deg(complementary_gravity(t, acc, gyro, idx, LevelConfig()), up[idx])
    assert np.median(naive) > 3.0 and np.median(ref[len(idx) // 2:]) > 1.0
    assert np.median(err) < 0.5 and np.max(err) < 1.0  # a tenth of what the turn would tilt


def test_smoother_refuses_a_too_short_imu_stream_with_what_to_do():
    t = np.arange(0.0, 0.6, 1.0 / RATE_HZ)
    acc = np.tile([0.0, 0.0, G], (len(t), 1))
    with pytest.raises(CaptureError, match=r"spans 0\.59\d s .*level\.method window"):
        smoother_gravity(t, acc, 0 * acc, np.array([0]), CFG)
    with pytest.raises(CaptureError, match="1 samples"):
        smoother_gravity(t[:1], acc[:1], 0 * acc[:1], np.array([0]), CFG)


def test_gravity_at_dispatches_to_the_smoother():
    t, acc, gyro, _ = _circle(tilt_deg=5.0, radius_m=3.0, speed_mps=1.0, duration_s=4.0)
    i = np.array([0, len(t) - 1])
    np.testing.assert_allclose(gravity_at(t, acc, gyro, i, CFG), smoother_gravity(t, acc, gyro, i, CFG))
    assert LevelConfig().method == "velocity"  # the default; the smoother one setting away (docs/bags.md)


def test_the_bias_walk_scale_levels_a_whole_walk_better_than_kalibrs_value():
    """The whole floor-1 GT walk (126 s) with the hand of seed 0 and Kalibr's noise (IMU at 200 Hz): with the
    calibration's gyro random walk (scale 1) the bias is too stiff to follow its walk over minutes, and
    the walk's accelerations tilt the attitude instead (measured, noise seeds 0-3, median / p95: 0.70 / 1.56,
    1.15 / 1.96, 0.71 / 1.99, 0.76 / 1.58 deg); the default scale 5 gives 0.48 / 0.84, 0.48 / 1.01, 0.55 /
    1.01, 0.47 / 0.85 (bench/level_walks.py: the same on both GT walks at 1 kHz, seeds held out)."""
    noise = replace(DEFAULT_NOISE, update_rate_hz=RATE_HZ)
    motion, t, idx, up = handheld_walk(RATE_HZ)
    assert t[-1] > 120 and LevelConfig().smoother_gyro_walk_scale == 5.0
    med, p95 = np.zeros((4, 2)), np.zeros((4, 2))
    for s in range(4):
        acc, gyro = synthesize_imu(motion, np.eye(4), t, noise, seed=s)
        for j, cfg in enumerate((CFG, CFG.model_copy(update={"smoother_gyro_walk_scale": 1.0}))):
            err = angle_deg(smoother_gravity(t, acc, gyro, idx, cfg, noise), up)
            med[s, j], p95[s, j] = np.median(err), np.percentile(err, 95)
    assert np.all(med[:, 0] < med[:, 1]) and np.all(p95[:, 0] < p95[:, 1])
    assert med[:, 0].mean() < 0.75 * med[:, 1].mean() and np.max(p95[:, 0]) < 1.1
