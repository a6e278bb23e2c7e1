"""Plan registration (rigor.method.plan): the fit recovers a known placement, still registers when half of
the plan's walls are missing or when there is clutter, and refuses an ambiguous plan (a uniform corridor)."""
import numpy as np
import pytest
from plan_worlds import RES_M, building, corridor, wall_points

from rigor.config.localize import LocalizeConfig
from rigor.method.plan.field import plan_field
from rigor.method.plan.register import PlanFitError, place, register_slice

CFG = LocalizeConfig(fine_cell_m=RES_M)


def fit(walls, truth_xy, pivot, theta, t):
    """Move the true slice by the inverse of (theta, t) and register it; returns the registered slice."""
    obs = place(truth_xy - t, pivot, -theta, np.zeros(2))
    lo, hi = obs.min(0) - 5, obs.max(0) + 5
    coarse = plan_field(walls, RES_M, lo, hi, CFG.coarse_cell_m, CFG.coarse_truncate_m)
    fine = plan_field(walls, RES_M, lo, hi, CFG.fine_cell_m, CFG.fine_truncate_m)
    best, _ = register_slice(coarse, fine, obs, pivot, 0.0, CFG)
    return place(obs, pivot, best.theta_rad, np.array(best.t_m)), best


def test_recovers_a_known_placement():
    rng = np.random.default_rng(0)
    walls = building()
    truth = wall_points(walls, rng, 3000)[:, :2]
    got, best = fit(walls, truth, np.array([12.0, 8.0]), np.radians(9.0), np.array([1.3, -0.7]))
    assert np.sqrt(np.mean(np.sum((got - truth) ** 2, 1))) < 0.03
    assert best.inliers > 0.95


def test_half_missing_walls_and_clutter_still_register():
    rng = np.random.default_rng(1)
    built = building()
    truth = wall_points(built, rng, 3000)[:, :2]
    drawn = built.copy()
    drawn[:, drawn.shape[1] // 2:] &= np.zeros_like(drawn[:, drawn.shape[1] // 2:])  # east half not drawn
    drawn[: drawn.shape[0] // 2, : drawn.shape[1] // 4] = False
    clutter = rng.uniform([3, 3], [20, 14], (400, 2))  # things that are in no plan
    slice_xy = np.vstack([truth, clutter])
    got, best = fit(drawn, slice_xy, np.array([12.0, 8.0]), np.radians(-6.0), np.array([-1.0, 1.5]))
    err = np.linalg.norm(got[:len(truth)] - truth, axis=1)
    assert np.median(err) < 0.05
    assert best.inliers < 0.7  # most points have no drawn wall: the truncated cost ignored them


def test_an_ambiguous_corridor_is_refused():
    rng = np.random.default_rng(2)
    walls = corridor()
    truth = wall_points(walls, rng, 2000, centre=np.array([16.0, 2.7]), radius_m=6.0)[:, :2]
    with pytest.raises(PlanFitError, match="ambiguous"):
        fit(walls, truth, np.array([16.0, 2.7]), 0.0, np.array([0.8, 0.1]))


def test_a_plan_that_does_not_fit_is_refused():
    rng = np.random.default_rng(3)
    truth = wall_points(building(), rng, 2000)[:, :2]
    with pytest.raises(PlanFitError, match="does not fit"):
        fit(corridor(), truth, np.array([12.0, 8.0]), 0.0, np.zeros(2))
