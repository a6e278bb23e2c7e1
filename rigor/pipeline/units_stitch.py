"""The bag front end (docs/bags.md): a ROS 2 bag of the dual-fisheye rig -> a levelled equirect capture.

``stitch_bag`` indexes the bag (one streaming pass, :mod:`rigor.io.bag`), selects the frames of
``bag.rate_hz``, levels them from the IMU (``rigor.method.level``; cheap, recomputed every time), builds the
remap tables once (``rigor.method.stitch_regions`` by default; ``stitch_folded``, ``stitch``: the
``stitch.levelling_remap`` setting) and stitches chunks of ``bag.frames_per_chunk`` frames as store
units: a chunk's key covers the sha256 of every image message it reads, the calibration, the device masks,
the ``stitch`` and ``level`` sections and the chunk's levelling rotations, so a re-run or a downstream change
never re-stitches and a killed stitch resumes at the first missing chunk. Then the capture folder is written
(hidden sibling, renamed into place): ``capture.json`` (source ``bag``, ``body_frame`` cam0,
``frame_timestamps_s`` = every cam0 stamp, ``R_pano_body`` = levelling ∘ stitch rotation per panorama,
timestamp = the cam0 stamp) and ``panoramas/*.png``; for a synthetic bag (``../gt/world.json`` beside the bag
folder) also the ground truth of the levelled rig.
"""
from __future__ import annotations

import hashlib
import logging
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

import rigor.method.level as level_stage
import rigor.method.stitch as stitch_stage
from rigor.config import RigorConfig
from rigor.core.rig import RigCalibration
from rigor.errors import CaptureError, ConfigError
from rigor.io.bag import BagIndex, Selection, bag_file, check_imu, index_bag, read_pairs, select_frames
from rigor.io.capture import Capture, Panorama
from rigor.io.images import decode_image_bytes as decode
from rigor.io.images import write_image
from rigor.io.store import ArtifactStore
from rigor.method.level import gravity_at, level_rotations, nearest_sample, rotate_equirect
from rigor.method.stitch import R_S_CAM0, build_maps, stitch
from rigor.method.stitch_folded import build_folded, stitch_levelled
from rigor.method.stitch_regions import build_regions, stitch_regions
from rigor.pipeline.stage_keys import StageDecl, unit_key
from rigor.pipeline.stitch_gt import write_stitched_gt

log = logging.getLogger(__name__)
STITCH = StageDecl.of(stitch_stage).plus(*level_stage.CONFIG_SECTIONS)


@dataclass(frozen=True)
class BagJob:
    """What the stitch needs: the bag, its index and selection, the rig, device masks (h, w) uint8 or None."""

    bag_dir: Path
    index: BagIndex
    sel: Selection
    calib: RigCalibration
    calib_path: Path
    masks: tuple
    R_P_cam0: np.ndarray  # (K, 3, 3) per selected frame

    @property
    def stamps_s(self) -> np.ndarray:
        return self.index.cam0.stamps_s[self.sel.cam0]


def load_masks(calib: RigCalibration, paths: dict[str, str | Path]) -> tuple:
    """Device masks from ``{"cam0": PNG, "cam1": PNG}`` (either may be absent), checked against the rig."""
    out = []
    for name in ("cam0", "cam1"):
        p = paths.get(name)
        if p is None:
            out.append(None)
            continue
        m = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if m is None:
            raise ConfigError(f"{p}: cannot read the {name} device mask (a PNG, 255 = not image)")
        size = getattr(calib, name).lens.size
        if (m.shape[1], m.shape[0]) != tuple(size):
            raise ConfigError(f"{p}: device mask is {m.shape[1]}x{m.shape[0]}, the {name} calibration "
                              f"{size[0]}x{size[1]}; give the mask of this camera")
        out.append(m)
    return tuple(out)


def plan_bag(bag_dir: Path, calib: RigCalibration, calib_path: Path, masks: tuple, cfg: RigorConfig) -> BagJob:
    """Index and select (module docstring), check the IMU and the image size, level every selected frame."""
    index = index_bag(bag_dir, cfg.bag)
    sel = select_frames(index, cfg.bag)
    if len(sel.cam0) < 2:
        raise CaptureError(f"{bag_file(bag_dir)}: only {len(sel.cam0)} synchronised cam0/cam1 frame(s) at "
                           f"{cfg.bag.rate_hz} Hz; a capture needs at least 2")
    stamps = index.cam0.stamps_s[sel.cam0]
    if cfg.level.method == "none":
        R = np.repeat(R_S_CAM0[None], len(stamps), axis=0)
    else:
        check_imu(index, cfg.bag, stamps)
        shift = calib.cam0.timeshift_cam_imu_s if cfg.level.use_timeshift else 0.0
        idx = nearest_sample(index.imu_t_s, stamps + shift)
        try:
            g = gravity_at(index.imu_t_s, index.imu_accel, index.imu_gyro, idx, cfg.level, calib.imu)
        except CaptureError as e:  # name the bag and topic (the level stage sees only arrays)
            raise CaptureError(f"{bag_file(bag_dir)}: {cfg.bag.imu_topic}: {e}") from None
        R = level_rotations(g, calib.cam0.T_cam_imu[:3, :3])
    job = BagJob(bag_dir, index, sel, calib, calib_path, masks, R)
    _check_size(job, cfg)
    return job


def _check_size(job: BagJob, cfg: RigorConfig) -> None:
    """Refuse a calibration whose resolution differs from the images (first decodable selected pair)."""
    for f, j0, j1 in read_pairs(job.index, cfg.bag, job.sel, list(range(min(3, len(job.sel.cam0))))):
        for name, data, topic in (("cam0", j0, cfg.bag.cam0_topic), ("cam1", j1, cfg.bag.cam1_topic)):
            img = decode(data)
            want = tuple(getattr(job.calib, name).lens.size)
            if img is not None and (img.shape[1], img.shape[0]) != want:
                raise CaptureError(f"{bag_file(job.bag_dir)}: {topic} images are {img.shape[1]}x{img.shape[0]} "
                                   f"but {job.calib_path} says {want[0]}x{want[1]}; give the calibration of "
                                   "this rig at this resolution")


def chunk_key(job: BagJob, cfg: RigorConfig, frames: list[int]) -> str:
    """Content key of the stitch chunk of ``frames`` (module docstring)."""
    masks = [hashlib.sha256(m.tobytes()).hexdigest() if m is not None else "none" for m in job.masks]
    inputs = [job.calib.digest(), *masks]
    for f in frames:
        inputs += [job.index.cam0.digests[job.sel.cam0[f]], job.index.cam1.digests[job.sel.cam1[f]]]
    rot = [[round(float(x), 12) for x in job.R_P_cam0[f].ravel()] for f in frames]
    return unit_key("stitch", STITCH, cfg, None, inputs, extra={"R_P_cam0": rot})


def stitch_chunk(job: BagJob, cfg: RigorConfig, store: ArtifactStore, maps_fn, frames: list[int]):
    """Compute-or-reuse one chunk: arrays ``equirect`` (n, H, W, 3) uint8 RGB (levelled, frame P) and
    ``ok`` (n,) bool (False: a message did not decode). Returns (ref, executed)."""
    def compute():
        maps = maps_fn()
        W, H = maps.size
        eq = np.zeros((len(frames), H, W, 3), np.uint8)
        ok = np.zeros(len(frames), bool)
        for f, j0, j1 in read_pairs(job.index, cfg.bag, job.sel, frames):
            k = frames.index(f)
            i0, i1 = decode(j0), decode(j1)
            if i0 is None or i1 is None:
                log.warning("%s: undecodable image at %.6f s skipped", bag_file(job.bag_dir), job.stamps_s[f])
                continue
            sizes = [(i.shape[1], i.shape[0]) for i in (i0, i1)]
            if sizes != [tuple(job.calib.cam0.lens.size), tuple(job.calib.cam1.lens.size)]:
                raise CaptureError(f"{bag_file(job.bag_dir)}: frame at {job.stamps_s[f]:.6f} s has images "
                                   f"{sizes}, the calibration {job.calib_path} other sizes")
            R_S_P = R_S_CAM0 @ job.R_P_cam0[f].T  # identity when level.method is none
            if cfg.stitch.levelling_remap == "regions":
                stitch_regions(maps, i0, i1, R_S_P, out=eq[k])
            elif cfg.stitch.levelling_remap == "folded":
                stitch_levelled(maps, i0, i1, R_S_P, out=eq[k])
            else:
                s = stitch(maps, i0, i1)
                eq[k] = rotate_equirect(s, R_S_P) if cfg.level.method != "none" else s
            ok[k] = True
        return {"equirect": eq, "ok": ok}, {"frames": frames}, {"frames": len(frames), "bad": int((~ok).sum())}

    return store.compute_or_reuse("stitch", chunk_key(job, cfg, frames), compute)


def stitch_bag(bag_dir: str | Path, calib: RigCalibration, calib_path: str | Path, masks: tuple, cfg: RigorConfig,
               store: ArtifactStore, out_dir: str | Path, progress=None) -> Capture:
    """Stitch and level the bag into the capture folder ``out_dir`` (module docstring); returns its Capture."""
    bag_dir, out = Path(bag_dir), Path(out_dir)
    job = plan_bag(bag_dir, calib, Path(calib_path), masks, cfg)
    cache = {}

    def maps_fn():
        if "maps" not in cache:
            build = {"regions": build_regions, "folded": build_folded, "two_pass": build_maps}
            cache["maps"] = build[cfg.stitch.levelling_remap](job.calib, cfg.stitch, job.masks)
        return cache["maps"]

    n = len(job.sel.cam0)
    step = cfg.bag.frames_per_chunk
    chunks = [list(range(s, min(s + step, n))) for s in range(0, n, step)]
    refs = []
    for c, frames in enumerate(chunks):
        refs.append(stitch_chunk(job, cfg, store, maps_fn, frames)[0])
        if progress:
            progress("stitch", c + 1, len(chunks))
    return _write_capture(job, cfg, store, refs, chunks, out)


def _write_capture(job: BagJob, cfg: RigorConfig, store: ArtifactStore, refs, chunks, out: Path) -> Capture:
    n_sel = len(job.sel.cam0) + len(job.sel.unsynced_s)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "panoramas").mkdir(parents=True)
    try:
        panos, bad, size = [], [], None
        for ref, frames in zip(refs, chunks):
            arrays, _ = store.read(ref)
            for k, f in enumerate(frames):
                t = float(job.stamps_s[f])
                if not arrays["ok"][k]:
                    bad.append(t)
                    continue
                img = arrays["equirect"][k]
                size = (img.shape[1], img.shape[0])
                name = f"panoramas/{len(panos):06d}_{t:.6f}.png"
                write_image(tmp / name, img)
                panos.append(Panorama(index=len(panos), timestamp_s=t, file=name,
                                      R_pano_body=tuple(float(x) for x in job.R_P_cam0[f].ravel())))
        _check_bad(job, cfg, bad, n_sel)
        gt = write_stitched_gt(job.bag_dir, tmp, panos) if (job.bag_dir.parent / "gt/world.json").is_file() else None
        capture = Capture(root=str(out.resolve()), source="bag", equirect_size=size, panoramas=tuple(panos),
                          ground_truth=gt, body_frame="cam0",
                          frame_timestamps_s=tuple(float(x) for x in job.index.cam0.stamps_s))
        capture.save(tmp / "capture.json")
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log.info("stitched %d panoramas %dx%d from %s -> %s", len(panos), *size, job.bag_dir, out)
    return capture


def _check_bad(job: BagJob, cfg: RigorConfig, bad: list[float], n_sel: int) -> None:
    n_bad = len(bad) + len(job.sel.unsynced_s)
    if n_bad > cfg.bag.max_bad_fraction * n_sel or n_sel - n_bad < 2:
        first = sorted(bad + list(job.sel.unsynced_s))[0]
        raise CaptureError(f"{bag_file(job.bag_dir)}: {n_bad} of {n_sel} selected frames unusable "
                           f"({len(bad)} undecodable image message(s), {len(job.sel.unsynced_s)} without a cam1 "
                           f"image within {cfg.bag.sync_tolerance_s} s; first at {first:.6f} s), more than "
                           f"bag.max_bad_fraction = {cfg.bag.max_bad_fraction:g}")
