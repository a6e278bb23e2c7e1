"""``rigor synth --format rosbag``: a real ROS 2 bag of the dual-fisheye rig from a synthetic world.

Layout::

    DIR/rosbag/                 the bag (rosbags Writer; sqlite3 .db3 or MCAP): cam0/cam1 JPEG
                                sensor_msgs/CompressedImage, sensor_msgs/Imu; header stamp = log time
    DIR/calib/kalibr_imucam_chain.yaml, kalibr_imu_chain.yaml, mask_cam0.png, mask_cam1.png
                                the calibration the images were made with (scaled with --scale)
    DIR/gt/trajectory_cam0.tum  T_world_cam0 at every cam0 stamp
    DIR/gt/cloud.ply            static surfaces seen from the walk
    DIR/gt/world.json           parameters that rebuild the world (rigor.synthetic.worlds)

The walk is planned at 3 Hz (the capture rate the walks are made for) and splined to the camera and IMU
rates (``rigor.synthetic.handheld``). Each fisheye pixel is unprojected through its calibrated model and ray-cast from its own camera centre
(cam1 at ``T_world_cam0 T_cam1_cam0^-1``); device-mask pixels (255) are dark grey. Camera time: the image
stamped ``t`` was exposed at IMU time ``t + timeshift_cam_imu``; IMU stamps are IMU time. Images start at
``t0_s`` (10000 s), the IMU one second earlier (so the filter has settled). Written into a hidden sibling
folder and renamed into place at the end.
"""
from __future__ import annotations

import json
import logging
import os
import shutil
from pathlib import Path

import cv2
import numpy as np

from rigor.core.rig import RigCalibration
from rigor.errors import ConfigError
from rigor.geometry.fisheye import unproject
from rigor.geometry.poses import invert_pose
from rigor.io.calib import write_imu_chain, write_kalibr
from rigor.io.images import encode_jpeg
from rigor.io.ply import write_ply
from rigor.io.tum import Trajectory, write_tum
from rigor.synthetic.capture_writer import check_out_dir, plan_capture
from rigor.synthetic.gtcloud import SeenVoxels, gt_cloud
from rigor.synthetic.handheld import HandheldMotion, synthesize_imu
from rigor.synthetic.raycast import Renderer, rotate_dirs
from rigor.synthetic.trajectories import Walk
from rigor.synthetic.worlds import world_from_params

log = logging.getLogger(__name__)
T0_S = 10000.0
IMU_LEAD_S = 1.0
DEVICE_GREY = 40
WALK_RATE_HZ = 3.0  # the walk is planned at capture rate (smooth), then splined to camera and IMU rates
CAM1_LAG_S = 0.0007  # cam1's stamp trails cam0's by < 1 ms, within the 5 ms sync tolerance
TOPICS = ("/cam0/image_raw/compressed", "/cam1/image_raw/compressed", "/imu/data_raw")


def fisheye_rays(calib: RigCalibration, cam: str) -> tuple[np.ndarray, np.ndarray]:
    """Unit rays (h w, 3) in the camera frame of every pixel of ``cam`` and their validity (h w,)."""
    lens = getattr(calib, cam).lens
    u, v = np.meshgrid(np.arange(lens.size[0], dtype=np.float64), np.arange(lens.size[1], dtype=np.float64))
    rays, ok = unproject(lens, u.ravel(), v.ravel())
    return np.nan_to_num(rays), ok


def render_fisheye(renderer: Renderer, T_world_cam: np.ndarray, rays: np.ndarray, ok: np.ndarray,
                   size: tuple[int, int], mask: np.ndarray | None, time_s: float) -> np.ndarray:
    """RGB image (h, w, 3) uint8 of one fisheye at pose ``T_world_cam``."""
    w, h = size
    img = np.zeros((w * h, 3), np.uint8)
    d = rotate_dirs(rays[ok], T_world_cam[:3, :3])
    _, rgb, _ = renderer.cast(np.broadcast_to(T_world_cam[:3, 3], d.shape), d, time_s)
    img[ok] = rgb
    img = img.reshape(h, w, 3)
    if mask is not None:
        img[mask == 255] = DEVICE_GREY
    return img


def synthesize_bag(out_dir: str | Path, calib: RigCalibration, *, masks: tuple = (None, None), world: str = "loop",
                   duration_s: float | None = None, cam_rate_hz: float = 30.0, imu_rate_hz: float = 1000.0,
                   trajectory_tum: str | Path | None = None, floorplan: str | Path | None = None,
                   floorplan_resolution_m: float = 0.01, seed: int = 0, tilt_max_deg: float = 15.0,
                   scale: float = 1.0, storage: str = "sqlite3", jpeg_quality: int = 90,
                   gt_vis_width: int = 256, gt_spacing_m: float = 0.015) -> Path:
    """Write ``out_dir`` (module docstring); returns it. ``duration_s`` None = the loop world's 120
    panoramas at 3 Hz or the whole TUM walk; ``scale`` shrinks the images and the calibration written beside
    the bag; ``gt_vis_width`` and ``gt_spacing_m`` set the GT cloud's visibility rays and sample spacing (tests
    coarsen them); ``masks`` (h, w) uint8 at the calibration's full resolution, 255 = not image."""
    out = Path(out_dir)
    check_out_dir(out)
    if storage not in ("sqlite3", "mcap"):
        raise ConfigError(f"--storage {storage!r}: use sqlite3 or mcap")
    if not (cam_rate_hz > 0 and imu_rate_hz > 0 and 0 < scale <= 1):
        raise ConfigError("--cam-rate-hz and --imu-rate-hz must be > 0 and --scale in (0, 1]")
    lead = IMU_LEAD_S + 0.5  # the walk also covers the IMU's lead and a tail
    n = None if duration_s is None else max(4, int(np.ceil((duration_s + lead) * WALK_RATE_HZ)) + 1)
    walk, params = plan_capture(world=world, n_panoramas=n, rate_hz=WALK_RATE_HZ, trajectory_tum=trajectory_tum,
                                floorplan=floorplan, floorplan_resolution_m=floorplan_resolution_m, people=0,
                                seed=seed)
    shift = walk.timestamps_s[0] - (T0_S - IMU_LEAD_S - 0.1)  # walk time -> bag time
    walk = Walk(walk.timestamps_s - shift, walk.T_world_pano)
    motion = HandheldMotion(walk, tilt_max_deg=tilt_max_deg, seed=seed)
    small = calib.scaled(scale) if scale != 1 else calib
    small_masks = tuple(None if m is None else cv2.resize(m, c.lens.size, interpolation=cv2.INTER_NEAREST)
                        for m, c in zip(masks, (small.cam0, small.cam1)))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        (tmp / "gt").mkdir(parents=True)
        (tmp / "calib").mkdir()
        _write_calib(tmp / "calib", small, small_masks)
        renderer = Renderer(world_from_params(params))
        t_cam = T0_S + np.arange(int(np.floor((walk.timestamps_s[-1] - 0.4 - T0_S) * cam_rate_hz)) + 1) / cam_rate_hz
        T_cam0 = _write_bag(tmp / "rosbag", small, small_masks, renderer, motion, t_cam, imu_rate_hz, storage,
                            jpeg_quality, seed)
        write_tum(tmp / "gt/trajectory_cam0.tum", Trajectory(t_cam, T_cam0),
                  header="timestamp tx ty tz qx qy qz qw  (T_world_cam0 at the cam0 stamps)")
        seen = SeenVoxels()
        for T in T_cam0[:: max(1, int(round(cam_rate_hz / 3.0)))]:
            seen.add_pano(renderer, T, gt_vis_width)
        pts, cols = gt_cloud(renderer, seen, spacing_m=gt_spacing_m, seed=seed)
        write_ply(tmp / "gt/cloud.ply", pts, cols)
        params["synth"] = {"format": "rosbag", "world": world, "cam_rate_hz": cam_rate_hz, "imu_rate_hz": imu_rate_hz,
                           "scale": scale, "seed": int(seed), "tilt_max_deg": tilt_max_deg,
                           "trajectory_tum": str(trajectory_tum) if trajectory_tum else None}
        (tmp / "gt/world.json").write_text(json.dumps(params))
        if out.is_dir():
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log.info("synthetic bag: %d frames, %s -> %s", len(t_cam), small.cam0.lens.size, out)
    return out


def _write_calib(folder: Path, calib: RigCalibration, masks: tuple) -> None:
    write_kalibr(folder / "kalibr_imucam_chain.yaml", calib)
    if calib.imu is not None:
        write_imu_chain(folder / "kalibr_imu_chain.yaml", calib.imu)
    for name, m in zip(("mask_cam0.png", "mask_cam1.png"), masks):
        if m is not None:
            cv2.imwrite(str(folder / name), m)


class _Messages:
    """CDR-serialized ``sensor_msgs`` messages (ROS 2 Humble types) with header stamp = log time."""

    def __init__(self) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.T = self.ts.types
        self.image_type = self.T["sensor_msgs/msg/CompressedImage"].__msgtype__
        self.imu_type = self.T["sensor_msgs/msg/Imu"].__msgtype__

    def _header(self, t: float, frame: str):
        ns = int(round(t * 1e9))
        Time = self.T["builtin_interfaces/msg/Time"]
        return self.T["std_msgs/msg/Header"](stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                                             frame_id=frame), ns

    def image(self, t: float, frame: str, jpeg: np.ndarray) -> tuple[int, bytes]:
        hd, ns = self._header(t, frame)
        msg = self.T["sensor_msgs/msg/CompressedImage"](header=hd, format="jpeg", data=jpeg)
        return ns, self.ts.serialize_cdr(msg, self.image_type)

    def imu(self, t: float, acc: np.ndarray, gyr: np.ndarray) -> tuple[int, bytes]:
        hd, ns = self._header(t, "imu")
        V, z9 = self.T["geometry_msgs/msg/Vector3"], np.zeros(9)
        msg = self.T["sensor_msgs/msg/Imu"](
            header=hd, orientation=self.T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.r_[-1.0, z9[1:]],  # -1: no orientation estimate (a raw IMU)
            angular_velocity=V(x=gyr[0], y=gyr[1], z=gyr[2]), angular_velocity_covariance=z9,
            linear_acceleration=V(x=acc[0], y=acc[1], z=acc[2]), linear_acceleration_covariance=z9)
        return ns, self.ts.serialize_cdr(msg, self.imu_type)


def _write_bag(path: Path, calib: RigCalibration, masks, renderer, motion, t_cam, imu_rate_hz, storage,
               quality, seed) -> np.ndarray:
    """Write the bag; returns T_world_cam0 (N, 4, 4) at the exposure of every frame."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    msgs = _Messages()
    shift1 = calib.cam1.timeshift_cam_imu_s
    T_cam0 = motion.T_world_cam0(t_cam + calib.cam0.timeshift_cam_imu_s)
    T_cam0_cam1 = invert_pose(calib.T_cam1_cam0)
    rays = {c: fisheye_rays(calib, c) for c in ("cam0", "cam1")}
    t_imu = np.arange(t_cam[0] - IMU_LEAD_S, t_cam[-1] + 0.05, 1.0 / imu_rate_hz)
    acc, gyr = synthesize_imu(motion, calib.cam0.T_cam_imu, t_imu, calib.imu, seed)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = [w.add_connection(TOPICS[0], msgs.image_type, typestore=msgs.ts),
                 w.add_connection(TOPICS[1], msgs.image_type, typestore=msgs.ts)]
        ci = w.add_connection(TOPICS[2], msgs.imu_type, typestore=msgs.ts)
        k = 0
        for i, t in enumerate(t_cam):
            while k < len(t_imu) and t_imu[k] <= t:
                w.write(ci, *msgs.imu(t_imu[k], acc[k], gyr[k]))
                k += 1
            T1 = motion.T_world_cam0(np.array([t + shift1]))[0] @ T_cam0_cam1
            for c, (name, T, lag) in enumerate((("cam0", T_cam0[i], 0.0), ("cam1", T1, CAM1_LAG_S))):
                img = render_fisheye(renderer, T, *rays[name], getattr(calib, name).lens.size, masks[c], float(t))
                w.write(conns[c], *msgs.image(t + lag, name, encode_jpeg(img, quality)))
        for k in range(k, len(t_imu)):
            w.write(ci, *msgs.imu(t_imu[k], acc[k], gyr[k]))
    return T_cam0
