"""The DP kernels: the relaxed optimum of a batch of frames (numpy), and of one frame (numba).

The DP eliminates the free part of each stage (free | a, b) in the graph's order
(paper §3, eqs. 6–7):

    msg_ab(b, c) = min_a [ stage_cost(a, b, c) + E_{free,a}(a, b) + E_{free,b}(a, c) ],

adds the message to the edge (a, b), then minimises the final triangle and backtracks: O(N·m³)
for N parts and m candidates (+1 "missing" state). A candidate may not take two parts of one
triangle (+inf on the pair tables' diagonals); across the graph distinctness is not enforced,
so the optimum is a lower bound on the best distinct labelling (`biomotion.label.search`).

* `batch_tables` builds the unary (B, n_u, M) and pair (B, n_p, M, M) tables of a batch of frames
  from the compiled quadratic terms (`biomotion.label.compiled`); no (m, m, m, 10) array is
  ever built.
* `dp_batch` (`_dp_full`, `_dp_missing`) runs the DP on the whole batch with a few numpy calls
  per stage and presence pattern: the reference implementation, which the tests hold the
  compiled kernel to.
* `frame_tables` and `dp_single` do the same for one frame in compiled code (numba): what the
  labeller runs. Every part runs over the states its penalty allows only (+inf forbids), in
  every stage it is in, so a part the search forces onto one candidate costs O(m²) at its
  stage instead of O(m³), and parts the search has pruned to a few candidates cost a few; a
  part that allows more than three quarters of its states runs over all of them (the loops
  over every state in order vectorise; a forbidden state costs +inf at the stage that adds
  the part's penalty, its elimination or the final one, so no labelling through it is ever
  the minimum: the same numbers).
  Every inner loop runs contiguously over the free part's states: the pair tables of a
  stage's (free, ·) pairs are stored with the free part last and each message slot is kept in
  both orientations, and the inner minimum is LLVM's ``minnum`` (`_fmin`), which vectorises
  (Python's ``min`` compiles to a compare and a select, which LLVM does not vectorise as a
  reduction). At m = 32 candidates with the missing state (a frame of the default model's
  component, one sitting, 2026-12-18, min of 25 runs): tables 0.17 → 0.075 ms, the DP 0.52 →
  0.37 ms, `min_marginals` 1.33 → 0.95 ms, the same numbers bit for bit; the batched numpy
  path takes 3.7 ms a frame. The stage's minimum over the free part is then taken for four
  states of the edge's second part at once (each row entry read once for four independent
  minima): the DP 0.62 → 0.52 ms on the same kind of frame (a slower sitting, medians of 12
  alternating rounds, 2026-12-18), the same numbers bit for bit.
  The forward pass no longer records which presence pattern gave each minimum (an int64 per
  stage and state pair, written in the innermost loop, which kept that loop from
  vectorising): the edge states (b, c) fix the edge parts' presence, so only the free part's
  is open, and the backtracking computes both numbers again for the one (b, c) of each stage
  it visits (the same sums in the same order, ties to the pattern the forward pass met
  first). Where a part's states are every real one in order, the
  inner loops index by the loop counter itself (numba cannot know that a state read from a
  list is ≥ 0, so it adds Python's wraparound of negative indices to every access, and that
  kept the loops scalar). Message slots are stored on their first write instead of zeroed and
  added to. One sitting, 2026-12-22, old and new alternating, min of 7 × 200 runs of
  `dp_single` on one frame (a walker seen at 90° by the default model's component there, with
  m − 16 spurious points): with the missing state at m = 16 / 32 / 64 93 / 253 / 1127 →
  82 / 181 / 745 µs, without it 36 / 120 / 628 → 31 / 91 / 501 µs; `min_marginals` at m = 32
  775 → 688 µs; the same costs, states and min-marginals bit for bit on 1,920 DP runs (m from
  16 to 48, person and clutter frames, the eight components, random added costs and
  forbidden states). A part with a few states forbidden, as every part but one has in the
  search's children (one candidate forbidden to all parts but the one that keeps it), then
  ran the scalar loops over its list: running such a part over all its states took that DP
  run from 239 to 185 µs at m = 32 and from 972 to 757 µs at m = 64 (the same sitting), with
  the same numbers.
  The forward pass and the backtracking call no compiled function that takes an array and
  take no array views inside their stage and pattern loops (2026-12-24): numba counts the
  references of every array passed to a function or viewed, each a call into its runtime, and
  at about 250 of them per stage and pattern those calls cost as much as a small pattern's
  work (a DP run at m = 1 took 45 µs, 2.6 µs of it outside the pattern loop). So the free
  part's terms and the stage's minima are written out in `_forward`, each part's states for
  both presences are read from one table (`_state_table`), both orientations of the message
  slots are one array, each slot is stored only in the orientation the stage that reads it
  reads, the loops that build the free part's terms are unswitched on which terms a pattern
  has, and a free part with one state (missing) takes its single sum without a minimum. The
  tables' unary terms and the pair tables' row products run along the candidates (before, each
  candidate's 4 × 4 product was a chain of dependent adds), and the positions are centred in
  compiled code. One sitting, old and new alternating, min of 7 × 200 runs on one frame as
  above (`frame_tables` with its Python wrapper): with the missing state at m = 16 / 32 / 64 the
  DP 85 / 188 / 767 → 43 / 132 / 647 µs and the tables 41 / 84 / 197 → 26 / 56 / 141 µs,
  without it the DP 33 / 93 / 507 → 20 / 74 / 465 µs; `min_marginals` at m = 32 713 → 669 µs.
  The same tables, costs, states and min-marginals bit for bit on 2,400 frames (m from 1 to
  48, the eight components, with and without the missing state, random added costs,
  forbidden and forced states) and on 600 DP runs recorded from the labeller
  (`benchmarks/bench_label.py`'s mixed video: 213 → 163 µs a run on average).
* `min_marginals`: for every part and state the least relaxed cost of a labelling giving the
  part that state (a forward pass that keeps each stage's message, then a backward pass that
  gives each stage the cost of the rest of the graph: the least total cost of each state of
  its edge, found by the stage that reads it, less its own message), about two DP runs; the
  search prunes with it (`biomotion.label.search`).

Both take ``pen``: per-part added costs over the candidates (+inf forbids), the last column for
"missing".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from .compiled import _Stack
from .features import PATTERNS

__all__ = ["batch_tables", "frame_tables", "dp_batch", "dp_single", "min_marginals"]

_INF = np.inf


#: A state read from a list, ANDed with this, is the same number (states are >= 0), and numba
#: then knows it is not negative: without it every array access through it carries Python's
#: wraparound of negative indices (a compare and a select), which keeps the loop scalar.
_NONNEG = 0x7FFFFFFFFFFFFFFF


@intrinsic
def _fmin(typingctx, a, b):  # pragma: no cover - compiled
    """min(a, b) of two float64 as LLVM's ``minnum`` (no NaNs: the tables hold finite values and
    +inf only). Python's ``min`` compiles to a compare and a select, which LLVM does not
    vectorise as a reduction; ``minnum`` with no-NaN flags it does (AVX2: four lanes), and a
    minimum is the same whichever order it is taken in."""
    if a != types.float64 or b != types.float64:
        return None

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.minnum", [d], ir.FunctionType(d, [d, d]))
        return builder.call(fn, args, fastmath=("nnan", "nsz"))

    return types.float64(types.float64, types.float64), codegen


@dataclass
class _Batch:
    """Tables of a batch of B frames padded to M candidates (padding costs +inf)."""

    m: int
    counts: np.ndarray   # (B,) real candidates per frame
    u: np.ndarray        # (B, n_u, M)
    p: np.ndarray        # (B, n_p, M, M)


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


def dp_batch(stack: _Stack, batch: _Batch, pen: dict, *, allow_missing: bool) -> tuple[np.ndarray, dict]:
    """Relaxed optimum of every frame of ``batch``: costs (B,) and part -> (B,) states (M = missing).

    ``pen``: part -> (B, k) added costs (k = M + 1 with the missing state, else M).
    """
    return (_dp_missing if allow_missing else _dp_full)(stack, batch, pen)


@njit(cache=True, nogil=True)
def _tables(cands, qu, gu, qp, free_last):  # pragma: no cover - compiled
    """Unary (n_u, m) and pair (n_p, m, m) tables of one frame's centred candidates (m, 4); a
    pair table marked in ``free_last`` (a stage's (free, ·) pair, `KernelLayout.free_last`) is
    stored transposed, p[r, b, a] for the free part's candidate a, so that the DP reads it along
    a. Each entry is the same sum of the same products either way, and each sum runs in the
    same order whichever loop runs innermost: the loops run along the candidates (``ct``, the
    coordinates as rows), so the candidates' sums proceed side by side.

    ``cands`` (m, 4) is not changed: its positions are centred on a copy, by their mean as
    numpy's ``np.add.reduce(c[:, :2], axis=0) / m`` takes it (the rows summed in order)."""
    m = cands.shape[0]
    c = cands.copy()
    if m:
        for x in range(2):
            t = c[0, x]
            for a in range(1, m):
                t += c[a, x]
            t /= m
            for a in range(m):
                c[a, x] -= t
    n_u, n_p = gu.shape[1], qp.shape[1] // 4
    ct = np.empty((4, m))  # the candidates' coordinates as rows: the inner loops run contiguously
    for x in range(4):
        for b in range(m):
            ct[x, b] = c[b, x]
    u = np.empty((n_u, m))
    w = np.empty(m)
    for r in range(n_u):  # u[r, a] = sum_x c_ax (0.5 sum_y Q_xy c_ay + g_x), each sum in that order
        for a in range(m):
            u[r, a] = 0.0
        for x in range(4):
            for a in range(m):
                w[a] = 0.0
            for y in range(4):
                q = qu[x, 4 * r + y]
                for a in range(m):
                    w[a] += q * ct[y, a]
            g = gu[x, r]
            for a in range(m):
                u[r, a] += ct[x, a] * (0.5 * w[a] + g)
    p = np.empty((n_p, m, m))
    cq = np.empty((4, m))  # cq[y, a] = (c_a^T Q_r)_y
    for r in range(n_p):
        for y in range(4):
            for a in range(m):
                cq[y, a] = 0.0
            for x in range(4):
                q = qp[x, 4 * r + y]
                for a in range(m):
                    cq[y, a] += ct[x, a] * q
        if free_last[r]:  # p[r, b, a] = (c_a^T Q_r) c_b
            for b in range(m):
                d0, d1, d2, d3 = c[b, 0], c[b, 1], c[b, 2], c[b, 3]
                for a in range(m):
                    p[r, b, a] = cq[0, a] * d0 + cq[1, a] * d1 + cq[2, a] * d2 + cq[3, a] * d3
                p[r, b, b] = np.inf
        else:  # p[r, a, b] = (c_a^T Q_r) c_b
            for a in range(m):
                q0, q1, q2, q3 = cq[0, a], cq[1, a], cq[2, a], cq[3, a]
                for b in range(m):
                    p[r, a, b] = q0 * ct[0, b] + q1 * ct[1, b] + q2 * ct[2, b] + q3 * ct[3, b]
                p[r, a, a] = np.inf
    return u, p


@njit(cache=True, nogil=True)
def _edge_terms(out, lst, cnt, init, p, r, has_p, msgs, q, has_e, alist, na):  # pragma: no cover - compiled
    """out[b, n] = init[n] + p[r, b, a] + msgs[q, b, a] (each added when present) for the first
    ``cnt`` states b of ``lst`` and the free part's states a = alist[n], n < na; the reads run
    along a, contiguously when alist is every real state in order."""
    dense = na == p.shape[2] and alist[0] == 0
    for y in range(cnt):
        b = lst[y]
        for n in range(na):
            a = n if dense else alist[n] & _NONNEG  # masked: known >= 0, so no wraparound
            v = init[n]
            if has_p:
                v += p[r, b, a]
            if has_e:
                v += msgs[q, b, a]
            out[b, n] = v


@njit(cache=True, nogil=True)
def _free_terms(row, col, u, p, pen, msg, msgt, s, g, i, ucol, pcol, edge, flip, alist, na, blist, nb, clist,
                nc, own):  # pragma: no cover - compiled
    """Stage s, pattern g: row[b, n] = the free part i's own terms at its state a = alist[n]
    and those it shares with the neighbour b (penalty, unary table, pair table, message),
    col[c, n] those it shares with c; for the first na, nb, nc states of the lists. The forward
    pass and the backtracking both read these, so the backtracking's argmin sees exactly the
    sums the minimum was taken over.

    Every term is read along the free part's states, contiguously (`_edge_terms`): a pair table
    with the free part holds it last (p[r, b, a], `_tables`), and each message slot is read
    from the orientation (``msg`` or its transpose ``msgt``) that holds the free part last. The
    terms are added in the same order as one by one (penalty, unary, pair, message), so the
    sums are the same numbers. ``own`` is a (2, ≥ na) scratch whose second row is zeros."""
    u0, p01, p02 = ucol[s, g, 0], pcol[s, g, 0], pcol[s, g, 1]
    e0, e1 = edge[s, 0], edge[s, 1]
    for n in range(na):
        a = alist[n] & _NONNEG
        v = pen[i, a]
        if u0 >= 0:
            v += u[u0, a]
        own[0, n] = v
    _edge_terms(row, blist, nb, own[0], p, max(p01, 0), p01 >= 0, msg if flip[s, 0] else msgt, max(e0, 0), e0 >= 0,
                alist, na)
    _edge_terms(col, clist, nc, own[1], p, max(p02, 0), p02 >= 0, msg if flip[s, 1] else msgt, max(e1, 0), e1 >= 0,
                alist, na)


@njit(cache=True, nogil=True)
def _allowed_states(pen, m, missing):  # pragma: no cover - compiled
    """Each part's real states its penalty allows (+inf forbids), in order: (lists (n, m),
    their lengths (n,), whether "missing" is allowed (n,)). A part that allows more than three
    quarters of its states gets all of them: the loops over every state in order vectorise,
    and the forbidden ones cost +inf where the part's penalty is added, so the optimum is the
    same number (the module docstring)."""
    n = pen.shape[0]
    real = np.empty((n, max(m, 1)), dtype=np.int64)
    n_real = np.zeros(n, dtype=np.int64)
    miss_ok = np.zeros(n, dtype=np.bool_)
    for q in range(n):
        cnt = 0
        for x in range(m):
            if pen[q, x] < np.inf:
                real[q, cnt] = x
                cnt += 1
        if m > cnt > 3 * m // 4:  # most states allowed: all of them, in order (the module docstring)
            for x in range(m):
                real[q, x] = x
            cnt = m
        n_real[q] = cnt
        miss_ok[q] = missing and pen[q, m] < np.inf
    return real, n_real, miss_ok


@njit(cache=True, nogil=True)
def _states_of(q, present, real, n_real, miss_ok, mlist):  # pragma: no cover - compiled
    """The states part q may take in a pattern where it is present (real ones) or not (missing)."""
    if present:
        return real[q], n_real[q]
    return mlist, 1 if miss_ok[q] else 0


@njit(cache=True, nogil=True)
def _stage_ranges(g, m, k):  # pragma: no cover - compiled
    """The state ranges of the free part and the edge parts in presence pattern g."""
    pa, pb, pc = g >= 4, (g >> 1) & 1 == 1, g & 1 == 1
    a_lo, a_hi = (0, m) if pa else (m, m + 1)
    b_lo, b_hi = (0, m) if pb else (m, m + 1)
    c_lo, c_hi = (0, m) if pc else (m, m + 1)
    ok = not (a_hi > k or b_hi > k or c_hi > k or a_lo >= a_hi or b_lo >= b_hi or c_lo >= c_hi)
    return ok, a_lo, a_hi, b_lo, b_hi, c_lo, c_hi


@njit(cache=True, nogil=True)
def _state_table(real, n_real, miss_ok, m):  # pragma: no cover - compiled
    """`_allowed_states` as one table: lists[q, 1, :cnts[q, 1]] the real states part q may take,
    lists[q, 0, 0] = m ("missing", allowed when cnts[q, 0] is 1)."""
    n_parts = real.shape[0]
    lists = np.empty((n_parts, 2, max(m, 1)), dtype=np.int64)
    cnts = np.zeros((n_parts, 2), dtype=np.int64)
    for q in range(n_parts):
        for x in range(n_real[q]):
            lists[q, 1, x] = real[q, x]
        cnts[q, 1] = n_real[q]
        lists[q, 0, 0] = m
        cnts[q, 0] = 1 if miss_ok[q] else 0
    return lists, cnts


# fastmath: no NaNs (the tables are finite; +inf, which forbids, is kept) and no signed zeros;
# the inner min over the free part is `_fmin`, which vectorises; no reassociation, so every sum
# is the same as without it and the argmin recomputed in the backtracking finds the same candidate
@njit(cache=True, nogil=True, fastmath={"nnan", "nsz"})
def _forward(u, p, pen, parts, ucol, pcol, const, edge, flip, n_slots, missing, lists, cnts,
             news, row, col):  # pragma: no cover - compiled
    """The DP's forward pass: for each stage and presence pattern, row[b, a] holds the free
    part's own terms and those it shares with b, col[c, a] those it shares with c; the stage's
    message is min_a row + col plus the (b, c) terms, and it is added to the
    stage's output slot (and kept in news[s] when ``news`` has a row per stage; with one row it
    is a scratch); the final stage's minimum is returned as (cost, pattern, b, c), with the
    message slots (``msgs[0]``, and its transpose ``msgs[1]``; each slot is stored only in the
    orientation its reader reads). Each part runs over the states its penalty allows only
    (``lists``, ``cnts``: `_state_table`). Which pattern gave each minimum is not kept: the
    (b, c) states fix the edge parts' presence, so only the free part's is open, and the
    backtracking computes both numbers again for the one (b, c) it needs (`_single`).

    The stage and pattern loops call no compiled function that takes an array, and take no
    array views: numba counts references to an array passed to a function or viewed, with a
    call into its runtime each time, and those calls (about 250 per stage and pattern) cost as
    much as the work of a small pattern. So the free part's terms (as `_free_terms` builds them
    for `_min_marginals`) and the stage's minima are written out here, and the states of each
    part and presence are read from one table. The sums are the same, in the same order."""
    m = u.shape[1]
    k = m + 1 if missing else m
    n_st = parts.shape[0]
    n_parts = pen.shape[0]
    msgs = np.empty((2, n_slots, k, k))  # [0]: msg, [1]: msgt; each slot is written before the stage that reads it
    written = np.zeros(n_slots, dtype=np.bool_)
    need = np.zeros(n_slots, dtype=np.int64)  # bit o: a stage reads the slot in orientation o (msgs[o])
    for s in range(n_st):
        for pos in range(2):
            if edge[s, pos] >= 0:
                need[edge[s, pos]] |= 1 if flip[s, pos] else 2
    if edge[n_st - 1, 2] >= 0:  # the final stage reads its (b, c) slot from msgs[0]
        need[edge[n_st - 1, 2]] |= 1
    own0 = np.empty(k)  # the free part's own terms
    acc = np.empty(k)
    best_cost = np.inf
    bg, bb, bc = -1, -1, -1
    for s in range(n_st):
        i, j, kk = parts[s, 0], parts[s, 1], parts[s, 2]
        final = s == n_st - 1
        e0, e1, e2 = edge[s, 0], edge[s, 1], edge[s, 2]
        o0 = 0 if flip[s, 0] else 1  # the orientation whose slot holds the free part last
        o1 = 0 if flip[s, 1] else 1
        out_slot = -1 if final else e2
        new = news[s if news.shape[0] > 1 else 0]
        new[:, :] = np.inf
        for g in range(8):
            cst = const[s, g]
            if not np.isfinite(cst):
                continue
            if not _stage_ranges(g, m, k)[0]:
                continue
            ia, ib, ic = 1 if g >= 4 else 0, (g >> 1) & 1, g & 1
            na, nb, nc = cnts[i, ia], cnts[j, ib], cnts[kk, ic]
            if na == 0 or nb == 0 or nc == 0:
                continue
            u0, u1, u2 = ucol[s, g, 0], ucol[s, g, 1], ucol[s, g, 2]
            p01, p02, p12 = pcol[s, g, 0], pcol[s, g, 1], pcol[s, g, 2]
            dense_a = ia == 1 and na == m  # every real state in order: a = n
            for n in range(na):
                a = lists[i, ia, n] & _NONNEG
                v = pen[i, a]
                if u0 >= 0:
                    v += u[u0, a]
                own0[n] = v
            # row[b, n]: the free part's own terms + p[p01, b, a] + the (free, b) slot; col[c, n]: 0 + p[p02, c, a]
            # + the (free, c) slot (each loop along n contiguous where a = n)
            hp, he, r, q = p01 >= 0, e0 >= 0, max(p01, 0), max(e0, 0)
            for y in range(nb):
                b = lists[j, ib, y] & _NONNEG
                if dense_a and hp and he:
                    for n in range(m):
                        row[b, n] = own0[n] + p[r, b, n] + msgs[o0, q, b, n]
                elif dense_a and hp:
                    for n in range(m):
                        row[b, n] = own0[n] + p[r, b, n]
                elif dense_a and he:
                    for n in range(m):
                        row[b, n] = own0[n] + msgs[o0, q, b, n]
                else:
                    for n in range(na):
                        a = lists[i, ia, n] & _NONNEG
                        v = own0[n]
                        if hp:
                            v += p[r, b, a]
                        if he:
                            v += msgs[o0, q, b, a]
                        row[b, n] = v
            hp, he, r, q = p02 >= 0, e1 >= 0, max(p02, 0), max(e1, 0)
            for y in range(nc):
                b = lists[kk, ic, y] & _NONNEG
                if dense_a and hp and he:
                    for n in range(m):
                        col[b, n] = 0.0 + p[r, b, n] + msgs[o1, q, b, n]
                elif dense_a and hp:
                    for n in range(m):
                        col[b, n] = 0.0 + p[r, b, n]
                elif dense_a and he:
                    for n in range(m):
                        col[b, n] = 0.0 + msgs[o1, q, b, n]
                else:
                    for n in range(na):
                        a = lists[i, ia, n] & _NONNEG
                        v = 0.0
                        if hp:
                            v += p[r, b, a]
                        if he:
                            v += msgs[o1, q, b, a]
                        col[b, n] = v
            dense_c = ic == 1 and nc == m
            for y in range(nb):
                b = lists[j, ib, y] & _NONNEG
                ub = cst
                if u1 >= 0:
                    ub += u[u1, b]
                if final:
                    ub += pen[j, b]
                if not ub < np.inf:
                    continue
                # acc[z] = min_n row[b, n] + col[c_z, n]: four c at a time, each row[b, n] read
                # once for four independent minima, each vectorised along n (`_fmin`); with
                # one free state the sum itself (min(x, inf) = x)
                if na == 1:
                    r0 = row[b, 0]
                    for z in range(nc):
                        acc[z] = r0 + col[lists[kk, ic, z] & _NONNEG, 0]
                else:
                    z = 0
                    while z + 4 <= nc:
                        c0 = lists[kk, ic, z] & _NONNEG
                        c1 = lists[kk, ic, z + 1] & _NONNEG
                        c2 = lists[kk, ic, z + 2] & _NONNEG
                        c3 = lists[kk, ic, z + 3] & _NONNEG
                        l0 = np.inf
                        l1 = np.inf
                        l2 = np.inf
                        l3 = np.inf
                        for n in range(na):
                            rv = row[b, n]
                            l0 = _fmin(rv + col[c0, n], l0)
                            l1 = _fmin(rv + col[c1, n], l1)
                            l2 = _fmin(rv + col[c2, n], l2)
                            l3 = _fmin(rv + col[c3, n], l3)
                        acc[z] = l0
                        acc[z + 1] = l1
                        acc[z + 2] = l2
                        acc[z + 3] = l3
                        z += 4
                    while z < nc:
                        cz = lists[kk, ic, z] & _NONNEG
                        lo = np.inf
                        for n in range(na):
                            lo = _fmin(row[b, n] + col[cz, n], lo)
                        acc[z] = lo
                        z += 1
                if not final:  # new[b, c] = min(new[b, c], acc + t): t summed as the backtracking sums it
                    if dense_c and u2 >= 0 and p12 >= 0:  # c = z, and the loop vectorises
                        for z in range(nc):
                            new[b, z] = _fmin(acc[z] + ((ub + u[u2, z]) + p[p12, b, z]), new[b, z])
                    else:
                        for z in range(nc):
                            c = lists[kk, ic, z] & _NONNEG
                            t = ub
                            if u2 >= 0:
                                t += u[u2, c]
                            if p12 >= 0:
                                t += p[p12, b, c]
                            new[b, c] = _fmin(acc[z] + t, new[b, c])
                    continue
                for z in range(nc):
                    c = lists[kk, ic, z] & _NONNEG
                    t = ub
                    if u2 >= 0:
                        t += u[u2, c]
                    if p12 >= 0:
                        t += p[p12, b, c]
                    t += pen[kk, c]
                    if e2 >= 0:
                        t += msgs[0, e2, c, b] if flip[s, 2] else msgs[0, e2, b, c]
                    lo = acc[z] + t  # +inf when either is: never below a finite minimum
                    if lo < best_cost:
                        best_cost = lo
                        bg, bb, bc = g, b, c
        if out_slot >= 0:
            first = not written[out_slot]  # a slot's first message is stored, later ones added
            written[out_slot] = True
            x0, x1 = (0, 1) if flip[s, 2] else (1, 0)  # x0 holds (c, b), x1 (b, c): each stored where read
            if need[out_slot] & (1 << x1):
                for b in range(k):
                    for c in range(k):
                        v = new[b, c]
                        msgs[x1, out_slot, b, c] = v if first else msgs[x1, out_slot, b, c] + v
            if need[out_slot] & (1 << x0):
                for b in range(k):
                    for c in range(k):
                        v = new[b, c]
                        msgs[x0, out_slot, c, b] = v if first else msgs[x0, out_slot, c, b] + v
    return msgs, best_cost, bg, bb, bc


@njit(cache=True, nogil=True, fastmath={"nnan", "nsz"})
def _single(u, p, pen, parts, ucol, pcol, const, edge, flip, n_slots, missing):  # pragma: no cover - compiled
    """The DP on one frame: the forward pass (`_forward`), then the backtracking, which
    recomputes the free part's argmin for the one (b, c) it needs (a message slot a stage reads
    is never written after it, so it still holds what the stage saw): at each stage the free
    part's terms summed as the forward pass sums them (its own, then those shared with b, then
    with c) for both its presences, the lesser kept (the missing one on a tie, which the
    forward pass met first), the first state of the least on a tie. Written out, as the forward
    pass is, without calls that take arrays.

    Each part runs over the states its penalty allows only (+inf forbids): a forced part has
    one, and a part the search has pruned a few. Skipping an edge part's forbidden states in a
    stage that does not add its penalty is exact too: the stage that eliminates that part, or
    the final one, adds +inf to every labelling through them."""
    m = u.shape[1]
    k = m + 1 if missing else m
    n_st = parts.shape[0]
    news = np.empty((1, k, k))
    row = np.empty((k, k))
    col = np.empty((k, k))
    real, n_real, miss_ok = _allowed_states(pen, m, missing)
    lists, cnts = _state_table(real, n_real, miss_ok, m)
    msgs, best_cost, bg, bb, bc = _forward(u, p, pen, parts, ucol, pcol, const, edge, flip, n_slots, missing,
                                           lists, cnts, news, row, col)
    state = np.full(pen.shape[0], -1, dtype=np.int64)
    if bg < 0:
        return np.inf, state
    for s in range(n_st - 1, -1, -1):
        i, j, kk = parts[s, 0], parts[s, 1], parts[s, 2]
        final = s == n_st - 1
        if final:
            g0, b, c = bg, bb, bc
            state[j], state[kk] = b, c
        else:
            b, c = state[j], state[kk]
            g0 = (2 if b < m else 0) + (1 if c < m else 0)
        o0 = 0 if flip[s, 0] else 1
        o1 = 0 if flip[s, 1] else 1
        e0, e1 = edge[s, 0], edge[s, 1]
        best_v, best_a = np.inf, -1
        for h in range(1 if final else 2):  # the free part missing (h = 0), then present
            g = g0 if final else g0 + 4 * h
            cst = const[s, g]
            if not np.isfinite(cst) or not _stage_ranges(g, m, k)[0]:
                continue
            ia = 1 if g >= 4 else 0
            na = cnts[i, ia]
            if na == 0:
                continue
            u0, u1, u2 = ucol[s, g, 0], ucol[s, g, 1], ucol[s, g, 2]
            p01, p02, p12 = pcol[s, g, 0], pcol[s, g, 1], pcol[s, g, 2]
            t = cst
            if not final:  # the (b, c) terms, as the forward pass adds them to the minimum
                if u1 >= 0:
                    t += u[u1, b]
                if not t < np.inf:
                    continue
                if u2 >= 0:
                    t += u[u2, c]
                if p12 >= 0:
                    t += p[p12, b, c]
            lo, la = np.inf, -1
            for n in range(na):
                a = lists[i, ia, n] & _NONNEG
                rv = pen[i, a]
                if u0 >= 0:
                    rv += u[u0, a]
                if p01 >= 0:
                    rv += p[p01, b, a]
                if e0 >= 0:
                    rv += msgs[o0, e0, b, a]
                cv = 0.0
                if p02 >= 0:
                    cv += p[p02, c, a]
                if e1 >= 0:
                    cv += msgs[o1, e1, c, a]
                v = rv + cv
                if v < lo:
                    lo, la = v, a
            if final:
                best_a = la
            elif lo + t < best_v:
                best_v, best_a = lo + t, la
        state[i] = best_a
    return best_cost, state


@njit(cache=True, nogil=True, fastmath={"nnan", "nsz"})
def _min_marginals(u, p, pen, parts, ucol, pcol, const, edge, flip, n_slots, missing):  # pragma: no cover - compiled
    """Min-marginals of the relaxed DP: out[q, x] = the least relaxed cost of a labelling that
    gives part q the state x (+inf where none is feasible). The forward pass (`_forward`) keeps
    every stage's message; a backward pass gives each stage the cost of everything outside
    the part of the graph it eliminated ("outside" costs: the least total cost of each state of
    the stage's edge, which its reader found, less the stage's own message), from which the
    least total cost of each (free, edge) state triple follows, and so that of each state of the
    free part, of the edge's states (for the stages that fed it) and, at the final stage, of
    its three parts. (fastmath as `_single`: every value is finite or +inf, never NaN.)"""
    m = u.shape[1]
    k = m + 1 if missing else m
    n_st = parts.shape[0]
    n_parts = pen.shape[0]
    news = np.empty((n_st, k, k))
    row = np.empty((k, k))
    col = np.empty((k, k))
    real, n_real, miss_ok = _allowed_states(pen, m, missing)
    mlist = np.full(1, m, dtype=np.int64)
    lists, cnts = _state_table(real, n_real, miss_ok, m)
    msgs = _forward(u, p, pen, parts, ucol, pcol, const, edge, flip, n_slots, missing, lists, cnts, news, row, col)[0]
    msg, msgt = msgs[0], msgs[1]
    own = np.zeros((2, k))  # `_free_terms`' scratch (the second row stays 0)
    out = np.full((n_parts, k), np.inf)
    em = np.full((n_slots, k, k), np.inf)   # least total cost of each state of each message slot's edge
    outside = np.empty((k, k))
    e_ab = np.empty((k, k))                 # [b, a]: least total cost with the free part at a, b-part at b
    e_ac = np.empty((k, k))                 # [c, a]
    e_bc = np.empty((k, k))                 # [b, c]
    n_ab = np.empty((k, k))
    n_ac = np.empty((k, k))
    for s in range(n_st - 1, -1, -1):
        i, j, kk = parts[s, 0], parts[s, 1], parts[s, 2]
        final = s == n_st - 1
        e0, e1, e2 = edge[s, 0], edge[s, 1], edge[s, 2]
        if not final:
            for b in range(k):
                for c in range(k):
                    tot = em[e2, c, b] if flip[s, 2] else em[e2, b, c]
                    outside[b, c] = tot - news[s, b, c] if (tot < np.inf and news[s, b, c] < np.inf) else np.inf
        e_ab[:, :] = np.inf
        e_ac[:, :] = np.inf
        e_bc[:, :] = np.inf
        for g in range(8):
            cst = const[s, g]
            if not np.isfinite(cst):
                continue
            ok, a_lo, a_hi, b_lo, b_hi, c_lo, c_hi = _stage_ranges(g, m, k)
            if not ok:
                continue
            alist, na = _states_of(i, g >= 4, real, n_real, miss_ok, mlist)
            blist, nb = _states_of(j, (g >> 1) & 1 == 1, real, n_real, miss_ok, mlist)
            clist, nc = _states_of(kk, g & 1 == 1, real, n_real, miss_ok, mlist)
            if na == 0 or nb == 0 or nc == 0:
                continue
            u1, u2, p12 = ucol[s, g, 1], ucol[s, g, 2], pcol[s, g, 2]
            _free_terms(row, col, u, p, pen, msg, msgt, s, g, i, ucol, pcol, edge, flip, alist, na, blist, nb, clist, nc,
                        own)
            for y in range(nb):  # n_ab[b, n], n_ac[c, n]: as e_ab, e_ac, for the free part's n-th state
                n_ab[blist[y], :na] = np.inf
            for z in range(nc):
                n_ac[clist[z], :na] = np.inf
            for y in range(nb):
                b = blist[y]
                for z in range(nc):
                    c = clist[z]
                    t = cst
                    if u1 >= 0:
                        t += u[u1, b]
                    if u2 >= 0:
                        t += u[u2, c]
                    if p12 >= 0:
                        t += p[p12, b, c]
                    if final:
                        t += pen[j, b] + pen[kk, c]
                        if e2 >= 0:
                            t += msg[e2, c, b] if flip[s, 2] else msg[e2, b, c]
                    else:
                        t += outside[b, c]
                    if not t < np.inf:
                        continue
                    lo = np.inf
                    for n in range(na):  # contiguous in n
                        v = row[b, n] + col[c, n] + t
                        lo = _fmin(lo, v)
                        n_ab[b, n] = _fmin(n_ab[b, n], v)
                        n_ac[c, n] = _fmin(n_ac[c, n], v)
                    e_bc[b, c] = min(e_bc[b, c], lo)
            for y in range(nb):  # this pattern's free states back to their state numbers
                b = blist[y]
                for n in range(na):
                    a = alist[n]
                    e_ab[b, a] = min(e_ab[b, a], n_ab[b, n])
            for z in range(nc):
                c = clist[z]
                for n in range(na):
                    a = alist[n]
                    e_ac[c, a] = min(e_ac[c, a], n_ac[c, n])
        for a in range(k):
            lo = np.inf
            for b in range(k):
                lo = min(lo, e_ab[b, a])
            out[i, a] = lo
        if e0 >= 0:
            for b in range(k):
                for a in range(k):
                    if flip[s, 0]:
                        em[e0, b, a] = e_ab[b, a]
                    else:
                        em[e0, a, b] = e_ab[b, a]
        if e1 >= 0:
            for c in range(k):
                for a in range(k):
                    if flip[s, 1]:
                        em[e1, c, a] = e_ac[c, a]
                    else:
                        em[e1, a, c] = e_ac[c, a]
        if final:
            for b in range(k):
                for c in range(k):
                    out[j, b] = min(out[j, b], e_bc[b, c])
                    out[kk, c] = min(out[kk, c], e_bc[b, c])
            if e2 >= 0:
                for b in range(k):
                    for c in range(k):
                        if flip[s, 2]:
                            em[e2, c, b] = e_bc[b, c]
                        else:
                            em[e2, b, c] = e_bc[b, c]
    return out


def dp_single(stack: _Stack, u: np.ndarray, p: np.ndarray, pen: np.ndarray, *, allow_missing: bool,
              log_scale: float = 0.0) -> tuple[float, np.ndarray]:
    """Relaxed optimum of one frame, in compiled code.

    Parameters
    ----------
    stack : the compiled model's stack for ``allow_missing``
    u : ndarray (n_u, m)       unary tables of the frame (`batch_tables`, no padding)
    p : ndarray (n_p, m, m)    pair tables
    pen : ndarray (n_parts, k) added cost of each part taking each state (k = m + 1 with the
        missing state, the last column; else m); +inf forbids
    allow_missing : bool
    log_scale : float
        log s: each stage's cost is raised by its density's dimension times log s
        (`KernelLayout.dims`), so that the cost is that of the candidates before they were
        divided by s (`biomotion.label.scale`); 0 leaves the costs as they are

    Returns
    -------
    cost : float (inf when no labelling is feasible)
    state : ndarray (n_parts,) int, the state of each part (m = missing)
    """
    lay = stack.layout
    const = lay.const if log_scale == 0.0 else lay.const + lay.dims * float(log_scale)
    return _single(np.ascontiguousarray(u), np.ascontiguousarray(p), np.ascontiguousarray(pen, dtype=np.float64),
                   lay.parts, lay.ucol, lay.pcol, const, lay.edge, lay.flip, lay.n_slots, bool(allow_missing))


def min_marginals(stack: _Stack, u: np.ndarray, p: np.ndarray, pen: np.ndarray, *, allow_missing: bool) -> np.ndarray:
    """The least relaxed cost of a labelling giving each part each state (`_min_marginals`).

    Parameters as `dp_single` (no ``log_scale``).

    Returns
    -------
    ndarray (n_parts, k): entry (q, x) the relaxed DP's optimum with part q forced to state x
    (+inf where no labelling is feasible); the minimum of any row is the relaxed optimum.
    """
    lay = stack.layout
    return _min_marginals(np.ascontiguousarray(u), np.ascontiguousarray(p), np.ascontiguousarray(pen, dtype=np.float64),
                          lay.parts, lay.ucol, lay.pcol, lay.const, lay.edge, lay.flip, lay.n_slots, bool(allow_missing))


def frame_tables(stack: _Stack, cands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unary (n_u, m) and pair (n_p, m, m) tables of one frame, in compiled code (as
    `batch_tables` for one frame: positions centred, +inf on the pair diagonals), for
    `dp_single` and `min_marginals`: the pair tables of the (free, ·) pairs of the stages are
    stored transposed (`_tables`), so they are not `batch_tables`' pair tables."""
    c = np.ascontiguousarray(cands, dtype=np.float64).reshape(-1, 4)  # centred by `_tables`, on a copy
    return _tables(c, stack.qu, stack.gu, stack.qp, stack.layout.free_last)
