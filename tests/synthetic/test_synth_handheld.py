import numpy as np

from rigor.geometry.views import pano_rotation_from_heading
from rigor.synthetic.handheld import GRAVITY_MPS2, HandheldMotion, synthesize_imu
from rigor.synthetic.trajectories import Walk
from tests.bag_helpers import toy_rig


def _walk(speed_mps: float, n: int = 40) -> Walk:
    t = 100.0 + np.arange(n) / 3.0
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = pano_rotation_from_heading(0.3)
    T[:, :3, 3] = np.c_[speed_mps * (t - t[0]) * np.cos(0.3), speed_mps * (t - t[0]) * np.sin(0.3), np.full(n, 1.6)]
    return Walk(t, T)


def test_hand_tilts_up_to_the_amplitude_and_cam0_is_upside_down():
    m = HandheldMotion(_walk(1.0), tilt_max_deg=15.0, seed=3)
    T = m.T_world_cam0(np.linspace(101.0, 112.0, 500))
    up_in_cam0 = np.einsum("nji,j->ni", T[:, :3, :3], [0.0, 0.0, 1.0])
    tilt = np.degrees(np.arccos(up_in_cam0[:, 1]))  # sensor mounted upside down: its +y is up
    assert tilt.max() < 15.0 * np.sqrt(2) + 1.5 and tilt.max() > 5.0
    flat = HandheldMotion(_walk(1.0), tilt_max_deg=0.0, step_hz=0.0).T_world_cam0(np.array([105.0]))[0]
    np.testing.assert_allclose(flat[:3, 1], [0.0, 0.0, 1.0], atol=1e-12)


def test_imu_at_constant_velocity_reads_gravity_up_and_the_gyro_integrates_the_attitude():
    rig = toy_rig()
    m = HandheldMotion(_walk(1.0), tilt_max_deg=10.0, step_hz=0.0, seed=1)
    t = np.arange(102.0, 106.0, 0.001)
    acc, gyro = synthesize_imu(m, rig.cam0.T_cam_imu, t, None)
    T_imu = m.T_world_cam0(t) @ rig.cam0.T_cam_imu
    up = np.einsum("nji,j->ni", T_imu[:, :3, :3], [0.0, 0.0, GRAVITY_MPS2])
    assert np.abs(acc - up).max() < 0.3  # only the slow tilt's lever-arm accelerations remain
    R = T_imu[0, :3, :3]
    from rigor.geometry.so3 import so3_exp
    for w in gyro[:-1]:
        R = R @ so3_exp(w * 0.001)
    assert np.degrees(np.arccos((np.trace(R.T @ T_imu[-1, :3, :3]) - 1) / 2)) < 0.05
    noisy, _ = synthesize_imu(m, rig.cam0.T_cam_imu, t, rig.imu, seed=2)
    sd = np.std(noisy - acc, axis=0)
    assert np.all(np.abs(sd / (rig.imu.accelerometer_noise_density * np.sqrt(1000.0)) - 1) < 0.3)
