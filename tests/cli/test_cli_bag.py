"""`rigor synth --format rosbag`, `rigor stitch BAG`, `rigor run BAG`: one-line errors, real outputs."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rigor.cli import main
from rigor.io.calib import write_imu_chain, write_kalibr
from rigor.io.tum import read_tum
from tests.bag_helpers import toy_rig


@pytest.fixture(scope="module")
def synth_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    rig = toy_rig()
    write_kalibr(d / "rig.yaml", rig)
    write_imu_chain(d / "kalibr_imu_chain.yaml", rig.imu)
    out = d / "syn"
    assert main(["synth", "--format", "rosbag", "--calib", str(d / "rig.yaml"), "--out", str(out),
                 "--duration-s", "3.4", "--cam-rate-hz", "4", "--imu-rate-hz", "100"]) == 0
    return out


def test_synth_rosbag_layout(synth_bag):
    for rel in ("rosbag/metadata.yaml", "calib/kalibr_imucam_chain.yaml", "calib/kalibr_imu_chain.yaml",
                "gt/trajectory_cam0.tum", "gt/cloud.ply", "gt/world.json"):
        assert (synth_bag / rel).is_file(), rel
    t = read_tum(synth_bag / "gt/trajectory_cam0.tum").timestamps_s
    assert t[0] == 10000.0 and np.allclose(np.diff(t), 0.25)


def test_bag_errors_are_one_line(synth_bag, tmp_path, capsys):
    bag = str(synth_bag / "rosbag")
    assert main(["run", bag, "--out", str(tmp_path / "r")]) == 2
    assert main(["synth", "--format", "rosbag", "--out", str(tmp_path / "s")]) == 2
    assert main(["run", str(tmp_path), "--calib", "x.yaml", "--out", str(tmp_path / "r2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("rigor: error:") for line in err)
    assert "needs --calib kalibr_imucam_chain.yaml" in err[0] and bag in err[0]
    assert "--format rosbag needs --calib" in err[1] and "are for ROS 2 bag folders" in err[2]
    assert not (tmp_path / "r").exists()  # nothing written


def test_stitch_writes_a_capture(synth_bag, tmp_path, capsys):
    out = tmp_path / "cap"
    assert main(["stitch", str(synth_bag / "rosbag"), "--calib", str(synth_bag / "calib/kalibr_imucam_chain.yaml"),
                 "--rate-hz", "2", "--set", "stitch.width_px=64", "--out", str(out)]) == 0
    assert "rigor stitch: 8 panoramas 64x32 of 15 cam0 frames (synthetic" in capsys.readouterr().out
    doc = json.loads((out / "capture.json").read_text())
    assert doc["body_frame"] == "cam0" and len(doc["frame_timestamps_s"]) == 15


@pytest.mark.slow
def test_run_a_bag_writes_trajectory_cam0(synth_bag, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(synth_bag / "rosbag"), "--calib", str(synth_bag / "calib/kalibr_imucam_chain.yaml"),
                 "--set", "stitch.width_px=128", "--preset", "fast", "--no-flow", "--out", str(out)]) == 0
    est = read_tum(out / "reconstruction/trajectory_cam0.tum")
    pano = read_tum(out / "reconstruction/trajectory.tum")
    assert len(est) == len(pano) >= 8
    # cam0 = the panorama frame turned by R_pano_body: about 180° about the optical axis (upside down)
    rel = np.swapaxes(pano.poses[:, :3, :3], 1, 2) @ est.poses[:, :3, :3]
    assert np.all(np.einsum("nii->n", rel) < -0.5)
    assert json.loads((out / "eval/metrics.json").read_text())["ate_rmse_m"] < 0.5
