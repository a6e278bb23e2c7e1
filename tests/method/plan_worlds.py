"""Small floor plans for the plan-registration tests (no rendering): walls at 0.02 m/px, wall points sampled
the way a wall slice of a cloud sees them (surface points from the free side, at heights 0.2-2.8 m)."""
import numpy as np

RES_M = 0.02


def box(walls, x0, y0, x1, y1):
    """Mark the map box [x0, x1] x [y0, y1] (metres) as wall."""
    walls[int(y0 / RES_M):int(np.ceil(y1 / RES_M)), int(x0 / RES_M):int(np.ceil(x1 / RES_M))] = True


def building(width_m=24.0, depth_m=16.0):
    """An asymmetric building: outer walls, three rooms of different sizes with doors, columns. (H, W) bool,
    rows from the bottom."""
    walls = np.zeros((int(depth_m / RES_M) + 100, int(width_m / RES_M) + 100), dtype=bool)
    box(walls, 1, 1, 1 + width_m, 1.2)
    box(walls, 1, depth_m + 0.8, 1 + width_m, depth_m + 1)
    box(walls, 1, 1, 1.2, depth_m + 1)
    box(walls, width_m + 0.8, 1, width_m + 1, depth_m + 1)
    box(walls, 8, 1, 8.2, 6)            # room walls with door gaps
    box(walls, 8, 7.2, 8.2, 10)
    box(walls, 1, 10, 5, 10.2)
    box(walls, 6.2, 10, 14, 10.2)
    box(walls, 16, 6, 16.2, depth_m + 1)
    box(walls, 16, 6, 21, 6.2)
    for cx, cy in [(11, 4), (11, 13.5), (19.5, 3), (4, 6.5)]:
        box(walls, cx - 0.2, cy - 0.2, cx + 0.2, cy + 0.2)
    return walls


def corridor(length_m=30.0, width_m=3.0):
    """A straight corridor, the same all along (ambiguous along its axis)."""
    walls = np.zeros((int((width_m + 3) / RES_M), int((length_m + 2) / RES_M)), dtype=bool)
    box(walls, 0, 1, length_m + 2, 1.2)
    box(walls, 0, 1.2 + width_m, length_m + 2, 1.4 + width_m)
    return walls


def wall_points(walls, rng, n, centre=None, radius_m=np.inf):
    """(n, 3) map points on wall boundaries (pixels next to free space), optionally within ``radius_m`` of
    ``centre`` (2,), z in [0.2, 2.8] m."""
    free = ~walls
    edge = walls & (np.roll(free, 1, 0) | np.roll(free, -1, 0) | np.roll(free, 1, 1) | np.roll(free, -1, 1))
    r, c = np.nonzero(edge)
    xy = (np.c_[c, r] + 0.5) * RES_M
    if centre is not None:
        xy = xy[np.linalg.norm(xy - centre, axis=1) < radius_m]
    xy = xy[rng.choice(len(xy), min(n, len(xy)), replace=False)]
    return np.c_[xy + rng.normal(0, 0.01, xy.shape), rng.uniform(0.2, 2.8, len(xy))]
