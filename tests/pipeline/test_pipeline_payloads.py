"""Typed unit results (rigor.pipeline.payloads): the JSON layouts earlier stores hold read back as records and
write out unchanged, and the published CSV rows keep their columns."""
from __future__ import annotations

import json
import math

import numpy as np

from rigor.core.records import from_json, to_json
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import so3_exp
from rigor.method.fuse.cleanup import FusionStats
from rigor.method.repair.overlap import OverlapCheck
from rigor.method.repair.rig_fit import RigDecision
from rigor.pipeline.export.outputs import loop_rows
from rigor.pipeline.payloads import (Alignment, Candidates, FuseAttrs, PoseGraph, RepairDecisions, RepairRow,
                                     VerifiedLoop)

S = Sim3(1.1, so3_exp([0.01, 0.2, -0.03]), np.array([0.5, -0.1, 2.0]))
CAND = {"pano_a": 3, "pano_b": 101, "view_a": 1, "view_b": 2, "shift": 1, "score": 0.8125,
        "view_scores": [0.75, 0.8, 0.85, 0.85], "mode": "cyclic"}
CROSS = {"status": "ok", "n_candidates_a": 10, "n_candidates_b": 12, "n_points_a": 8, "n_points_b": 9,
         "overlap_ab": 0.5, "overlap_ba": 0.25, "mutual_count": 4, "mutual_rmse_m": 0.1, "mutual_median_m": 0.05,
         "symmetric_rmse_m": None, "directed_rmse_ab_m": 0.2, "directed_rmse_ba_m": 0.3}


def old_layouts() -> dict:
    """Attrs exactly as the units wrote them before the typed records (hand-written to_json)."""
    diag = {"S": S.to_json(), "mean_error_m": None, "n_points": 0, "iterations": 0, "method": "identity",
            "ok": False, "reason": "no overlap; identity used"}
    ver = {"block_a": 20, "block_b": 0, "accepted": False, "reasons": ["alignment_error_a", "attachment_failed"],
           "Z": None, "err_a_m": None, "err_b_m": 0.125, "scale": None, "rig_acceptance_a": 1.0,
           "rig_acceptance_b": 0.75, "cross_side": CROSS}
    graph = {"G": [Sim3.identity().to_json(), S.to_json()], "G_pre_loop": [Sim3.identity().to_json(), S.to_json()],
             "result": {"G": [Sim3.identity().to_json(), S.to_json()], "iterations": 0, "error_before": 0.0,
                        "error_after": 0.0, "edge_residuals": [{"kind": "sequential", "i": 1, "j": 0,
                                                                "rot_deg": 0.0, "trans": 0.0, "log_scale": 0.0}]}}
    stats = {"n_input": 10, "n_kept": 8, "n_removed": 2, "voxels_input": 5, "voxels_kept": 4, "voxel_m": 0.05,
             "min_points": 2, "min_neighbors": 3, "bounds_min": [0.0, -1.0, 0.5], "bounds_max": [1.0, 2.0, 3.0],
             "n_blocks": 2}
    return {Alignment: {"edges": [{"k": 1, "S": S.to_json(), "diagnostics": diag}]},
            Candidates: {"candidates": [CAND]},
            VerifiedLoop: {"verification": ver, "candidate": CAND, "range_a": [80, 100], "range_b": [0, 20]},
            PoseGraph: graph, FuseAttrs: {"stats": stats}}


# Fields added since (align and graph VERSION 2, verify VERSION 4, so their units never read older artifacts):
# they read back with their defaults and are written out.
ADDED = {Alignment: lambda d: d["edges"][0]["diagnostics"].update(spread_m=None),
         PoseGraph: lambda d: d["result"].update(loops=[], solves=0),
         VerifiedLoop: lambda d: d["verification"].update(separation_m=None)}


def test_earlier_stores_read_back_typed_and_write_out_unchanged():
    for cls, doc in old_layouts().items():
        doc = json.loads(json.dumps(doc))
        rec = from_json(cls, doc)
        ADDED.get(cls, lambda d: None)(doc)
        assert isinstance(rec, cls) and to_json(rec) == doc, cls.__name__
    ver = from_json(VerifiedLoop, old_layouts()[VerifiedLoop]).verification
    assert ver.err_a_m == math.inf and math.isnan(ver.scale) and ver.err_b_m == 0.125 and ver.Z is None
    edge = from_json(Alignment, old_layouts()[Alignment]).edges[0]
    assert not edge.diagnostics.ok and math.isnan(edge.diagnostics.mean_error_m) and edge.S.s == S.s
    assert isinstance(from_json(FuseAttrs, old_layouts()[FuseAttrs]).stats, FusionStats)


def _decisions() -> list[RigDecision]:
    ov = OverlapCheck(150, 0.02, 0.01, 0.05, 0.04, True)
    full = RigDecision(7, True, True, 3, (0, 1, 3), 2, True, True, (0.01, 0.02, math.nan, 0.03),
                       (0.5, 0.4, 9.0, 0.3), 0.1, 5.0, 2.5, ov, "")
    return [full, RigDecision(8, False, reason="views [0, 1] of 0..3 in block")]


def test_repair_rows_keep_the_published_columns():
    for d in _decisions():
        row = RepairRow.of(4, d)
        assert to_json(row) == {"block": 4, **d.to_row()}
        assert list(to_json(row)) == ["block", *d.to_row()]  # column order of rig_repair.csv
        doc = json.loads(json.dumps(to_json(RepairDecisions((row,))), allow_nan=False))
        assert from_json(RepairDecisions, doc).decisions == (row,)
    assert to_json(RepairRow.of(4, _decisions()[0]))["residual_center_m_v2"] is None


def test_loop_rows_join_candidates_with_their_verification():
    layouts = old_layouts()
    cands = list(from_json(Candidates, layouts[Candidates]).candidates)
    other = from_json(Candidates, {"candidates": [{**CAND, "pano_a": 5, "pano_b": 90}]}).candidates[0]
    rows = loop_rows(cands + [other], [from_json(VerifiedLoop, layouts[VerifiedLoop])])
    assert [r["verified"] for r in rows] == [True, False]
    r = rows[0]
    assert r["range_a"] == [80, 100] and r["err_a_m"] is None and r["scale"] is None and r["err_b_m"] == 0.125
    assert r["cross_status"] == "ok" and r["cross_symmetric_rmse_m"] is None and r["view_scores"] == CAND["view_scores"]
    assert r["reasons"] == "alignment_error_a;attachment_failed" and r["accepted"] is False
    assert rows[1]["reasons"].startswith("not_verified") and rows[1]["block_a"] is None  # every row, every column
