"""The calibrated dual-fisheye rig: two fisheye cameras, their extrinsics to the IMU, time shifts, IMU noise.

Parsed from Kalibr YAML by :mod:`rigor.io.calib`; read by the stitch and level stages (``rigor.method``) and
the synthetic bag writer. Convention: ``T_cam_imu`` (4, 4) float64 maps IMU coordinates into the camera's
OpenCV frame (Kalibr's ``T_cam_imu``); ``timeshift_cam_imu_s`` is Kalibr's ``t_imu = t_cam + shift``.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

from rigor.geometry.fisheye import FisheyeModel
from rigor.geometry.poses import invert_pose


@dataclass(frozen=True)
class RigCamera:
    """One camera of the rig: its lens, ``T_cam_imu`` (row-major 16 floats) and time shift (s)."""

    lens: FisheyeModel
    T_cam_imu_flat: tuple[float, ...]
    timeshift_cam_imu_s: float = 0.0

    @property
    def T_cam_imu(self) -> np.ndarray:
        """(4, 4) float64, IMU -> camera."""
        return np.array(self.T_cam_imu_flat, dtype=np.float64).reshape(4, 4)


@dataclass(frozen=True)
class ImuNoise:
    """Kalibr IMU noise: densities per sqrt(Hz) (m/s^2, rad/s) and random walks (m/s^3, rad/s^2) per sqrt(Hz)."""

    accelerometer_noise_density: float
    accelerometer_random_walk: float
    gyroscope_noise_density: float
    gyroscope_random_walk: float
    update_rate_hz: float


@dataclass(frozen=True)
class RigCalibration:
    """cam0 (the body frame of the rig's outputs), cam1 and optionally the IMU's noise."""

    cam0: RigCamera
    cam1: RigCamera
    imu: ImuNoise | None = None

    @property
    def T_cam1_cam0(self) -> np.ndarray:
        """(4, 4) float64 cam0 -> cam1: ``T_cam1_imu T_cam0_imu^-1``."""
        return self.cam1.T_cam_imu @ invert_pose(self.cam0.T_cam_imu)

    def scaled(self, factor: float) -> "RigCalibration":
        """The same rig for images resized by ``factor`` (lenses scaled, extrinsics unchanged)."""
        return RigCalibration(*(RigCamera(c.lens.scaled(factor), c.T_cam_imu_flat, c.timeshift_cam_imu_s)
                                for c in (self.cam0, self.cam1)), self.imu)

    def to_json(self) -> dict:
        """A JSON-able description (what the stitch key covers)."""
        def cam(c: RigCamera) -> dict:
            return {"model": c.lens.model, "intrinsics": [float(x) for x in c.lens.intrinsics],
                    "distortion": [float(x) for x in c.lens.distortion], "size": [int(x) for x in c.lens.size],
                    "T_cam_imu": [float(x) for x in c.T_cam_imu_flat], "timeshift_cam_imu_s": float(c.timeshift_cam_imu_s)}
        return {"cam0": cam(self.cam0), "cam1": cam(self.cam1)}

    def digest(self) -> str:
        """sha256 of :meth:`to_json` (canonical JSON; the IMU noise does not change a stitched image)."""
        return hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()
