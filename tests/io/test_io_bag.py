import numpy as np
import pytest

from rigor.config.capture_in import BagConfig
from rigor.errors import CaptureError
from rigor.io.bag import check_imu, index_bag, is_bag_dir, read_pairs, select_frames
from tests.bag_helpers import handmade_bag

CAM = [10000.0 + k / 30.0 for k in range(60)]  # 2 s at 30 Hz
IMU = [9999.5 + k / 200.0 for k in range(560)]


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_index_and_select_at_3_hz(tmp_path, storage):
    bag = handmade_bag(tmp_path / "b", CAM, IMU, storage=storage)
    assert is_bag_dir(bag)
    idx = index_bag(bag, BagConfig())
    assert len(idx.cam0.stamps_s) == 60 and len(idx.imu_t_s) == 560 and len(set(idx.cam0.digests)) == 60
    sel = select_frames(idx, BagConfig(rate_hz=3.0))
    np.testing.assert_allclose(idx.cam0.stamps_s[sel.cam0], 10000.0 + np.arange(6) / 3.0, atol=0.017)
    assert (sel.cam1 == sel.cam0).all() and sel.unsynced_s == ()
    got = list(read_pairs(idx, BagConfig(), sel, [1, 4]))
    assert [f for f, _, _ in got] == [1, 4] and got[0][1][:2] == b"\xff\xd8"


def test_cam1_beyond_the_tolerance_is_refused(tmp_path):
    idx = index_bag(handmade_bag(tmp_path / "b", CAM, IMU, cam1_lag_s=0.012), BagConfig())
    sel = select_frames(idx, BagConfig(rate_hz=3.0, sync_tolerance_s=0.005))
    assert len(sel.cam0) == 0 and len(sel.unsynced_s) == 6
    assert len(select_frames(idx, BagConfig(rate_hz=3.0, sync_tolerance_s=0.02)).cam0) == 6


def test_missing_topic_lists_what_the_bag_has(tmp_path):
    bag = handmade_bag(tmp_path / "b", CAM[:3], IMU[:3], topics=("/a/compressed", "/cam1/image_raw/compressed",
                                                                  "/imu"))
    with pytest.raises(CaptureError) as err:
        index_bag(bag, BagConfig())
    msg = str(err.value)
    assert "no topic /cam0/image_raw/compressed" in msg and "/a/compressed (sensor_msgs/msg/CompressedImage)" in msg
    assert ".db3:" in msg and "\n" not in msg


def test_imu_gap_says_where(tmp_path):
    imu = [t for t in IMU if not 10000.5 < t < 10001.2]
    idx = index_bag(handmade_bag(tmp_path / "b", CAM, imu), BagConfig())
    with pytest.raises(CaptureError, match=r"gap of 0\.70\d s between 10000\.50\d s and 10001\.20\d s"):
        check_imu(idx, BagConfig(), idx.cam0.stamps_s)
    check_imu(idx, BagConfig(max_imu_gap_s=1.0), idx.cam0.stamps_s)  # a looser limit passes
