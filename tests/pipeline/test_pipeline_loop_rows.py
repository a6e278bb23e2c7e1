"""loops.csv rows: every candidate, its verification and the pose graph's decision, in a stable column order."""
import csv

from rigor.pipeline.export.outputs import GRAPH_COLUMNS, loop_rows, write_csv


def candidate(a, b):
    return {"pano_a": a, "pano_b": b, "view_a": 0, "view_b": 1, "shift": 1, "score": 0.9, "view_scores": [0.9] * 4}


def verification(a, b, accepted):
    return {"candidate": candidate(a, b), "range_a": [0, 20], "range_b": [200, 220],
            "verification": {"block_a": 9, "block_b": 0, "err_a_m": 0.05, "err_b_m": 0.06, "scale": 1.01,
                             "rig_acceptance_a": 1.0, "rig_acceptance_b": 0.9, "cross_side": {"ok": True},
                             "accepted": accepted, "reasons": [] if accepted else ["scale"]}}


def decision(a, b, kept, reason):
    return {"i": 9, "j": 0, "chain_chi2": 3.5, "consistent": kept, "kept": kept, "residual_before": 12.0,
            "residual_after": 1.5, "reason": reason, "info": {"pano_a": a, "pano_b": b}}


def test_graph_columns_come_last_and_hold_the_decision(tmp_path):
    cands = [candidate(1, 90), candidate(2, 95), candidate(3, 99), candidate(4, 120)]  # first: not verified
    vers = [verification(2, 95, True), verification(3, 99, False), verification(4, 120, True)]
    graph = [decision(2, 95, True, "kept"), decision(4, 120, False, "inconsistent with the sequential chain")]
    rows = loop_rows(cands, vers, graph)
    cols = list(rows[0])
    assert all(list(r) == cols for r in rows)
    assert tuple(cols[-len(GRAPH_COLUMNS):]) == GRAPH_COLUMNS
    assert cols[:8] == ["pano_a", "pano_b", "view_a", "view_b", "shift", "score", "view_scores", "verified"]
    assert cols.index("block_a") < cols.index("accepted") < cols.index("graph_consistent")
    assert rows[0]["graph_kept"] is None and rows[2]["graph_kept"] is None  # not verified / not accepted
    assert rows[1]["graph_kept"] is True and rows[1]["graph_reason"] == "kept"
    assert rows[3]["graph_kept"] is False and rows[3]["graph_reason"].startswith("inconsistent")
    write_csv(tmp_path / "loops.csv", rows)
    read = list(csv.DictReader(open(tmp_path / "loops.csv")))
    assert list(read[0]) == cols and read[3]["graph_residual_after"] == "1.5" and read[0]["block_a"] == ""


def test_without_graph_decisions_the_columns_are_empty():
    rows = loop_rows([candidate(2, 95)], [verification(2, 95, True)])
    assert all(rows[0][k] is None for k in GRAPH_COLUMNS) and rows[0]["accepted"] is True
