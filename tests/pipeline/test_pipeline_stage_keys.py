"""Unit keys come from what each stage declares (rigor.pipeline.stage_keys): a declared section's change moves
the key, an undeclared one does not, reading an undeclared section raises, and today's keys are kept."""
from __future__ import annotations

import types

import numpy as np
import pytest

import rigor.method.align as align_stage
import rigor.method.fuse.fusion as fuse_stage
import rigor.method.graph as graph_stage
import rigor.method.loops.retrieval as retrieve_stage
import rigor.method.loops.verify as verify_stage
import rigor.method.render as render_stage
import rigor.method.repair.rig_fit as repair_stage
from rigor.config import RigorConfig, load_config
from rigor.core.prediction import BlockPrediction
from rigor.core.records import to_json
from rigor.errors import RigorError
from rigor.geometry.camera import intrinsics_from_hfov
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.views import pano_rotation_from_heading, view_poses_from_pano
from rigor.io.store import make_key
from rigor.method.blocks import Block
from rigor.method.loops.jobs import LoopJob
from rigor.method.loops.retrieval import LoopCandidate
from rigor.method.loops.verify import verify_loop
from rigor.pipeline.stage_keys import ConfigView, StageDecl, UndeclaredSectionError, stage_config, unit_key
from rigor.pipeline.units_front import PREDICT, RENDER
from rigor.pipeline.units_loops import DESCRIBE, JOINT

INPUTS = ["a" * 64, "b" * 64]
METHOD_STAGES = {"render": render_stage, "align": align_stage, "repair": repair_stage, "retrieve": retrieve_stage,
                 "verify": verify_stage, "graph": graph_stage, "fuse": fuse_stage}


def with_field(cfg: RigorConfig, section: str, field: str, value) -> RigorConfig:
    return cfg.model_copy(update={section: getattr(cfg, section).model_copy(update={field: value})})


def test_changing_a_declared_section_changes_the_key_and_an_undeclared_one_does_not():
    cfg = load_config("paper")
    key = unit_key("verify", verify_stage, cfg, None, INPUTS)
    assert unit_key("verify", verify_stage, with_field(cfg, "align", "max_iters", 7), None, INPUTS) != key
    assert unit_key("verify", verify_stage, with_field(cfg, "repair", "rotation_deg", 4.0), None, INPUTS) != key
    assert unit_key("verify", verify_stage, with_field(cfg, "graph", "loop_sigma", 2.0), None, INPUTS) == key
    assert unit_key("verify", verify_stage, with_field(cfg, "fusion", "seed", 1), None, INPUTS) == key


def test_declaring_a_new_section_changes_the_key_by_itself():
    cfg = load_config("paper")
    stage = types.ModuleType("fake_stage")
    stage.VERSION, stage.CONFIG_SECTIONS = "1", ("verify",)
    before = unit_key("verify", stage, cfg, None, INPUTS)
    stage.CONFIG_SECTIONS = ("verify", "graph")
    assert unit_key("verify", stage, cfg, None, INPUTS) != before


def test_a_stage_reading_an_undeclared_section_raises():
    stage = types.ModuleType("rigor.method.fake")
    stage.VERSION, stage.CONFIG_SECTIONS = "1", ("verify", "align")
    view = stage_config(load_config("paper"), stage)
    assert isinstance(view, ConfigView) and view.align.max_iters == 5 and view.verify.enabled
    with pytest.raises(UndeclaredSectionError, match="rigor.method.fake.*'graph'.*CONFIG_SECTIONS"):
        view.graph
    with pytest.raises(UndeclaredSectionError):
        view.preset


def test_a_one_section_stage_gets_that_section_and_unknown_sections_are_refused():
    cfg = load_config("paper")
    assert stage_config(cfg, align_stage) is cfg.align and stage_config(cfg, fuse_stage) is cfg.fusion
    bad = StageDecl("1", ("verfy",), "rigor.method.typo")
    with pytest.raises(RigorError, match="'verfy'"):
        unit_key("verify", bad, cfg, None, INPUTS)
    with pytest.raises(RigorError, match="repeat config sections"):
        unit_key("verify", verify_stage, cfg, None, INPUTS, extra={"align": 1})


def _rig_block(n_panos: int = 8, h: int = 24, w: int = 32) -> BlockPrediction:
    """An exact block: rig poses along a curve, smooth depth (metres), confidence 1."""
    T = np.concatenate([view_poses_from_pano(pose_from_rt(pano_rotation_from_heading(0.2 * p),
                                                          [0.4 * p, 0.05 * p * p, 1.5])) for p in range(n_panos)])
    yy, xx = np.mgrid[0:h, 0:w]
    n = 4 * n_panos
    depth = np.stack([2.5 + 0.5 * np.sin(xx / 5 + i) + 0.3 * np.cos(yy / 4) for i in range(n)]).astype(np.float32)
    K = np.tile(intrinsics_from_hfov(w, h, 95.0), (n, 1, 1))
    return BlockPrediction(depth, np.ones((n, h, w), np.float32), K, T, np.zeros((n, h, w, 3), np.uint8))


def test_the_verify_stage_runs_on_its_declared_view_with_the_full_configs_result():
    """verify_loop reads only its CONFIG_SECTIONS: on the view the unit hands it, it neither raises nor
    decides otherwise than on the whole config."""
    cfg = load_config("paper", overrides={"repair.overlap_stride_px": 1})
    pred = _rig_block()
    side = pred.views(slice(8, 28))
    job = LoopJob(LoopCandidate(2, 6, 0, 0, 0, 0.9, (0.9,) * 4, "cyclic"), Block(1, 0, 32, 0, 32),
                  Block(0, 0, 32, 0, 32), (8, 28), (8, 28))
    joint = BlockPrediction(*(np.concatenate([getattr(side, f)] * 2) for f in ("depth", "conf", "K", "T_block_cam",
                                                                               "images")))
    view = stage_config(cfg, verify_stage)
    assert isinstance(view, ConfigView)
    on_view = verify_loop(job, joint, pred, pred, view)
    assert to_json(on_view) == to_json(verify_loop(job, joint, pred, pred, cfg))
    assert on_view.Z is not None and abs(on_view.Z.s - 1.0) < 1e-6


@pytest.mark.parametrize("preset", ["paper", "legacy"])
def test_keys_equal_the_hand_kept_ones_of_earlier_stores(preset):
    """The dicts the units used to build by hand (so existing artifact stores keep being reused)."""
    cfg = load_config(preset)

    def js(section):
        d = getattr(cfg, section).model_dump(mode="json")
        if section == "predictor":  # added since, and never in a key (NOT_IN_KEY): earlier stores stay valid
            d["simulated"].pop("latency_s_per_view")
        if section == "retrieval":  # the same (a memory bound of the search, the same candidates)
            d.pop("max_pairs_in_memory")
        return d

    backend = {"kind": "x"}
    old = {"render": make_key("render", "1", {"render": js("render"), "masker": js("masker")}, backend, INPUTS),
           "predict": make_key("predict", "1", {"predictor": js("predictor")}, backend, INPUTS),
           "joint": make_key("joint", "1", {"predictor": js("predictor")}, backend, INPUTS),
           "describe": make_key("describe", "1", {"descriptor": js("descriptor")}, backend, INPUTS),
           # align at VERSION 3 (2: the alignment's point spread; 3: rows sampled before the validity test), graph
           # at 3 (2: the weighted robust graph; 3: the Huber kernel on the metric scale gauge, plan factors),
           # verify at 5 (3: the cross-side structure check; 4: the separation bound; 5: align 3's
           # correspondences), fuse at 2 (the drawn sample), retrieve at 2 (the verification budget)
           "align": make_key("align", "3", {"align": js("align")}, None, INPUTS),
           "repair": make_key("repair", "1", {"repair": js("repair")}, None, INPUTS),
           "retrieve": make_key("retrieve", "2", {"retrieval": js("retrieval")}, None, INPUTS),
           "verify": make_key("verify", "5", {"verify": js("verify"), "align": js("align"), "repair": js("repair"),
                                              "job": [[0, 20], [40, 60]]}, None, INPUTS),
           "graph": make_key("graph", "3", {"graph": js("graph")}, None, INPUTS),
           "fuse": make_key("fuse", "2", {"fusion": js("fusion")}, None, INPUTS)}
    decls = {**METHOD_STAGES, "render": RENDER, "predict": PREDICT, "joint": JOINT, "describe": DESCRIBE}
    for name, decl in decls.items():
        b = backend if name in ("render", "predict", "joint", "describe") else None
        extra = {"job": [[0, 20], [40, 60]]} if name == "verify" else None
        assert unit_key(name, decl, cfg, b, INPUTS, extra=extra) == old[name], name
