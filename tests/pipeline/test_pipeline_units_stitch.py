from pathlib import Path

import numpy as np
import pytest

import rigor.pipeline.units_stitch as units
from rigor.config import load_config
from rigor.errors import CaptureError
from rigor.io.bag import index_bag
from rigor.io.readers import load_capture_json
from rigor.io.store import ArtifactStore
from rigor.io.tum import read_tum
from tests.bag_helpers import handmade_bag, tiny_bag, toy_rig

CFG = load_config("paper", None, {"stitch.width_px": 64, "bag.frames_per_chunk": 2})


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return tiny_bag(tmp_path_factory.mktemp("syn") / "b") / "rosbag"


def _stitch(bag, tmp, out="cap", rig=None, cfg=CFG, store="store"):
    rig = rig or toy_rig()
    return units.stitch_bag(bag, rig, "toy.yaml", (None, None), cfg, ArtifactStore(str(tmp / store)), tmp / out)


def test_capture_of_a_bag(bag, tmp_path):
    cap = _stitch(bag, tmp_path)
    back = load_capture_json(tmp_path / "cap")
    assert back.source == "bag" and back.body_frame == "cam0" and back.equirect_size == (64, 32)
    stamps = index_bag(bag, CFG.bag).cam0.stamps_s
    np.testing.assert_array_equal(back.frame_timestamps_s, stamps)  # every cam0 frame
    assert set(back.timestamps()) <= set(stamps) and cap.n_panoramas == back.n_panoramas >= 7
    R = np.array(back.panoramas[3].R_pano_body).reshape(3, 3)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    # ground truth of the levelled rig: T_world_P = T_world_cam0 R_pano_body^T, and y_P points down
    gt = read_tum(tmp_path / "cap/gt/trajectory.tum")
    cam0 = read_tum(tmp_path / "cap/gt/trajectory_cam0.tum")
    k = int(np.flatnonzero(cam0.timestamps_s == back.panoramas[3].timestamp_s)[0])
    np.testing.assert_allclose(gt.poses[3, :3, :3], cam0.poses[k, :3, :3] @ R.T, atol=1e-6)
    assert gt.poses[3, :3, 1] @ np.array([0.0, 0.0, -1.0]) > np.cos(np.radians(5.0))  # levelled within 5°


def test_rerun_reuses_and_a_killed_stitch_resumes(bag, tmp_path, monkeypatch):
    calls = {"n": 0, "fail_at": 3}
    real = units.stitch_regions  # the default path (stitch.levelling_remap: regions)

    def counting(*a, **kw):
        calls["n"] += 1
        if calls["n"] == calls["fail_at"]:
            raise KeyboardInterrupt("killed")
        return real(*a, **kw)

    monkeypatch.setattr(units, "stitch_regions", counting)
    with pytest.raises(KeyboardInterrupt):
        _stitch(bag, tmp_path)
    assert not (tmp_path / "cap").exists()  # nothing half-written
    calls.update(n=0, fail_at=-1)
    cap = _stitch(bag, tmp_path)
    assert calls["n"] == cap.n_panoramas - 2  # the first chunk (2 frames) was kept
    calls["n"] = 0
    _stitch(bag, tmp_path, out="cap2")
    assert calls["n"] == 0  # a re-run never re-stitches
    changed = load_config("paper", None, {"stitch.width_px": 64, "bag.frames_per_chunk": 2,
                                                 "level.window_sigma_s": 2.0})
    _stitch(bag, tmp_path, out="cap3", cfg=changed)
    assert calls["n"] == cap.n_panoramas  # a level change re-stitches everything


def test_the_two_pass_path_is_one_setting_away(bag, tmp_path):
    import cv2

    two = load_config("paper", None, {"stitch.width_px": 64, "bag.frames_per_chunk": 2,
                                      "stitch.levelling_remap": "two_pass"})
    a, b = _stitch(bag, tmp_path), _stitch(bag, tmp_path, out="cap2", cfg=two)
    pa, pb = (load_capture_json(tmp_path / d) for d in ("cap", "cap2"))
    assert list(pa.timestamps()) == list(pb.timestamps()) and a.n_panoramas == b.n_panoramas
    ia, ib = (cv2.imread(str(c.path_of(c.panoramas[2]))).astype(np.float32) for c in (pa, pb))
    assert 0.0 < np.abs(ia - ib).mean() < 10.0  # 0-255: one bilinear interpolation less, 5.6° pixels


def test_the_folded_path_is_one_setting_away_and_gives_the_same_pixels(bag, tmp_path):
    import cv2

    folded = load_config("paper", None, {"stitch.width_px": 64, "bag.frames_per_chunk": 2,
                                         "stitch.levelling_remap": "folded"})
    _stitch(bag, tmp_path), _stitch(bag, tmp_path, out="cap2", cfg=folded)
    pa, pb = (load_capture_json(tmp_path / d) for d in ("cap", "cap2"))
    for k in (0, 3):
        ia, ib = (cv2.imread(str(c.path_of(c.panoramas[k]))).astype(np.float32) for c in (pa, pb))
        assert np.abs(ia - ib).max() <= 1.0  # 0-255: the regions path is the folded one where it is needed


def test_calibration_of_another_size_is_refused(bag, tmp_path):
    with pytest.raises(CaptureError, match=r"images are 74x72 but toy.yaml says 148x144") as err:
        _stitch(bag, tmp_path, rig=toy_rig(148, 144))
    assert ".db3" in str(err.value) and not (tmp_path / "cap").exists()


def test_an_imu_stream_too_short_for_the_smoother_names_the_bag(bag, tmp_path):
    long_nodes = load_config("paper", None, {"stitch.width_px": 64, "level.smoother_node_dt_s": 5.0})
    with pytest.raises(CaptureError, match=r"rosbag\.db3: /imu/data_raw: the IMU stream spans 3\.\d+ s .*at least "
                       r"10 s .*level\.method window"):
        _stitch(bag, tmp_path, cfg=long_nodes)
    assert not (tmp_path / "cap").exists()


def test_undecodable_images_are_counted(tmp_path):
    cam = [10000.0 + k / 30.0 for k in range(60)]
    imu = [9999.5 + k / 200.0 for k in range(560)]
    b = handmade_bag(tmp_path / "b", cam, imu, bad=(20,))  # frame 20 is the selected frame at 10000.667 s
    with pytest.raises(CaptureError, match=r"1 of 6 selected frames unusable \(1 undecodable.*first at 10000\.666"):
        _stitch(b, tmp_path)
    loose = load_config("paper", None, {"stitch.width_px": 64, "bag.max_bad_fraction": 0.2})
    assert _stitch(b, tmp_path, cfg=loose).n_panoramas == 5


HILTI = Path(__file__).resolve().parents[3] / "shared/data/hilti/calibration"


@pytest.mark.skipif(not HILTI.is_dir(), reason="shared Hilti data not found beside the checkout")
def test_the_hilti_rig_at_a_twentieth_with_its_masks(tmp_path):
    import cv2

    from rigor.io.calib import read_kalibr
    from rigor.method.stitch import build_maps

    rig = read_kalibr(HILTI / "kalibr_imucam_chain.yaml")
    masks = tuple(cv2.imread(str(HILTI / f"mask_cam{i}.png"), cv2.IMREAD_GRAYSCALE) for i in (0, 1))
    out = tiny_bag(tmp_path / "h", rig, masks=masks, scale=0.05)
    small = read_kalibr(out / "calib/kalibr_imucam_chain.yaml")
    assert small.cam0.lens.size == (74, 72) and small.imu == rig.imu
    small_masks = tuple(cv2.imread(str(out / f"calib/mask_cam{i}.png"), cv2.IMREAD_GRAYSCALE) for i in (0, 1))
    cap = units.stitch_bag(out / "rosbag", small, out / "calib/kalibr_imucam_chain.yaml", small_masks, CFG,
                           ArtifactStore(str(tmp_path / "s")), tmp_path / "cap")
    assert cap.n_panoramas >= 7
    assert build_maps(small, CFG.stitch, small_masks).coverage.mean() > 0.97
    gt = read_tum(tmp_path / "cap/gt/trajectory.tum")
    assert np.all(gt.poses[:, :3, 1] @ np.array([0.0, 0.0, -1.0]) > np.cos(np.radians(5.0)))
