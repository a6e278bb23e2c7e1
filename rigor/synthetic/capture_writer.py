"""Write a synthetic capture: panoramas, ``capture.json`` and ground truth (``rigor synth``).

Layout (see ``rigor.io.capture``)::

    OUT/capture.json                      Capture(source="synthetic", ground_truth=..., world params)
    OUT/panoramas/{index:06d}_{t:.6f}.png  equirect RGB
    OUT/gt/trajectory.tum                 T_world_pano per panorama
    OUT/gt/depth/{index:06d}.png           uint16 mm range (0 = miss or > 65.535 m)
    OUT/gt/masks/{index:06d}.png           uint8, 255 = person
    OUT/gt/cloud.ply                      static surfaces seen from the walk (rigor.synthetic.gtcloud)

A TUM walk denser than ``rate_hz`` (the Hilti GT at 30 Hz) also puts its own timestamps within the walk's
span into ``capture.json`` as ``frame_timestamps_s`` (the camera frames a pose is wanted for: frames.tum).

Everything is written into a hidden sibling folder and renamed into place at the end, so a failed or
interrupted run never leaves a half capture behind. Same arguments and seed -> byte-identical files.
"""
from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from rigor.errors import ConfigError, OutputDirError
from rigor.io.capture import DEPTH_UNIT_M, Capture, GroundTruth, Panorama
from rigor.io.ply import write_ply
from rigor.io.tum import Trajectory, write_tum
from rigor.synthetic.floorplan import floorplan_world_params
from rigor.synthetic.gtcloud import SeenVoxels, gt_cloud
from rigor.synthetic.loopworld import loop_world_params
from rigor.synthetic.raycast import Renderer, equirect_dirs_flat, rotate_dirs
from rigor.synthetic.tours import tour_walk
from rigor.synthetic.trajectories import Walk, loop_walk, tum_frame_times, tum_walk
from rigor.synthetic.worlds import world_from_params

log = logging.getLogger(__name__)
VIS_WIDTH = 1024  # visibility rays for the GT cloud are never coarser than a 1024 x 512 equirect
WALKS = ("loop", "trajectory", "tour")


def plan_capture(*, world: str, n_panoramas: int | None, rate_hz: float, trajectory_tum: str | Path | None,
                 floorplan: str | Path | None, floorplan_resolution_m: float, people: int,
                 seed: int, walk: str | None = None, length_m: float | None = None,
                 revisits: int = 0) -> tuple[Walk, dict[str, Any]]:
    """The walk and the world parameters of a capture (pure: nothing is rendered or written).

    ``walk``: "loop" (the loop world's ring), "trajectory" (``trajectory_tum``) or "tour" (a walking tour of
    ``length_m`` through ``floorplan`` with ``revisits``, :mod:`rigor.synthetic.tours`); None = "trajectory"
    when a TUM file is given, else "loop". A tour's record goes into the world parameters as ``tour``.
    """
    if not rate_hz > 0:
        raise ConfigError(f"--rate-hz must be > 0, got {rate_hz}")
    if n_panoramas is not None and n_panoramas < 2:
        raise ConfigError(f"--panoramas must be at least 2, got {n_panoramas}")
    if people < 0:
        raise ConfigError(f"--people must be >= 0, got {people}")
    kind = walk or ("trajectory" if trajectory_tum else "loop")
    _check_walk(world, kind, trajectory_tum, floorplan, n_panoramas, length_m)
    tour = None
    if world == "loop":
        n = 120 if n_panoramas is None else int(n_panoramas)
        params = loop_world_params(n, rate_hz, people, seed)
        walk_ = (tum_walk(trajectory_tum, rate_hz, n) if kind == "trajectory"
                 else loop_walk(params, n, rate_hz, seed))
    else:
        if kind == "tour":
            tour = tour_walk(floorplan, floorplan_resolution_m, float(length_m), rate_hz, revisits, seed)
            walk_ = tour.walk
        else:
            walk_ = tum_walk(trajectory_tum, rate_hz, n_panoramas)
        params = floorplan_world_params(floorplan, floorplan_resolution_m, walk_.T_world_pano[:, :3, 3],
                                        people=people, seed=seed)
    if tour is not None:
        params["tour"] = tour.params
    if len(walk_) < 2:
        raise ConfigError(f"the walk has {len(walk_)} panorama(s); a capture needs at least 2")
    return walk_, params


def _check_walk(world: str, kind: str, trajectory_tum, floorplan, n_panoramas, length_m) -> None:
    """Refuse combinations of world and walk that do not make a capture, saying what to give instead."""
    if world not in ("loop", "floorplan"):
        raise ConfigError(f"unknown world {world!r}; use 'loop' or 'floorplan'")
    if kind not in WALKS:
        raise ConfigError(f"unknown walk {kind!r}; use one of {', '.join(WALKS)}")
    if kind == "trajectory" and trajectory_tum is None:
        raise ConfigError("--walk trajectory needs --trajectory TUM (the walk to follow)")
    if world == "floorplan" and floorplan is None:
        raise ConfigError("the floorplan world needs --floorplan PNG (and --trajectory TUM or --walk tour)")
    if world == "floorplan" and kind == "loop":
        raise ConfigError("the floorplan world needs --trajectory TUM (the walk) or --walk tour --length-m L")
    if kind == "tour":
        if world != "floorplan":
            raise ConfigError("--walk tour walks through a floor plan: add --world floorplan --floorplan PNG")
        if length_m is None:
            raise ConfigError("--walk tour needs --length-m L (metres to walk, e.g. 150)")
        if n_panoramas is not None:
            raise ConfigError("a tour stops at --length-m; drop --panoramas (the count follows from the length)")
        if trajectory_tum is not None:
            raise ConfigError("--walk tour plans its own walk; drop --trajectory")


def check_out_dir(out: Path) -> None:
    """Refuse an output folder that is a file or holds anything (another capture or other files)."""
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"{out}: exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()):
        what = "another capture (capture.json)" if (out / "capture.json").exists() else "files"
        raise OutputDirError(f"{out}: already holds {what}; choose an empty or new --out folder")


def synthesize_capture(out_dir: str | Path, *, world: Literal["loop", "floorplan"] = "loop",
                       n_panoramas: int | None = None, size: tuple[int, int] = (1024, 512),
                       rate_hz: float = 3.0, trajectory_tum: str | Path | None = None,
                       floorplan: str | Path | None = None, floorplan_resolution_m: float = 0.01,
                       people: int = 0, seed: int = 0, gt_vis_width: int = VIS_WIDTH, walk: str | None = None,
                       length_m: float | None = None, revisits: int = 0, progress=None,
                       walk_and_world: tuple[Walk, dict[str, Any]] | None = None) -> Capture:
    """Render a synthetic capture into ``out_dir`` (new or empty) and return its :class:`Capture`.

    ``size`` = (W, H) of the panoramas, W = 2 H. ``n_panoramas`` None = 120 (loop) or every sample of the
    TUM walk (a tour's count follows from its length and refuses ``n_panoramas``). ``world="floorplan"``
    needs ``floorplan`` (PNG) and either ``trajectory_tum`` or ``walk="tour"`` with ``length_m`` (and
    ``revisits``); see :func:`plan_capture`.
    ``gt_vis_width``: narrowest equirect whose rays decide which surfaces the GT cloud holds (tests lower it).
    ``progress(stage, i, n)``, when given, is called after each panorama and after the GT cloud.
    ``walk_and_world``: render exactly these panorama poses (their timestamps kept) in the world of these
    parameters instead of planning them (``world``, ``trajectory_tum``, ``n_panoramas`` ... are then only
    recorded): e.g. the levelled rig of a stitched bag, for a like-for-like comparison
    (``bench/bag_vs_equirect.py --same-poses``).
    """
    walk_kind = walk
    width, height = (int(x) for x in size)
    if width != 2 * height or height < 8:
        raise ConfigError(f"panorama size {width}x{height} is not 2:1 (W = 2 H, H >= 8)")
    out = Path(out_dir)
    check_out_dir(out)
    if walk_and_world is None:
        walk, params = plan_capture(world=world, n_panoramas=n_panoramas, rate_hz=rate_hz,
                                    trajectory_tum=trajectory_tum, floorplan=floorplan,
                                    floorplan_resolution_m=floorplan_resolution_m, people=people, seed=seed,
                                    walk=walk_kind, length_m=length_m, revisits=revisits)
    else:
        walk, params = walk_and_world[0], {k: v for k, v in walk_and_world[1].items() if k != "synth"}
    params["synth"] = {"world": world, "n_panoramas": len(walk), "size": [width, height], "rate_hz": rate_hz,
                       "trajectory_tum": str(trajectory_tum) if trajectory_tum else None, "seed": int(seed),
                       "walk": walk_kind or ("trajectory" if trajectory_tum else "loop")}
    if "tour" in params:
        params["synth"].update(length_m=float(length_m), revisits=int(revisits))
    renderer = Renderer(world_from_params(params))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        for sub in ("panoramas", "gt/depth", "gt/masks"):
            (tmp / sub).mkdir(parents=True)
        seen = SeenVoxels()
        panos = []
        if progress:
            progress("panoramas", 0, len(walk))
        for i in range(len(walk)):
            panos.append(_write_panorama(renderer, walk, i, (width, height), tmp, seen, gt_vis_width))
            if progress:
                progress("panoramas", i + 1, len(walk))
        write_tum(tmp / "gt/trajectory.tum", Trajectory(walk.timestamps_s.copy(), walk.T_world_pano.copy()))
        pts, cols = gt_cloud(renderer, seen, seed=seed)
        write_ply(tmp / "gt/cloud.ply", pts, cols)
        if progress:
            progress("gt cloud", 1, 1)
        gt = GroundTruth(trajectory="gt/trajectory.tum", cloud="gt/cloud.ply", depth_dir="gt/depth",
                         mask_dir="gt/masks", world=params)
        frames = tum_frame_times(trajectory_tum, walk, rate_hz) if trajectory_tum and not walk_and_world else None
        capture = Capture(root=str(out), source="synthetic", equirect_size=(width, height),
                          panoramas=tuple(panos), ground_truth=gt,
                          frame_timestamps_s=None if frames is None else tuple(float(x) for x in frames))
        capture.save(tmp / "capture.json")
        if out.is_dir():
            check_out_dir(out)
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log.info("synthetic capture: %d panoramas %dx%d, %d GT points -> %s", len(panos), width, height,
             len(pts), out)
    return capture


def _write_panorama(renderer: Renderer, walk: Walk, i: int, size: tuple[int, int], root: Path,
                    seen: SeenVoxels, vis_width: int) -> Panorama:
    width, height = size
    T, ts = walk.T_world_pano[i], float(walk.timestamps_s[i])
    rgb, rng, person = renderer.render_equirect(T, width, height, ts)
    name = f"panoramas/{i:06d}_{ts:.6f}.png"
    _imwrite(root / name, rgb[..., ::-1])
    mm = np.round(np.nan_to_num(rng, nan=0.0) / DEPTH_UNIT_M)
    _imwrite(root / f"gt/depth/{i:06d}.png", np.where(mm <= 65535, mm, 0).astype(np.uint16))
    _imwrite(root / f"gt/masks/{i:06d}.png", np.where(person, 255, 0).astype(np.uint8))
    if width >= vis_width:
        d = rotate_dirs(equirect_dirs_flat(width, height), T[:3, :3])
        seen.add(T[:3, 3], d, np.where(person, np.nan, rng).ravel())
    else:
        seen.add_pano(renderer, T, vis_width)
    return Panorama(index=i, timestamp_s=ts, file=name)


def _imwrite(path: Path, img: np.ndarray) -> None:
    if not cv2.imwrite(str(path), img):
        raise OutputDirError(f"{path}: could not write image (disk full or not writable?)")
