"""The report's pictures, drawn with matplotlib (Agg) into PNG bytes: top view, cloud plan and side views,
errors along the walk, repair / loop statistics and stage timings. Pure: the same inputs give the same
bytes (no clock in the PNG metadata). Plane and height come from :mod:`rigor.geometry.gravity`."""
from __future__ import annotations

import io
from collections import Counter

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import cv2  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar  # noqa: E402

from rigor.geometry.gravity import Frame, points_to_plane  # noqa: E402

ESTIMATE, GT, ACCEPTED, REJECTED = "#1f77b4", "#8c8c8c", "#2ca02c", "#d62728"
DPI = 80


def to_png(fig) -> bytes:
    """Render and close ``fig``; PNG bytes without a timestamp."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def nice_length(span_m: float) -> float:
    """A 1-2-5 length (m) about a fifth of ``span_m``: the scale bar's."""
    target = max(span_m, 1e-6) / 5
    base = 10 ** np.floor(np.log10(target))
    return float(max(m * base for m in (1, 2, 5) if m * base <= target))


def add_scale_bar(ax, span_m: float) -> None:
    length = nice_length(span_m)
    label = f"{length:g} m" if length >= 1 else f"{100 * length:g} cm"
    ax.add_artist(AnchoredSizeBar(ax.transData, length, label, "lower right", pad=0.5, sep=4, frameon=True,
                                  size_vertical=span_m / 200))


PLAN_MAX_PX = 2000  # a plan is drawn at most this many pixels on its long side (a figure is ~800 px wide)


def plan_min_pooled(plan: np.ndarray, max_px: int = PLAN_MAX_PX) -> tuple[np.ndarray, int]:
    """``plan`` (H, W) reduced by an integer factor k so that its long side is at most ``max_px``, each output
    pixel the minimum of its k x k block (walls are 0: a 1-pixel wall survives); returns (image, k). The edge
    blocks are padded with white."""
    k = max(1, -(-max(plan.shape) // max_px))
    if k == 1:
        return plan, 1
    H, W = plan.shape
    padded = np.full((-(-H // k) * k, -(-W // k) * k), 255, dtype=np.uint8)
    padded[:H, :W] = plan
    block_min = cv2.erode(padded, np.ones((k, k), np.uint8), anchor=(0, 0))  # min over [r, r+k) x [c, c+k)
    return block_min[::k, ::k].copy(), k


def plan_image(ax, plan: np.ndarray, resolution_m: float) -> None:
    """A floor plan (H, W) under the axes: pixel (row, col) centre at world (col r, (H - 1 - row) r), z-up.
    Drawn min-pooled (:func:`plan_min_pooled`): a 7351 x 4206 Hilti plan colour-mapped at full size cost the
    report 1 GB and seconds per figure."""
    H, W = plan.shape
    r = resolution_m
    small, k = plan_min_pooled(plan)
    h, w = small.shape
    top = (H - 0.5) * r  # the first row's top edge stays where it was; the padded blocks reach below 0
    ax.imshow(small, cmap="gray", vmin=0, vmax=255, alpha=0.45, origin="upper", zorder=0,
              extent=(-r / 2, -r / 2 + w * k * r, top - h * k * r, top), interpolation="nearest")


def plan_figsize(uv: np.ndarray, width_in: float = 7.0, extra_in: float = 1.2) -> tuple[float, float]:
    """A figure size whose plot area has the aspect of the points ``uv`` (N, 2) (clamped to 0.35..1.6)."""
    d = np.ptp(uv, axis=0) + 1e-9
    return width_in, extra_in + (width_in - 1.6) * float(np.clip(d[1] / d[0], 0.35, 1.6))


def _fit_view(ax, uv: np.ndarray) -> float:
    lo, hi = uv.min(0), uv.max(0)
    span = float(max(hi - lo)) or 1.0
    pad = 0.08 * span
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    return span


def top_view(centres: np.ndarray, frame: Frame, loops: list[tuple[int, int, bool]], gt: np.ndarray | None = None,
             est_samples: np.ndarray | None = None, err_m: np.ndarray | None = None,
             plan: tuple[np.ndarray, float] | None = None) -> bytes:
    """Top view of the panorama ``centres`` (P, 3) in ``frame``; ``gt`` (M, 3) grey, the estimate's matched
    samples ``est_samples`` (M, 3) coloured by ``err_m`` (M,) when evaluated; loop candidates between
    panoramas (green accepted, red dashed rejected); start, end and a scale bar in metres."""
    uv = points_to_plane(centres, frame)[0]
    extent = [uv] + ([points_to_plane(gt, frame)[0]] if gt is not None else [])
    fig, ax = plt.subplots(figsize=plan_figsize(np.vstack(extent)))
    if plan is not None:
        plan_image(ax, *plan)
    if gt is not None:
        g = points_to_plane(gt, frame)[0]
        ax.plot(g[:, 0], g[:, 1], color=GT, lw=4, alpha=0.7, label="ground truth (aligned)", zorder=1)
    ax.plot(uv[:, 0], uv[:, 1], color=ESTIMATE, lw=1.5, label="estimate", zorder=2)
    if est_samples is not None and err_m is not None:
        s = points_to_plane(est_samples, frame)[0]
        sc = ax.scatter(s[:, 0], s[:, 1], c=err_m, cmap="plasma", s=9, zorder=3)
        fig.colorbar(sc, ax=ax, fraction=0.04, pad=0.02, label="position error [m]")
    for a, b, ok in loops:
        ax.plot(*zip(uv[a], uv[b]), color=ACCEPTED if ok else REJECTED, lw=1.2, ls="-" if ok else "--", zorder=4)
    ax.plot([], [], color=ACCEPTED, label="loop accepted")
    ax.plot([], [], color=REJECTED, ls="--", label="loop rejected")
    ax.plot(*uv[0], marker="^", color="#000", ms=9, ls="", label="start", zorder=5)
    ax.plot(*uv[-1], marker="s", color="#000", mfc="none", ms=9, ls="", label="end", zorder=5)
    add_scale_bar(ax, _fit_view(ax, np.vstack(extent)))
    ax.set_xlabel("m"), ax.set_ylabel("m")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
    ax.set_title(("ground plane of the ground truth" if frame == "z-up" else "ground plane of block 0") +
                 " (seen from above)", fontsize=10)
    fig.tight_layout()
    return to_png(fig)


def _density(ax, uv: np.ndarray, h: np.ndarray, cell_m: float) -> None:
    """Height-coloured density: colour = mean height of a cell, opacity = log point count."""
    lo, hi = uv.min(0), uv.max(0)
    nb = np.maximum(np.ceil((hi - lo) / cell_m).astype(int), 1)
    rng = [(lo[0], lo[0] + nb[0] * cell_m), (lo[1], lo[1] + nb[1] * cell_m)]
    n, _, _ = np.histogram2d(uv[:, 0], uv[:, 1], bins=nb, range=rng)
    hs, _, _ = np.histogram2d(uv[:, 0], uv[:, 1], bins=nb, range=rng, weights=h)
    mean_h = np.divide(hs, n, out=np.zeros_like(hs), where=n > 0)
    hlo, hhi = np.percentile(h, [2, 98]) if len(h) else (0.0, 1.0)
    rgba = plt.get_cmap("viridis")(np.clip((mean_h - hlo) / max(hhi - hlo, 1e-6), 0, 1))
    rgba[..., 3] = np.log1p(n) / max(np.log1p(n).max(), 1e-9)
    ax.imshow(np.swapaxes(rgba, 0, 1), origin="lower", extent=(*rng[0], *rng[1]), interpolation="nearest", zorder=1)
    sm = plt.cm.ScalarMappable(cmap="viridis", norm=plt.Normalize(hlo, hhi))
    ax.figure.colorbar(sm, ax=ax, fraction=0.04, pad=0.02, label="height [m]")


def cloud_views(points: np.ndarray, frame: Frame, plan: tuple[np.ndarray, float] | None = None) -> bytes:
    """The fused cloud (N, 3) in ``frame``: plan view (height-coloured density, the floor plan underneath when
    given) and one side view (first plane axis against height)."""
    uv, h = points_to_plane(points, frame)
    fig_w, fig_h = plan_figsize(uv, extra_in=0.8)
    fig, (top, side) = plt.subplots(2, 1, figsize=(fig_w, fig_h + 2.2), gridspec_kw={"height_ratios": [fig_h, 2.2]})
    if plan is not None:
        plan_image(top, *plan)
    span = _fit_view(top, uv)
    _density(top, uv, h, cell_m=max(span / 140, 0.02))
    add_scale_bar(top, span)
    top.set_title(f"cloud plan view ({len(points)} points shown)", fontsize=10)
    side.hist2d(uv[:, 0], h, bins=(250, 60), cmap="Greys", norm=matplotlib.colors.LogNorm())
    side.set_xlabel("m (first ground-plane axis)"), side.set_ylabel("height [m]")
    side.set_title("side view (point density)", fontsize=10)
    fig.tight_layout()
    return to_png(fig)


def errors_along_walk(times_s: np.ndarray, ate_m: np.ndarray, rpe_times_s: np.ndarray, rpe_m: np.ndarray) -> bytes:
    """ATE per matched pose and RPE per pair (the pair's start time) against time (s from the first)."""
    t0 = float(times_s[0]) if len(times_s) else 0.0
    fig, ax = plt.subplots(figsize=(7, 2.8))
    ax.plot(times_s - t0, ate_m, color=ESTIMATE, label="ATE (position error after the SE(3) fit)")
    if len(rpe_m):
        ax.plot(rpe_times_s - t0, rpe_m, color="#ff7f0e", label="RPE over 10 s")
    ax.set_xlabel("time [s]"), ax.set_ylabel("error [m]"), ax.set_ylim(bottom=0)
    ax.legend(fontsize=8), ax.grid(alpha=0.3)
    fig.tight_layout()
    return to_png(fig)


def statistics(summary: dict, loop_rows: list[dict]) -> bytes:
    """Two bar charts: rig repair (panoramas, eligible, accepted, applied) and loops (candidates, verified,
    accepted, in graph) with the rejection reasons counted."""
    fig, (rep, loops, why) = plt.subplots(1, 3, figsize=(10, 2.8), gridspec_kw={"width_ratios": [1, 1, 1.4]})
    r = {k: summary.get(k, 0) for k in ("panoramas", "rig_eligible", "rig_accepted", "repairs_applied")}
    rep.bar(range(4), list(r.values()), color=["#bbb", "#9ecae1", "#3182bd", "#08519c"])
    rep.set_xticks(range(4), ["panoramas", "eligible", "rig ok", "repaired"], fontsize=8, rotation=30)
    rep.set_title("rig repair", fontsize=10)
    lo = {k: summary.get(k, 0) for k in ("loop_candidates", "loops_verified", "loops_accepted", "loops_in_graph")}
    loops.bar(range(4), list(lo.values()), color=["#bbb", "#fdae6b", ACCEPTED, "#006d2c"])
    loops.set_xticks(range(4), ["candidates", "verified", "accepted", "in graph"], fontsize=8, rotation=30)
    loops.set_title("loops", fontsize=10)
    reasons = Counter(x.split(" ")[0] for row in loop_rows if not row.get("accepted")
                      for x in str(row.get("reasons") or "").split(";") if x)
    if reasons:
        names, counts = zip(*reasons.most_common(6))
        why.barh(range(len(names)), counts, color=REJECTED)
        why.set_yticks(range(len(names)), names, fontsize=7)
        why.invert_yaxis()
    else:
        why.text(0.5, 0.5, "no rejected candidates", ha="center", va="center", transform=why.transAxes)
    why.set_title("why candidates were rejected", fontsize=10)
    fig.tight_layout()
    return to_png(fig)


def timings(rows: list[dict]) -> bytes:
    """Seconds per stage (horizontal bars), with the executed / reused unit counts."""
    fig, ax = plt.subplots(figsize=(7, 0.35 * max(len(rows), 1) + 1.0))
    names = [f"{r['stage']} ({r['executed']} run, {r['reused']} reused)" for r in rows]
    ax.barh(range(len(rows)), [r["seconds"] for r in rows], color=ESTIMATE)
    ax.set_yticks(range(len(rows)), names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("seconds")
    fig.tight_layout()
    return to_png(fig)
