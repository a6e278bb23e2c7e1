"""ROS 2 bags of the dual-fisheye rig (``rosbags``: no ROS installation; sqlite3 ``.db3`` and MCAP storages).

A bag directory is the folder holding ``metadata.yaml``. :func:`index_bag` makes one streaming pass: per
image message its header stamp (s), log time (ns) and the sha256 of its bytes; every IMU sample (header
stamp, acceleration, angular rate). No image is decoded and no message is kept. :func:`select_frames` picks
the frames of ``bag.rate_hz`` (nearest cam0 stamp to each target time; cam1 by nearest stamp, refused beyond
``bag.sync_tolerance_s``); :func:`read_pairs` streams the JPEG bytes of chosen frames back by log-time range.
Every problem is a one-line :class:`CaptureError` naming the bag file.
"""
from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from rigor.config.capture_in import BagConfig
from rigor.errors import CaptureError

log = logging.getLogger(__name__)
METADATA = "metadata.yaml"


def is_bag_dir(path: str | Path) -> bool:
    """True for a folder holding a ROS 2 bag's ``metadata.yaml``."""
    return Path(path).is_dir() and (Path(path) / METADATA).is_file()


def bag_file(bag_dir: Path) -> Path:
    """The storage file named in messages (``*.db3`` or ``*.mcap``; the folder if neither is found)."""
    files = sorted(Path(bag_dir).glob("*.db3")) + sorted(Path(bag_dir).glob("*.mcap"))
    return files[0] if files else Path(bag_dir)


@dataclass
class ImageStream:
    """One camera topic: header stamps (N,) s, log times (N,) ns int64, sha256 hex per message."""

    stamps_s: np.ndarray
    log_ns: np.ndarray
    digests: list[str]


@dataclass
class BagIndex:
    """What one pass over a bag learned (module docstring); IMU arrays (M,), (M, 3), (M, 3)."""

    path: Path
    cam0: ImageStream
    cam1: ImageStream
    imu_t_s: np.ndarray
    imu_accel: np.ndarray
    imu_gyro: np.ndarray
    imu_digest: str
    topics: dict[str, int] = field(default_factory=dict)


def _stamp(msg) -> float:
    return float(msg.header.stamp.sec) + float(msg.header.stamp.nanosec) * 1e-9


def _open(bag_dir: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    reader = AnyReader([Path(bag_dir)], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    try:
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for unreadable bags
        raise CaptureError(f"{bag_file(bag_dir)}: not a readable ROS 2 bag ({exc})") from None
    return reader


def _connections(reader, bag_dir: Path, cfg: BagConfig) -> dict[str, list]:
    have = {c.topic: c for c in reader.connections}
    out = {}
    for role, topic in (("cam0", cfg.cam0_topic), ("cam1", cfg.cam1_topic), ("imu", cfg.imu_topic)):
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            listing = ", ".join(f"{t} ({have[t].msgtype})" for t in sorted(have)) or "none"
            raise CaptureError(f"{bag_file(bag_dir)}: no topic {topic} ({role}); the bag has {listing}; set "
                               f"bag.{role}_topic (--set bag.{role}_topic=/name)")
        out[role] = conns
    return out


def index_bag(bag_dir: str | Path, cfg: BagConfig) -> BagIndex:
    """One streaming pass over the bag (module docstring)."""
    bag_dir = Path(bag_dir)
    reader = _open(bag_dir)
    try:
        conns = _connections(reader, bag_dir, cfg)
        cams = {"cam0": ([], [], []), "cam1": ([], [], [])}
        imu_t, acc, gyr = [], [], []
        h_imu = hashlib.sha256()
        role_of = {c.id: role for role, cs in conns.items() for c in cs}
        every = [c for cs in conns.values() for c in cs]
        for conn, t_ns, raw in reader.messages(connections=every):
            role = role_of[conn.id]
            msg = reader.deserialize(raw, conn.msgtype)
            if role == "imu":
                h_imu.update(raw)
                imu_t.append(_stamp(msg))
                a, w = msg.linear_acceleration, msg.angular_velocity
                acc.append((a.x, a.y, a.z))
                gyr.append((w.x, w.y, w.z))
            else:
                st, lg, dg = cams[role]
                st.append(_stamp(msg))
                lg.append(int(t_ns))
                dg.append(hashlib.sha256(raw).hexdigest())
        topics = {c.topic: c.msgcount for c in reader.connections}
    finally:
        reader.close()
    streams = {}
    for role, (st, lg, dg) in cams.items():
        order = np.argsort(np.asarray(st), kind="stable")
        streams[role] = ImageStream(np.asarray(st, dtype=np.float64)[order], np.asarray(lg, np.int64)[order],
                                    [dg[i] for i in order])
        if len(st) == 0:
            raise CaptureError(f"{bag_file(bag_dir)}: topic {getattr(cfg, role + '_topic')} has no messages")
    order = np.argsort(np.asarray(imu_t), kind="stable")
    return BagIndex(bag_dir, streams["cam0"], streams["cam1"], np.asarray(imu_t, np.float64)[order],
                    np.asarray(acc, np.float64).reshape(-1, 3)[order],
                    np.asarray(gyr, np.float64).reshape(-1, 3)[order], h_imu.hexdigest(), topics)


@dataclass(frozen=True)
class Selection:
    """Chosen frames: cam0 and cam1 message indices (K,), and the frames dropped for want of a cam1 image
    within the tolerance (their cam0 stamps)."""

    cam0: np.ndarray
    cam1: np.ndarray
    unsynced_s: tuple[float, ...]


def select_frames(index: BagIndex, cfg: BagConfig) -> Selection:
    """The cam0 frame nearest each target time ``t0 + k / rate_hz`` (duplicates dropped) and the cam1 frame
    nearest each, kept within ``sync_tolerance_s``."""
    t0 = index.cam0.stamps_s
    targets = np.arange(t0[0], t0[-1] + 1e-9, 1.0 / cfg.rate_hz)
    hi = np.clip(np.searchsorted(t0, targets), 1, max(len(t0) - 1, 1))
    lo = hi - 1
    pick = np.where(np.abs(t0[np.minimum(hi, len(t0) - 1)] - targets) < np.abs(targets - t0[lo]), hi, lo)
    pick = np.unique(np.minimum(pick, len(t0) - 1))
    t1 = index.cam1.stamps_s
    j = np.clip(np.searchsorted(t1, t0[pick]), 1, max(len(t1) - 1, 1))
    j = np.where(np.abs(t1[np.minimum(j, len(t1) - 1)] - t0[pick]) < np.abs(t0[pick] - t1[j - 1]), j, j - 1)
    j = np.minimum(j, len(t1) - 1)
    ok = np.abs(t1[j] - t0[pick]) <= cfg.sync_tolerance_s
    return Selection(pick[ok], j[ok], tuple(float(x) for x in t0[pick][~ok]))


def check_imu(index: BagIndex, cfg: BagConfig, frame_times_s: np.ndarray) -> None:
    """Refuse an IMU stream that does not cover the frames or has a gap longer than ``max_imu_gap_s``."""
    t = index.imu_t_s
    where = bag_file(index.path)
    if len(t) < 2:
        raise CaptureError(f"{where}: topic {cfg.imu_topic} has {len(t)} samples; levelling needs the IMU")
    lo, hi = float(np.min(frame_times_s)), float(np.max(frame_times_s))
    if t[0] > lo + cfg.max_imu_gap_s or t[-1] < hi - cfg.max_imu_gap_s:
        raise CaptureError(f"{where}: {cfg.imu_topic} spans {t[0]:.3f}-{t[-1]:.3f} s but the frames span "
                           f"{lo:.3f}-{hi:.3f} s; record the IMU over the whole capture")
    gaps = np.diff(t)
    bad = np.flatnonzero(gaps > cfg.max_imu_gap_s)
    if len(bad):
        k = bad[np.argmax(gaps[bad])]
        raise CaptureError(f"{where}: {cfg.imu_topic} has a gap of {gaps[k]:.3f} s between {t[k]:.3f} s and "
                           f"{t[k + 1]:.3f} s (more than bag.max_imu_gap_s = {cfg.max_imu_gap_s} s); "
                           f"{len(bad)} such gap(s)")


def read_pairs(index: BagIndex, cfg: BagConfig, sel: Selection, frames: list[int]) -> Iterator[
        tuple[int, bytes, bytes]]:
    """``(frame, cam0 JPEG bytes, cam1 JPEG bytes)`` for the selected ``frames`` (positions in ``sel``),
    streamed from the smallest log-time range that holds them (a message whose bytes differ from the index is
    refused: the bag changed)."""
    want: dict[tuple[str, int], list[int]] = {}
    for f in frames:  # two frames may share a cam1 message
        want.setdefault(("cam0", int(sel.cam0[f])), []).append(f)
        want.setdefault(("cam1", int(sel.cam1[f])), []).append(f)
    logs = [index.cam0.log_ns[sel.cam0[f]] for f in frames] + [index.cam1.log_ns[sel.cam1[f]] for f in frames]
    by_log = {(r, int((index.cam0 if r == "cam0" else index.cam1).log_ns[i])): i for (r, i) in want}
    got: dict[int, dict[str, bytes]] = {f: {} for f in frames}
    reader = _open(index.path)
    try:
        conns = _connections(reader, index.path, cfg)
        role_of = {c.id: r for r in ("cam0", "cam1") for c in conns[r]}
        for conn, t_ns, raw in reader.messages(connections=conns["cam0"] + conns["cam1"],
                                               start=int(min(logs)), stop=int(max(logs)) + 1):
            role = role_of[conn.id]
            i = by_log.get((role, int(t_ns)))
            if i is None or (role, i) not in want:
                continue
            stream = index.cam0 if role == "cam0" else index.cam1
            if hashlib.sha256(raw).hexdigest() != stream.digests[i]:
                continue  # another message with the same log time
            data = bytes(reader.deserialize(raw, conn.msgtype).data)
            for f in want[(role, i)]:
                got[f][role] = data
    finally:
        reader.close()
    for f in frames:
        if len(got[f]) != 2:
            raise CaptureError(f"{bag_file(index.path)}: frame at {index.cam0.stamps_s[sel.cam0[f]]:.6f} s not "
                               "found on the second read; the bag changed while rigor read it")
        yield f, got[f]["cam0"], got[f]["cam1"]
