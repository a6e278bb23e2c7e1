"""`rigor weights fetch` against a local server: hub files through huggingface_hub (HF_ENDPOINT), SALAD from a
release URL; a broken transfer resumes, a truncated file and a wrong checksum are refused clearly; what it
fetched is recorded so that `rigor doctor` says ready and `rigor run`'s config has it."""
import hashlib
import json
import os

import pytest
from weights_server import Served, WeightsServer

import rigor.backends.fetch as F
import rigor.backends.weights as W
from rigor.cli import main
from rigor.errors import WeightsFetchError

REPO = "depth-anything/DA3NESTED-GIANT-LARGE-1.1"
CONFIG = json.dumps({"model_name": "da3nested-giant-large"}).encode()
MODEL = os.urandom(300_000)


def _pin(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:8]


@pytest.fixture
def hub(monkeypatch, tmp_path):
    """A local hub serving a small random DA3 checkpoint, pinned like the real one; a private weights file."""
    known = W.KnownWeights("DA3-test", {"config.json": _pin(CONFIG), "model.safetensors": _pin(MODEL)},
                           "local", config_key="predictor.da3.weights")
    monkeypatch.setattr(W, "DA3_NESTED", known)
    monkeypatch.setitem(F.HUB_MODELS, "da3", (F.HubModel(REPO, ("config.json", "model.safetensors"), known,
                                                         "DA3", "predictor.da3.weights"),))
    monkeypatch.setenv("RIGOR_WEIGHTS_FILE", str(tmp_path / "weights.yaml"))
    monkeypatch.setenv("HF_HUB_DISABLE_PROGRESS_BARS", "1")
    with WeightsServer() as server:
        monkeypatch.setenv("HF_ENDPOINT", server.url)
        server.files[f"/{REPO}/resolve/main/config.json"] = Served(CONFIG)
        server.files[f"/{REPO}/resolve/main/model.safetensors"] = Served(MODEL)
        yield server


def test_fetch_records_the_weights_and_doctor_says_ready(hub, tmp_path, capsys):
    assert main(["weights", "fetch", "da3", "--dir", str(tmp_path / "w")]) == 0
    assert (tmp_path / "w" / "DA3" / "model.safetensors").read_bytes() == MODEL
    capsys.readouterr()
    assert main(["doctor", "--json"]) == 0
    da3 = next(r for r in json.loads(capsys.readouterr().out)["backends"] if r["kind"] == "da3")
    assert da3["weights"]["present"] and da3["weights"]["verified"] == "verified"

    from argparse import Namespace

    from rigor.cli.options import config_from_args
    args = Namespace(set=[], predictor="da3", weights=None, descriptor=None, descriptor_weights=None, masker=None,
                     static_mask=None, preset="fast", config=None)
    assert config_from_args(args, synthetic=False).predictor.da3.weights == str(tmp_path / "w" / "DA3")
    args.predictor = "simulated"  # a run without DA3 never sees the recorded path (its keys stay)
    assert config_from_args(args, synthetic=True).predictor.da3.weights is None


def test_a_broken_transfer_is_refused_then_resumes(hub, tmp_path):
    served = hub.files[f"/{REPO}/resolve/main/model.safetensors"]
    served.cut_at = len(MODEL) // 2
    with pytest.raises(WeightsFetchError, match="run the command again: it resumes"):
        F.fetch("da3", tmp_path / "w")
    served.cut_at = None
    F.fetch("da3", tmp_path / "w")
    assert served.ranges[-1] >= len(MODEL) // 2  # the last request asked only for the rest
    assert (tmp_path / "w" / "DA3" / "model.safetensors").read_bytes() == MODEL


def test_a_wrong_checksum_is_refused_and_the_file_removed(hub, tmp_path):
    hub.files[f"/{REPO}/resolve/main/model.safetensors"].sha256 = "ab" * 32
    with pytest.raises(WeightsFetchError, match="server's metadata says abab"):
        F.fetch("da3", tmp_path / "w")
    assert not (tmp_path / "w" / "DA3" / "model.safetensors").exists()


def test_a_file_the_project_does_not_pin_is_refused(hub, tmp_path):
    other = os.urandom(1000)
    hub.files[f"/{REPO}/resolve/main/model.safetensors"] = Served(other)  # consistent metadata, another file
    with pytest.raises(WeightsFetchError, match="this project pins"):
        F.fetch("da3", tmp_path / "w")


def test_salad_from_its_release_url_resumes_and_checks_the_pin(hub, tmp_path, monkeypatch):
    ckpt = os.urandom(200_000)
    monkeypatch.setattr(F, "SALAD", W.KnownWeights("salad", {"dino_salad.ckpt": _pin(ckpt)},
                                                   config_key="descriptor.salad.weights"))
    hub.files["/release/dino_salad.ckpt"] = served = Served(ckpt, cut_at=50_000)
    url = hub.url + "/release/dino_salad.ckpt"
    with pytest.raises(WeightsFetchError, match="resumes"):
        F.fetch("salad", tmp_path / "w", salad_url=url)
    served.cut_at = None
    out = F.fetch("salad", tmp_path / "w", salad_url=url)
    assert served.ranges[-1] == 50_000 and open(out["descriptor.salad.weights"], "rb").read() == ckpt
    hub.files["/release/dino_salad.ckpt"] = Served(ckpt[:-10])  # a short file, served "completely"
    (tmp_path / "w" / "dino_salad.ckpt").unlink()
    with pytest.raises(WeightsFetchError, match="this project pins"):
        F.fetch("salad", tmp_path / "w", salad_url=url)
