"""Deliverables of a run along a 30 Hz walk: frames.tum reaches the benchmark's coverage where trajectory.tum
cannot, and every `rigor export` format is read back by its own library (docs/exports.md)."""
import json

import numpy as np
import pytest

from rigor.cli import main
from rigor.eval.scoring import score_trajectory
from rigor.geometry.poses import invert_pose
from rigor.io.ply import read_ply
from rigor.io.tum import read_tum
from rigor.pipeline.deliver.nerfstudio import nerfstudio_to_opencv


def _views(run):
    return np.loadtxt(run / "reconstruction" / "camera_poses.txt").reshape(-1, 4, 4)


def test_frames_tum_covers_the_30hz_frames_and_trajectory_tum_a_tenth(dense_walk_run):
    run, tum = dense_walk_run
    gt = read_tum(tum)
    frames = read_tum(run / "reconstruction" / "frames.tum")
    traj = read_tum(run / "reconstruction" / "trajectory.tum")
    span = (gt.timestamps_s >= traj.timestamps_s[0] - 1 / 6) & (gt.timestamps_s <= traj.timestamps_s[-1] + 1 / 6)
    t, p = gt.timestamps_s[span], gt.positions[span]
    full = score_trajectory("slam", frames.timestamps_s, frames.positions, t, p)
    alone = score_trajectory("slam", traj.timestamps_s, traj.positions, t, p)
    assert full.coverage_strict >= 0.99 and full.score > 80
    assert alone.coverage_strict == pytest.approx(0.1, abs=0.02) and alone.score == 0.0


def test_challenge_export_checks_name_and_coverage(dense_walk_run, tmp_path, capsys):
    run, tum = dense_walk_run
    out = tmp_path / "sub"
    assert main(["export", str(run), "--format", "challenge", "--name", "floor1", "--out", str(out)]) == 2
    assert "floor_X_YYYY-MM-DD_run_Z" in capsys.readouterr().err and not out.exists()
    # against the whole 30 Hz walk (the run covers 5.3 s of its 12 s): refused, nothing written
    assert main(["export", str(run), "--format", "challenge", "--name", "floor_1_2025-05-05_run_1", "--out",
                 str(out), "--gt-trajectory", str(tum)]) == 2
    assert "99 %" in capsys.readouterr().err and not out.exists()
    assert main(["export", str(run), "--format", "challenge", "--name", "floor_1_2025-05-05_run_1",
                 "--out", str(out)]) == 0
    sub = read_tum(out / "floor_1_2025-05-05_run_1.txt")
    frames = read_tum(run / "reconstruction" / "frames.tum")
    np.testing.assert_array_equal(sub.timestamps_s, frames.timestamps_s)
    np.testing.assert_allclose(sub.poses, frames.poses, atol=1e-12)


def test_colmap_model_reads_back_with_pycolmap(dense_walk_run, tmp_path):
    import pycolmap

    run, _ = dense_walk_run
    assert main(["export", str(run), "--format", "colmap", "--out", str(tmp_path), "--max-points", "5000"]) == 0
    rec = pycolmap.Reconstruction(str(tmp_path / "sparse" / "0"))
    T = _views(run)
    assert rec.num_images() == len(T) and rec.num_cameras() == 1 and 0 < rec.num_points3D() <= 5000
    cam = rec.cameras[1]
    assert cam.model.name == "PINHOLE" and (cam.width, cam.height) == (128, 96)
    for img in rec.images.values():
        g = img.image_id - 1
        assert img.name == f"{g // 4:06d}_v{g % 4:02d}.png" and (tmp_path / "images" / img.name).is_file()
        np.testing.assert_allclose(img.cam_from_world().matrix(), invert_pose(T[g])[:3], atol=1e-6)
    pts, _ = read_ply(run / "reconstruction" / "reconstruction.ply")
    xyz = np.array([p.xyz for p in rec.points3D.values()])
    assert np.abs(xyz.min(0) - pts.min(0)).max() < 0.5 and np.abs(xyz.max(0) - pts.max(0)).max() < 0.5


def test_nerfstudio_transforms_follow_its_convention(dense_walk_run, tmp_path):
    run, _ = dense_walk_run
    assert main(["export", str(run), "--format", "nerfstudio", "--out", str(tmp_path), "--max-points", "2000"]) == 0
    doc = json.loads((tmp_path / "transforms.json").read_text())
    T = _views(run)
    assert len(doc["frames"]) == len(T) and (doc["w"], doc["h"]) == (128, 96)
    assert all(k in doc for k in ("fl_x", "fl_y", "cx", "cy")) and (tmp_path / doc["ply_file_path"]).is_file()
    pts, _ = read_ply(tmp_path / doc["ply_file_path"])
    for g in (0, 5, len(T) - 1):
        f = doc["frames"][g]
        c2w = np.array(f["transform_matrix"])
        np.testing.assert_allclose(nerfstudio_to_opencv(c2w), T[g], atol=1e-9)        # round trip
        assert (tmp_path / f["file_path"]).is_file() and (tmp_path / f["mask_path"]).is_file()
        # OpenGL camera axes: a point in front of the camera has z < 0; x right, y up in the image
        X = (np.linalg.inv(c2w) @ np.c_[pts, np.ones(len(pts))].T)[:3].T
        front = X[:, 2] < -0.1
        u = doc["fl_x"] * X[front, 0] / -X[front, 2] + doc["cx"]
        v = -doc["fl_y"] * X[front, 1] / -X[front, 2] + doc["cy"]
        Xcv = (invert_pose(T[g]) @ np.c_[pts[front], np.ones(front.sum())].T)[:3].T      # OpenCV projection
        np.testing.assert_allclose(u, doc["fl_x"] * Xcv[:, 0] / Xcv[:, 2] + doc["cx"], atol=1e-6)
        np.testing.assert_allclose(v, doc["fl_y"] * Xcv[:, 1] / Xcv[:, 2] + doc["cy"], atol=1e-6)


@pytest.mark.parametrize("fmt", ["las", "laz", "e57"])
def test_clouds_read_back_with_their_libraries(dense_walk_run, tmp_path, fmt):
    run, _ = dense_walk_run
    assert main(["export", str(run), "--format", fmt, "--out", str(tmp_path)]) == 0
    pts, cols = read_ply(run / "reconstruction" / "reconstruction.ply")
    path = tmp_path / f"reconstruction.{fmt}"
    if fmt == "e57":
        import pye57

        scan = pye57.E57(str(path)).read_scan_raw(0)
        xyz = np.stack([scan["cartesianX"], scan["cartesianY"], scan["cartesianZ"]], 1)
        rgb = np.stack([scan["colorRed"], scan["colorGreen"], scan["colorBlue"]], 1)
        np.testing.assert_allclose(xyz, pts, atol=1e-6)
    else:
        import laspy

        las = laspy.read(str(path))
        xyz = np.stack([las.x, las.y, las.z], 1)
        rgb = np.stack([las.red, las.green, las.blue], 1) // 257
        np.testing.assert_allclose(las.header.scales, 0.001)
        np.testing.assert_allclose(las.header.offsets, np.floor(pts.min(0)))
        np.testing.assert_allclose(xyz, pts, atol=0.0005 + 1e-9)        # millimetre grid
    np.testing.assert_array_equal(rgb, cols)


def test_views_are_re_rendered_when_the_store_is_gone(dense_walk_run, tmp_path):
    import shutil

    run, _ = dense_walk_run
    copy = tmp_path / "run"
    shutil.copytree(run, copy, ignore=shutil.ignore_patterns("artifacts"))
    doc = json.loads((copy / "run.json").read_text())
    doc["store"] = str(tmp_path / "no-store")
    (copy / "run.json").write_text(json.dumps(doc))
    out = tmp_path / "ns"
    assert main(["export", str(copy), "--format", "nerfstudio", "--out", str(out), "--max-points", "100"]) == 0
    frames = json.loads((out / "transforms.json").read_text())["frames"]
    assert all((out / f["file_path"]).is_file() and "mask_path" not in f for f in frames)
    assert not (out / "masks").exists()
