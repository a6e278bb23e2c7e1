"""`rigor doctor`: lists every backend, reports absent weights with the expected files, verifies sha256."""
from __future__ import annotations

import json

from rigor.cli import main

KINDS = ("simulated", "da3", "classical", "salad", "oracle", "none", "hog", "grounded-sam")


def test_doctor_lists_backends_and_missing_weights(capsys, tmp_path):
    assert main(["doctor", "--da3-weights", str(tmp_path / "nope"), "--no-verify"]) == 0
    out = capsys.readouterr().out
    for kind in KINDS:
        assert f"  {kind} " in out
    assert "device:" in out and "torch " in out and "depth-anything-3" in out
    assert "model.safetensors (sha256 8ebe871a" in out and "predictor.da3.weights" in out
    assert "dino_salad.ckpt (sha256 6b3f1720" in out and "descriptor.salad.weights" in out
    assert "masker.grounded_sam.detector_weights" in out


def test_doctor_json_verifies_present_weights(capsys, tmp_path):
    ckpt = tmp_path / "dino_salad.ckpt"
    ckpt.write_bytes(b"not the published file")
    da3 = tmp_path / "da3"
    da3.mkdir()
    (da3 / "config.json").write_text(json.dumps({"model_name": "da3nested-giant-large"}))
    (da3 / "model.safetensors").write_bytes(b"x")
    assert main(["doctor", "--json", "--salad-weights", str(ckpt), "--da3-weights", str(da3)]) == 0
    rep = json.loads(capsys.readouterr().out)
    rows = {r["kind"]: r for r in rep["backends"]}
    assert set(rows) == set(KINDS)
    salad = rows["salad"]["weights"]
    assert salad["present"] and salad["verified"] == "mismatch" and len(salad["sha256"]["dino_salad.ckpt"]) == 64
    assert rows["da3"]["weights"]["verified"] == "mismatch" and rows["da3"]["model_name"] == "da3nested-giant-large"
    assert rows["grounded-sam"]["weights"]["present"] is False and rows["grounded-sam"]["ready"] is False
    assert rows["classical"]["ready"] and "cuda_available" in rep["device"]
