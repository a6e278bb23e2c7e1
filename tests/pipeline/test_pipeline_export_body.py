import numpy as np

from rigor.geometry.so3 import rot_x
from rigor.io.capture import Capture, Panorama
from rigor.pipeline.export.outputs import body_poses


def _capture(R_list, body="cam0"):
    panos = tuple(Panorama(index=i, timestamp_s=10000.0 + i, file=f"{i}.png",
                           R_pano_body=None if R is None else tuple(R.ravel())) for i, R in enumerate(R_list))
    return Capture(root="/x", source="bag", equirect_size=(8, 4), panoramas=panos, body_frame=body)


def test_body_pose_is_the_panorama_pose_turned_by_R_pano_body():
    R_pb = [rot_x(0.1) @ np.diag([-1.0, -1.0, 1.0]), rot_x(-0.2) @ np.diag([-1.0, -1.0, 1.0])]
    T = np.tile(np.eye(4), (2, 1, 1))
    T[:, :3, :3] = rot_x(0.5)
    T[:, :3, 3] = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
    B = body_poses(_capture(R_pb), T)
    np.testing.assert_allclose(B[:, :3, 3], T[:, :3, 3])  # stitched at cam0: same centre
    for k in range(2):
        np.testing.assert_allclose(B[k, :3, :3], T[k, :3, :3] @ R_pb[k], atol=1e-12)
        x_body = np.array([0.3, -0.1, 2.0])  # a point in cam0 lands where its panorama direction does
        np.testing.assert_allclose(B[k, :3, :3] @ x_body, T[k, :3, :3] @ (R_pb[k] @ x_body), atol=1e-12)


def test_no_body_frame_no_body_poses():
    T = np.tile(np.eye(4), (2, 1, 1))
    assert body_poses(_capture([np.eye(3), None]), T) is None
    assert body_poses(_capture([np.eye(3), np.eye(3)], body=None), T) is None
