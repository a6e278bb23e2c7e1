"""End to end through `rigor run` / `rigor demo`: exactness with a perfect predictor, outputs, bad input,
predictor failures (docs/architecture.md §7, §9)."""
import json
import shutil

import numpy as np
import pytest
from pipeline_fixtures import TINY

from rigor.cli import main
from rigor.io.tum import read_tum

OUTPUTS = ("reconstruction.ply", "trajectory.tum", "views.tum", "views.csv", "camera_poses.txt", "loops.csv",
           "rig_repair.csv", "report.html")


def run_cli(args, capsys=None):
    code = main(args)
    err = capsys.readouterr().err if capsys else ""
    return code, err


def test_run_writes_the_output_contract(small_capture, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(small_capture), "--out", str(out), "--no-flow", *TINY]) == 0
    rec = out / "reconstruction"
    for name in OUTPUTS:
        assert (rec / name).is_file(), name
    assert (out / "eval" / "metrics.json").is_file()
    traj = read_tum(rec / "trajectory.tum")
    assert len(traj) == 24 and np.all(np.isfinite(traj.poses))
    assert np.loadtxt(rec / "camera_poses.txt").shape == (96, 16)
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "completed" and run["backends"]["predictor"]["simulated"] is True
    report = (rec / "report.html").read_text()
    assert "SIMULATED" in report and "ate_rmse_m" in report and "data:image/png;base64," in report


@pytest.mark.slow
def test_perfect_predictor_adds_no_error_on_the_loop_world(tmp_path):
    """The machinery itself adds no error: ATE < 2 cm and F@0.25 > 0.98 with the `perfect` simulator
    (paper sizes: 768x512 views, 504x336 predictions)."""
    from rigor.synthetic.capture_writer import synthesize_capture

    cap = tmp_path / "cap"
    synthesize_capture(cap, world="loop", n_panoramas=48, size=(512, 256), seed=0, gt_vis_width=512)
    out = tmp_path / "run"
    assert main(["run", str(cap), "--out", str(out), "--no-flow", "--set", "predictor.simulated.noise=perfect"]) == 0
    m = json.loads((out / "eval" / "metrics.json").read_text())
    assert m["coverage"] == 1.0
    assert m["ate_rmse_m"] < 0.02
    assert m["fscore_25"] > 0.98


def test_another_captures_output_dir_is_refused_and_kept(small_capture, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(small_capture), "--out", str(out), "--no-flow", *TINY]) == 0
    before = (out / "reconstruction" / "reconstruction.ply").read_bytes()
    other = tmp_path / "other"
    shutil.copytree(small_capture, other)
    (other / "panoramas" / sorted(p.name for p in (other / "panoramas").iterdir())[0]).write_bytes(
        (other / "panoramas" / sorted(p.name for p in (other / "panoramas").iterdir())[1]).read_bytes())
    code, err = run_cli(["run", str(other), "--out", str(out), "--no-flow", *TINY], capsys)
    errors = [ln for ln in err.splitlines() if ln.startswith("rigor: error")]
    assert code == 2 and len(errors) == 1 and "another capture" in errors[0]
    assert (out / "reconstruction" / "reconstruction.ply").read_bytes() == before


@pytest.mark.parametrize("breakage", ["aspect", "unreadable", "timestamps", "single"])
def test_bad_capture_is_one_line_and_nonzero(small_capture, tmp_path, capsys, breakage):
    import cv2

    cap = tmp_path / "bad"
    shutil.copytree(small_capture, cap)
    doc = json.loads((cap / "capture.json").read_text())
    first = cap / doc["panoramas"][0]["file"]
    if breakage == "aspect":
        cv2.imwrite(str(first), np.zeros((128, 200, 3), np.uint8))
    elif breakage == "unreadable":
        first.write_bytes(first.read_bytes()[:200])
    elif breakage == "timestamps":
        doc["panoramas"][3]["timestamp_s"] = doc["panoramas"][1]["timestamp_s"]
        (cap / "capture.json").write_text(json.dumps(doc))
    else:
        doc["panoramas"] = doc["panoramas"][:1]
        (cap / "capture.json").write_text(json.dumps(doc))
    out = tmp_path / "run"
    code, err = run_cli(["run", str(cap), "--out", str(out), "--no-flow", *TINY], capsys)
    assert code == 2
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("rigor: error")]
    assert len(lines) == 1
    assert not (out / "reconstruction").exists()
