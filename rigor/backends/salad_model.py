"""SALAD aggregation head (Izquierdo & Civera, "Optimal Transport Aggregation for Visual Place Recognition",
CVPR 2024), written from the paper's description; the upstream code (GPL-3.0) is not used.

| call | input | output |
|---|---|---|
| ``SaladAggregator(x, t)`` | patch features x (B, C, h, w), global token t (B, C) | (B, token_dim + clusters * cluster_dim) f32, unit L2 norm |

Method (paper §3): every patch feature gets a score for each of ``m`` clusters plus one learned "dustbin"
score; an entropic optimal-transport problem (log-domain Sinkhorn, a few iterations) turns the (m + 1) x n
score matrix into soft assignments in which each of the n features carries mass 1, the clusters share
m/(n+m) of the total and the dustbin absorbs what is left, so uninformative features can be discarded.
The dustbin row is dropped; each cluster sums its assigned (dimension-reduced) features, is L2-normalised,
and the flattened clusters are concatenated after the L2-normalised reduced global token, then the whole
vector is L2-normalised. Layer layout (state_dict names) matches the published checkpoint:
``cluster_features.{0,3}``, ``score.{0,3}`` (1x1 convs C->512->d), ``token_features.{0,2}`` (MLP C->512->g)
and the scalar ``dust_bin``.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

NUM_CHANNELS = 768
NUM_CLUSTERS = 64
CLUSTER_DIM = 128
TOKEN_DIM = 256
HIDDEN = 512
SINKHORN_ITERS = 3


def sinkhorn_log(scores: torch.Tensor, log_row_mass: torch.Tensor, log_col_mass: torch.Tensor,
                 iters: int = SINKHORN_ITERS) -> torch.Tensor:
    """Entropic OT in log space: returns log P (B, R, C) with rows summing to ``exp(log_row_mass)`` and
    columns to ``exp(log_col_mass)`` (exactly after the last column update).

    ``scores`` (B, R, C); ``log_row_mass`` (R,), ``log_col_mass`` (C,). Alternates the row scaling u and the
    column scaling v, rows first, for ``iters`` rounds (the paper uses 3).
    """
    u = scores.new_zeros(scores.shape[0], scores.shape[1])
    v = scores.new_zeros(scores.shape[0], scores.shape[2])
    for _ in range(iters):
        u = log_row_mass[None] - torch.logsumexp(scores + v[:, None, :], dim=2)
        v = log_col_mass[None] - torch.logsumexp(scores + u[:, :, None], dim=1)
    return scores + u[:, :, None] + v[:, None, :]


def assignment_probs(scores: torch.Tensor, dust_bin: torch.Tensor, iters: int = SINKHORN_ITERS) -> torch.Tensor:
    """Cluster scores (B, m, n) + dustbin -> soft assignments (B, m, n), dustbin row removed.

    Masses (paper §3.2): each of the m clusters 1/(n+m), the dustbin (n-m)/(n+m), each feature 1/(n+m);
    the plan is rescaled by (n+m) so every feature's assignments (dustbin included) sum to 1.
    """
    B, m, n = scores.shape
    bin_row = dust_bin.reshape(1, 1, 1).to(scores.dtype).expand(B, 1, n)
    aug = torch.cat([scores, bin_row], dim=1)
    log_norm = -math.log(n + m)
    rows = torch.full((m + 1,), log_norm, dtype=scores.dtype, device=scores.device)
    rows[-1] = rows[-1] + math.log(max(n - m, 1))  # needs n > m patches for a positive dustbin mass
    cols = torch.full((n,), log_norm, dtype=scores.dtype, device=scores.device)
    log_p = sinkhorn_log(aug, rows, cols, iters) - log_norm
    return log_p[:, :m].exp()


def _conv_head(c_in: int, c_out: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, HIDDEN, 1), nn.Dropout(dropout), nn.ReLU(), nn.Conv2d(HIDDEN, c_out, 1))


class SaladAggregator(nn.Module):
    """The SALAD head; defaults are the published configuration (8448-d output)."""

    def __init__(self, num_channels: int = NUM_CHANNELS, num_clusters: int = NUM_CLUSTERS,
                 cluster_dim: int = CLUSTER_DIM, token_dim: int = TOKEN_DIM, dropout: float = 0.3):
        super().__init__()
        self.num_clusters = num_clusters
        self.cluster_dim = cluster_dim
        self.token_dim = token_dim
        self.token_features = nn.Sequential(nn.Linear(num_channels, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, token_dim))
        self.cluster_features = _conv_head(num_channels, cluster_dim, dropout)
        self.score = _conv_head(num_channels, num_clusters, dropout)
        self.dust_bin = nn.Parameter(torch.tensor(1.0))

    @property
    def out_dim(self) -> int:
        return self.token_dim + self.num_clusters * self.cluster_dim

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """x (B, C, h, w) patch features, t (B, C) global token -> (B, out_dim) unit-norm descriptors."""
        feats = self.cluster_features(x).flatten(2)  # (B, d, n)
        probs = assignment_probs(self.score(x).flatten(2), self.dust_bin)  # (B, m, n)
        token = self.token_features(t)  # (B, g)
        # Σ_n f[d, n] p[k, n] -> (B, d, m): per-cluster aggregated features, normalised per cluster
        agg = torch.einsum("bdn,bkn->bdk", feats, probs)
        agg = F.normalize(agg, p=2, dim=1).flatten(1)  # layout d-major, cluster-minor
        desc = torch.cat([F.normalize(token, p=2, dim=-1), agg], dim=-1)
        return F.normalize(desc, p=2, dim=-1)
