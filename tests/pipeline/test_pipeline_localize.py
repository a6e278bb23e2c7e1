"""RUN/localization/ from a run's files (rigor.pipeline.localize): the outputs' frames and rows, the initial
pose from the benchmark's CSV or a string, and the CLI's one-line errors."""
import json

import cv2
import numpy as np
import pytest

from rigor.cli import main
from rigor.config.localize import LocalizeConfig
from rigor.geometry.poses import invert_pose, pose_from_rt
from rigor.geometry.so3 import rot_z
from rigor.geometry.views import pano_rotation_from_heading
from rigor.io.capture import Capture, Panorama
from rigor.io.ply import write_ply
from rigor.io.tum import Trajectory, read_tum, write_tum
from rigor.pipeline.localize import InitPoseError, localize_files, parse_init_pose
from rigor.pipeline.units_plan import PlanSpec

RES_M = 0.02


def plan_png(path):
    """An 18 m x 12 m plan with rooms and columns at 0.02 m/px (0 = wall); returns the wall mask (rows from
    the bottom)."""
    walls = np.zeros((700, 1000), dtype=bool)

    def box(x0, y0, x1, y1):
        walls[int(y0 / RES_M):int(y1 / RES_M), int(x0 / RES_M):int(x1 / RES_M)] = True

    for b in [(1, 1, 19, 1.2), (1, 12.8, 19, 13), (1, 1, 1.2, 13), (18.8, 1, 19, 13), (7, 1, 7.2, 5),
              (7, 6.2, 7.2, 13), (12, 8, 18.8, 8.2), (3, 9, 3.4, 9.4), (15, 3, 15.4, 3.4), (10, 10.5, 10.4, 10.9)]:
        box(*b)
    cv2.imwrite(str(path), np.where(walls, 0, 255).astype(np.uint8)[::-1])
    return walls


def fake_run(tmp_path):
    """A run directory (trajectory.tum, reconstruction.ply) of a walk through the plan, in a world frame =
    the first panorama's, and its Capture with 30 Hz frame times."""
    walls = plan_png(tmp_path / "plan.png")
    xy = np.c_[np.linspace(4, 15, 40), 6.0 + 1.5 * np.sin(np.linspace(0, 3, 40))]
    head = np.arctan2(*np.gradient(xy, axis=0)[:, ::-1].T)
    T_map = np.stack([pose_from_rt(pano_rotation_from_heading(h), [x, y, 1.4]) for (x, y), h in zip(xy, head)])
    T_world_map = invert_pose(T_map[0])
    free = ~walls
    r, c = np.nonzero(walls & (np.roll(free, 1, 0) | np.roll(free, -1, 0) | np.roll(free, 1, 1) | np.roll(free, -1, 1)))
    rng = np.random.default_rng(0)
    sel = rng.choice(len(r), min(6000, len(r)), replace=False)
    cloud = np.c_[(np.c_[c[sel], r[sel]] + 0.5) * RES_M, rng.uniform(0.1, 2.9, len(sel))]
    rec = tmp_path / "run" / "reconstruction"
    rec.mkdir(parents=True)
    times = 10004.0 + np.arange(40) / 3.0
    write_tum(rec / "trajectory.tum", Trajectory(times, T_world_map[None] @ T_map))
    write_ply(rec / "reconstruction.ply", (cloud @ T_world_map[:3, :3].T + T_world_map[:3, 3]).astype(np.float32))
    frames = np.arange(times[0] - 0.5, times[-1] + 0.5, 1 / 30)
    cap = Capture(root=str(tmp_path), equirect_size=(64, 32), frame_timestamps_s=tuple(frames),
                  panoramas=tuple(Panorama(index=k, timestamp_s=float(t), file=f"{k}.png") for k, t in enumerate(times)))
    return tmp_path / "run", cap, times, T_map, frames


def test_localization_outputs_are_in_the_plan_frame(tmp_path):
    run, cap, times, T_map, frames = fake_run(tmp_path)
    T0 = T_map[6].copy()  # the given pose: 0.3 m and 3 deg off the truth
    T0[:3, :3] = rot_z(np.radians(3)) @ T0[:3, :3]
    T0[:2, 3] += [0.3, -0.2]
    spec = PlanSpec.of(tmp_path / "plan.png", RES_M, times[6], T0)
    doc = localize_files(run, cap, spec, LocalizeConfig(fine_cell_m=RES_M))
    out = run / "localization"
    assert {p.name for p in out.iterdir()} == {"trajectory_map.tum", "frames_map.tum", "reconstruction_map.ply",
                                                "overlay.png", "localization.json"}
    traj = read_tum(out / "trajectory_map.tum")
    assert np.abs(traj.positions[:, :2] - T_map[:, :2, 3]).max() < 0.05
    frames_map = read_tum(out / "frames_map.tum")
    assert len(frames_map) == len(frames)  # every frame, the ends held within 1 s
    k = np.searchsorted(frames_map.timestamps_s, times[10] - 1e-9)
    assert abs(frames_map.timestamps_s[k] - times[10]) < 1e-6
    np.testing.assert_allclose(frames_map.positions[k], traj.positions[10], atol=1e-6)
    saved = json.loads((out / "localization.json").read_text())
    assert saved["registration"]["inliers"] > 0.9 and saved["refined"] is False
    assert saved["frames"] == {"source": "frame_timestamps_s", "written": len(frames), "outside_walk": 0}
    assert doc["registration"]["score"] == pytest.approx(saved["registration"]["score"])


def test_init_pose_from_the_csv_or_a_string(tmp_path):
    csv = tmp_path / "init.csv"
    csv.write_text("#Sequence Name,Floor Plan,timestamp,tx,ty,tz,qx,qy,qz,qw\n"
                   "floor_1_x,floor_1.png,10005.0,1.0,2.0,3.0,0,0,0.7071068,0.7071068\n")
    t, T = parse_init_pose(str(csv), "floor_1_x")
    assert t == 10005.0 and np.allclose(T[:3, 3], [1, 2, 3]) and np.allclose(T[:3, :3], rot_z(np.pi / 2), atol=1e-6)
    t2, T2 = parse_init_pose("10005 1 2 3 0 0 0.7071068 0.7071068")
    assert t2 == t and np.allclose(T2, T)
    with pytest.raises(InitPoseError, match="--sequence"):
        parse_init_pose(str(csv), None)
    with pytest.raises(InitPoseError, match="no row for sequence 'floor_9'"):
        parse_init_pose(str(csv), "floor_9")


def test_cli_without_an_init_pose_is_one_line(tmp_path, capsys):
    plan_png(tmp_path / "plan.png")
    assert main(["localize", str(tmp_path), "--floorplan", str(tmp_path / "plan.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--init-pose" in err[0]
