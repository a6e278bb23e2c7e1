"""Synthetic captures end to end: files, formats, determinism, ground-truth consistency, bad input."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

from rigor.errors import ConfigError, OutputDirError
from rigor.geometry.equirect import equirect_dirs
from rigor.io.capture import load_gt_mask, load_gt_range
from rigor.io.ply import read_ply
from rigor.io.readers import load_capture_json
from rigor.io.tum import read_tum
from rigor.synthetic.capture_writer import synthesize_capture
from rigor.synthetic.people import people_mesh, person_vertices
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


ON_SURFACE_M = 0.01  # a sample of a surface lies within float32 precision of it: 1 cm is generous


def _distance_to_mesh(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unsigned distance (M,) of points (M, 3) to the triangles (F, 3) of vertices (V, 3), metres."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(triangles.astype(np.uint32)))
    return scene.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()


def _on_people(points: np.ndarray, params: dict, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(near, on) bool (M,): ``near`` = within ON_SURFACE_M of a person's surface at one of ``times``; ``on`` =
    near and farther than ON_SURFACE_M from every static surface (so feet on the floor or an arm swinging
    through a pillar are near but not on, a sample of a body is on). The static surfaces are those of the
    world rebuilt without its people, so people baked into the static mesh would count as people."""
    world, static = world_from_params(params), world_from_params({**params, "people": []})
    near = np.zeros(len(points), bool)
    for t in times:
        in_box = np.zeros(len(points), bool)
        for person in world.people:  # cheap pre-selection: the person's bounding box
            v = person_vertices(person, t)
            in_box |= np.all((points > v.min(0) - ON_SURFACE_M) & (points < v.max(0) + ON_SURFACE_M), axis=1)
        idx = np.flatnonzero(in_box & ~near)
        if len(idx):
            pv, pf, _ = people_mesh(world.people, t)
            near[idx] = _distance_to_mesh(points[idx], pv, pf) < ON_SURFACE_M
    on = near.copy()
    if near.any():
        on[near] = _distance_to_mesh(points[near], static.vertices, static.triangles) > ON_SURFACE_M
    return near, on


def _surface_samples(vertices: np.ndarray, triangles: np.ndarray, n: int, seed: int) -> np.ndarray:
    """n points (n, 3) uniformly on the surface of a triangle mesh."""
    rng = np.random.default_rng(seed)
    tri = vertices[triangles]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    k = rng.choice(len(tri), n, p=area / area.sum())
    u, v = rng.random((2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    return tri[k, 0] + u[:, None] * (tri[k, 1] - tri[k, 0]) + v[:, None] * (tri[k, 2] - tri[k, 0])


def test_people_are_masked_and_not_in_cloud(capture_dir):
    cap = load_capture_json(capture_dir)
    masked = sum(int(load_gt_mask(cap, i).sum()) for i in range(cap.n_panoramas))
    assert masked > 0  # two walkers on a small ring are seen at least once
    params, times = cap.ground_truth.world, cap.timestamps()
    cloud, _ = read_ply(capture_dir / cap.ground_truth.cloud)
    near, on = _on_people(cloud, params, times)
    assert near.any()  # the walkers stand on the cloud's floor: the check looks where they are
    assert not on.any(), f"{on.sum()} GT cloud points lie on people, e.g. {cloud[on][:3]}"
    body = _surface_samples(*people_mesh(world_from_params(params).people, times[3])[:2], n=2000, seed=0)
    assert _on_people(body, params, times)[1].mean() > 0.8  # the check does see points on a person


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


def test_given_poses_and_world_are_rendered_as_they_are(tmp_path):
    from rigor.synthetic.capture_writer import plan_capture
    from rigor.synthetic.trajectories import Walk

    walk, world = plan_capture(world="loop", n_panoramas=4, rate_hz=3.0, trajectory_tum=None, floorplan=None,
                               floorplan_resolution_m=0.01, people=0, seed=1)
    t = np.array([10000.0, 10000.3, 10000.7])  # a bag's irregular panorama times
    T = walk.T_world_pano[:3].copy()
    T[1, :3, 3] += [0.05, -0.02, 0.01]  # a hand's offset: not a pose the planner would give
    cap = synthesize_capture(tmp_path / "c", size=(32, 16), gt_vis_width=32, walk_and_world=(Walk(t, T), world))
    gt = read_tum(tmp_path / "c/gt/trajectory.tum")
    np.testing.assert_allclose(gt.timestamps_s, t, atol=1e-6)
    np.testing.assert_allclose(gt.poses, T, atol=1e-6)
    assert [p.timestamp_s for p in cap.panoramas] == pytest.approx(list(t), abs=1e-6)
    assert {k: v for k, v in cap.ground_truth.world.items() if k != "synth"} == world
