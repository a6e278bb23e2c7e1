"""loops.csv rows: every candidate, its verification and the pose graph's decision, in a stable column order."""
import csv

from rigor.geometry.sim3 import Sim3
from rigor.method.graph import LoopDecision
from rigor.method.loops.retrieval import LoopCandidate
from rigor.method.loops.verify import LoopVerification
from rigor.pipeline.export.outputs import GRAPH_COLUMNS, TRUTH_COLUMNS, loop_rows, write_csv
from rigor.pipeline.payloads import VerifiedLoop


def candidate(a, b):
    return LoopCandidate(a, b, 4 * a, 4 * b + 1, 1, 0.9, (0.9,) * 4, "cyclic")


def verification(a, b, accepted):
    ver = LoopVerification(9, 0, accepted, () if accepted else ("scale",), Sim3.identity(), 0.05, 0.06, 1.01,
                           1.0, 0.9, {"ok": True})
    return VerifiedLoop(ver, candidate(a, b), (0, 20), (200, 220))


def decision(a, b, kept, reason):
    return LoopDecision(9, 0, 3.5, kept, kept, 12.0, 1.5, reason, {"pano_a": a, "pano_b": b})


def test_graph_columns_come_last_and_hold_the_decision(tmp_path):
    cands = [candidate(1, 90), candidate(2, 95), candidate(3, 99), candidate(4, 120)]  # first: not verified
    vers = [verification(2, 95, True), verification(3, 99, False), verification(4, 120, True)]
    graph = [decision(2, 95, True, "kept"), decision(4, 120, False, "inconsistent with the sequential chain")]
    rows = loop_rows(cands, vers, graph)
    cols = list(rows[0])
    assert all(list(r) == cols for r in rows)
    assert tuple(cols[-len(GRAPH_COLUMNS) - len(TRUTH_COLUMNS):]) == GRAPH_COLUMNS + TRUTH_COLUMNS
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
