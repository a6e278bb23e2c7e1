"""Walking tours through a floor plan's free space: long, exploring walks with revisits at other headings.

``tour_walk(plan, resolution_m, length_m, rate_hz, revisits, seed)`` plans a route over the plan's walkable
places (:mod:`rigor.synthetic.tour_space`: inside the building, ``clearance_m`` from every wall, corridors
walked in their middle) and walks it at the pace of the Hilti ground-truth walks
(:mod:`rigor.synthetic.tour_motion`):

1. **explore**: from a seeded start, go again and again to a place that the walk has not come within
   ``COVER_RADIUS_M`` of: one of the 8 best by unexplored distance x exp(-path cost / ``EXPLORE_SCALE_M``) x
   a preference for places ahead; when everything is covered the coverage is forgotten and a new round
   starts (at most ``MAX_ROUNDS``: a longer tour is refused as more than the plan holds);
2. **revisit** (``revisits`` N): the k-th after ``REVISIT_GAP_M + 5 + (L - REVISIT_GAP_M - REVISIT_TAIL_M) k / N``
   metres and at least ``REVISIT_SPACING_M`` after the previous one: walk back to a place passed at least
   ``REVISIT_GAP_M`` earlier where the first pass went straight, one whose shortest approach is straight and
   differs from the first pass's heading by > ``REVISIT_TURN_DEG`` (else approach it backwards along the first
   pass), and walk on ``THROUGH_M`` through it; a route whose revisits do not fit in L is drawn again (at
   most ``ATTEMPTS``, from the seed), then refused;
3. **walk**: smoothed, swayed, kept ``clearance_m`` from every wall, timed and sampled at ``rate_hz`` until
   ``length_m`` is walked (:mod:`rigor.synthetic.tour_motion`).

The pace comes from the two GT walks (``tum_walk`` at 3 Hz): median speed 1.32 / 1.10 m/s (floor 1 / 2),
max 1.60 / 1.43; yaw rate 95th percentile 45 / 42 deg/s, 99th 97 / 82, max 185 / 167; tours take speed
v0 between the medians (+-18 %), turn at most 90 deg/s. On the Hilti plans (28 tours of 100-400 m) the tours
turn somewhat more often than the GT walks: 5-7.5 % of panoramas turn faster than 45 deg/s (GT 5 %), yaw-rate
95th percentile 42-67 deg/s. Same arguments and seed -> the same walk.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from rigor.synthetic.tour_motion import WALK_SPEED_RANGE_MPS, YAW_RATE_MAX_DEG_S, sample_walk, smooth_route, time_along
from rigor.synthetic.tour_space import TourError, WalkableSpace, path_to, walkable_space
from rigor.synthetic.trajectories import LOOP_CAMERA_HEIGHT_M, Walk

COVER_RADIUS_M, EXPLORE_SCALE_M, AHEAD_FLOOR, MAX_ROUNDS = 3.0, 25.0, 0.1, 3
REVISIT_GAP_M, REVISIT_TURN_DEG, THROUGH_M = 45.0, 60.0, 2.0  # 45 m at <= 1.56 m/s: > 86 panoramas at 3 Hz
REVISIT_SPACING_M, REVISIT_TAIL_M = 15.0, 25.0  # walked between two revisits; left for the last one
ATTEMPTS = 4  # routes drawn (from the seed) before a tour whose revisits do not fit is refused


@dataclass(frozen=True)
class Tour:
    """walk: the panorama poses; revisits: (first pass, revisit) panorama index pairs, one per revisit;
    params: JSON-able record of the tour (written into the capture's world metadata)."""

    walk: Walk
    revisits: tuple[tuple[int, int], ...]
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Route:
    """places (K,) place ids walked through; revisits: (k_first, k_again) indices into places."""

    places: list[int]
    revisits: list[tuple[int, int]]


def tour_walk(plan: str | Path, resolution_m: float, length_m: float, rate_hz: float = 3.0, revisits: int = 0,
              seed: int = 0, clearance_m: float = 0.7, camera_height_m: float = LOOP_CAMERA_HEIGHT_M,
              grid_m: float = 0.2, max_rounds: int = MAX_ROUNDS) -> Tour:
    """A tour of ``length_m`` metres through the plan PNG (``resolution_m`` m/px), sampled at ``rate_hz``,
    with ``revisits`` returns to earlier places at another heading (module docstring), covering the plan at
    most ``max_rounds`` times (a 30-minute walk covers a Hilti floor 5-6 times). Timestamps from 0 s.
    Raises :class:`TourError` on arguments or plans that cannot give such a tour."""
    if not (np.isfinite(length_m) and length_m > 0) or not rate_hz > 0 or int(revisits) != revisits \
            or revisits < 0:
        raise TourError(f"a tour needs --length-m > 0, --rate-hz > 0 and --revisits >= 0 (got {length_m} m, "
                        f"{rate_hz} Hz, {revisits})")
    if revisits and length_m < REVISIT_GAP_M + 15.0:
        raise TourError(f"revisits come at least {REVISIT_GAP_M:.0f} m after the first pass: a tour with "
                        f"--revisits needs --length-m >= {REVISIT_GAP_M + 15.0:.0f} (got {length_m})")
    space = walkable_space(plan, resolution_m, clearance_m, grid_m)
    for attempt in range(ATTEMPTS):
        rng = np.random.default_rng([int(seed), 17, attempt])
        route = plan_route(space, float(length_m), int(revisits), rng, max_rounds)
        base, sway, at_place = smooth_route(space, space.xy[route.places], clearance_m, rng)
        v0 = float(rng.uniform(*WALK_SPEED_RANGE_MPS))
        t, heading = time_along(base, v0, rng)
        walk, walked = sample_walk(base, sway, heading, t, float(length_m), rate_hz, camera_height_m, rng)
        pairs = tuple((int(round(t[at_place[a]] * rate_hz)), int(round(t[at_place[b]] * rate_hz)))
                      for a, b in route.revisits)
        if all(b < len(walk) for _, b in pairs):
            break
    else:
        raise TourError(f"{plan}: the {revisits} revisits of a {length_m} m tour do not fit in it ({ATTEMPTS} "
                        "routes tried): ask for a longer --length-m or fewer --revisits")
    params = {"walk": "tour", "length_m": float(length_m), "walked_m": round(walked, 3), "revisits": int(revisits),
              "seed": int(seed), "attempt": attempt, "clearance_m": float(clearance_m),
              "grid_m": float(space.grid_m), "speed_mps": round(v0, 4), "yaw_rate_max_deg_s": YAW_RATE_MAX_DEG_S,
              "camera_height_m": float(camera_height_m), "revisit_panoramas": [list(p) for p in pairs]}
    return Tour(walk, pairs, params)


def plan_route(space: WalkableSpace, length_m: float, revisits: int, rng: np.random.Generator,
               max_rounds: int = MAX_ROUNDS) -> Route:
    """Places of an exploring route with revisits, a little longer than ``length_m`` (smoothing shortens)."""
    goal = 1.1 * length_m + 10.0
    span = max(0.0, length_m - REVISIT_GAP_M - REVISIT_TAIL_M)
    triggers = [REVISIT_GAP_M + 5.0 + span * k / max(revisits, 1) for k in range(revisits)]
    roomy = np.flatnonzero(space.clear_m >= min(1.0, space.clear_m.max()))
    places, arc = [int(rng.choice(roomy))], [0.0]
    visited = np.zeros(space.index.shape, dtype=bool)
    pairs: list[tuple[int, int]] = []
    rounds = 0
    while arc[-1] < goal:
        cost, pred = space.shortest_from(places[-1])
        if len(pairs) < revisits and arc[-1] >= triggers[len(pairs)]:
            leg, k_first, at = _revisit_leg(space, places, arc, cost, pred, rng)
            pairs.append((k_first, len(places) - 1 + at))
            if len(pairs) < revisits:  # the next one only after walking on: revisits are separate events
                gap = arc[-1] + float(np.sum(np.linalg.norm(np.diff(space.xy[leg], axis=0), axis=1)))
                triggers[len(pairs)] = max(triggers[len(pairs)], gap + REVISIT_SPACING_M)
        else:
            target = _explore_target(space, visited, cost, places, rng)
            if target is None:
                rounds += 1
                if rounds >= max_rounds:
                    raise TourError(f"the plan's walkable space is covered {max_rounds} times after "
                                    f"{arc[-1]:.0f} m of a {length_m:.0f} m tour: ask for a shorter --length-m "
                                    "or a bigger plan")
                visited[:] = False
                continue
            leg = path_to(pred, target)
        for p in leg[1:]:
            arc.append(arc[-1] + float(np.linalg.norm(space.xy[p] - space.xy[places[-1]])))
            places.append(p)
        cells = np.floor(space.xy[leg] / space.grid_m).astype(int)
        visited[cells[:, 1], cells[:, 0]] = True
    return Route(places, pairs)


def _explore_target(space: WalkableSpace, visited: np.ndarray, cost: np.ndarray, places: list[int], rng
                    ) -> int | None:
    """A place at least COVER_RADIUS_M from every visited cell, nearer ones and ones ahead preferred (people
    seldom turn back); None when every place is covered."""
    far = cv2.distanceTransform((~visited).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * space.grid_m
    cells = np.floor(space.xy / space.grid_m).astype(int)
    unexplored = far[cells[:, 1], cells[:, 0]]
    cand = np.flatnonzero((unexplored >= COVER_RADIUS_M) & np.isfinite(cost))
    if not len(cand):
        return None
    here = space.xy[places[-1]]
    ahead = here - space.xy[places[max(0, len(places) - 10)]]
    to = space.xy[cand] - here
    cos = to @ ahead / np.maximum(np.linalg.norm(to, axis=1) * np.linalg.norm(ahead), 1e-9)
    ahead_weight = AHEAD_FLOOR + (1 - AHEAD_FLOOR) * (1 + cos) / 2
    score = unexplored[cand] * np.exp(-cost[cand] / EXPLORE_SCALE_M) * ahead_weight
    return int(rng.choice(cand[np.argsort(-score, kind="stable")[:8]]))


def _revisit_leg(space: WalkableSpace, places: list[int], arc: list[float], cost: np.ndarray,
                 pred: np.ndarray, rng) -> tuple[list[int], int, int]:
    """(leg from the current place through an earlier place, index of its first pass, its index in leg)."""
    xy = space.xy
    last = int(np.searchsorted(arc, arc[-1] - REVISIT_GAP_M, side="right"))
    ks = np.arange(8, last, 5)  # every ~1 m of the route at least REVISIT_GAP_M back
    if not len(ks):
        raise TourError("no place far enough back to revisit: ask for a longer --length-m")
    target = [places[k] for k in ks]
    before, first = xy[target] - xy[[places[k - 8] for k in ks]], xy[[places[k + 8] for k in ks]] - xy[target]
    straight = _angle_deg(before, first) < 30.0  # the first pass's heading is defined there (not a turn)
    mid = _back(pred, target, 4)  # the shortest approach's last ~1.6 m, in two halves
    start = _back(pred, mid, 4)
    approach = xy[target] - xy[start]
    ok = straight & (_angle_deg(xy[mid] - xy[start], xy[target] - xy[mid]) < 30.0)
    ok &= (_angle_deg(approach, first + before) > REVISIT_TURN_DEG) & (cost[target] > 4.0)
    found = []
    for i in np.flatnonzero(ok)[np.argsort(cost[target][ok], kind="stable")]:
        through = _through(space, target[i], approach[i])
        if through is not None:
            found.append((int(ks[i]), path_to(pred, target[i]), through))
        if len(found) == 3:
            break
    if found:
        k, path, through = found[int(rng.integers(len(found)))]
        return path + through, k, len(path) - 1
    # no side approach: come back along the first pass, against its direction
    k = int(ks[int(np.argmin(np.where(straight, cost[target], cost[target] + 1e9)))])
    a = places[int(np.searchsorted(arc, arc[k] + 3.0))]
    leg = path_to(pred, a) + path_to(space.shortest_from(a)[1], places[k])[1:]
    at = len(leg) - 1
    return leg + (_through(space, places[k], xy[places[k]] - xy[a]) or []), k, at


def _back(pred: np.ndarray, ps: list[int], n: int) -> list[int]:
    """The places n steps back along the shortest paths to ps."""
    for _ in range(n):
        ps = [int(pred[p]) if pred[p] >= 0 else p for p in ps]
    return ps


def _through(space: WalkableSpace, p: int, direction: np.ndarray) -> list[int] | None:
    """Places of a straight walk of THROUGH_M on from p along ``direction`` (p excluded), None if it leaves
    the places (a wall or a corner ahead)."""
    u = direction / max(float(np.linalg.norm(direction)), 1e-9)
    out = [p]
    for d in np.arange(0.5 * space.grid_m, THROUGH_M + 1e-9, 0.5 * space.grid_m):  # neighbour by neighbour
        q = space.place_of(space.xy[p] + d * u)
        if q < 0:
            return None
        if q != out[-1]:
            out.append(q)
    return out[1:]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (N,) in degrees [0, 180] between the 2D vectors a (N, 2) and b (N, 2)."""
    return np.degrees(np.abs(np.angle(np.exp(1j * (np.arctan2(a[:, 1], a[:, 0]) - np.arctan2(b[:, 1], b[:, 0]))))))
