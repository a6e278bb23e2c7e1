"""Walking tours through a floor plan: determinism, clearance, pace, length, revisits, bad plans, the CLI."""
from __future__ import annotations

import json
from functools import partial
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from rigor.cli import main as cli_main
from rigor.errors import ConfigError, RigorError
from rigor.synthetic import capture_writer
from rigor.synthetic.capture_writer import plan_capture
from rigor.synthetic.tours import YAW_RATE_MAX_DEG_S, TourError, tour_walk

HILTI = Path(__file__).resolve().parents[3] / "shared/data/hilti"
RES = 0.05  # m/px of the test plans
CLEARANCE = 0.7


def _draw(shape_m, walls_m) -> np.ndarray:
    """A plan image (rows from the top, as in the file) of free space with the given wall boxes (x0, y0, x1, y1)."""
    h, w = int(round(shape_m[1] / RES)), int(round(shape_m[0] / RES))
    img = np.full((h, w), 255, np.uint8)
    for x0, y0, x1, y1 in walls_m:
        img[h - int(round(y1 / RES)):h - int(round(y0 / RES)), int(round(x0 / RES)):int(round(x1 / RES))] = 0
    return img


def building_walls() -> list[tuple[float, float, float, float]]:
    """A 30 m x 20 m building at (5, 5) in a 40 m x 30 m plan: a facade of 1 m columns with 1 m windows and a
    2.2 m entrance (the free space outside is reachable but must not be walked), a core to walk around, a
    column grid and an inner wall with a 2.5 m door."""
    walls = [(x, 24.7, x + 1.0, 25.0) for x in np.arange(5.0, 35.0, 2.0)]
    walls += [(x, 5.0, x + 1.0, 5.3) for x in (*np.arange(5.0, 18.0, 2.0), *np.arange(20.2, 35.0, 2.0))]
    for y in np.arange(5.0, 25.0, 2.0):
        walls += [(5.0, y, 5.3, y + 1.0), (34.7, y, 35.0, y + 1.0)]
    walls += [(14.0, 11.0, 26.0, 17.0), (29.0, 5.0, 29.2, 13.5), (29.0, 16.0, 29.2, 25.0)]
    walls += [(x, y, x + 0.6, y + 0.6) for x in (8.5, 11.0) for y in (9.0, 14.0, 19.0)]
    return walls


@pytest.fixture(scope="module")
def plan(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("plan") / "building.png"
    cv2.imwrite(str(path), _draw((40.0, 30.0), building_walls()))
    return path


@pytest.fixture(scope="module")
def tour(plan):
    return tour_walk(plan, RES, 150.0, 3.0, revisits=2, seed=4, clearance_m=CLEARANCE)


def _wall_distance(plan: Path, res: float, xy: np.ndarray) -> np.ndarray:
    """Distance (N,) m from points to the nearest wall pixel (its square, not its centre) of the plan file."""
    walls = cv2.imread(str(plan), cv2.IMREAD_GRAYSCALE)[::-1] < 128
    r, c = np.nonzero(walls)
    d, _ = cKDTree(np.c_[(c + 0.5) * res, (r + 0.5) * res]).query(xy)
    return d - res / np.sqrt(2)


def _headings(T: np.ndarray) -> np.ndarray:
    return np.unwrap(np.arctan2(T[:, 1, 2], T[:, 0, 2]))


def test_tour_is_deterministic_from_its_seed(plan, tour):
    again = tour_walk(plan, RES, 150.0, 3.0, revisits=2, seed=4, clearance_m=CLEARANCE)
    assert np.array_equal(again.walk.T_world_pano, tour.walk.T_world_pano)  # same code, same inputs
    assert again.revisits == tour.revisits and again.params == tour.params
    other = tour_walk(plan, RES, 150.0, 3.0, revisits=2, seed=5, clearance_m=CLEARANCE)
    n = min(len(other.walk), len(tour.walk))
    assert np.abs(other.walk.T_world_pano[:n, :2, 3] - tour.walk.T_world_pano[:n, :2, 3]).max() > 1.0


def test_tour_keeps_its_clearance_and_stays_inside_the_building(plan, tour):
    P = tour.walk.T_world_pano[:, :3, 3]
    assert _wall_distance(plan, RES, P[:, :2]).min() >= CLEARANCE - 0.02
    assert (P[:, 0] > 5.3).all() and (P[:, 0] < 34.7).all() and (P[:, 1] > 5.3).all() and (P[:, 1] < 24.7).all()
    assert (P[:, 0] > 29.2).any()  # it went through the door into the side room
    np.testing.assert_allclose(P[:, 2], 1.6, atol=0.051)  # camera height with a bob of <= 5 cm
    np.testing.assert_allclose(tour.walk.T_world_pano[:, :3, 1], np.tile([0, 0, -1.0], (len(P), 1)), atol=1e-12)


def test_tour_walks_at_the_pace_of_the_gt_walks(tour):
    T = tour.walk.T_world_pano
    np.testing.assert_allclose(np.diff(tour.walk.timestamps_s), 1 / 3.0, atol=1e-9)
    speed = np.linalg.norm(np.diff(T[:, :2, 3], axis=0), axis=1) * 3.0
    assert 1.0 <= np.median(speed) <= 1.4 and speed.max() <= 1.6  # GT medians 1.10 / 1.32, max 1.60 m/s
    yaw = np.degrees(np.abs(np.diff(_headings(T)))) * 3.0
    assert yaw.max() <= 1.02 * YAW_RATE_MAX_DEG_S  # ~ the GT walks' 99th percentiles (82, 97 deg/s)
    assert np.mean(yaw > 45.0) <= 0.15  # GT: 5 %; this small building has a corner or door every few metres
    vel = np.gradient(T[:, :2, 3], axis=0)
    moving = np.linalg.norm(vel, axis=1) > 0.2
    assert np.mean(np.einsum("ij,ij->i", vel[moving], T[moving, :2, 2]) > 0) > 0.95  # looks where it walks


def test_tour_stops_at_its_length(tour):
    P = tour.walk.T_world_pano[:, :2, 3]
    walked = np.linalg.norm(np.diff(P, axis=0), axis=1).sum()
    assert walked == pytest.approx(150.0, rel=0.02)
    assert tour.params["length_m"] == 150.0 and tour.params["walked_m"] == pytest.approx(150.0, abs=0.5)


def _revisit_events(T: np.ndarray) -> int:
    """Revisit events found from the poses alone: panorama pairs > 80 apart, < 1.5 m apart, headings > 45°
    apart, grouped by the later panorama (a new event after a pause of > 15 panoramas)."""
    P, h = T[:, :2, 3], _headings(T)
    later = []
    for i, j in cKDTree(P).query_pairs(1.5):
        a = np.degrees(np.abs(np.angle(np.exp(1j * (h[i] - h[j])))))
        if abs(i - j) > 80 and a > 45.0:
            later.append(max(i, j))
    later = np.unique(later)
    return 0 if not len(later) else 1 + int((np.diff(later) > 15).sum())


def test_tour_revisits_places_at_another_heading(plan):
    for n in (1, 3):
        tour = tour_walk(plan, RES, 180.0, 3.0, revisits=n, seed=n, clearance_m=CLEARANCE)
        T = tour.walk.T_world_pano
        assert len(tour.revisits) == n
        h = _headings(T)
        for j, i in tour.revisits:
            assert i - j > 80 and np.linalg.norm(T[i, :2, 3] - T[j, :2, 3]) < 1.5
            assert np.degrees(np.abs(np.angle(np.exp(1j * (h[i] - h[j]))))) > 45.0
        assert _revisit_events(T) >= n


def test_bad_plans_and_lengths_are_refused(tmp_path, plan):
    narrow = tmp_path / "narrow.png"  # enclosed, but no corridor is 2 x 0.7 m wide
    cv2.imwrite(str(narrow), _draw((12.0, 12.0), [(2, 2, 10, 2.3), (2, 9.7, 10, 10), (2, 2, 2.3, 10),
                                                  (9.7, 2, 10, 10), (2, 3.3, 8.7, 8.7)]))
    with pytest.raises(TourError, match="keeps 0.7 m"):
        tour_walk(narrow, RES, 50.0)
    open_plan = tmp_path / "open.png"  # nothing encloses the free space: all of it is outside
    cv2.imwrite(str(open_plan), _draw((12.0, 12.0), [(5, 5, 5.5, 5.5)]))
    with pytest.raises(TourError, match="inside the building"):
        tour_walk(open_plan, RES, 50.0)
    room = tmp_path / "room.png"
    cv2.imwrite(str(room), _draw((10.0, 10.0), [(1, 1, 9, 1.3), (1, 8.7, 9, 9), (1, 1, 1.3, 9), (8.7, 1, 9, 9)]))
    with pytest.raises(TourError, match="shorter --length-m"):
        tour_walk(room, RES, 2000.0)
    with pytest.raises(TourError, match="--length-m >= 60"):
        tour_walk(plan, RES, 40.0, revisits=1)
    for bad in (dict(length_m=-5.0), dict(length_m=50.0, revisits=-1), dict(length_m=50.0, rate_hz=0.0)):
        with pytest.raises(TourError):
            tour_walk(plan, RES, **bad)
    with pytest.raises(RigorError, match="floor plan missing"):
        tour_walk(tmp_path / "nothing.png", RES, 50.0)


def test_plan_capture_records_the_tour_and_refuses_bad_combinations(plan):
    kw = dict(world="floorplan", n_panoramas=None, rate_hz=3.0, trajectory_tum=None, floorplan=plan,
              floorplan_resolution_m=RES, people=1, seed=2)
    walk, params = plan_capture(**kw, walk="tour", length_m=30.0)
    assert params["kind"] == "floorplan" and params["tour"]["walk"] == "tour"
    assert params["tour"]["length_m"] == 30.0 and len(walk) == len(walk.timestamps_s) > 60
    json.dumps(params)  # the record is JSON
    for over, match in ((dict(walk="tour"), "--length-m"), (dict(walk="tour", length_m=30.0, n_panoramas=10),
                        "drop --panoramas"), (dict(walk="tour", length_m=30.0, world="loop"), "--world floorplan"),
                        (dict(walk="loop"), "--walk tour"), (dict(walk="trajectory"), "--trajectory TUM")):
        with pytest.raises(ConfigError, match=match):
            plan_capture(**{**kw, **over})


def test_cli_synth_writes_a_tour_capture(tmp_path, capsys, monkeypatch):
    quick = partial(capture_writer.synthesize_capture, gt_vis_width=64)  # GT-cloud visibility at 64 px: quick
    monkeypatch.setattr(capture_writer, "synthesize_capture", quick)
    room = tmp_path / "room.png"
    cv2.imwrite(str(room), _draw((12.0, 9.0), [(1, 1, 11, 1.3), (1, 7.7, 11, 8), (1, 1, 1.3, 8), (10.7, 1, 11, 8),
                                               (5, 4, 7, 5)]))
    out = tmp_path / "cap"
    rc = cli_main(["synth", "--out", str(out), "--world", "floorplan", "--walk", "tour", "--length-m", "6",
                   "--floorplan", str(room), "--floorplan-resolution-m", str(RES), "--size", "64x32"])
    assert rc == 0 and "tour" in capsys.readouterr().out
    doc = json.loads((out / "capture.json").read_text())
    world = doc["ground_truth"]["world"]
    assert world["synth"]["walk"] == "tour" and world["synth"]["length_m"] == 6.0
    assert world["tour"]["revisits"] == 0 and len(doc["panoramas"]) == len(list((out / "panoramas").iterdir()))


@pytest.mark.skipif(not HILTI.is_dir(), reason="shared Hilti data not found beside the checkout")
def test_tour_of_hilti_floor_1_at_low_resolution(tmp_path):
    walls = cv2.imread(str(HILTI / "floorplans/floor_1.png"), cv2.IMREAD_GRAYSCALE) < 128
    h, w = walls.shape[0] // 5, walls.shape[1] // 5  # 5 cm pixels, wall if any 1 cm pixel is
    small = walls[: h * 5, : w * 5].reshape(h, 5, w, 5).any(axis=(1, 3))
    path = tmp_path / "floor_1_5cm.png"
    cv2.imwrite(str(path), np.where(small, 0, 255).astype(np.uint8))
    tour = tour_walk(path, RES, 150.0, 3.0, revisits=2, seed=0)
    P = tour.walk.T_world_pano[:, :3, 3]
    assert _wall_distance(path, RES, P[:, :2]).min() >= CLEARANCE - 0.02
    assert P[:, 0].max() < 49.5  # the free space east of the facade (x > ~49.5 m) is outside the building
    assert len(tour.revisits) == 2 and _revisit_events(tour.walk.T_world_pano) >= 2
    yaw = np.degrees(np.abs(np.diff(_headings(tour.walk.T_world_pano)))) * 3.0
    assert np.mean(yaw > 45.0) <= 0.09  # the GT walks of this building: 5 % of panoramas turn > 45 deg/s
