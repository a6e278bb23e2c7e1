"""Information of the pose graph's edges (issue 15): per-edge sigmas from the alignment and attachment fits.

Error model of an edge with measurement ``M`` (a sequential ``S_{k-1,k}`` or a loop ``Z``): the true relative
transform is ``M Exp(δ)`` (right perturbation, gtsam's ``BetweenFactor`` convention), ``δ = [ω (3, rad),
u (3, block units ≈ m, in the measurement's source frame), λ = log-scale]``, zero mean, diagonal covariance.
Every component has its own units; nothing is traded 1 rad = 1 m = 1 log-unit (the reference's unit weights).

Sigma per axis of a component = sqrt(floor² + fit²) (docs/method.md, "Pose graph"):

- fit, translation: ``mean_error_m / sqrt(n_eff)``, ``n_eff = min(n_points, effective_points_max)`` (the fit's
  residuals are spatially correlated, so a 65 k-pixel fit is not 65 k independent measurements);
  rotation and log-scale: the translation term over the points' RMS spread (a lever arm);
- floor: the systematic error a DA3-like predictor leaves however many points agree, measured on the
  simulator (``graph.information`` documents the numbers). A sequential edge also carries a *systematic*
  part, the same on every edge (capture-wide drift bias): it adds to the edge's own sigma in the graph and is
  propagated fully correlated along the chain by the consistency check (rigor.method.graph_consistency);
- an edge without a point fit (``ok`` false: bridged by the shared camera poses or the identity) has every
  sigma multiplied by ``bridged_factor``;
- a loop ``Z = H_b H_a^-1`` composes two attachments: its fit term adds both residuals in quadrature.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rigor.config.stages import GraphConfig
from rigor.method.sim3_fit import AlignResult


@dataclass(frozen=True)
class EdgeSigmas:
    """Per-axis sigmas of one edge: independent part ``rot_rad``, ``trans_m``, ``log_scale`` and the systematic
    part ``bias_*`` shared by every sequential edge (0 for loops)."""

    rot_rad: float
    trans_m: float
    log_scale: float
    bias_rot_rad: float = 0.0
    bias_trans_m: float = 0.0
    bias_log_scale: float = 0.0

    def independent(self) -> np.ndarray:
        """(7,) sigmas of the independent part, gtsam tangent order ``[ω, u, λ]``."""
        return np.array([self.rot_rad] * 3 + [self.trans_m] * 3 + [self.log_scale])

    def systematic(self) -> np.ndarray:
        """(7,) sigmas of the systematic part (same order)."""
        return np.array([self.bias_rot_rad] * 3 + [self.bias_trans_m] * 3 + [self.bias_log_scale])

    def total(self) -> np.ndarray:
        """(7,) sigmas the graph uses for this edge alone: independent and systematic in quadrature."""
        return np.hypot(self.independent(), self.systematic())

    def to_json(self) -> dict:
        return {"rot_deg": math.degrees(self.rot_rad), "trans_m": self.trans_m, "log_scale": self.log_scale,
                "bias_rot_deg": math.degrees(self.bias_rot_rad), "bias_trans_m": self.bias_trans_m,
                "bias_log_scale": self.bias_log_scale}


@dataclass(frozen=True)
class AlignEvidence:
    """What a sequential alignment reports about itself (rigor.method.sim3_fit.AlignResult): mean residual
    (block units ≈ m, NaN if unmeasured), number of points, RMS spread of the target points about their
    centroid (m, NaN if unknown), and whether it was a point fit (``ok``)."""

    mean_error_m: float
    n_points: int
    spread_m: float
    ok: bool

    @staticmethod
    def from_result(r: AlignResult) -> "AlignEvidence":
        """From an alignment's result (``spread_m`` NaN when unknown: the nominal spread is used)."""
        return AlignEvidence(float(r.mean_error_m), int(r.n_points), float(r.spread_m), bool(r.ok))


def unit_sigmas(sigma: float) -> EdgeSigmas:
    """The reference's unit weights (``sigma`` = 1): the same number on every component, no systematic part."""
    return EdgeSigmas(sigma, sigma, sigma)


def _fit_terms(err2_m2: float, n_points: float, spread_m: float, cfg: GraphConfig) -> tuple[float, float]:
    """(translation, angular) fit terms from a squared mean residual, a point count and a spread."""
    info = cfg.information
    if not math.isfinite(err2_m2) or err2_m2 <= 0 or n_points <= 0:
        return 0.0, 0.0
    t = math.sqrt(err2_m2 / min(float(n_points), float(info.effective_points_max)))
    spread = spread_m if math.isfinite(spread_m) and spread_m > 0 else info.nominal_spread_m
    return t, t / spread


def sequential_sigmas(ev: AlignEvidence | None, cfg: GraphConfig) -> EdgeSigmas:
    """Sigmas of a sequential edge from its alignment (``None``: floors only, as for a good fit)."""
    if cfg.weights == "unit":
        return unit_sigmas(cfg.sequential_sigma)
    info = cfg.information
    t_fit, a_fit = (0.0, 0.0) if ev is None else _fit_terms(ev.mean_error_m ** 2, ev.n_points, ev.spread_m, cfg)
    f = 1.0 if ev is None or ev.ok else info.bridged_factor
    return EdgeSigmas(f * math.hypot(math.radians(info.seq_rot_deg), a_fit), f * math.hypot(info.seq_trans_m, t_fit),
                      f * math.hypot(info.seq_log_scale, a_fit), f * math.radians(info.seq_bias_rot_deg),
                      f * info.seq_bias_trans_m, f * info.seq_bias_log_scale)


def loop_sigmas(err_a_m: float, err_b_m: float, cfg: GraphConfig, weight: float = 1.0) -> EdgeSigmas:
    """Sigmas of a loop edge from its two attachment residuals (m; non-finite = unknown, floors only).
    ``weight`` > 0 scales the information (sigmas / sqrt(weight)), as the unit model's ``loop_sigma``."""
    if cfg.weights == "unit":
        return unit_sigmas(cfg.loop_sigma / math.sqrt(weight))
    info = cfg.information
    errs = [e for e in (err_a_m, err_b_m) if math.isfinite(e)]
    t_fit, a_fit = _fit_terms(sum(e * e for e in errs), info.effective_points_max, math.nan, cfg)
    w = 1.0 / math.sqrt(weight)
    return EdgeSigmas(w * math.hypot(math.radians(info.loop_rot_deg), a_fit), w * math.hypot(info.loop_trans_m, t_fit),
                      w * math.hypot(info.loop_log_scale, a_fit))
