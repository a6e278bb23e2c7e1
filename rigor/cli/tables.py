"""Plain-text tables for the terminal (metrics, ablations)."""
from __future__ import annotations

METRIC_COLUMNS = (("ate_rmse_m", "ATE [m]"), ("rpe10_rmse_m", "RPE-10s [m]"), ("cd_m", "CD [m]"),
                  ("precision_25", "P@.25"), ("recall_25", "R@.25"), ("fscore_25", "F@.25"),
                  ("coverage", "coverage"), ("n_loops_accepted", "loops acc."), ("n_repairs_applied", "repairs"))


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def format_table(rows: list[dict], columns=METRIC_COLUMNS, label: str = "run") -> str:
    """Rows of metric dicts (each with a ``label`` key) -> an aligned text table (markdown-compatible)."""
    head = [label] + [title for _, title in columns]
    body = [[str(r.get(label, ""))] + [_cell(r.get(k)) for k, _ in columns] for r in rows]
    widths = [max(len(x) for x in col) for col in zip(head, *body)]
    line = lambda cells: "| " + " | ".join(c.rjust(w) for c, w in zip(cells, widths)) + " |"  # noqa: E731
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(head), sep] + [line(b) for b in body])
