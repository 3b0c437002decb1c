"""A label model compiled for the dynamic programme: per-candidate and per-pair quadratic terms.

A Gaussian exponent is a quadratic form in the triangle feature X (paper eq. 2), and X is linear
in the three candidates' 4-vectors c = (x, y, vx, vy), so a triangle's cost splits exactly into
per-candidate and per-pair terms,

    cost(a, b, c) = U_i(a) + U_j(b) + U_k(c) + P_ij(a, b) + P_ik(a, c) + P_jk(b, c) + const,

with U_r(c) = ½ cᵀ Q_rr c + g_rᵀ c, P_rs(c, c') = cᵀ Q_rs c', Q_rs = A_rᵀ Λ A_s and
g_r = −A_rᵀ Λ μ (A_r the rows of X that candidate r fills). A stage (free | a, b) costs
−log p(free, a, b) + log p(a, b) (paper eqs. 4, 6, 7), so its terms are the joint's minus the
pair marginal's. With the "missing" state (paper §5) every presence pattern S of the triangle
has its own Gaussian of the present members' features F_S = B_S X and the missing members'
uniform-volume and prior terms (`TriangleModel.extra_cost`).

`compile_model` computes all of these once per model; `CompiledModel.stacks[allow_missing]`
stacks the Q blocks, from which `biomotion.label.kernels.frame_tables` (one frame, compiled)
and `batch_tables` (a batch, numpy) build the unary and pair tables, and `_Stack.layout`
flattens the stage and pattern structure into integer arrays for the compiled kernel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .features import FULL, PATTERNS, pattern_matrices
from .model import LabelModel, TriangleModel

__all__ = ["CompiledModel", "compile_model", "KernelLayout", "pattern_index"]

@dataclass
class _Terms:
    """Per-candidate and per-pair quadratic terms of one presence pattern of one triangle."""

    pattern: tuple[bool, bool, bool]
    quad: dict          # role -> (Q (4,4), g (4,))
    pair: dict          # (r, s) r<s -> Q_rs (4,4)
    const: float
    dims: int = 0       # dimension of the density (features of the pattern; a stage: joint's − marginal's)


def _gaussian_terms(mats, mu: np.ndarray, cov: np.ndarray, pattern) -> _Terms:
    d = mu.shape[0]
    quad, pair = {}, {}
    if d == 0:
        return _Terms(tuple(pattern), {r: (np.zeros((4, 4)), np.zeros(4)) for r in range(3) if pattern[r]}, {}, 0.0, 0)
    lam = np.linalg.inv(cov)
    lam = (lam + lam.T) / 2
    for r in range(3):
        if pattern[r]:
            quad[r] = (mats[r].T @ lam @ mats[r], -mats[r].T @ lam @ mu)
    for r in range(3):
        for s in range(r + 1, 3):
            if pattern[r] and pattern[s]:
                pair[(r, s)] = mats[r].T @ lam @ mats[s]
    _, logdet = np.linalg.slogdet(2 * np.pi * cov)
    return _Terms(tuple(pattern), quad, pair, float(0.5 * mu @ lam @ mu + 0.5 * logdet), d)


def _pattern_terms(tri: TriangleModel, pattern) -> _Terms:
    mu, cov = tri.pattern_gaussian(pattern)
    return _gaussian_terms(pattern_matrices(tuple(pattern), tri.features), mu, cov, pattern)


def _minus(a: _Terms, b: _Terms) -> _Terms:
    """Terms of a − b (b over a subset of a's roles)."""
    quad = {r: (q - b.quad[r][0], g - b.quad[r][1]) if r in b.quad else (q, g) for r, (q, g) in a.quad.items()}
    pair = {k: q - b.pair[k] if k in b.pair else q for k, q in a.pair.items()}
    return _Terms(a.pattern, quad, pair, a.const - b.const, a.dims - b.dims)


@dataclass
class _Stage:
    parts: tuple[str, str, str]      # (free, a, b), or the final triangle
    terms: dict                      # pattern -> (unary columns {role: u}, pair columns {(r, s): p}, const)
    dims: dict = field(default_factory=dict)  # pattern -> dimension of the stage's density


@dataclass
class _Stack:
    """Every stage's quadratic terms for one state space, stacked: two matrix products a frame."""

    stages: list
    qu: np.ndarray   # (4, 4·n_u) unary Q blocks
    gu: np.ndarray   # (4, n_u)   unary linear terms
    qp: np.ndarray   # (4, 4·n_p) pair Q blocks
    fold: tuple = ()  # all-present only: column indices (p01, u0, p12, u1, u2, p02) and consts
    layout: "KernelLayout | None" = None


def pattern_index(pattern) -> int:
    """Index 0..7 of a presence pattern (free, a, b): 4·free + 2·a + b."""
    return 4 * int(pattern[0]) + 2 * int(pattern[1]) + int(pattern[2])


@dataclass
class KernelLayout:
    """A stack's stage and pattern structure as integer arrays (for `kernels.dp_single`).

    Attributes
    ----------
    parts : ndarray (S, 3) int        each stage's (free, a, b) as indices into the model's parts
    ucol : ndarray (S, 8, 3) int      unary table of each role per pattern (`pattern_index`), −1 if absent
    pcol : ndarray (S, 8, 3) int      pair table of (0, 1), (0, 2), (1, 2) per pattern, −1 if absent
    const : ndarray (S, 8)            pattern constant; +inf where the pattern is not in the state space
    dims : ndarray (S, 8)             dimension of the stage's density per pattern (a labelling's
                                      stages sum to the number of image coordinates it explains)
    edge : ndarray (S, 3) int         message slot read on (free, a), (free, b) and written on (a, b)
                                      (the final stage reads (a, b)); −1: none
    flip : ndarray (S, 3) bool        the slot holds the transpose of that edge
    n_slots : int
    free_last : ndarray (n_p,) bool   the pair table is a stage's (free, ·) pair: one frame's table
                                      holds it with the free part last (`kernels.frame_tables`)
    """

    parts: np.ndarray
    ucol: np.ndarray
    pcol: np.ndarray
    const: np.ndarray
    edge: np.ndarray
    flip: np.ndarray
    n_slots: int
    dims: np.ndarray
    free_last: np.ndarray


def _layout(stages: list, parts: tuple, n_pairs: int) -> KernelLayout:
    n = len(stages)
    index = {p: i for i, p in enumerate(parts)}
    ucol = np.full((n, 8, 3), -1, dtype=np.int64)
    pcol = np.full((n, 8, 3), -1, dtype=np.int64)
    const = np.full((n, 8), np.inf)
    dims = np.zeros((n, 8))
    edge = np.full((n, 3), -1, dtype=np.int64)
    flip = np.zeros((n, 3), dtype=np.bool_)
    slots: dict = {}  # (p, q) -> slot holding the (p, q) matrix, as the numpy DP's message dict

    def read(p, q):
        if (p, q) in slots:
            return slots[(p, q)], False
        if (q, p) in slots:
            return slots[(q, p)], True
        return -1, False

    for s, st in enumerate(stages):
        for pattern, (ucols, pcols, c) in st.terms.items():
            g = pattern_index(pattern)
            const[s, g] = c
            dims[s, g] = st.dims.get(pattern, 0)
            for r, col in ucols.items():
                ucol[s, g, r] = col
            for key, col in pcols.items():
                pcol[s, g, {(0, 1): 0, (0, 2): 1, (1, 2): 2}[key]] = col
        i, j, k = st.parts
        edge[s, 0], flip[s, 0] = read(i, j)
        edge[s, 1], flip[s, 1] = read(i, k)
        if s == n - 1:
            edge[s, 2], flip[s, 2] = read(j, k)
        else:
            slot, fl = read(j, k)
            if slot < 0:
                slot = slots[(j, k)] = len(slots)
            edge[s, 2], flip[s, 2] = slot, fl
    free_last = np.zeros(n_pairs, dtype=np.bool_)
    free_last[pcol[:, :, :2][pcol[:, :, :2] >= 0]] = True
    return KernelLayout(np.array([[index[p] for p in st.parts] for st in stages], dtype=np.int64), ucol, pcol, const,
                        edge, flip, len(slots), dims, free_last)


@dataclass
class CompiledModel:
    """A model turned into per-pattern quadratic terms, ready for the DP.

    ``stacks[False]``: all parts present (one pattern); ``stacks[True]``: "missing" allowed.
    """

    model: LabelModel
    parts: tuple[str, ...]
    stacks: dict
    none: float | None = None  # cost of the all-missing labelling, cached by `search.none_cost`
    clutter: float | None = None  # the person score's reference cost, cached by `search.clutter_cost`


def compile_model(model: LabelModel) -> CompiledModel:
    """Precompute, for every stage and presence pattern, the U/P quadratic terms of its cost."""
    raw = []
    n = len(model.triangles)
    for t_i, tri in enumerate(model.triangles):
        terms = {}
        for pattern in PATTERNS:
            joint = _pattern_terms(tri, pattern)
            joint.const += tri.extra_cost(pattern)
            if t_i < n - 1:  # a stage: p(i, j, k) / p(j, k)
                marg_pattern = (False, pattern[1], pattern[2])
                marg = _pattern_terms(tri, marg_pattern)
                marg.const += tri.extra_cost(marg_pattern, roles=(1, 2))
                joint = _minus(joint, marg)
            terms[pattern] = joint
        raw.append((tuple(tri.parts), terms))
    stacks = {}
    for allow_missing in (False, True):
        qu, gu, qp, stages = [], [], [], []
        for parts, terms in raw:
            idx, dims = {}, {}
            for pattern in (PATTERNS if allow_missing else (FULL,)):
                t = terms[pattern]
                ucols, pcols = {}, {}
                for r, (q, g) in t.quad.items():
                    ucols[r] = len(gu)
                    qu.append(q)
                    gu.append(g)
                for key, q in t.pair.items():
                    pcols[key] = len(qp)
                    qp.append(q)
                idx[pattern] = (ucols, pcols, t.const)
                dims[pattern] = t.dims
            stages.append(_Stage(parts, idx, dims))
        stack = _Stack(stages, np.concatenate(qu, 1), np.stack(gu, 1), np.concatenate(qp, 1))
        if not allow_missing:
            full = [st.terms[FULL] for st in stages]
            stack.fold = tuple(np.array(v) for v in (
                [t[1][(0, 1)] for t in full], [t[0][0] for t in full], [t[1][(1, 2)] for t in full],
                [t[0][1] for t in full], [t[0][2] for t in full], [t[1][(0, 2)] for t in full],
                [t[2] for t in full]))
        stack.layout = _layout(stages, model.parts, len(qp))
        stacks[allow_missing] = stack
    return CompiledModel(model, model.parts, stacks)

