"""Exhaustive search over all labellings: the reference the DP is tested against.

Independent of the DP's speed trick: every assignment's cost is computed from the 10-D (or
pattern) features built directly (`features_for_pattern`) and the Gaussian log density
(`gaussian.neg_log_density`), stage by stage as p(i, j, k) / p(j, k). Only for small graphs.
"""

from __future__ import annotations

from itertools import permutations, product
from math import comb, perm

import numpy as np

from .features import features_for_pattern
from .gaussian import neg_log_density
from .model import LabelModel

__all__ = ["count_assignments", "enumerate_assignments", "assignment_costs", "brute_force"]


def count_assignments(n_parts: int, m: int, *, allow_missing: bool) -> int:
    """How many assignments `enumerate_assignments` yields: P(m, N), or Σ_k C(N, k)·P(m, k)."""
    if not allow_missing:
        return perm(m, n_parts) if m >= n_parts else 0
    return sum(comb(n_parts, k) * perm(m, k) for k in range(min(n_parts, m) + 1))


def enumerate_assignments(n_parts: int, m: int, *, allow_missing: bool) -> np.ndarray:
    """All assignments (K, n_parts) of distinct candidates (−1 = missing, repeatable)."""
    rows = []
    if not allow_missing:
        return np.array(list(permutations(range(m), n_parts)), dtype=int).reshape(-1, n_parts)
    for present in product((True, False), repeat=n_parts):
        idx = [i for i in range(n_parts) if present[i]]
        if len(idx) > m:
            continue
        perms = list(permutations(range(m), len(idx)))
        chosen = np.array(perms, dtype=int).reshape(len(perms), len(idx))
        block = np.full((len(chosen), n_parts), -1, dtype=int)
        block[:, idx] = chosen
        rows.append(block)
    return np.concatenate(rows).reshape(-1, n_parts) if rows else np.zeros((0, n_parts), dtype=int)


def assignment_costs(model: LabelModel, cands: np.ndarray, assignments: np.ndarray) -> np.ndarray:
    """Cost (nats) of each assignment (K, N) over ``model.parts`` for candidates (m, 4)."""
    parts = list(model.parts)
    ext = np.concatenate([np.asarray(cands, float), np.full((1, 4), np.nan)], 0)  # row m = missing
    states = np.where(assignments < 0, len(cands), assignments)
    total = np.zeros(len(assignments))
    n = len(model.triangles)
    for t_i, tri in enumerate(model.triangles):
        cols = [parts.index(p) for p in tri.parts]
        s = states[:, cols]
        cvals = [ext[s[:, r]] for r in range(3)]
        present = ~np.isnan(np.stack([cv[:, 0] for cv in cvals], 1))
        code = present @ np.array([4, 2, 1])  # each row's presence pattern as a number
        for c in np.unique(code):
            pat = (bool(c & 4), bool(c & 2), bool(c & 1))
            rows = code == c
            sub = [cv[rows] for cv in cvals]
            mu, cov = tri.pattern_gaussian(pat)
            cost = neg_log_density(features_for_pattern(pat, *sub, tri.features), mu, cov) + tri.extra_cost(pat)
            if t_i < n - 1:
                mpat = (False, pat[1], pat[2])
                mmu, mcov = tri.pattern_gaussian(mpat)
                cost = cost - neg_log_density(features_for_pattern(mpat, *sub, tri.features), mmu, mcov) \
                    - tri.extra_cost(mpat, roles=(1, 2))
            total[rows] += cost
    return total


def brute_force(model: LabelModel, cands: np.ndarray, *, allow_missing: bool = False) -> tuple[dict, float, int]:
    """Best assignment by exhaustive search: ({part: candidate or −1}, cost, number of optima)."""
    assigns = enumerate_assignments(len(model.parts), len(cands), allow_missing=allow_missing)
    costs = assignment_costs(model, cands, assigns)
    best = int(np.argmin(costs))
    ties = int(np.sum(costs <= costs[best] + 1e-9))
    return dict(zip(model.parts, (int(v) for v in assigns[best]))), float(costs[best]), ties
