"""Grounded-SAM masker with tiny random Grounding DINO / SAM 2 configs (offline, CPU, no tokenizer download)."""
from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")

from rigor.backends.grounded_sam import (GroundedSamMasker, detector_size, prompt_text,  # noqa: E402
                                         refine_instance, select_boxes)
from rigor.backends.protocols import Masker, ViewInput  # noqa: E402
from rigor.config.backends import GroundedSamConfig  # noqa: E402
from rigor.errors import WeightsMissingError  # noqa: E402

IDS = [101, 2711, 1012, 2000, 1012, 102]  # BERT ids of "[CLS] person . helmet . [SEP]"
SAM = 256


def _detector():
    from transformers import BertConfig, GroundingDinoConfig, GroundingDinoForObjectDetection, SwinConfig

    bb = SwinConfig(embed_dim=24, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1], window_size=7,
                    out_indices=[2, 3, 4], out_features=["stage2", "stage3", "stage4"])
    tc = BertConfig(hidden_size=32, num_hidden_layers=1, num_attention_heads=2, intermediate_size=64)
    cfg = GroundingDinoConfig(backbone_config=bb, text_config=tc, d_model=32, encoder_layers=1, decoder_layers=2,
                              encoder_ffn_dim=64, decoder_ffn_dim=64, encoder_attention_heads=2,
                              decoder_attention_heads=2, num_queries=20)
    return GroundingDinoForObjectDetection(cfg)


def _segmenter():
    from transformers import (Sam2Config, Sam2HieraDetConfig, Sam2MaskDecoderConfig, Sam2Model,
                              Sam2PromptEncoderConfig, Sam2VisionConfig)

    bb = Sam2HieraDetConfig(hidden_size=16, num_attention_heads=1, image_size=[SAM, SAM], blocks_per_stage=[1, 1, 2, 1],
                            embed_dim_per_stage=[16, 32, 64, 128], num_attention_heads_per_stage=[1, 1, 1, 1],
                            global_attention_blocks=[3])  # not a stage's first (pooling) block
    vc = Sam2VisionConfig(backbone_config=bb, backbone_channel_list=[128, 64, 32, 16], fpn_hidden_size=32,
                          backbone_feature_sizes=[[SAM // 4] * 2, [SAM // 8] * 2, [SAM // 16] * 2])
    return Sam2Model(Sam2Config(vision_config=vc, prompt_encoder_config=Sam2PromptEncoderConfig(hidden_size=32, image_size=SAM),
                                mask_decoder_config=Sam2MaskDecoderConfig(hidden_size=32, mlp_dim=64, num_attention_heads=2,
                                                                          iou_head_hidden_dim=32)))


@pytest.fixture(scope="module")
def models():
    torch.manual_seed(0)
    return _detector().eval(), _segmenter().eval()


CFG = GroundedSamConfig(detector_short_side_px=64, detector_max_side_px=128, device="cpu")


def _views(n=2):
    rng = np.random.default_rng(0)
    return [ViewInput(rng.integers(0, 255, (48, 72, 3), dtype=np.uint8), 0, i, 0.0) for i in range(n)]


def test_mask_runs_with_random_weights(models):
    m = GroundedSamMasker.from_models(CFG, *models, torch.tensor([IDS]))
    assert isinstance(m, Masker)
    assert len(m.detect(_views(1)[0].image)) > 0  # random logits pass 0.3: the SAM 2 path really runs
    out = m.mask(_views())
    assert out.shape == (2, 48, 72) and out.dtype == bool
    none = GroundedSamMasker.from_models(CFG.model_copy(update={"box_threshold": 1.0}), *models, torch.tensor([IDS]))
    assert not none.mask(_views(1)).any()  # no box passes a threshold of 1 -> nothing suppressed


def test_loads_strictly_from_local_dirs_with_a_local_tokenizer(models, tmp_path):
    from transformers import BertTokenizer

    det, seg = models
    vocab = {f"[unused{i}]": i for i in range(2712)}
    for i, tok in {0: "[PAD]", 100: "[UNK]", 101: "[CLS]", 102: "[SEP]", 103: "[MASK]", 1012: ".",
                   2711: "person", 2000: "helmet"}.items():
        vocab = {k: v for k, v in vocab.items() if v != i} | {tok: i}
    det.save_pretrained(tmp_path / "gdino")
    BertTokenizer(vocab=vocab).save_pretrained(tmp_path / "gdino")
    seg.save_pretrained(tmp_path / "sam2")
    cfg = CFG.model_copy(update={"detector_weights": str(tmp_path / "gdino"), "segmenter_weights": str(tmp_path / "sam2")})
    m = GroundedSamMasker(cfg)
    assert m.input_ids[0].tolist() == IDS
    assert len(m.identity["sha256"]["detector"]) == 64
    assert m.mask(_views(1)).shape == (1, 48, 72)


def test_absent_dirs_fail_fast(tmp_path):
    with pytest.raises(WeightsMissingError, match="grounding-dino-base.*masker.grounded_sam.detector_weights"):
        GroundedSamMasker(GroundedSamConfig())
    with pytest.raises(WeightsMissingError, match="lacks config.json"):
        GroundedSamMasker(GroundedSamConfig(detector_weights=str(tmp_path)))


def test_refine_instance_close_fill_dilate():
    ring = np.zeros((40, 40), bool)
    ring[10:30, 10:30] = True
    ring[15:25, 15:25] = False  # a hole: filled
    ring[10:30, 19] = False  # a 1-px crack: closed by r=3
    out = refine_instance(ring, 3, 5)
    assert out[20, 20] and out[10, 19]
    assert out[5, 20] and not out[4, 20]  # dilated by exactly 5 px at the top edge's middle
    assert not refine_instance(np.zeros((8, 8), bool), 3, 5).any()


def test_select_boxes_and_sizes():
    logits = torch.full((3, 256), -10.0)
    logits[0, 1] = 5.0  # "person" token, above thresholds
    logits[1, 2] = 5.0  # only the "." special token fires: not a phrase -> dropped
    boxes = torch.tensor([[0.5, 0.5, 0.5, 0.5], [0.5, 0.5, 0.2, 0.2], [0.1, 0.1, 0.1, 0.1]])
    out = select_boxes(logits, boxes, torch.tensor(IDS), 100, 200, 0.3, 0.3)
    np.testing.assert_allclose(out, [[50.0, 25.0, 150.0, 75.0]])
    assert detector_size(512, 768, 800, 1333) == (800, 1200)
    assert detector_size(100, 1000, 800, 1333) == (133, 1333)
    assert prompt_text(" Person.Helmet") == "person.helmet."
