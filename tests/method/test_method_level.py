import numpy as np

from rigor.config.capture_in import LevelConfig
from rigor.geometry.so3 import rot_x, rot_z, so3_exp
from rigor.method.level import (complementary_gravity, gravity_at, integrate_gyro, level_rotations,
                                levelling_rotation, nearest_sample, rotate_equirect, window_gravity)


def test_levelling_rotation_makes_y_down_and_keeps_the_optical_axis_heading():
    R_tilt = rot_x(np.radians(12.0)) @ rot_z(np.radians(-8.0))  # cam0 <- level, a handheld tilt
    up_cam0 = R_tilt @ np.array([0.0, -1.0, 0.0])
    R = levelling_rotation(up_cam0)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R @ up_cam0, [0.0, -1.0, 0.0], atol=1e-12)  # up -> -y of the panorama
    z = R @ np.array([0.0, 0.0, 1.0])  # cam0's optical axis stays in the panorama's y-z plane, forward
    assert abs(z[0]) < 1e-12 and z[2] > 0.9


def test_levelling_matches_the_reference_L_times_rotate180():
    d = np.array([0.1, 0.95, -0.2])
    d /= np.linalg.norm(d)
    f = np.array([0.0, 0.0, 1.0]) - d[2] * d
    f /= np.linalg.norm(f)
    L = np.stack([np.cross(d, f), d, f], axis=1)  # the reference's [r | d | f] (columns in cam0)
    np.testing.assert_allclose(levelling_rotation(d).T, L @ np.diag([-1.0, -1.0, 1.0]), atol=1e-12)


def test_filter_follows_gyro_and_settles_on_the_accelerometer():
    # the rig turns at 0.3 rad/s about x for 4 s; the accelerometer reads the true up with a bias-free
    # tilt, so the filter must track it (gyro) and not lag (tau only weighs the accelerometer)
    t = np.arange(0.0, 4.0, 0.005)
    w = np.array([0.3, 0.0, 0.0])
    up = np.array([0.0, 0.0, 9.81])
    acc = np.stack([so3_exp(-w * ti) @ up for ti in t])
    gyro = np.tile(w, (len(t), 1))
    g = complementary_gravity(t, acc, gyro, np.array([len(t) - 1, 0, 200]), LevelConfig())
    for k, i in enumerate([len(t) - 1, 0, 200]):
        np.testing.assert_allclose(g[k], acc[i], atol=2e-3)
    # a wrong initial direction decays with tau = 2 s when the rig rests
    acc_rest = np.tile(up, (len(t), 1))
    acc_rest[0] = [0.0, 9.81 * np.sin(0.2), 9.81 * np.cos(0.2)]
    g = complementary_gravity(t, acc_rest, gyro * 0, np.array([len(t) - 1]), LevelConfig(tau_s=1.0))[0]
    err = np.arccos(g @ up / np.linalg.norm(g) / 9.81)
    assert err < 0.2 * np.exp(-3.5) and err > 0.2 * np.exp(-4.5)


def test_nearest_sample_prefers_the_earlier_on_ties():
    t = np.array([0.0, 1.0, 2.0])
    np.testing.assert_array_equal(nearest_sample(t, np.array([0.5, 1.4, 1.6, -3.0, 9.0])), [0, 1, 2, 0, 2])


def test_level_rotations_reuse_the_previous_on_nan():
    R_c_i = np.eye(3)
    g = np.array([[0.0, -9.8, 0.0], [np.nan, 0.0, 0.0], [0.0, -9.8, 0.5]])
    R = level_rotations(g, R_c_i)
    np.testing.assert_allclose(R[1], R[0])
    assert not np.allclose(R[2], R[0])


def test_rotate_equirect_round_trip():
    H, W = 64, 128
    yy, xx = np.mgrid[0:H, 0:W]
    img = (127 + 60 * np.sin(2 * np.pi * xx / W) * np.cos(np.pi * (yy + 0.5) / H)).astype(np.float32)
    R = rot_x(np.radians(10.0)) @ rot_z(np.radians(5.0))
    back = rotate_equirect(rotate_equirect(img, R), R.T)
    inner = slice(12, H - 12)  # the poles resample worst
    assert np.abs(back[inner] - img[inner]).mean() < 0.5
    assert np.abs(rotate_equirect(img, R)[inner] - img[inner]).mean() > 2.0  # the rotation does something


def _deg(g: np.ndarray, up: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(g @ up / np.linalg.norm(g) / np.linalg.norm(up), -1, 1))))


def test_window_follows_the_gyro_while_the_rig_turns():
    t = np.arange(0.0, 12.0, 0.005)
    w = np.array([0.3, 0.0, 0.1])
    up = np.array([0.0, 0.0, 9.81])
    acc = np.stack([so3_exp(-w * ti) @ up for ti in t])
    idx = np.array([0, 1200, len(t) - 1])
    g = window_gravity(t, acc, np.tile(w, (len(t), 1)), idx, LevelConfig(method="window"))
    for k, i in enumerate(idx):
        assert _deg(g[k], acc[i]) < 0.01


def test_window_cancels_a_gyro_bias_and_a_walk_s_acceleration():
    # the rig rests level; the gyro has a constant bias (the reference filter lags by ~ bias tau), and the rig
    # speeds up to 1 m/s and stops again over 4 s (a 2 s filter reads the push as tilt)
    t = np.arange(0.0, 30.0, 0.005)
    up = np.array([0.0, 0.0, 9.81])
    gyro = np.tile([0.01, 0.0, 0.0], (len(t), 1))
    acc = np.tile(up, (len(t), 1))
    push = (t > 13) & (t < 17)
    acc[push, 0] = np.where(t[push] < 15, 0.5, -0.5)
    i = np.array([int(np.searchsorted(t, 15.0))])
    win = window_gravity(t, acc, gyro, i, LevelConfig(method="window"))[0]
    ref = complementary_gravity(t, acc, gyro, i, LevelConfig())[0]
    assert _deg(ref, up) > 2.0
    assert _deg(win, up) < 0.05
    only_bias = window_gravity(t, np.tile(up, (len(t), 1)), gyro, i, LevelConfig(method="window"))[0]
    assert _deg(only_bias, up) < 1e-3  # a symmetric window: the bias's drift cancels


def test_gravity_at_dispatches_on_the_method():
    t = np.arange(0.0, 10.0, 0.01)
    acc = np.tile([0.0, 0.0, 9.81], (len(t), 1))
    acc[:500, 1] = 3.0  # a sideways push during the first half only
    gyro = np.zeros_like(acc)
    i = np.array([499])
    np.testing.assert_allclose(gravity_at(t, acc, gyro, i, LevelConfig(method="complementary")),
                               complementary_gravity(t, acc, gyro, i, LevelConfig()))
    np.testing.assert_allclose(gravity_at(t, acc, gyro, i, LevelConfig(method="window")),
                               window_gravity(t, acc, gyro, i, LevelConfig()))


def test_integrate_gyro_constant_rate():
    t = np.arange(0.0, 2.0, 0.001)
    w = np.array([0.2, -0.1, 0.4])
    R = integrate_gyro(t, np.tile(w, (len(t), 1)))
    np.testing.assert_allclose(R[-1], so3_exp(w * t[-1]), atol=1e-9)
