"""SALAD: our aggregator, the official<->transformers key mapping and strict checkpoint loading (random weights)."""
from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from rigor.backends.protocols import Descriptor  # noqa: E402
from rigor.backends.salad import (SaladDescriptor, SaladNet, backbone_config, dinov2_pos_embed,  # noqa: E402
                                  hf_to_official, official_to_hf)
from rigor.backends.salad_model import SaladAggregator, assignment_probs  # noqa: E402
from rigor.config.backends import SaladConfig  # noqa: E402
from rigor.errors import BackendError, WeightsMissingError  # noqa: E402


def _tiny_config():
    cfg = backbone_config(hidden=64, layers=2, heads=4)
    return cfg.__class__(**{**cfg.to_dict(), "image_size": 112})  # 8x8 patch grid, 65 positions


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory):
    torch.manual_seed(0)
    net = SaladNet(_tiny_config())
    with torch.no_grad():  # non-trivial LayerScale/dustbin so a wrong mapping changes the output
        for p in net.parameters():
            p.add_(0.05 * torch.randn_like(p))
    path = tmp_path_factory.mktemp("salad") / "dino_salad.ckpt"
    torch.save(net.state_dict_official(), path)
    return net, path


def _images(n, seed=0):
    return np.random.default_rng(seed).integers(0, 255, (n, 48, 64, 3), dtype=np.uint8)


def test_descriptor_dim_unit_norm_and_batch_invariance(tiny_ckpt):
    net, path = tiny_ckpt
    d = SaladDescriptor(SaladConfig(weights=str(path), image_size_px=56, batch_size=2, device="cpu"),
                        net=SaladNet(_tiny_config()))
    assert isinstance(d, Descriptor)
    ims = _images(3)
    out = d.describe(ims)
    assert out.shape == (3, 8448) and out.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-5)
    alone = d.describe(ims[1:2])
    np.testing.assert_allclose(alone[0], out[1], atol=1e-5)
    assert not np.allclose(out[0], out[1], atol=1e-4)  # different images, different descriptors
    assert d.identity["dim"] == 8448 and len(d.identity["sha256"]["dino_salad.ckpt"]) == 64


def test_loaded_weights_reproduce_the_saved_network(tiny_ckpt):
    net, path = tiny_ckpt
    d = SaladDescriptor(SaladConfig(weights=str(path), image_size_px=56, device="cpu"), net=SaladNet(_tiny_config()))
    x = torch.randn(2, 3, 56, 56)
    with torch.no_grad():
        np.testing.assert_allclose(d.net(x).numpy(), net(x).numpy(), atol=1e-6)


def test_official_names_round_trip_and_published_layout():
    torch.manual_seed(1)
    net = SaladNet(_tiny_config())
    sd = net.state_dict_official()
    assert "backbone.model.blocks.0.attn.qkv.weight" in sd and "backbone.model.blocks.1.ls2.gamma" in sd
    assert "aggregator.cluster_features.3.weight" in sd and "aggregator.dust_bin" in sd
    assert not any("q_proj" in k or "layernorm" in k for k in sd)
    back = {k.removeprefix("backbone.model."): v for k, v in sd.items() if k.startswith("backbone.model.")}
    hf = net.backbone.state_dict()
    mapped = official_to_hf(back)
    assert set(mapped) == set(hf) and all(torch.equal(mapped[k], hf[k]) for k in hf)
    again = hf_to_official(mapped)
    assert set(again) == set(back) and all(torch.equal(again[k], back[k]) for k in back)


def test_full_size_key_set_is_the_published_one():
    agg = SaladAggregator()
    assert agg.out_dim == 8448 and set(agg.state_dict()) == {
        "dust_bin", "token_features.0.weight", "token_features.0.bias", "token_features.2.weight",
        "token_features.2.bias", *(f"{h}.{i}.{p}" for h in ("cluster_features", "score") for i in (0, 3)
                                   for p in ("weight", "bias"))}


@pytest.mark.slow
def test_published_architecture_loads_its_own_official_checkpoint(tmp_path):
    """Full ViT-B/14 + SALAD: 188 official keys, strict load, 8448-d unit descriptors at 322 px."""
    torch.manual_seed(4)
    sd = SaladNet().state_dict_official()
    assert len(sd) == 188
    torch.save(sd, tmp_path / "dino_salad.ckpt")
    d = SaladDescriptor(SaladConfig(weights=str(tmp_path / "dino_salad.ckpt"), image_size_px=322, device="cpu"))
    out = d.describe(_images(2))
    assert out.shape == (2, 8448)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-5)


def test_missing_or_extra_key_fails(tiny_ckpt, tmp_path):
    net, _ = tiny_ckpt
    sd = net.state_dict_official()
    del sd["backbone.model.blocks.1.ls1.gamma"]
    torch.save(sd, tmp_path / "bad.ckpt")
    with pytest.raises(WeightsMissingError, match="missing key.*layer_scale1"):
        SaladDescriptor(SaladConfig(weights=str(tmp_path / "bad.ckpt")), net=SaladNet(_tiny_config()))
    sd = net.state_dict_official()
    sd["aggregator.extra"] = torch.zeros(1)
    torch.save(sd, tmp_path / "extra.ckpt")
    with pytest.raises(WeightsMissingError, match="unexpected key.*extra"):
        SaladDescriptor(SaladConfig(weights=str(tmp_path / "extra.ckpt")), net=SaladNet(_tiny_config()))


def test_absent_weights_message_names_file_and_sha(tmp_path):
    with pytest.raises(WeightsMissingError, match=r"dino_salad\.ckpt \(sha256 6b3f1720.*descriptor\.salad\.weights"):
        SaladDescriptor(SaladConfig(weights=str(tmp_path / "dino_salad.ckpt")))
    with pytest.raises(BackendError, match="multiple of 14"):
        SaladDescriptor(SaladConfig(weights=None, image_size_px=100))


def test_sinkhorn_assignments_are_a_partition_of_each_feature():
    torch.manual_seed(2)
    p = assignment_probs(torch.randn(2, 8, 30), torch.tensor(1.0))
    assert p.shape == (2, 8, 30) and float(p.min()) >= 0.0
    total = p.sum(dim=1)  # clusters only: the dustbin took the rest, so <= 1 per feature
    assert float(total.max()) <= 1.0 + 1e-5 and float(total.min()) < 0.999


def test_backbone_matches_transformers_forward_without_interpolation():
    torch.manual_seed(3)
    net = SaladNet(_tiny_config())
    x = torch.randn(1, 3, 112, 112)  # the native grid: no pos-embed interpolation on either path
    with torch.no_grad():
        ref = net.backbone(pixel_values=x).last_hidden_state
        emb = net.backbone.embeddings
        tok = torch.cat([emb.cls_token, emb.patch_embeddings(x)], 1) + dinov2_pos_embed(emb.position_embeddings, 112, 112)
        ours = net.backbone.layernorm(net.backbone.encoder(tok).last_hidden_state)
    np.testing.assert_allclose(ours.numpy(), ref.numpy(), atol=1e-5)
    grid = dinov2_pos_embed(emb.position_embeddings, 56, 84)
    assert grid.shape == (1, 1 + 4 * 6, 64)
