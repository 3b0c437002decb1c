"""Exact labelling by dynamic programming on a decomposable triangulated graph (paper §3, §5).

Cost of a labelling L (part -> candidate or "missing") is −log of the approximate joint density
(paper eqs. 3, 6, 7):

    cost(L) = Σ_stages [−log p(L_free, L_a, L_b) + log p(L_a, L_b)] − log p(final triangle),

each p the Gaussian of the triangle's presence pattern times the missing-part and prior terms
(`TriangleModel.extra_cost`). The DP eliminates the free part of each stage in order:

    msg_ab(b, c) = min_a [ stage_cost(a, b, c) + E_{free,a}(a, b) + E_{free,b}(a, c) ],

adds the message to the edge (a, b), then minimises the final triangle and backtracks. This is
O(N·m³) for N parts and m candidates (+1 "missing" state with ``allow_missing``).

Speed (docs/MODEL.md, "Labelling"): a Gaussian exponent is a quadratic form in X, and X is linear in the
candidates' 4-vectors, so a triangle's cost splits exactly into per-candidate and per-pair terms,

    cost(a, b, c) = U_i(a) + U_j(b) + U_k(c) + P_ij(a, b) + P_ik(a, c) + P_jk(b, c) + const,

with U_r(c) = ½ cᵀ Q_rr c + g_rᵀ c, P_rs(c, c') = cᵀ Q_rs c', Q_rs = A_rᵀ Λ A_s,
g_r = −A_rᵀ Λ μ. The m×m pair tables are built once per stage (incoming messages folded in)
and broadcast-added; no (m, m, m, 10) array is ever built. A candidate may not take two parts
of one triangle (+inf on the pair tables' diagonals).

Distinct candidates across the whole graph: the DP enforces distinctness only inside each
triangle, so it is a relaxation whose optimum is a lower bound. When parts p_1..p_r share a
candidate c, a best-first branch and bound makes r children — in child k only p_k may take c —
and re-runs the DP with the other parts' c forbidden; the first distinct solution popped is the
global optimum (exact, like the brute force it is tested against).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from ..errors import BiomotionError
from .features import FULL, PATTERNS, pattern_matrices
from .model import LabelModel, TriangleModel

__all__ = ["CompiledModel", "compile_model", "FrameResult", "solve_frame", "solve_frames", "dp_frame", "batch_tables",
           "frame_batches"]

_INF = np.inf


@dataclass
class _Terms:
    """Per-candidate and per-pair quadratic terms of one presence pattern of one triangle."""

    pattern: tuple[bool, bool, bool]
    quad: dict          # role -> (Q (4,4), g (4,))
    pair: dict          # (r, s) r<s -> Q_rs (4,4)
    const: float


def _gaussian_terms(mats, mu: np.ndarray, cov: np.ndarray, pattern) -> _Terms:
    d = mu.shape[0]
    quad, pair = {}, {}
    if d == 0:
        return _Terms(tuple(pattern), {r: (np.zeros((4, 4)), np.zeros(4)) for r in range(3) if pattern[r]}, {}, 0.0)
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
    return _Terms(tuple(pattern), quad, pair, float(0.5 * mu @ lam @ mu + 0.5 * logdet))


def _pattern_terms(tri: TriangleModel, pattern) -> _Terms:
    mu, cov = tri.pattern_gaussian(pattern)
    return _gaussian_terms(pattern_matrices(tuple(pattern), tri.features), mu, cov, pattern)


def _minus(a: _Terms, b: _Terms) -> _Terms:
    """Terms of a − b (b over a subset of a's roles)."""
    quad = {r: (q - b.quad[r][0], g - b.quad[r][1]) if r in b.quad else (q, g) for r, (q, g) in a.quad.items()}
    pair = {k: q - b.pair[k] if k in b.pair else q for k, q in a.pair.items()}
    return _Terms(a.pattern, quad, pair, a.const - b.const)


@dataclass
class _Stage:
    parts: tuple[str, str, str]      # (free, a, b), or the final triangle
    terms: dict                      # pattern -> (unary columns {role: u}, pair columns {(r, s): p}, const)


@dataclass
class _Stack:
    """Every stage's quadratic terms for one state space, stacked: two matrix products a frame."""

    stages: list
    qu: np.ndarray   # (4, 4·n_u) unary Q blocks
    gu: np.ndarray   # (4, n_u)   unary linear terms
    qp: np.ndarray   # (4, 4·n_p) pair Q blocks
    fold: tuple = ()  # all-present only: column indices (p01, u0, p12, u1, u2, p02) and consts


@dataclass
class CompiledModel:
    """A model turned into per-pattern quadratic terms, ready for the DP.

    ``stacks[False]``: all parts present (one pattern); ``stacks[True]``: "missing" allowed.
    """

    model: LabelModel
    parts: tuple[str, ...]
    stacks: dict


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
            idx = {}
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
            stages.append(_Stage(parts, idx))
        stack = _Stack(stages, np.concatenate(qu, 1), np.stack(gu, 1), np.concatenate(qp, 1))
        if not allow_missing:
            full = [st.terms[FULL] for st in stages]
            stack.fold = tuple(np.array(v) for v in (
                [t[1][(0, 1)] for t in full], [t[0][0] for t in full], [t[1][(1, 2)] for t in full],
                [t[0][1] for t in full], [t[0][2] for t in full], [t[1][(0, 2)] for t in full],
                [t[2] for t in full]))
        stacks[allow_missing] = stack
    return CompiledModel(model, model.parts, stacks)


@dataclass
class FrameResult:
    """Labelling of one frame: candidate index per graph part (−1 = missing) and its cost (nats).

    ``feasible`` is False when the frame cannot be labelled (fewer candidates than parts without
    the missing state): every part is then −1 and the cost infinite. ``exact`` is False when the
    branch and bound hit its node limit.
    """

    assignment: dict
    cost: float
    nodes: int = 1
    exact: bool = True
    feasible: bool = True


@dataclass
class _Batch:
    """Tables of a batch of B frames padded to M candidates (padding costs +inf)."""

    m: int
    counts: np.ndarray   # (B,) real candidates per frame
    u: np.ndarray        # (B, n_u, M)
    p: np.ndarray        # (B, n_p, M, M)

    def take(self, b: int) -> "_Batch":
        return _Batch(self.m, self.counts[b:b + 1], self.u[b:b + 1], self.p[b:b + 1])


def batch_tables(stack: _Stack, frames: list) -> _Batch:
    """Unary and pair tables of every stage for a list of candidate arrays (m_f, 4).

    Positions are centred per frame (the cost is translation invariant; this keeps numbers
    small). Pair tables are +inf on the diagonal (one candidate cannot take two parts of a
    triangle) and in the rows/columns of padding; unary tables are +inf for padding.
    """
    counts = np.array([len(f) for f in frames], dtype=int)
    # at least one (padding) slot: a batch of frames that are all empty still has tables
    big_m = max(1, int(counts.max()) if len(counts) else 0)
    c = np.zeros((len(frames), big_m, 4))
    for b, f in enumerate(frames):
        if len(f):
            f = np.asarray(f, dtype=np.float64)
            c[b, :len(f)] = f - np.r_[f[:, :2].mean(0), 0.0, 0.0]
    bsz = len(frames)
    cq = (c @ stack.qu).reshape(bsz, big_m, -1, 4)
    u = (0.5 * (cq * c[:, :, None, :]).sum(-1) + c @ stack.gu).transpose(0, 2, 1)
    cp = (c @ stack.qp).reshape(bsz, big_m, -1, 4).transpose(0, 2, 1, 3)
    p = cp @ c[:, None].transpose(0, 1, 3, 2)
    ar = np.arange(big_m)
    p[:, :, ar, ar] = _INF
    pad = ar[None, :] >= counts[:, None]  # (B, M)
    if pad.any():
        u = np.where(pad[:, None, :], _INF, u)
        p = np.where(pad[:, None, :, None] | pad[:, None, None, :], _INF, p)
    return _Batch(big_m, counts, u, p)


def _edge(msgs: dict, p: str, q: str):
    if (p, q) in msgs:
        return msgs[(p, q)]
    if (q, p) in msgs:
        return msgs[(q, p)].swapaxes(1, 2)
    return None


def _add_edge(msgs: dict, p: str, q: str, v: np.ndarray) -> None:
    if (q, p) in msgs:
        msgs[(q, p)] = msgs[(q, p)] + v.swapaxes(1, 2)
    elif (p, q) in msgs:
        msgs[(p, q)] = msgs[(p, q)] + v
    else:
        msgs[(p, q)] = v


def _dp_full(stack: _Stack, batch: _Batch, pen: dict) -> tuple[np.ndarray, dict]:
    """The DP when every part takes a candidate: a few numpy calls per stage for the whole batch.

    Stage message: min_a [T_ab(a, b) + T_ac(a, c)] + T_bc(b, c), with T_ab = U_i + P_ij + messages
    on (i, j), T_ac = P_ik + messages on (i, k), T_bc = U_j + U_k + P_jk + const. The argmin is
    not stored: backtracking recomputes it in O(m) for the one (b, c) it needs.
    """
    p01, u0, p12, u1, u2, p02, const = stack.fold
    u, p = batch.u, batch.p
    t_ab_all = p[:, p01] + u[:, u0][:, :, :, None]
    t_ac_all = p[:, p02]
    t_bc_all = p[:, p12] + u[:, u1][:, :, :, None] + u[:, u2][:, :, None, :] + const[None, :, None, None]
    msgs: dict = {}
    saved = []
    last = len(stack.stages) - 1
    for s_i, st in enumerate(stack.stages):
        i, j, kk = st.parts
        t_ab, t_ac, t_bc = t_ab_all[:, s_i], t_ac_all[:, s_i], t_bc_all[:, s_i]
        e = _edge(msgs, i, j)
        if e is not None:
            t_ab = t_ab + e
        if i in pen:
            t_ab = t_ab + pen[i][:, :, None]
        e = _edge(msgs, i, kk)
        if e is not None:
            t_ac = t_ac + e
        if s_i == last:
            e = _edge(msgs, j, kk)
            if e is not None:
                t_bc = t_bc + e
            if j in pen:
                t_bc = t_bc + pen[j][:, :, None]
            if kk in pen:
                t_bc = t_bc + pen[kk][:, None, :]
            block = t_ab[:, :, :, None] + t_ac[:, :, None, :]
            block += t_bc[:, None, :, :]
            flat = block.reshape(len(block), -1).argmin(axis=1)
            cost = block.reshape(len(block), -1)[np.arange(len(block)), flat]
            states = np.unravel_index(flat, block.shape[1:])
            break
        v = (t_ab[:, :, :, None] + t_ac[:, :, None, :]).min(axis=1)
        v += t_bc
        _add_edge(msgs, j, kk, v)
        saved.append((st.parts, t_ab, t_ac))
    assign = dict(zip(stack.stages[-1].parts, states))
    rows = np.arange(len(cost))
    for (i, j, kk), t_ab, t_ac in reversed(saved):
        assign[i] = (t_ab[rows, :, assign[j]] + t_ac[rows, :, assign[kk]]).argmin(axis=1)
    return cost, assign


def _dp_missing(stack: _Stack, batch: _Batch, pen: dict) -> tuple[np.ndarray, dict]:
    """The DP with a "missing" state (index M) per part: the 8 presence patterns as blocks."""
    m = batch.m
    bsz = len(batch.counts)
    k = m + 1
    u_all, p_all = batch.u, batch.p
    full_sl, miss_sl = slice(0, m), slice(m, m + 1)
    none1 = np.zeros((bsz, 1))
    msgs: dict = {}
    saved = []
    last = len(stack.stages) - 1
    best_cost = np.full(bsz, _INF)
    best_states = np.full((bsz, 3), m)
    rows = np.arange(bsz)
    for s_i, st in enumerate(stack.stages):
        i, j, kk = st.parts
        final = s_i == last
        e_ij, e_ik = _edge(msgs, i, j), _edge(msgs, i, kk)
        e_jk = _edge(msgs, j, kk) if final else None
        pen_i, pen_j, pen_k = pen.get(i), pen.get(j) if final else None, pen.get(kk) if final else None
        pieces = {}
        out = np.full((bsz, k, k), _INF)
        for pattern in PATTERNS:
            pa, pb, pc = pattern
            if m == 0 and (pa or pb or pc):
                continue
            ucols, pcols, const = st.terms[pattern]
            sa, sb, sc = (full_sl if x else miss_sl for x in pattern)
            la, lb, lc = (m if x else 1 for x in pattern)
            ua = u_all[:, ucols[0]] if pa else none1
            ub = u_all[:, ucols[1]] if pb else none1
            uc = u_all[:, ucols[2]] if pc else none1
            if pen_i is not None:
                ua = ua + pen_i[:, sa]
            if pen_j is not None:
                ub = ub + pen_j[:, sb]
            if pen_k is not None:
                uc = uc + pen_k[:, sc]
            t_ab = np.broadcast_to(ua[:, :, None], (bsz, la, lb))
            if pa and pb:
                t_ab = t_ab + p_all[:, pcols[(0, 1)]]
            if e_ij is not None:
                t_ab = t_ab + e_ij[:, sa, sb]
            t_ac = p_all[:, pcols[(0, 2)]] if pa and pc else np.zeros((bsz, la, lc))
            if e_ik is not None:
                t_ac = t_ac + e_ik[:, sa, sc]
            t_bc = (ub + const)[:, :, None] + uc[:, None, :]
            if pb and pc:
                t_bc = t_bc + p_all[:, pcols[(1, 2)]]
            if e_jk is not None:
                t_bc = t_bc + e_jk[:, sb, sc]
            pieces[pattern] = (t_ab, t_ac, t_bc)
            if final:
                block = t_ab[:, :, :, None] + t_ac[:, :, None, :]
                block += t_bc[:, None, :, :]
                flat = block.reshape(bsz, -1).argmin(axis=1)
                val = block.reshape(bsz, -1)[rows, flat]
                idx = np.stack(np.unravel_index(flat, block.shape[1:]), 1)
                idx = np.where(np.array(pattern)[None, :], idx, m)
                better = val < best_cost
                best_cost = np.where(better, val, best_cost)
                best_states = np.where(better[:, None], idx, best_states)
                continue
            if pa:
                v = (t_ab[:, :, :, None] + t_ac[:, :, None, :]).min(axis=1)
                v += t_bc
            else:
                v = t_ab[:, 0, :, None] + t_ac[:, 0, None, :] + t_bc
            out[:, sb, sc] = np.minimum(out[:, sb, sc], v)
        if not final:
            _add_edge(msgs, j, kk, out)
            saved.append((st.parts, pieces))
    assign = dict(zip(stack.stages[-1].parts, best_states.T))
    for (i, j, kk), pieces in reversed(saved):
        b, cc = assign[j], assign[kk]
        pb, pc = b < m, cc < m
        bi, ci = np.where(pb, b, 0), np.where(pc, cc, 0)
        choice_v = np.full(bsz, _INF)
        choice_s = np.full(bsz, m)
        for (pa, qb, qc), (t_ab, t_ac, t_bc) in pieces.items():
            sel = np.flatnonzero((pb == qb) & (pc == qc))
            if not len(sel):
                continue
            vals = t_ab[sel, :, bi[sel]] + t_ac[sel, :, ci[sel]] + t_bc[sel, bi[sel], ci[sel]][:, None]
            a = vals.argmin(axis=1)
            v = vals[np.arange(len(sel)), a]
            better = v < choice_v[sel]
            choice_v[sel] = np.where(better, v, choice_v[sel])
            choice_s[sel] = np.where(better, a if pa else m, choice_s[sel])
        assign[i] = choice_s
    return best_cost, assign


def _run(cm: CompiledModel, batch: _Batch, allow_missing: bool, pen: dict | None = None) -> list[FrameResult]:
    stack = cm.stacks[allow_missing]
    cost, assign = (_dp_missing if allow_missing else _dp_full)(stack, batch, pen or {})
    out = []
    for b in range(len(cost)):
        a = {p: (int(v[b]) if int(v[b]) < batch.counts[b] else -1) for p, v in assign.items()}
        out.append(FrameResult(a, float(cost[b])))
    return out


def _penalties(forbid: dict, k: int, base: dict | None = None) -> dict:
    """Per-part cost rows (1, k) to add to the DP: +inf for forbidden candidates, plus ``base``."""
    pen = {p: v.copy() for p, v in (base or {}).items()}
    for part, cs in forbid.items():
        v = pen.get(part)
        if v is None:
            v = pen[part] = np.zeros((1, k))
        v[0, list(cs)] = _INF
    return pen


def _prior_rows(cm: CompiledModel, priors: list, m: int, k: int) -> dict | None:
    """Stack per-frame priors (part -> (m_f + 1,) added costs, the last for "missing") into
    (B, k) rows per part; None if there are none. Without the missing state (k = m) the last
    entry is dropped."""
    if all(p is None for p in priors):
        return None
    out = {}
    for part in cm.parts:
        if any(p is not None and part in p for p in priors):
            rows = np.zeros((len(priors), k))
            for b, pr in enumerate(priors):
                if pr is not None and part in pr:
                    v = pr[part]
                    rows[b, :len(v) - 1] = v[:-1]
                    if k > m:
                        rows[b, m] = v[-1]
            out[part] = rows
    return out


def dp_frame(cm: CompiledModel, cands: np.ndarray, *, allow_missing: bool = False,
             forbid: dict | None = None) -> FrameResult:
    """The DP on one frame, with distinctness inside triangles only (the relaxation).

    Parameters
    ----------
    cm : CompiledModel
    cands : ndarray (m, 4) of (x, y, vx, vy)
    allow_missing : bool
        Add the "missing" state for every part.
    forbid : dict part -> candidate indices that part may not take.
    """
    batch = batch_tables(cm.stacks[allow_missing], [np.asarray(cands, float).reshape(-1, 4)])
    return _solve_one(cm, batch, allow_missing, forbid)


def _solve_one(cm, batch, allow_missing, forbid, base=None):
    k = batch.m + 1 if allow_missing else batch.m
    res = _run(cm, batch, allow_missing, _penalties(forbid or {}, k, base))[0]
    if not np.isfinite(res.cost):
        raise BiomotionError("no feasible labelling (fewer candidates than parts; use allow_missing)",
                             params=("allow_missing",))
    return res


def _conflict(assign: dict) -> tuple[list[str], int] | None:
    """The parts sharing the most-shared candidate, or None if every candidate is used once."""
    users: dict = {}
    for p, c in assign.items():
        if c >= 0:
            users.setdefault(c, []).append(p)
    shared = [(len(ps), c, ps) for c, ps in users.items() if len(ps) > 1]
    if not shared:
        return None
    _, c, ps = max(shared)
    return ps, c


def _branch_and_bound(cm, batch: _Batch, root: FrameResult, allow_missing: bool, max_nodes: int,
                      base: dict | None = None) -> FrameResult:
    """Best-first search until the labelling gives each candidate to at most one part.

    A node whose relaxed optimum gives candidate c to parts p_1..p_r has r children: in child k
    only p_k may take c. Every feasible labelling lies in some child, and a child's DP optimum is
    a lower bound on its labellings, so the first distinct optimum popped is the global one.
    """
    def children(forbid, res):
        parts, cand = _conflict(res.assignment)
        out = []
        for keep in parts:
            f = {q: set(v) for q, v in forbid.items()}
            for p in parts:
                if p != keep:
                    f.setdefault(p, set()).add(cand)
            try:
                out.append((f, _solve_one(cm, batch, allow_missing, f, base)))
            except BiomotionError:
                continue
        return out

    heap = [(root.cost, 0, {}, root)]
    counter, nodes = 1, 1
    while heap:
        cost, _, forbid, res = heapq.heappop(heap)
        if _conflict(res.assignment) is None:
            res.nodes = nodes
            return res
        if nodes >= max_nodes:
            # Out of budget: dive greedily from the best open node (always the cheapest child)
            # to a distinct labelling; it is feasible but not proven optimal. The dive has a
            # budget of its own; past it, each shared candidate stays with one part and (with
            # the missing state) the others are labelled missing, so no frame costs more than
            # about 2·max_nodes DP runs and no candidate is given to two parts.
            while _conflict(res.assignment) is not None and nodes < 2 * max_nodes:
                kids = children(forbid, res)
                nodes += len(kids)
                if not kids:
                    break
                forbid, res = min(kids, key=lambda fr: fr[1].cost)
            if allow_missing and _conflict(res.assignment) is not None:
                seen: set = set()
                assign = {}
                for p, c in res.assignment.items():
                    assign[p] = -1 if (c >= 0 and c in seen) else c
                    if c >= 0:
                        seen.add(c)
                res = FrameResult(assign, res.cost, nodes, False, True)
            res.exact = False
            res.nodes = nodes
            return res
        for f, child in children(forbid, res):
            nodes += 1
            heapq.heappush(heap, (child.cost, counter, f, child))
            counter += 1
    root.exact, root.nodes = False, nodes
    return root


def frame_batches(counts: np.ndarray, which: np.ndarray | None = None, *, batch_size: int | None = None):
    """Yield index arrays of frames to solve together: sorted by candidate count, each batch
    about 2^18 (m+1)³ cells (so it stays in cache) unless ``batch_size`` is given.

    ``counts`` (F,) candidates per frame; ``which`` the frame indices to batch (default all).
    """
    which = np.arange(len(counts)) if which is None else np.asarray(which)
    order = which[np.argsort(counts[which], kind="stable")]
    start = 0
    while start < len(order):
        size = batch_size or max(1, min(256, 2 ** 18 // (counts[order[start]] + 2) ** 3))
        yield order[start:start + size]
        start += size


def solve_frames(cm: CompiledModel, frames: list, *, allow_missing: bool = False, batch_size: int | None = None,
                 max_nodes: int = 200, priors: list | None = None) -> list[FrameResult]:
    """Globally optimal labelling of each frame (every candidate used at most once).

    Frames are solved in batches (similar candidate counts together, padded); by default a batch
    holds about 2^18 (m+1)³ cells, so it stays in cache. Where the DP's
    relaxed optimum gives one candidate to several parts, a best-first branch and bound ("only
    p_k may take c") re-runs the DP until the best labelling is distinct; past ``max_nodes`` DP
    runs it dives greedily to a distinct labelling and marks the frame ``exact=False``.
    A frame with fewer candidates than parts and no missing state is returned infeasible.

    ``priors``, when given, holds for each frame None or a dict part -> (m_f + 1,) costs (nats)
    added when that part takes each candidate, the last when it is missing (the temporal
    labeller's priors); the results' costs include them.
    """
    n_parts = len(cm.parts)
    results: list = [None] * len(frames)
    counts = np.array([len(f) for f in frames], dtype=int)
    ok = np.flatnonzero(counts >= n_parts) if not allow_missing else np.arange(len(frames))
    for b in np.setdiff1d(np.arange(len(frames)), ok):
        results[b] = FrameResult({p: -1 for p in cm.parts}, _INF, 0, True, False)
    for idx in frame_batches(counts, ok, batch_size=batch_size):
        batch = batch_tables(cm.stacks[allow_missing], [np.asarray(frames[b], float).reshape(-1, 4) for b in idx])
        k = batch.m + 1 if allow_missing else batch.m
        pen = None if priors is None else _prior_rows(cm, [priors[b] for b in idx], batch.m, k)
        for pos, res in enumerate(_run(cm, batch, allow_missing, pen)):
            if _conflict(res.assignment) is not None:
                base = None if pen is None else {p: v[pos:pos + 1] for p, v in pen.items()}
                res = _branch_and_bound(cm, batch.take(pos), res, allow_missing, max_nodes, base)
            results[idx[pos]] = res
    return results


def solve_frame(cm: CompiledModel, cands: np.ndarray, *, allow_missing: bool = False,
                max_nodes: int = 200) -> FrameResult:
    """Globally optimal labelling of one frame; raises `BiomotionError` when infeasible."""
    res = solve_frames(cm, [cands], allow_missing=allow_missing, batch_size=1, max_nodes=max_nodes)[0]
    if not res.feasible:
        raise BiomotionError(f"{len(cands)} candidates for {len(cm.parts)} parts: cannot label without allow_missing",
                             params=("allow_missing",))
    return res
