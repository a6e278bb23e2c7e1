"""The localize stage's fits on a small floor-plan world with a drifted walk (no rendering): the global fit
(b) registers the whole walk, the per-block plan factors in the graph (c) remove the drift that (b) cannot."""
import numpy as np
from plan_worlds import RES_M, building, wall_points

from rigor.config.localize import LocalizeConfig
from rigor.config.stages import GraphConfig
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import rot_y
from rigor.geometry.views import pano_rotation_from_heading
from rigor.method.graph import chain, optimize_pose_graph
from rigor.method.graph_plan import PlanFactors
from rigor.method.plan.fit import global_fit, whole_plan_fields
from rigor.method.plan.frame import initial_map_from_world, level_rotation
from rigor.method.plan.track import track_blocks

CFG = LocalizeConfig(fine_cell_m=RES_M)
WAYPOINTS = np.array([(4, 4), (4, 6.6), (12, 6.6), (12, 3), (18, 3), (22, 4), (22.5, 12), (18, 14)], float)


def walk(step_m=1.5):
    """True block poses T_map_block (K, 4, 4) every step_m along the waypoints, camera height 1.5 m."""
    seg = np.diff(WAYPOINTS, axis=0)
    s = np.r_[0, np.cumsum(np.linalg.norm(seg, axis=1))]
    d = np.arange(0, s[-1], step_m)
    xy = np.c_[np.interp(d, s, WAYPOINTS[:, 0]), np.interp(d, s, WAYPOINTS[:, 1])]
    head = np.arctan2(*np.gradient(xy, axis=0)[:, ::-1].T)
    return np.stack([pose_from_rt(pano_rotation_from_heading(h), [x, y, 1.5]) for (x, y), h in zip(xy, head)])


def drifted(T_true, drift_deg, rng):
    """Sequential edges (block k -> k-1) with a yaw drift about the vertical (block y) and 2 cm noise."""
    seq = []
    for k in range(1, len(T_true)):
        rel = np.linalg.inv(T_true[k - 1]) @ T_true[k]
        R = rot_y(np.radians(drift_deg)) @ rel[:3, :3]
        seq.append(Sim3(1.0, R, rel[:3, 3] + rng.normal(0, 0.02, 3)))
    return seq


def xy_rmse(T_map_world, G, T_true):
    p = np.array([T_map_world[:3, :3] @ g.t + T_map_world[:3, 3] for g in G])
    return float(np.sqrt(np.mean(np.sum((p[:, :2] - T_true[:, :2, 3]) ** 2, 1))))


def test_plan_factors_beat_the_global_registration_on_a_drifted_walk():
    rng = np.random.default_rng(0)
    walls = building()
    T_true = walk()
    pts_block = []
    for T in T_true:
        p = wall_points(walls, rng, 600, centre=T[:2, 3], radius_m=5.0)
        pts_block.append((p - T[:3, 3]) @ T[:3, :3])  # map -> block frame
    seq = drifted(T_true, 0.8, rng)
    G = chain(seq)
    T_world_body = np.stack([g.matrix() for g in G])
    cloud = np.vstack([g.apply(p) for g, p in zip(G, pts_block)])
    times = np.arange(len(G), dtype=float)
    fit = global_fit(walls, RES_M, times, T_world_body, cloud, 0.0, T_true[0], CFG)
    rmse_a = xy_rmse(fit.T_map_world_init, G, T_true)
    rmse_b = xy_rmse(fit.T_map_world, G, T_true)
    coarse, fine = whole_plan_fields(walls, RES_M, CFG)
    fits = track_blocks(coarse, fine, fit.T_map_world, G, pts_block, [np.zeros((1, 3))] * len(G), 0, CFG)
    cons = tuple(f.constraint for f in fits if f.constraint is not None)
    assert len(cons) > len(G) // 2
    res = optimize_pose_graph(seq, [], GraphConfig(), None,
                              PlanFactors(tuple(map(tuple, fit.T_map_world)), cons, CFG.block_robust_k))
    rmse_c = xy_rmse(fit.T_map_world, res.G, T_true)
    print(f"xy rmse: init {rmse_a:.3f} m, registration {rmse_b:.3f} m, plan factors {rmse_c:.3f} m, {len(cons)}/{len(G)} blocks")
    assert rmse_b < rmse_a and rmse_b > 0.3  # the drift is real and one rigid fit cannot remove it
    assert rmse_c < 0.5 * rmse_b and rmse_c < 0.25


def test_initial_alignment_levels_and_matches_the_given_pose():
    rng = np.random.default_rng(1)
    tilt = level_rotation(np.array([0.05, -0.99, 0.1]) / np.linalg.norm([0.05, -0.99, 0.1])).T  # a tilted world
    T_map_body = pose_from_rt(pano_rotation_from_heading(0.7), [5.0, 6.0, 1.4])
    T_world_body = pose_from_rt(tilt @ pano_rotation_from_heading(-0.3), rng.normal(size=3))
    T = initial_map_from_world(T_world_body, T_map_body, tilt @ np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose((T @ T_world_body)[:3, 3], T_map_body[:3, 3], atol=1e-9)
    np.testing.assert_allclose((T @ T_world_body)[:3, :3], T_map_body[:3, :3], atol=1e-9)


def test_the_registration_window_keeps_the_panoramas_near_the_given_time():
    from rigor.method.plan.fit import registration_window

    times = np.arange(10) * 10.0
    np.testing.assert_array_equal(np.nonzero(registration_window(times, 20.0, 15.0))[0], [1, 2, 3])
    assert registration_window(times, 20.0, None).all() and registration_window(times, 20.0, 1000.0).all()
    assert registration_window(times, 25.0, 1.0).all()  # no panorama that close: the whole walk


def test_the_wall_band_follows_each_points_camera_height():
    from rigor.method.plan.frame import wall_slice

    # a walk whose height drifts from 1.5 m to 0.5 m (a tilted estimate): per camera a wall point 0.3 m below
    # it and a floor point 1.2 m below; the band (0.9 m below, 0.4 m above) about each point's own camera
    # keeps every wall point and no floor point, one about the walk's median height (1.0 m) does not
    cam_z = np.linspace(1.5, 0.5, 50)
    x = np.arange(50.0)
    pts = np.r_[np.c_[x, np.zeros(50), cam_z - 0.3], np.c_[x, np.ones(50), cam_z - 1.2]]
    xy = wall_slice(pts, np.r_[cam_z, cam_z], CFG)
    assert len(xy) == 50 and np.all(xy[:, 1] == 0.0)
    xy_median = wall_slice(pts, float(np.median(cam_z)), CFG)
    assert np.any(xy_median[:, 1] == 1.0) or len(xy_median) < 50


def test_the_band_stays_clear_of_a_noisy_floor():
    from rigor.method.plan.frame import floor_below, wall_slice

    # an open hall seen from a camera 1.0 m above its floor: a dense floor with 0.06 m of height noise (many
    # of its points above the band's 0.9 m below the camera) and one wall, x = 0, over every height
    rng = np.random.default_rng(4)
    floor = np.c_[rng.uniform(1, 8, (20000, 2)), rng.normal(-1.0, 0.06, 20000)]
    wall = np.c_[np.zeros(3000), rng.uniform(0, 8, 3000), rng.uniform(-1.0, 2.0, 3000)]
    pts = np.r_[floor, wall]
    assert abs(floor_below(pts[:, 2], CFG) + 1.0) < 0.06
    assert floor_below(wall[:, 2], CFG) is None  # walls alone have no dense height
    big = CFG.model_copy(update={"max_points": 100000})
    xy = wall_slice(pts, 0.0, big)
    assert np.mean(xy[:, 0] == 0.0) > 0.95
    leaky = wall_slice(pts, 0.0, big.model_copy(update={"band_floor_clearance_m": 0.0}))
    assert np.mean(leaky[:, 0] == 0.0) < 0.8  # without the clearance the floor's noise fills the slice
