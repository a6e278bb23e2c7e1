"""report.html: a self-contained human report (trajectory plot, loop graph, repair statistics, timings)."""
from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def _svg_polyline(points: np.ndarray, to_px, colour: str, width: float = 1.5) -> str:
    pts = " ".join(f"{x:.1f},{y:.1f}" for x, y in (to_px(p) for p in points))
    return f'<polyline points="{pts}" fill="none" stroke="{colour}" stroke-width="{width}"/>'


# World = block 0's frame: an OpenCV camera of a gravity-aligned panorama, so y is vertical (down) and the
# ground plane is (x, z) (docs/conventions.md). A top view plots those two axes.
TOP_VIEW_AXES = (0, 2)


def trajectory_svg(centres: np.ndarray, loops: list[tuple[int, int, bool]], gt: np.ndarray | None = None,
                   size: int = 640) -> str:
    """Top view (the ground plane x, z of the world frame) of panorama centres (P, 3); loop candidates as lines
    (green accepted, red rejected)."""
    ax = list(TOP_VIEW_AXES)
    allp = centres[:, ax] if gt is None else np.vstack([centres[:, ax], gt[:, ax]])
    lo, hi = allp.min(0), allp.max(0)
    span = float(max(hi - lo)) or 1.0
    m = 20

    def to_px(p):
        q = (np.asarray(p)[ax] - lo) / span * (size - 2 * m) + m
        return q[0], size - q[1]

    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}" style="background:#fff">']
    if gt is not None:
        parts.append(_svg_polyline(gt, to_px, "#999", 3))
    parts.append(_svg_polyline(centres, to_px, "#1f77b4"))
    for a, b, ok in loops:
        (x1, y1), (x2, y2) = to_px(centres[a]), to_px(centres[b])
        parts.append(f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" '
                     f'stroke="{"#2ca02c" if ok else "#d62728"}" stroke-width="1" stroke-dasharray="{"" if ok else "4,3"}"/>')
    x0, y0 = to_px(centres[0])
    parts.append(f'<circle cx="{x0:.1f}" cy="{y0:.1f}" r="4" fill="#000"/>')
    legend = ("grey = ground truth (aligned), " if gt is not None else "") + "blue = estimate, green/red = accepted/rejected loops"
    parts.append(f'<text x="10" y="15" font-size="12">{span:.1f} m across; {legend}</text></svg>')
    return "".join(parts)


def loop_graph_svg(n_blocks: int, loops: list[tuple[int, int, bool]], size: int = 640) -> str:
    """Blocks on a circle, sequential edges grey, loop edges green (accepted) / red (rejected)."""
    c, r = size / 2, size / 2 - 30
    ang = np.linspace(0, 2 * np.pi, max(n_blocks, 1), endpoint=False)
    pos = np.stack([c + r * np.cos(ang), c + r * np.sin(ang)], 1)
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}">']
    for k in range(1, n_blocks):
        parts.append(f'<line x1="{pos[k-1,0]:.1f}" y1="{pos[k-1,1]:.1f}" x2="{pos[k,0]:.1f}" y2="{pos[k,1]:.1f}" stroke="#bbb"/>')
    for a, b, ok in loops:
        parts.append(f'<line x1="{pos[a,0]:.1f}" y1="{pos[a,1]:.1f}" x2="{pos[b,0]:.1f}" y2="{pos[b,1]:.1f}" '
                     f'stroke="{"#2ca02c" if ok else "#d62728"}" stroke-width="2"/>')
    for k in range(n_blocks):
        parts.append(f'<circle cx="{pos[k,0]:.1f}" cy="{pos[k,1]:.1f}" r="5" fill="#1f77b4"/>'
                     f'<text x="{pos[k,0]+6:.1f}" y="{pos[k,1]-6:.1f}" font-size="9">{k}</text>')
    return "".join(parts) + "</svg>"


def table(rows: list[dict]) -> str:
    """An HTML table of ``rows`` (columns of the first row; floats to 4 significant digits)."""
    if not rows:
        return "<p>(none)</p>"
    cols = list(rows[0])
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(r.get(c)))}</td>" for c in cols) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


@dataclass(frozen=True)
class ReportInputs:
    """What report.html shows of one run besides timings and metrics: ``summary`` (summary.json), the two
    SVG figures, the repair counts and the loop candidates' table rows (from loops.csv)."""

    title: str
    notices: list[str]
    summary: dict
    trajectory: str
    graph: str
    repair_stats: list[dict]
    loop_rows: list[dict]


def write_report(path: Path, report: ReportInputs, *, timings: list[dict], metrics: dict | None) -> None:
    """Write ``path`` atomically: ``report``, the stage ``timings`` (RunLog.stage_timings) and the evaluation's
    flat ``metrics`` (nested dicts are left out) when there is one."""
    title, summary = report.title, report.summary
    style = ("body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse;font-size:12px}"
             "td,th{border:1px solid #ccc;padding:2px 6px}.notice{background:#fff3cd;padding:.6em;border:1px solid #e0c97f}")
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
             f"<style>{style}</style></head><body><h1>{html.escape(title)}</h1>"]
    parts += [f"<p class='notice'>{html.escape(n)}</p>" for n in report.notices]
    parts.append("<h2>Summary</h2>" + table([summary]))
    if metrics:
        parts.append("<h2>Evaluation</h2>" + table([{k: v for k, v in metrics.items() if not isinstance(v, dict)}]))
    parts.append("<h2>Trajectory (top view)</h2>" + report.trajectory)
    parts.append("<h2>Loop graph (blocks)</h2>" + report.graph)
    parts.append("<h2>Rig repair</h2>" + table(report.repair_stats))
    parts.append("<h2>Loop candidates</h2>" + table(report.loop_rows))
    parts.append("<h2>Timings</h2>" + table(timings))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(parts) + "</body></html>")
    tmp.replace(path)
