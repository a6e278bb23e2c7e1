"""Shared by the bag tests: a toy dual-fisheye rig (made-up numbers of the same kind as a real Kalibr
calibration), a tiny synthetic bag written by ``rigor synth``'s writer, and hand-made bags for bad input."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from rigor.core.rig import ImuNoise, RigCalibration, RigCamera
from rigor.geometry.fisheye import FisheyeModel

R_CAM0_IMU = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def toy_rig(width: int = 74, height: int = 72, shift_s: float = -0.0065) -> RigCalibration:
    """Two 195° equidistant fisheyes back to back (cam1 = cam0 turned 180° about y, 4 cm behind)."""
    f = 0.5 * height / np.radians(97.5)
    lens = FisheyeModel("equidistant", (f, f * 0.996, (width - 1) / 2 + 0.4, (height - 1) / 2 - 0.3),
                        (0.03, -0.02, 0.003, -0.0005), (width, height))
    T0 = np.eye(4)
    T0[:3, :3] = R_CAM0_IMU
    T0[:3, 3] = (0.02, 0.014, -0.012)
    T10 = np.eye(4)
    T10[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    T10[:3, 3] = (0.0, 0.0, -0.04)
    T1 = T10 @ T0
    imu = ImuNoise(0.003, 0.0013, 0.0005, 0.0004, 1000.0)
    return RigCalibration(RigCamera(lens, tuple(T0.ravel()), shift_s), RigCamera(lens, tuple(T1.ravel()), shift_s),
                          imu)


def tiny_bag(out: Path, rig: RigCalibration | None = None, **kw) -> Path:
    """A few seconds of the loop world: 4 Hz images, 100 Hz IMU (``kw`` overrides); returns ``out``."""
    from rigor.synthetic.bag_writer import synthesize_bag

    args = dict(world="loop", duration_s=2.5, cam_rate_hz=4.0, imu_rate_hz=100.0, gt_vis_width=64, gt_spacing_m=0.1)
    args.update(kw)
    return synthesize_bag(out, rig or toy_rig(), **args)


def handmade_bag(path: Path, cam_stamps: list[float], imu_stamps: list[float], *, bad: tuple[int, ...] = (),
                 topics: tuple[str, str, str] = ("/cam0/image_raw/compressed", "/cam1/image_raw/compressed",
                                                 "/imu/data_raw"), size: tuple[int, int] = (74, 72),
                 storage: str = "sqlite3", cam1_lag_s: float = 0.001) -> Path:
    """A bag with grey JPEGs of ``size`` at ``cam_stamps`` (cam1 ``cam1_lag_s`` later; the frames in ``bad``
    carry bytes that are no image) and a resting IMU at ``imu_stamps``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Img, Imu = T["sensor_msgs/msg/CompressedImage"], T["sensor_msgs/msg/Imu"]
    jpeg = cv2.imencode(".jpg", np.full((size[1], size[0], 3), 128, np.uint8))[1].ravel()

    def hdr(t):
        ns = int(round(t * 1e9))
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                        frame_id="x"), ns

    events = [(t, 0, i) for i, t in enumerate(cam_stamps)] + [(t + cam1_lag_s, 1, i) for i, t in enumerate(cam_stamps)]
    events += [(t, 2, i) for i, t in enumerate(imu_stamps)]
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = [w.add_connection(topics[0], Img.__msgtype__, typestore=ts),
                 w.add_connection(topics[1], Img.__msgtype__, typestore=ts),
                 w.add_connection(topics[2], Imu.__msgtype__, typestore=ts)]
        V, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
        for t, kind, i in sorted(events):
            h, ns = hdr(t)
            if kind < 2:
                data = np.frombuffer(b"not a jpeg", np.uint8) if i in bad else jpeg
                raw = ts.serialize_cdr(Img(header=h, format="jpeg", data=data), Img.__msgtype__)
            else:
                raw = ts.serialize_cdr(Imu(header=h, orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
                                           orientation_covariance=np.zeros(9), angular_velocity=V(x=0.0, y=0.0, z=0.0),
                                           angular_velocity_covariance=np.zeros(9),
                                           linear_acceleration=V(x=9.81, y=0.0, z=0.0),
                                           linear_acceleration_covariance=np.zeros(9)), Imu.__msgtype__)
            w.write(conns[kind], ns, raw)
    return path
