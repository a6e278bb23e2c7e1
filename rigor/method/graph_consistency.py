"""Loop consistency before the pose-graph solve (issue 15; PCM, Mangelson et al. 2018).

A loop ``(i -> j, Z)`` says ``G_j^{-1} G_i = Z``; the sequential chain says ``G_j^{-1} G_i = C(j, i)``
(``C(a, b) = G_a^{-1} G_b`` of the dead-reckoned ``G``). Tests, all chi-square with 7 degrees of freedom:

- **chain**: the loop's cycle with the chain alone, ``E = Z^{-1} C(j, i)``;
- **pair**: loops 1 and 2 close ``E = C(i1, i2) Z2^{-1} C(j2, j1) Z1`` (maps block i1 to itself).

``E`` should be the identity; its error ``e = sim3_log(E)`` = ``[ω, t, log s]`` is tested against its
first-order covariance (right perturbations, ``S_true = S Exp(δ)``; ``S Exp(δ) = Exp(Ad(S) δ) S``). A chain
segment's covariance is the sum over its edges, each moved into the segment's frame by the adjoint (lever arms
included), plus the sequential edges' *systematic* part (the same error on every edge, e.g. a capture-wide
yaw drift), which adds up coherently: ``n`` edges give ``n²`` times its variance, not ``n`` times. Both come
from prefix sums over the chain, so a test costs O(1) after O(K) set-up. The loops that pass the chain test
(``graph.consistency_chain``) and are pairwise consistent form a graph; its maximum clique is kept (exactly
by Bron-Kerbosch up to ``graph.max_clique_exact_loops`` loops, greedily above; ties go to the clique whose
loops agree best with the chain).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from rigor.config.stages import GraphConfig
from rigor.geometry.sim3 import Sim3, sim3_log
from rigor.method.graph_information import EdgeSigmas

DOF = 7  # a Sim(3) residual's degrees of freedom (every chi-square bound)


def skew(v: np.ndarray) -> np.ndarray:
    """(3, 3) cross-product matrix of v (3,)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def sim3_adjoint(S: Sim3) -> np.ndarray:
    """(7, 7) adjoint of ``S`` for tangent vectors ``[ω, t, λ]`` (convention: ``S Exp(δ) S^{-1} = Exp(Ad δ)``
    to first order): ``[[R, 0, 0], [[t]x R, s R, -t], [0, 0, 1]]``."""
    A = np.zeros((7, 7))
    A[:3, :3] = S.R
    A[3:6, :3] = skew(S.t) @ S.R
    A[3:6, 3:6] = S.s * S.R
    A[3:6, 6] = -S.t
    A[6, 6] = 1.0
    return A


@dataclass(frozen=True)
class Factor:
    """One factor of a cycle product: measurement ``M``, covariance ``cov`` (7, 7) of its independent right
    perturbation and ``bias`` (7, 7) mapping the shared unit systematic draw into it."""

    M: Sim3
    cov: np.ndarray
    bias: np.ndarray


class ChainCovariance:
    """Prefix sums of the dead-reckoned chain's edge covariances in the world frame (block 0).

    ``sequential[k-1] = S_{k-1,k}``; ``sig_ind[k-1]``, ``sig_sys[k-1]``: (7,) per-axis sigmas of edge k's
    independent and systematic parts (``[ω, t, λ]``)."""

    def __init__(self, sequential: list[Sim3], sig_ind: list[np.ndarray], sig_sys: list[np.ndarray]):
        G = [Sim3.identity()]
        for S in sequential:
            G.append(G[-1] @ S)
        self.G = G
        self.P = np.zeros((len(G), 7, 7))
        self.Q = np.zeros((len(G), 7, 7))
        for m in range(1, len(G)):
            A = sim3_adjoint(G[m])
            self.P[m] = self.P[m - 1] + (A * sig_ind[m - 1] ** 2) @ A.T
            self.Q[m] = self.Q[m - 1] + A * sig_sys[m - 1]

    def segment(self, a: int, b: int) -> Factor:
        """``C(a, b) = G_a^{-1} G_b`` (maps block b into block a) with its right-perturbation statistics."""
        Ainv = sim3_adjoint(self.G[b].inverse())
        lo, hi = min(a, b), max(a, b)
        return Factor(self.G[a].inverse() @ self.G[b], Ainv @ (self.P[hi] - self.P[lo]) @ Ainv.T,
                      Ainv @ (self.Q[b] - self.Q[a]))


def loop_factor(Z: Sim3, sigmas: np.ndarray, inverse: bool = False) -> Factor:
    """A loop measurement (or its inverse) as a cycle factor; ``sigmas`` (7,) per axis."""
    cov = np.diag(sigmas ** 2)
    if not inverse:
        return Factor(Z, cov, np.zeros((7, 7)))
    A = sim3_adjoint(Z)  # (Z Exp(ε))^{-1} = Z^{-1} Exp(-Ad(Z) ε)
    return Factor(Z.inverse(), A @ cov @ A.T, np.zeros((7, 7)))


def cycle_chi2(factors: list[Factor]) -> float:
    """Squared Mahalanobis distance of ``sim3_log(F_1 ... F_n)`` from the identity under its first-order
    covariance (every factor's perturbation moved to the product's right frame)."""
    B = Sim3.identity()
    cov = np.zeros((7, 7))
    bias = np.zeros((7, 7))
    for f in reversed(factors):
        T = sim3_adjoint(B.inverse())
        cov += T @ f.cov @ T.T
        bias += T @ f.bias
        B = f.M @ B
    e = sim3_log(B)
    return float(e @ np.linalg.solve(cov + bias @ bias.T, e))


def chain_chi2(cc: ChainCovariance, i: int, j: int, Z: Sim3, sigmas: np.ndarray) -> float:
    """Loop ``(i -> j, Z)`` against the chain: ``E = Z^{-1} C(j, i)``."""
    return cycle_chi2([loop_factor(Z, sigmas, inverse=True), cc.segment(j, i)])


Loop = tuple[int, int, Sim3, np.ndarray]  # (i, j, Z, per-axis sigmas (7,))


def pair_chi2(cc: ChainCovariance, l1: Loop, l2: Loop) -> float:
    """Loops ``(i, j, Z, sigmas)`` 1 and 2: ``E = C(i1, i2) Z2^{-1} C(j2, j1) Z1``."""
    i1, j1, Z1, s1 = l1
    i2, j2, Z2, s2 = l2
    return cycle_chi2([cc.segment(i1, i2), loop_factor(Z2, s2, inverse=True), cc.segment(j2, j1),
                       loop_factor(Z1, s1)])


def max_consistent_set(adj: np.ndarray, cost: np.ndarray, exact_max: int) -> list[int]:
    """Indices of a maximum clique of the symmetric bool adjacency ``adj`` (n, n) (diagonal ignored); ties
    broken by the smallest summed ``cost`` (n,). Exact (Bron-Kerbosch with pivot) for n <= ``exact_max``,
    greedy from every start vertex above. Returns sorted indices ([] for n = 0)."""
    n = len(adj)
    nbr = [set(np.flatnonzero(adj[v])) - {v} for v in range(n)]
    best: list[int] = []

    def better(c: list[int]) -> bool:
        return len(c) > len(best) or (len(c) == len(best) and float(cost[c].sum()) < float(cost[best].sum()))

    if n <= exact_max:
        stack = [(set(), set(range(n)), set())]
        while stack:
            R, P, X = stack.pop()
            if not P and not X:
                if better(sorted(R)):
                    best = sorted(R)
                continue
            pivot = max(P | X, key=lambda u: len(nbr[u] & P))
            for v in list(P - nbr[pivot]):
                stack.append((R | {v}, P & nbr[v], X & nbr[v]))
                P = P - {v}
                X = X | {v}
        return best
    for start in range(n):
        clique, cand = [start], set(nbr[start])
        while cand:
            v = min(cand, key=lambda u: (-len(nbr[u] & cand), cost[u]))
            clique.append(v)
            cand &= nbr[v]
        if better(sorted(clique)):
            best = sorted(clique)
    return best


@dataclass(frozen=True)
class Consistency:
    """Outcome of :func:`check_loops` for n loops: ``chain_chi2`` (n,) each loop against the chain,
    ``chain_ok`` (n,) bool, ``pair_ok`` (n, n) bool pairwise consistency, ``kept`` the chosen set (sorted),
    ``threshold`` the chi-square bound used."""

    chain_chi2: np.ndarray
    chain_ok: np.ndarray
    pair_ok: np.ndarray
    kept: list[int]
    threshold: float


def check_loops(cc: ChainCovariance, loops: list[Loop], threshold: float,
                use_chain: bool, exact_max: int) -> Consistency:
    """Chain test of every loop, pairwise tests among those that pass (all, when ``use_chain`` is false),
    and the maximum consistent set. ``loops``: ``(i, j, Z, sigmas (7,))``."""
    n = len(loops)
    chi = np.array([chain_chi2(cc, i, j, Z, s) for i, j, Z, s in loops])
    ok = chi <= threshold if use_chain else np.ones(n, dtype=bool)
    pair = np.zeros((n, n), dtype=bool)
    cand = np.flatnonzero(ok)
    for a_pos, a in enumerate(cand):
        for b in cand[a_pos + 1:]:
            pair[a, b] = pair[b, a] = pair_chi2(cc, loops[a], loops[b]) <= threshold
    sub = max_consistent_set(pair[np.ix_(cand, cand)], chi[cand], exact_max)
    return Consistency(chi, ok, pair, sorted(int(cand[k]) for k in sub), float(threshold))


def consistent_loops(sequential: list[Sim3], seq_sig: list[EdgeSigmas], loops: list[tuple[int, int, Sim3]],
                     loop_sig: list[EdgeSigmas], cfg: GraphConfig) -> tuple[np.ndarray, list[int], list[str]]:
    """The graph's consistency step: (chain chi² per loop, NaN when ``graph.consistency`` is off; indices
    of the kept set; a reason per loop, '' for the kept ones). ``loops``: ``(i, j, Z)``."""
    n = len(loops)
    if not cfg.consistency:
        return np.full(n, np.nan), list(range(n)), [""] * n
    cc = ChainCovariance(sequential, [s.independent() for s in seq_sig], [s.systematic() for s in seq_sig])
    thr = float(chi2.ppf(cfg.consistency_quantile, DOF))
    res = check_loops(cc, [(i, j, Z, s.total()) for (i, j, Z), s in zip(loops, loop_sig)], thr,
                      cfg.consistency_chain, cfg.max_clique_exact_loops)
    why = []
    for a in range(n):
        if a in res.kept:
            why.append("")
        elif not res.chain_ok[a]:
            why.append(f"inconsistent with the sequential chain (chi2 {res.chain_chi2[a]:.3g} > {thr:.3g})")
        else:
            agree = int(res.pair_ok[a, res.kept].sum())
            why.append(f"not in the largest consistent set ({len(res.kept)} loops; consistent with {agree} of them)")
    return res.chain_chi2, res.kept, why
