"""The stress suite's table (bench/stress.py): the loop truth of a run from its loops.csv, the markdown table,
and ``--merge``, which joins several suites into one with the summary of the issue's aims."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from rigor.eval.loop_truth import accepted_truth_counts

TRUE = {"True", "true"}  # how loops.csv writes a true bool


def loop_truth(run_dir: Path) -> dict | None:
    """Accepted loops of a run by ground truth, from its loops.csv (None without the file or without GT):
    ``true`` / ``false`` (its ``true_loop``: GT distance <= 1.5 m, counted by ``rigor ablate``'s own
    :func:`accepted_truth_counts`), ``false_kept`` the false ones still in the final pose graph
    (``graph_kept``), ``max_kept_m`` the largest GT distance of a kept loop and ``max_kept_rel_err_m`` the
    largest error of a kept loop's final relative pose against the GT (``gt_relative_error_m``; None when the
    run's loops.csv predates that column)."""
    path = run_dir / "reconstruction" / "loops.csv"
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    counts = accepted_truth_counts(rows)
    if counts["n_loops_accepted_true"] is None:
        return None
    kept = [r for r in rows if r["accepted"] in TRUE and r["true_loop"] and r["graph_kept"] in TRUE]
    rel = [float(r["gt_relative_error_m"]) for r in kept if r.get("gt_relative_error_m")]
    return {"true": counts["n_loops_accepted_true"], "false": counts["n_loops_accepted_false"],
            "false_kept": sum(1 for r in kept if r["true_loop"] not in TRUE),
            "max_kept_m": max((float(r["gt_distance_m"]) for r in kept), default=None),
            "max_kept_rel_err_m": max(rel, default=None)}


def markdown(rows: list[dict], presets: list[str]) -> str:
    head = ["walk", "length m", "panoramas"] + [f"ATE {p} [m]" for p in presets] + \
           [f"loops {p}: true/false, false kept, max kept m, max kept rel. err. m" for p in presets] + \
           ["synth s", "run s"]

    def loops(r, p):
        n, tf = r[f"loops:{p}"], r[f"true_false:{p}"]
        if n is None or not tf or n == 0:
            return "-" if n is None else str(n)
        far = "-" if tf["max_kept_m"] is None else f"{tf['max_kept_m']:.1f}"
        rel = "-" if tf.get("max_kept_rel_err_m") is None else f"{tf['max_kept_rel_err_m']:.2f}"
        return f"{n}: {tf['true']}/{tf['false']}, {tf['false_kept']}, {far}, {rel}"

    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        ate = ["-" if r[f"ate_m:{p}"] is None else f"{r[f'ate_m:{p}']:.3f}" for p in presets]
        cells = [r["walk"], f"{r['length_m']:.0f}", str(r["panoramas"])] + ate + [loops(r, p) for p in presets]
        secs = ["?" if r.get(k) is None else f"{r[k]:.0f}" for k in ("synth_s", "run_s")]
        lines.append("| " + " | ".join(cells + secs) + " |")
    return "\n".join(lines)


def merge_suites(sources: list[Path], presets: list[str]) -> tuple[list[dict], str]:
    """One table from several suites: each source is a suite folder (its stress.json) or a stress JSON file
    of one (its run dirs beside it). Rows of the same walk are merged in the order given (a later source's
    columns win: a rerun of one preset updates that preset only); the loop truth of every preset is re-read
    from the run's loops.csv (so newer truth columns count). Returns the rows and the markdown with
    ``summary_lines``."""
    by_walk: dict[str, dict] = {}
    for src in sources:
        suite, doc = (src, src / "stress.json") if src.is_dir() else (src.parent, src)
        for r in json.loads(doc.read_text())["rows"]:
            row = by_walk.setdefault(r["walk"], {})
            row.update({k: v for k, v in r.items() if v is not None or k not in row})
            row["_suite"] = str(suite)
    rows = []
    for row in by_walk.values():
        run_dir = next((Path(row.pop("_suite")) / "runs").glob(f"{row['walk']}@*"), None)
        for p in presets:
            if run_dir is not None and f"ate_m:{p}" in row:
                row[f"true_false:{p}"] = loop_truth(run_dir / p)
        rows.append(row)
    return rows, markdown(rows, presets) + "\n\n" + "\n".join(summary_lines(rows, presets))


def summary_lines(rows: list[dict], presets: list[str], base: str = "sequential") -> list[str]:
    """Per preset: ATE ratio to ``base`` (median, worst), walks more than 5 % worse, false loops kept."""
    out = []
    for p in [p for p in presets if p != base]:
        ratios = [r[f"ate_m:{p}"] / r[f"ate_m:{base}"] for r in rows
                  if r.get(f"ate_m:{p}") is not None and r.get(f"ate_m:{base}")]
        kept = [r[f"true_false:{p}"] for r in rows if r.get(f"true_false:{p}")]
        rel = [k["max_kept_rel_err_m"] for k in kept if k.get("max_kept_rel_err_m") is not None]
        if ratios:
            out.append(f"- {p} / {base} ATE over {len(ratios)} walks: median {np.median(ratios):.2f}x, worst "
                       f"{max(ratios):.2f}x, {sum(x > 1.05 for x in ratios)} walks more than 5 % worse; false loops "
                       f"kept in the final graph: {sum(k['false_kept'] for k in kept)}"
                       + (f"; largest final relative-pose error of a kept loop {max(rel):.2f} m" if rel else ""))
    return out
