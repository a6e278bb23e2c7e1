"""Kalibr calibration files of the dual-fisheye rig -> :class:`rigor.core.rig.RigCalibration`.

``kalibr_imucam_chain.yaml`` (camchain): ``cam0`` and ``cam1`` with ``camera_model`` ``pinhole`` +
``distortion_model`` ``equidistant`` (4 coefficients) or ``camera_model`` ``eucm`` (``distortion_model``
``none``, 6 intrinsics alpha, beta, fx, fy, cx, cy), ``resolution``, ``T_cam_imu``, ``timeshift_cam_imu``.
``kalibr_imu_chain.yaml``: ``imu0`` noise densities and random walks. Kalibr writes a ``%YAML:1.0`` first
line that YAML 1.1 parsers refuse; it is dropped. Every problem is a one-line :class:`ConfigError` naming
the file.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from rigor.core.rig import ImuNoise, RigCalibration, RigCamera
from rigor.errors import ConfigError
from rigor.geometry.fisheye import FisheyeModel

IMU_CHAIN_NAME = "kalibr_imu_chain.yaml"


def _load_yaml(path: Path) -> dict:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the calibration ({exc.strerror}); give --calib "
                          "kalibr_imucam_chain.yaml") from None
    body = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("%"))
    try:
        doc = yaml.safe_load(body)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a Kalibr YAML mapping (cam0:, cam1: or imu0:)")
    return doc


def _camera(path: Path, name: str, doc: dict) -> RigCamera:
    cam = doc.get(name)
    if not isinstance(cam, dict):
        raise ConfigError(f"{path}: no {name} camera; a dual-fisheye camchain needs cam0 and cam1")
    try:
        model = cam["camera_model"]
        dist_model = cam.get("distortion_model", "none")
        intr = tuple(float(x) for x in cam["intrinsics"])
        dist = tuple(float(x) for x in cam.get("distortion_coeffs") or ())
        size = tuple(int(x) for x in cam["resolution"])
        T = np.array(cam["T_cam_imu"], dtype=np.float64)
        shift = float(cam.get("timeshift_cam_imu", 0.0))
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: {name} lacks or has an unreadable field ({exc})") from None
    if model == "pinhole" and dist_model == "equidistant":
        lens_model, n_intr, n_dist = "equidistant", 4, 4
    elif model == "eucm":
        lens_model, n_intr, n_dist = "eucm", 6, 0
    else:
        raise ConfigError(f"{path}: {name} has camera_model {model!r} / distortion_model {dist_model!r}; "
                          "supported: pinhole + equidistant, eucm")
    if len(intr) != n_intr or len(dist) != n_dist or len(size) != 2 or T.shape != (4, 4):
        raise ConfigError(f"{path}: {name} ({lens_model}) needs {n_intr} intrinsics, {n_dist} distortion "
                          f"coefficients, resolution [w, h] and a 4x4 T_cam_imu")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise ConfigError(f"{path}: {name} T_cam_imu is not a rigid transform")
    return RigCamera(FisheyeModel(lens_model, intr, dist, (size[0], size[1])), tuple(T.ravel().tolist()), shift)


def read_imu_chain(path: str | Path) -> ImuNoise:
    """``imu0`` noise of a Kalibr imu chain (densities, random walks, update rate)."""
    doc = _load_yaml(Path(path))
    imu = doc.get("imu0")
    if not isinstance(imu, dict):
        raise ConfigError(f"{path}: no imu0 section (expected a Kalibr kalibr_imu_chain.yaml)")
    try:
        return ImuNoise(float(imu["accelerometer_noise_density"]), float(imu["accelerometer_random_walk"]),
                        float(imu["gyroscope_noise_density"]), float(imu["gyroscope_random_walk"]),
                        float(imu.get("update_rate", 1000.0)))
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: imu0 lacks or has an unreadable noise field ({exc})") from None


def read_kalibr(path: str | Path, imu_chain: str | Path | None = None) -> RigCalibration:
    """The rig of a Kalibr camchain; the IMU noise from ``imu_chain``, else from ``kalibr_imu_chain.yaml``
    beside the camchain when present (else None)."""
    path = Path(path)
    doc = _load_yaml(path)
    sibling = path.parent / IMU_CHAIN_NAME
    imu = read_imu_chain(imu_chain) if imu_chain else (read_imu_chain(sibling) if sibling.is_file() else None)
    return RigCalibration(_camera(path, "cam0", doc), _camera(path, "cam1", doc), imu)


def write_kalibr(path: str | Path, calib: RigCalibration, topics: tuple[str, str] = ("/cam0/image_raw",
                                                                                       "/cam1/image_raw")) -> None:
    """Write ``calib`` as a Kalibr camchain (read back by :func:`read_kalibr`)."""
    doc = {}
    for name, cam, topic in (("cam0", calib.cam0, topics[0]), ("cam1", calib.cam1, topics[1])):
        eq = cam.lens.model == "equidistant"
        doc[name] = {"T_cam_imu": cam.T_cam_imu.tolist(), "cam_overlaps": [],
                     "camera_model": "pinhole" if eq else "eucm",
                     "distortion_coeffs": [float(x) for x in cam.lens.distortion],
                     "distortion_model": "equidistant" if eq else "none",
                     "intrinsics": [float(x) for x in cam.lens.intrinsics],
                     "resolution": [int(x) for x in cam.lens.size], "rostopic": topic,
                     "timeshift_cam_imu": float(cam.timeshift_cam_imu_s)}
    Path(path).write_text(yaml.safe_dump(doc, sort_keys=False))


def write_imu_chain(path: str | Path, imu: ImuNoise, topic: str = "/imu/data_raw") -> None:
    """Write ``imu`` as a Kalibr imu chain."""
    doc = {"imu0": {"accelerometer_noise_density": float(imu.accelerometer_noise_density),
                    "accelerometer_random_walk": float(imu.accelerometer_random_walk),
                    "gyroscope_noise_density": float(imu.gyroscope_noise_density),
                    "gyroscope_random_walk": float(imu.gyroscope_random_walk), "model": "kalibr", "rostopic": topic,
                    "update_rate": float(imu.update_rate_hz)}}
    Path(path).write_text(yaml.safe_dump(doc, sort_keys=False))
