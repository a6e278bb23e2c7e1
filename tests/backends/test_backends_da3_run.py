"""End to end through the real DA3 code path: ``rigor run --predictor da3`` with a random-weight da3-small
checkpoint on a tiny synthetic capture (issue "Real backends", Must show). Random weights make the geometry
meaningless, so only completion, finiteness, shapes and provenance are checked; plus the fail-fast path
when the weights are absent."""
from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("depth_anything_3")

from da3_checkpoint import save_checkpoint  # noqa: E402

from rigor.backends.da3 import build_network  # noqa: E402
from rigor.cli import main  # noqa: E402
from rigor.io.ply import read_ply  # noqa: E402
from rigor.io.tum import read_tum  # noqa: E402
from rigor.synthetic.capture_writer import synthesize_capture  # noqa: E402

N_PANOS = 12  # 48 views = two blocks of 32 with 16 shared: one sequential alignment
SMALL = ["--preset", "fast", "--set", "render.width_px=128", "--set", "render.height_px=96",
         "--set", "predictor.da3.process_res=70", "--set", "predictor.da3.device=cpu", "--no-flow"]
OUTPUTS = ["reconstruction.ply", "trajectory.tum", "views.tum", "camera_poses.txt", "loops.csv",
           "rig_repair.csv", "report.html"]


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    out = tmp_path_factory.mktemp("da3run") / "capture"
    synthesize_capture(out, world="loop", n_panoramas=N_PANOS, size=(256, 128), seed=5, gt_vis_width=256)
    return out


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    torch.manual_seed(0)
    return save_checkpoint(build_network("da3-small"), tmp_path_factory.mktemp("da3ckpt") / "small")


@pytest.mark.slow
def test_rigor_run_with_da3_random_weights_completes(capture, ckpt, tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["run", str(capture), "--out", str(out), "--predictor", "da3", "--weights", str(ckpt), *SMALL])
    assert rc == 0, capsys.readouterr().err[-2000:]
    rec = out / "reconstruction"
    for name in OUTPUTS:
        assert (rec / name).is_file() and (rec / name).stat().st_size > 0, name
    traj = read_tum(rec / "trajectory.tum")
    assert traj.poses.shape == (N_PANOS, 4, 4) and np.isfinite(traj.poses).all()
    views = np.loadtxt(rec / "views.tum")  # one row per view, the panorama's timestamp repeated
    assert views.shape == (4 * N_PANOS, 8) and np.isfinite(views).all()
    cams = np.loadtxt(rec / "camera_poses.txt")
    assert cams.shape[0] == 4 * N_PANOS and np.isfinite(cams).all()
    pts, cols = read_ply(rec / "reconstruction.ply")
    assert pts.shape[1] == 3 and cols.shape == pts.shape and np.isfinite(pts).all()
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "completed"
    ident = run["backends"]["predictor"]
    want = hashlib.sha256((ckpt / "model.safetensors").read_bytes()).hexdigest()
    assert ident["kind"] == "da3" and ident["model_name"] == "da3-small"
    assert ident["sha256"]["model.safetensors"] == want
    summary = json.loads((rec / "summary.json").read_text())
    assert summary["predictor"] == "da3" and summary["blocks"] == 2


def test_rigor_run_da3_without_weights_fails_fast(tmp_path, capsys):
    capture = synthesize_capture(tmp_path / "cap", n_panoramas=2, size=(64, 32), gt_vis_width=64).root
    out = tmp_path / "run"
    missing = tmp_path / "no-such-ckpt"
    rc = main(["run", str(capture), "--out", str(out), "--predictor", "da3", "--weights", str(missing), *SMALL])
    assert rc == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("rigor: error:")]
    assert len(err) == 1 and "model.safetensors" in err[0] and str(missing) in err[0]
    assert not (out / "artifacts").exists() or not any((out / "artifacts").rglob("*.zarr"))
    assert not (out / "reconstruction").exists()
    run = out / "run.json"
    if run.exists():  # the run log may record the attempt, but never as running or completed
        assert json.loads(run.read_text())["status"] == "failed"
