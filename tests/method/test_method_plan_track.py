"""The tracking registration of the blocks (rigor.method.plan.track): on a walk that drifts so far that its
far blocks lie beyond the local search window of the global fit, fitting each block from its fitted
neighbour's correction gives every block a factor and removes the drift; fitting each from the global fit
alone does not."""
import numpy as np
from plan_worlds import RES_M, building, wall_points
from test_method_plan_fit import drifted, walk, xy_rmse

from rigor.config.localize import LocalizeConfig
from rigor.config.stages import GraphConfig
from rigor.method.graph import chain, optimize_pose_graph
from rigor.method.graph_plan import PlanFactors
from rigor.method.plan.fit import global_fit, whole_plan_fields
from rigor.method.plan.track import anchor_block, track_blocks


def test_anchor_is_the_block_nearest_the_given_time():
    times = [np.array([0.0, 1.0]), np.array([2.0, 3.0]), np.array([]), np.array([4.0, 5.0])]
    assert anchor_block(times, 2.4) == 1 and anchor_block(times, 9.0) == 3 and anchor_block(times, -5.0) == 0


def _localize(track: bool, drift_deg: float = 1.5, blind: range = range(0), relocate_after: int = 2):
    cfg = LocalizeConfig(fine_cell_m=RES_M, block_track=track, register_window_s=3.0,
                         block_relocate_after=relocate_after)
    rng = np.random.default_rng(0)
    walls, T_true = building(), walk()
    pts_block = []
    for T in T_true:
        p = wall_points(walls, rng, 600, centre=T[:2, 3], radius_m=5.0)
        pts_block.append((p - T[:3, 3]) @ T[:3, :3])  # map -> block frame (block = its camera)
    for k in blind:  # blocks that see no wall (open space): no fit, the tracking is lost
        pts_block[k] = pts_block[k][:0]
    seq = drifted(T_true, drift_deg, rng)
    G = chain(seq)
    cloud = np.vstack([g.apply(p) for g, p in zip(G, pts_block)])
    fit = global_fit(walls, RES_M, np.arange(len(G), dtype=float), np.stack([g.matrix() for g in G]), cloud, 0.0,
                     T_true[0], cfg)
    coarse, fine = whole_plan_fields(walls, RES_M, cfg)
    fits = track_blocks(coarse, fine, fit.T_map_world, G, pts_block, [np.zeros((1, 3))] * len(G), 0, cfg)
    cons = tuple(f.constraint for f in fits if f.constraint is not None)
    res = optimize_pose_graph(seq, [], GraphConfig(), None,
                              PlanFactors(tuple(map(tuple, fit.T_map_world)), cons, cfg.block_robust_k))
    return len(cons), len(G), xy_rmse(fit.T_map_world, G, T_true), xy_rmse(fit.T_map_world, res.G, T_true)


def test_tracking_fits_every_block_of_a_strongly_drifted_walk():
    used_t, n, rmse_b, rmse_t = _localize(track=True)
    used_g, _, _, rmse_g = _localize(track=False)
    print(f"(b) {rmse_b:.3f} m; (c) tracking {rmse_t:.3f} m ({used_t}/{n} blocks), "
          f"from the global fit {rmse_g:.3f} m ({used_g}/{n})")
    assert rmse_b > 2.0                       # 1.5 deg per block: metres off at the far end
    assert used_t == n and used_g < 0.8 * n    # the far blocks lie beyond the window of the global fit alone
    assert rmse_t < 0.1 and rmse_t < 0.25 * rmse_g


def test_a_lost_track_is_relocated_after_blind_blocks():
    # five blocks see nothing while the walk drifts 2 deg per block: beyond the blind stretch the drift since the
    # last fit exceeds the tracking window; the relocation (a global-style search, refusals kept) finds it again
    used_r, n, _, rmse_r = _localize(True, 2.0, range(8, 13))
    used_0, _, _, rmse_0 = _localize(True, 2.0, range(8, 13), relocate_after=0)
    print(f"relocated: {rmse_r:.3f} m ({used_r}/{n} blocks); never: {rmse_0:.3f} m ({used_0}/{n})")
    assert used_r == n - 5 and used_0 < used_r
    assert rmse_r < 0.15 and rmse_r < 0.5 * rmse_0
