"""Plan factors in the pose graph (graph_plan.py): absolute (x, y, yaw) block constraints in the map frame
remove a chain's yaw drift, a wrong constraint is held off by the Cauchy kernel, the gauge keeps height."""
import numpy as np

from rigor.config.stages import GraphConfig
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import rot_x, rot_y
from rigor.method.graph import chain, optimize_pose_graph
from rigor.method.graph_plan import PlanConstraint, PlanFactors, plan_error, plan_residuals

# world = block 0's camera frame (y down); the map is z up: world -y -> map z
R_MAP_WORLD = rot_x(-np.pi / 2)
T_MAP_WORLD = np.eye(4)
T_MAP_WORLD[:3, :3], T_MAP_WORLD[:3, 3] = R_MAP_WORLD, [10.0, 5.0, 1.5]
CENTRE, HEADING = (0.5, 0.0, 3.0), (1.0, 0.0, 0.0)


def walk(K=16, drift_deg=0.6):
    """True blocks 2 m apart along world z (forward), and a chain whose every edge turns by drift_deg."""
    G_true = [Sim3(1.0, np.eye(3), np.array([0.0, 0.0, 2.0 * k])) for k in range(K)]
    rel = Sim3(1.0, rot_y(np.radians(drift_deg)), np.array([0.0, 0.0, 2.0]))
    return G_true, [rel] * (K - 1)


def constraint(k, G, info=(400.0, 400.0, 1e4), shift=(0.0, 0.0)):
    S = Sim3(1.0, R_MAP_WORLD, T_MAP_WORLD[:3, 3]) @ G
    p = S.apply(np.array([CENTRE]))[0]
    d = S.R @ np.array(HEADING)
    return PlanConstraint(k, CENTRE, HEADING, (p[0] + shift[0], p[1] + shift[1]), float(np.arctan2(d[1], d[0])),
                          tuple(map(tuple, np.diag(info))))


def map_xy(G):
    return np.array([(R_MAP_WORLD @ g.t + T_MAP_WORLD[:3, 3]) for g in G])


def test_plan_factors_remove_the_chains_yaw_drift():
    G_true, seq = walk()
    plan = PlanFactors(tuple(map(tuple, T_MAP_WORLD)), tuple(constraint(k, G_true[k]) for k in range(0, 16, 3)))
    res = optimize_pose_graph(seq, [], GraphConfig(), None, plan)
    err_chain = np.linalg.norm(map_xy(chain(seq)) - map_xy(G_true), axis=1).max()
    err_plan = np.linalg.norm(map_xy(res.G) - map_xy(G_true), axis=1).max()
    assert err_chain > 1.0
    assert err_plan < 0.1 * err_chain
    assert max(abs(r["dx_m"]) + abs(r["dy_m"]) for r in plan_residuals(res.G, plan)) < 0.1
    # the gauge keeps block 0's height and tilt: map z of every block stays that of the truth (a level walk)
    assert np.abs(map_xy(res.G)[:, 2] - T_MAP_WORLD[2, 3]).max() < 1e-3


def test_a_wrong_plan_constraint_is_held_off_by_the_kernel():
    G_true, seq = walk()
    good = [constraint(k, G_true[k]) for k in range(0, 16, 2)]
    bad = constraint(5, G_true[5], shift=(4.0, -3.0))
    res = optimize_pose_graph(seq, [], GraphConfig(), None,
                              PlanFactors(tuple(map(tuple, T_MAP_WORLD)), tuple(good + [bad])))
    err = np.linalg.norm(map_xy(res.G) - map_xy(G_true), axis=1)
    assert err.max() < 0.3
    e_bad = plan_error(Sim3(1.0, R_MAP_WORLD, T_MAP_WORLD[:3, 3]) @ res.G[5], bad)
    assert np.hypot(e_bad[0], e_bad[1]) > 4.0  # the outlier's 5 m stays in its residual


def test_without_a_plan_the_graph_is_unchanged():
    G_true, seq = walk(K=5)
    res = optimize_pose_graph(seq, [], GraphConfig())
    assert res.iterations == 0 and all(np.allclose(a.t, b.t) for a, b in zip(res.G, chain(seq)))
