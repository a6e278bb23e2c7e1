"""frames.tum (rigor.pipeline.export.frames): one pose per source frame, in the body frame the capture names."""
import numpy as np
import pytest

from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import rot_x, rot_z, so3_log
from rigor.io.capture import Capture, Panorama
from rigor.io.tum import read_tum
from rigor.pipeline.export.frames import frame_poses, write_frames_tum


def _capture(R_pano_body=None, body_frame=None, frames=None):
    panos = tuple(Panorama(index=i, timestamp_s=100.0 + i / 3.0, file=f"{i}.png",
                           R_pano_body=None if R_pano_body is None else tuple(R_pano_body[i].ravel()))
                  for i in range(4))
    return Capture(root="/nowhere", equirect_size=(64, 32), panoramas=panos, body_frame=body_frame,
                   frame_timestamps_s=frames)


def _walk():
    """T_world_pano of 4 panoramas: 1 m apart along x, turning 30° per panorama about the y (down) axis."""
    from rigor.geometry.so3 import rot_y
    return pose_from_rt(np.stack([rot_y(np.radians(30 * i)) for i in range(4)]),
                        np.stack([[float(i), 0.0, 0.0] for i in range(4)]))


def test_panorama_frame_rows_at_every_frame_time():
    frames = tuple(100.0 - 0.195 + k / 30.0 for k in range(40))  # 30 Hz from 0.195 s before the first panorama
    fp = frame_poses(_capture(frames=frames), _walk())
    t = np.asarray(frames)
    inside = (t >= 100.0 - 1 / 6 - 1e-9) & (t <= 101.0 + 1 / 6 + 1e-9)  # half an interval beyond each end
    assert fp.frame == "pano" and fp.n_dropped == int((~inside).sum()) > 0
    np.testing.assert_allclose(fp.times_s, t[inside])
    mid = np.argmin(np.abs(fp.times_s - (100.0 + 0.5 / 3.0)))  # halfway between panoramas 0 and 1
    f = (fp.times_s[mid] - 100.0) * 3.0
    np.testing.assert_allclose(fp.T_world_body[mid, :3, 3], [f, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(so3_log(fp.T_world_body[mid, :3, :3])), np.radians(30) * f, atol=1e-9)
    held = fp.times_s > 101.0                                   # beyond the end: the last pose, held
    np.testing.assert_allclose(fp.T_world_body[held], np.broadcast_to(_walk()[-1], (held.sum(), 4, 4)))


def test_without_frame_timestamps_the_panoramas_are_the_frames():
    fp = frame_poses(_capture(), _walk())
    np.testing.assert_allclose(fp.times_s, 100.0 + np.arange(4) / 3.0)
    np.testing.assert_allclose(fp.T_world_body, _walk(), atol=1e-12)


def test_body_frame_rows_are_the_body_pose(tmp_path):
    """A hand-made bag-like capture: cam0 is tilted by a per-panorama levelling rotation R_pano_body."""
    R_pb = np.stack([rot_x(np.radians(10 + i)) @ rot_z(np.radians(180)) for i in range(4)])
    cap = _capture(R_pano_body=R_pb, body_frame="cam0", frames=tuple(100.0 + np.arange(31) / 30.0))
    fp = write_frames_tum(tmp_path / "frames.tum", cap, _walk())
    back = read_tum(tmp_path / "frames.tum")
    assert "body frame cam0" in (tmp_path / "frames.tum").read_text().splitlines()[0]
    at_pano = [int(np.argmin(np.abs(back.timestamps_s - (100.0 + i / 3.0)))) for i in range(4)]
    for i, k in enumerate(at_pano):
        np.testing.assert_allclose(back.poses[k, :3, :3], _walk()[i, :3, :3] @ R_pb[i], atol=1e-9)
        np.testing.assert_allclose(back.poses[k, :3, 3], _walk()[i, :3, 3], atol=1e-9)
    assert fp.frame == "cam0" and len(back) == 31


@pytest.mark.parametrize("rate_hz,expect_none", [(3.0, False), (40.0, True)])
def test_synth_lists_the_tum_frames_under_its_walk(tmp_path, rate_hz, expect_none):
    from rigor.io.tum import Trajectory, write_tum
    from rigor.synthetic.trajectories import Walk, tum_frame_times

    t = 10000.0 + np.arange(600) / 30.0
    write_tum(tmp_path / "gt.tum", Trajectory(t, pose_from_rt(np.tile(np.eye(3), (600, 1, 1)), np.zeros((600, 3)))))
    walk = Walk(10005.01 + np.arange(10) / rate_hz, np.tile(np.eye(4), (10, 1, 1)))
    frames = tum_frame_times(tmp_path / "gt.tum", walk, rate_hz)
    if expect_none:                                             # the walk is denser than the file: no list
        assert frames is None
        return
    half = 0.5 / rate_hz
    np.testing.assert_allclose(frames, t[(t >= 10005.01 - half) & (t <= walk.timestamps_s[-1] + half)])
