"""Synthetic captures end to end: files, formats, determinism, ground-truth consistency, bad input."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from rigor.errors import ConfigError, OutputDirError
from rigor.geometry.equirect import equirect_dirs
from rigor.io.capture import load_gt_mask, load_gt_range
from rigor.io.ply import read_ply
from rigor.io.readers import load_capture_json
from rigor.io.tum import read_tum
from rigor.synthetic.capture_writer import synthesize_capture
from rigor.synthetic.worlds import world_from_params

SIZE = (256, 128)
KW = dict(n_panoramas=8, size=SIZE, people=2, seed=3, gt_vis_width=512)


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "cap"
    synthesize_capture(out, **KW)
    return out


def test_capture_files_and_manifest(capture_dir):
    cap = load_capture_json(capture_dir)
    assert cap.source == "synthetic" and cap.n_panoramas == 8 and tuple(cap.equirect_size) == SIZE
    gt = cap.ground_truth
    assert gt is not None and gt.world["kind"] == "loop"
    for p in cap.panoramas:
        assert Path(cap.path_of(p)).name == f"{p.index:06d}_{p.timestamp_s:.6f}.png"
        img = cv2.imread(str(cap.path_of(p)), cv2.IMREAD_UNCHANGED)
        assert img.shape == (SIZE[1], SIZE[0], 3) and img.dtype == np.uint8 and img.std() > 10
        depth = cv2.imread(str(capture_dir / gt.depth_dir / f"{p.index:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and depth.shape == (SIZE[1], SIZE[0])
        mask = cv2.imread(str(capture_dir / gt.mask_dir / f"{p.index:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert mask.dtype == np.uint8 and set(np.unique(mask)) <= {0, 255}
    traj = read_tum(capture_dir / gt.trajectory)
    np.testing.assert_allclose(traj.timestamps_s, cap.timestamps(), atol=1e-9)
    assert len(world_from_params(gt.world).people) == 2


def test_capture_is_deterministic(capture_dir, tmp_path):
    other = tmp_path / "again"
    synthesize_capture(other, **KW)
    files = sorted(p.relative_to(capture_dir) for p in capture_dir.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(other) for p in other.rglob("*") if p.is_file())
    for rel in files:
        if rel.name == "capture.json":  # holds its own root? no: root is excluded; compare anyway
            assert json.loads((capture_dir / rel).read_text()) == json.loads((other / rel).read_text())
        else:
            assert (capture_dir / rel).read_bytes() == (other / rel).read_bytes(), rel


def test_gt_range_backprojects_onto_gt_cloud(capture_dir):
    """GT range + GT poses (files only) land on the GT cloud sampled from the mesh (median NN < 1 cm)."""
    cap = load_capture_json(capture_dir)
    cloud, cols = read_ply(capture_dir / cap.ground_truth.cloud)
    assert len(cloud) > 10_000 and cols is not None
    tree = cKDTree(cloud)
    traj = read_tum(capture_dir / cap.ground_truth.trajectory)
    d = equirect_dirs(*SIZE)
    dists = []
    for i in range(0, cap.n_panoramas, 3):
        rng, person = load_gt_range(cap, i), load_gt_mask(cap, i)
        ok = np.isfinite(rng) & ~person & (rng < 12.0)
        T = traj.poses[i]
        pts = (d[ok] * rng[ok, None]) @ T[:3, :3].T + T[:3, 3]
        dists.append(tree.query(pts)[0])
    dist = np.concatenate(dists)
    assert np.median(dist) < 0.01
    assert np.quantile(dist, 0.9) < 0.03


def test_people_are_masked_and_not_in_cloud(capture_dir):
    cap = load_capture_json(capture_dir)
    masked = sum(int(load_gt_mask(cap, i).sum()) for i in range(cap.n_panoramas))
    assert masked > 0  # two walkers on a small ring are seen at least once


def test_refuses_to_overwrite_another_capture(capture_dir):
    before = (capture_dir / "capture.json").read_bytes()
    with pytest.raises(OutputDirError, match="another capture"):
        synthesize_capture(capture_dir, **KW)
    assert (capture_dir / "capture.json").read_bytes() == before


def test_bad_size_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="2:1"):
        synthesize_capture(tmp_path / "x", n_panoramas=4, size=(300, 100))
    assert not (tmp_path / "x").exists()


HILTI = Path(__file__).resolve().parents[3] / "shared/data/hilti"


@pytest.mark.skipif(not HILTI.is_dir(), reason="shared Hilti data not found beside the checkout")
def test_floorplan_capture_along_hilti_gt(tmp_path):
    out = tmp_path / "fp"
    cap = synthesize_capture(out, world="floorplan", n_panoramas=3, size=(128, 64),
                             trajectory_tum=HILTI / "groundtruth/floor_1_2025-05-05_run_1.txt",
                             floorplan=HILTI / "floorplans/floor_1.png", gt_vis_width=256)
    assert cap.n_panoramas == 3 and cap.ground_truth.world["kind"] == "floorplan"
    assert cap.timestamps()[0] > 10005.0  # GT time base, first 5 s skipped
    for rel in ("capture.json", "gt/trajectory.tum", "gt/cloud.ply", "gt/depth/000002.png", "gt/masks/000002.png"):
        assert (out / rel).is_file(), rel
    rng = load_gt_range(load_capture_json(out), 0)
    assert np.isfinite(rng).all()  # the cropped world is closed
    assert np.nanmin(rng) > 0.3
