"""report.html: one self-contained page a person reads after a run (docs/outputs.md): the simulated-predictor
notice on top, the summary and the evaluation, then pictures (inline PNGs, :mod:`report_figures`) beside
their tables. A pure function of :class:`ReportInputs`, the evaluation's :class:`EvalOverlay`, the stage
timings and the metrics: no clock, no file read here."""
from __future__ import annotations

import base64
import html
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rigor.eval.trajectory import PoseErrors
from rigor.io.images import encode_png
from rigor.pipeline.export import report_figures as figs


@dataclass(frozen=True)
class LoopCard:
    """One loop candidate as the report shows it: the four views (4, h, w, 3) uint8 of each panorama, its
    retrieval ``score`` and view ``shift``, the decision and its ``reason``."""

    pano_a: int
    pano_b: int
    score: float
    shift: int
    accepted: bool
    reason: str
    views_a: np.ndarray
    views_b: np.ndarray


@dataclass(frozen=True)
class EvalOverlay:
    """What the evaluation adds, in the ground truth's z-up frame (metres): the per-pose errors (with the
    matched GT and aligned estimate), the panorama centres after the ATE's fit, the cloud after the
    evaluation's registration (None without a GT cloud) and the floor plan ``(plan (H, W) uint8, m/px)``."""

    errors: PoseErrors
    centres: np.ndarray
    cloud: np.ndarray | None = None
    plan: tuple[np.ndarray, float] | None = None


@dataclass(frozen=True)
class ReportInputs:
    """What report.html shows of one run besides timings and metrics: ``summary`` (summary.json), the
    panorama ``centres`` (P, 3) in the run's y-down world, loop candidates ``(pano_a, pano_b, accepted)``,
    a subsample of the fused ``cloud`` (N, 3), the repair counts, the loop candidates' table rows (from
    loops.csv) and the loop cards (accepted ones and the three best rejected)."""

    title: str
    notices: list[str]
    summary: dict
    centres: np.ndarray
    loops: list[tuple[int, int, bool]]
    cloud: np.ndarray
    repair_stats: list[dict]
    loop_rows: list[dict]
    loop_cards: list[LoopCard] = field(default_factory=list)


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


def img(png: bytes, alt: str, cls: str = "fig") -> str:
    """An inline PNG ``<img>`` (data URI)."""
    return f"<img class='{cls}' alt='{html.escape(alt)}' src='data:image/png;base64,{base64.b64encode(png).decode()}'>"


def loop_card_html(c: LoopCard) -> str:
    """Both panoramas' four views side by side, with score, shift and the decision's reason."""
    verdict = "accepted" if c.accepted else "rejected"
    strip = lambda v: img(encode_png(np.concatenate(list(v), axis=1)), "panorama views", "views")  # noqa: E731
    return (f"<div class='card {verdict}'><b>panorama {c.pano_a} ↔ {c.pano_b}: {verdict}</b> — score "
            f"{c.score:.3f}, shift {c.shift} view(s); {html.escape(c.reason or '-')}<br>"
            f"<span class='lbl'>{c.pano_a}</span>{strip(c.views_a)}<br>"
            f"<span class='lbl'>{c.pano_b}</span>{strip(c.views_b)}</div>")


def figures_html(report: ReportInputs, overlay: EvalOverlay | None) -> list[str]:
    """The top view, the cloud views and (evaluated) the errors along the walk."""
    if overlay is None:
        top = figs.top_view(report.centres, "y-down", report.loops)
        cloud = figs.cloud_views(report.cloud, "y-down") if len(report.cloud) else None
    else:
        e = overlay.errors
        top = figs.top_view(overlay.centres, "z-up", report.loops, gt=e.gt, est_samples=e.est_aligned,
                            err_m=e.ate_m, plan=overlay.plan)
        pts = overlay.cloud if overlay.cloud is not None else None
        cloud = figs.cloud_views(pts, "z-up", overlay.plan) if pts is not None and len(pts) else None
    parts = ["<h2>Trajectory (top view)</h2>" + img(top, "trajectory top view", "fig topview")]
    if cloud is not None:
        parts.append("<h2>Point cloud</h2>" + img(cloud, "cloud plan and side view"))
    if overlay is not None:
        parts.append("<h2>Error along the walk</h2>" + img(figs.errors_along_walk(
            overlay.errors.times_s, overlay.errors.ate_m, overlay.errors.rpe_times_s, overlay.errors.rpe_m),
            "errors along the walk"))
    return parts


STYLE = ("body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse;font-size:12px}"
         "td,th{border:1px solid #ccc;padding:2px 6px}.notice{background:#fff3cd;padding:.6em;border:1px solid "
         "#e0c97f;font-weight:bold}img.fig{max-width:100%}img.views{height:72px;vertical-align:middle}"
         ".card{margin:.6em 0;padding:.4em;border-left:4px solid #d62728}.card.accepted{border-color:#2ca02c}"
         ".lbl{display:inline-block;width:3em;font-size:11px}")


def write_report(path: Path, report: ReportInputs, *, timings: list[dict], metrics: dict | None,
                 overlay: EvalOverlay | None = None) -> None:
    """Write ``path`` atomically: ``report``, the stage ``timings`` (RunLog.stage_timings), the evaluation's
    flat ``metrics`` (nested dicts left out) and its ``overlay`` when there is one."""
    title = html.escape(report.title)
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{title}</title>"
             f"<style>{STYLE}</style></head><body>"]
    parts += [f"<p class='notice'>{html.escape(n)}</p>" for n in report.notices]
    parts.append(f"<h1>{title}</h1><h2>Summary</h2>" + table([report.summary]))
    if metrics:
        parts.append("<h2>Evaluation</h2>" + table([{k: v for k, v in metrics.items() if not isinstance(v, dict)}]))
    parts += figures_html(report, overlay)
    parts.append("<h2>Rig repair and loops</h2>" + img(figs.statistics(report.summary, report.loop_rows),
                                                      "repair and loop statistics") + table(report.repair_stats))
    parts.append("<h2>Loop candidates</h2>" + table(report.loop_rows))
    if report.loop_cards:
        parts.append("<h2>Loop candidates seen</h2>" + "".join(loop_card_html(c) for c in report.loop_cards))
    if timings:
        parts.append("<h2>Timings</h2>" + img(figs.timings(timings), "stage timings") + table(timings))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(parts) + "</body></html>")
    tmp.replace(path)
