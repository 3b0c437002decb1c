"""Distinct labellings: the search over the DP's relaxed optima, with a bounded budget per frame.

The DP (`biomotion.label.kernels`) enforces distinct candidates only inside each triangle, so
its optimum is a lower bound on the best labelling that gives each candidate to at most one
part. When parts p_1..p_r share a candidate c, a best-first branch and bound splits the labellings
into r + 1 disjoint children — "p_k takes c and no other part does" for each k (the DP with p_k
forced to c and c forbidden to every other part), and "none of p_1..p_r takes c". Each node is
bounded by Lagrangian relaxation of distinctness (multipliers on the candidates, raised by
subgradient steps where several candidates are shared; `_lagrangian_search`), and the search
stops when no open node's bound is below the best distinct labelling found: that labelling is
the global optimum (exact, like the brute force it is tested against). Each node's DP runs in
compiled code on the one frame (`kernels.dp_single`).

Pruning. For multipliers λ ≥ 0 the min-marginal MM_λ(p, c) (`kernels.min_marginals`: the
least λ-relaxed cost of a labelling that gives part p the state c) less Σ λ is a lower bound on
the cost of every distinct labelling giving p the state c, by the same argument as the node
bound. So once a distinct labelling of cost U is known, every (p, c) with MM_λ(p, c) − Σλ ≥ U
can be forbidden for the rest of the search: no labelling using it beats U. It is done with the
root's multipliers (after the root's subgradient steps) and again whenever U improves; the DP
then skips the forbidden states (`kernels._single`), so every later node is cheaper.

The search has a budget per frame: ``max_nodes`` DP runs and ``time_budget`` seconds. Out of
it, the frame gets the best distinct labelling the search met or, when it met none, the root's
optimum with each contested candidate kept by one part and the others labelled missing (with
the missing state) or moved to the nearest free candidates (without). Such a frame is reported
``exact=False``; no labelling ever gives one candidate to two parts.

Person present? (Song, Feng & Perona 2000.) With the missing state, the labelling "every part
missing" explains every candidate as clutter: its cost C_none is the model's density of the
frame without a person. That cost holds the presence priors, −log(1 − q) per part, which say
how often a *present* person's part is hidden; they are not evidence that nobody is there, and
they differ between models (a side view's components expect the far hip and shoulder hidden,
q ≈ 0.5, a front view's q ≈ 0.99). The reference, C_clutter, is C_none with every part's prior
term at the model's presence floor instead, −log(floor) (what q = 1 − floor gives): for a model
that expects every part seen it is C_none itself. The score of a frame is the per-part log
likelihood ratio of its best labelling against it,

    score = (C_clutter − C_best) / N        (nats per part, N parts in the graph),

so one threshold serves graphs of any size and models of any view. The relaxed DP's cost is a
lower bound on C_best, so when (C_clutter − C_relaxed) / N is already below the threshold the
frame holds no person
whatever the search would find: it is labelled all missing at once (exact, and no search is
needed on clutter-only frames, where the search is slowest). Otherwise the search starts with
"no person" as a labelling of the cost that scores the threshold (`_lagrangian_search`,
``give_up``): a frame whose labellings all cost more ends as soon as its bounds prove it, not
when the best of them is found, and is scored just below the threshold. A frame the search did not solve
exactly is scored from the tightest lower bound on C_best it proved (the cheapest open node's
relaxed cost), so its score is an upper bound on the best labelling's, while its ``cost`` is
that of the labelling returned.
"""

from __future__ import annotations

import heapq
import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..errors import BiomotionError
from .compiled import CompiledModel
from .kernels import dp_single, frame_tables, min_marginals

__all__ = ["FrameResult", "solve_frame", "solve_frames", "person_decisions", "check_whole", "dp_frame", "none_cost", "clutter_cost", "nobody",
           "labelling_costs"]

_INF = np.inf


@dataclass
class FrameResult:
    """Labelling of one frame: candidate index per graph part (−1 = missing) and its cost (nats).

    ``feasible`` is False when the frame cannot be labelled (fewer candidates than parts without
    the missing state): every part is then −1 and the cost infinite. ``exact`` is False when the
    search hit its budget. ``score`` is the person-present score (nats per part, module
    docstring); ``person`` the decision (always True when no threshold was given). ``seconds``
    is the frame's wall time (its tables, relaxed DP and search).
    """

    assignment: dict
    cost: float
    nodes: int = 1
    exact: bool = True
    feasible: bool = True
    score: float = float("nan")
    person: bool = True
    seconds: float = 0.0
    bound: float = float("nan")  # a proven lower bound on the best distinct labelling's cost (inexact frames)
    #: the assignment as an (n_parts,) array in the model's part order (−1 = missing), where the search made it
    states: np.ndarray | None = field(default=None, repr=False, compare=False)


def _empty_frame(cm: CompiledModel) -> tuple:
    """The missing-state stack and the tables and added costs of a frame with no candidates."""
    stack = cm.stacks[True]
    n_u, n_p = stack.gu.shape[1], stack.qp.shape[1] // 4
    return stack, np.zeros((n_u, 0)), np.zeros((n_p, 0, 0)), np.zeros((len(cm.parts), 1))


def none_cost(cm: CompiledModel) -> float:
    """C_none: the cost (nats) of labelling every part missing (no person; module docstring)."""
    if cm.none is None:
        cm.none = float(dp_single(*_empty_frame(cm), allow_missing=True)[0])
    return cm.none


def clutter_cost(cm: CompiledModel) -> float:
    """C_clutter: the reference cost of the person score (nats; module docstring): C_none with
    each part's presence-prior term −log(1 − q) (q from the triangle the part is free in, or
    the final one) replaced by −log(presence floor)."""
    if cm.clutter is None:
        tris = cm.model.triangles
        prior = sum(-np.log1p(-t.presence[0]) for t in tris[:-1]) + sum(-np.log1p(-q) for q in tris[-1].presence)
        cm.clutter = none_cost(cm) - float(prior) - len(cm.parts) * float(np.log(cm.model.presence_floor))
    return cm.clutter


def _prior_pen(cm: CompiledModel, prior: dict | None, m: int, allow_missing: bool) -> np.ndarray | None:
    """One frame's prior (part -> (m + 1,) added costs, the last for "missing") as the DP's
    (n_parts, k) added costs; None without a prior. Without the missing state (k = m) the last
    entry is dropped."""
    if not prior:
        return None
    k = m + 1 if allow_missing else m
    pen = np.zeros((len(cm.parts), k))
    for i, part in enumerate(cm.parts):
        if part in prior:
            pen[i] = np.asarray(prior[part], float)[:k]
    return pen


class _Frame:
    """One frame's tables (`kernels.frame_tables`), ready for repeated compiled DP runs."""

    def __init__(self, cm: CompiledModel, cands: np.ndarray, allow_missing: bool, base: np.ndarray | None):
        self.cm, self.m, self.allow_missing = cm, len(cands), allow_missing
        self.stack = cm.stacks[allow_missing]
        self.cands = cands
        self.u, self.p = frame_tables(self.stack, cands)
        k = self.m + 1 if allow_missing else self.m
        self.base = np.zeros((len(cm.parts), k)) if base is None else base
        self.index = {p: i for i, p in enumerate(cm.parts)}

    def penalty(self, forbid: np.ndarray | None, force: dict | None = None,
                lam: np.ndarray | None = None) -> np.ndarray:
        """The DP's added costs (n_parts, k) under the constraints of `solve`."""
        pen = self.base
        if forbid is not None or force or lam is not None:
            pen = pen.copy()
            if lam is not None:
                pen[:, :self.m] += lam
            if forbid is not None:
                pen[:, :self.m][forbid] = _INF
            for part, c in (force or {}).items():
                row = pen[self.index[part]]
                keep = row[c]
                row[:] = _INF
                row[c] = keep
        return pen

    def solve(self, forbid: np.ndarray | None, force: dict | None = None,
              lam: np.ndarray | None = None) -> FrameResult | None:
        """The relaxed optimum with ``forbid`` ((n_parts, m) bool mask of the (part, candidate)
        pairs forbidden, parts in the model's order; None: none), ``force`` (part -> the
        candidate it must take) and ``lam`` ((m,) nats added to every part that takes each
        candidate: the multipliers of `_lagrangian_search`); None when infeasible."""
        pen = self.penalty(forbid, force, lam)
        cost, state = dp_single(self.stack, self.u, self.p, pen, allow_missing=self.allow_missing)
        if not math.isfinite(cost):
            return None
        states = np.where(state < self.m, state, -1)
        res = FrameResult(dict(zip(self.cm.parts, states.tolist())), float(cost))
        res.states = states
        return res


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
    frame = _Frame(cm, np.asarray(cands, float).reshape(-1, 4), allow_missing, None)
    mask = None
    if forbid:
        mask = np.zeros((len(cm.parts), frame.m), bool)
        for part, cs in forbid.items():
            mask[frame.index[part], list(cs)] = True
    res = frame.solve(mask)
    if res is None:
        raise BiomotionError("no feasible labelling (fewer candidates than parts; use allow_missing)",
                             params=("allow_missing",))
    return res


def labelling_costs(cm: CompiledModel, cands: np.ndarray, labels: np.ndarray, *, allow_missing: bool = True) -> np.ndarray:
    """The cost (nats) of each of some labellings of one frame by ``cm``: the DP with every part
    forced onto its state (so the same sum of stage costs the DP minimises), on one set of the
    frame's tables.

    Parameters
    ----------
    cm : CompiledModel
    cands : ndarray (m, 4), the frame's candidates in the model's scale
    labels : ndarray (k, n_parts) int, each labelling's candidate for each of ``cm.parts`` (−1: missing)
    allow_missing : bool
        Score with the missing state's stack (presence priors included); without it no part may
        be −1.

    Returns
    -------
    ndarray (k,), inf for a labelling that is not allowed (a part missing without
    ``allow_missing``, or one candidate given to two parts of a triangle).
    """
    frame = _Frame(cm, np.asarray(cands, float).reshape(-1, 4), allow_missing, None)
    labels = np.asarray(labels, int)
    if labels.ndim != 2 or labels.shape[1] != len(cm.parts) or (labels >= frame.m).any():
        raise BiomotionError(f"labellings of {len(cm.parts)} parts over {frame.m} candidates were expected")
    out = np.full(len(labels), _INF)
    for i, lab in enumerate(labels):
        if allow_missing or (lab >= 0).all():
            res = frame.solve(None, {p: (int(c) if c >= 0 else frame.m) for p, c in zip(cm.parts, lab)})
            out[i] = _INF if res is None else res.cost
    return out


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


def _distinct_repair(frame: "_Frame", res: FrameResult, nodes: int) -> FrameResult:
    """Each contested candidate kept by its first part, the others labelled missing; the cost is
    that of the repaired labelling (the DP with it forced), not the relaxed optimum's."""
    seen: set = set()
    assign = {}
    for p, c in res.assignment.items():
        assign[p] = -1 if (c >= 0 and c in seen) else c
        if c >= 0:
            seen.add(c)
    forced = frame.solve(None, {p: (c if c >= 0 else frame.m) for p, c in assign.items()})
    return FrameResult(assign, forced.cost if forced is not None else _INF, nodes + 1, False, True)


def _assignment_repair(frame: "_Frame", res: FrameResult, nodes: int) -> FrameResult:
    """Without the missing state: every part on a distinct candidate, moving as few as possible —
    the assignment (scipy's linear_sum_assignment) minimising the squared image distance from
    each part's relaxed choice; its cost is then evaluated exactly by the DP with it forced."""
    from scipy.optimize import linear_sum_assignment

    parts = list(frame.cm.parts)
    cands = frame.cands
    chosen = cands[[res.assignment[p] for p in parts], :2]
    dist = ((chosen[:, None, :] - cands[None, :, :2]) ** 2).sum(-1)
    rows, cols = linear_sum_assignment(dist)
    assign = {parts[r]: int(c) for r, c in zip(rows, cols)}
    forced = frame.solve(None, assign)
    cost = forced.cost if forced is not None else _INF
    return FrameResult(assign, cost, nodes + 1, False, True)


@njit(cache=True, nogil=True)
def _subgradient(states, lam):  # pragma: no cover - compiled
    """The numbers a subgradient step of `_lagrangian_search` needs, in one compiled pass (a
    dozen small numpy calls before): for a relaxed optimum's states (n_parts,) (−1 missing)
    under multipliers ``lam`` (m,), the uses n_c of each candidate, the subgradient g
    ((m,): n_c − 1 where λ_c > 0 or n_c > 1, else 0), Σ λ_c, Σ λ_c n_c, |g|², the number of
    shared candidates (n_c > 1) and whether any λ_c > 0. The sums run over the candidates in
    order (numpy's ``sum`` and ``@`` took them in another, so a bound may differ in its last
    bits). On the 894 searches of `benchmarks/bench_label.py`'s person windows (m = 32, K = 8,
    ``--widen 2``; 2026-12-24, the least of five runs of each search, summed) the searches took
    1.289 s instead of 1.445 s, in 9,595 DP runs instead of 9,597; on those and the 94 searches
    of its clutter windows the same labellings, their costs within 1.2e-13 nats."""
    m = lam.shape[0]
    n = np.zeros(m)
    for x in states:
        if x >= 0:
            n[x] += 1.0
    g = np.zeros(m)
    lam_sum, lam_n, gg, n_shared, on_any = 0.0, 0.0, 0.0, 0, False
    for c in range(m):
        lam_sum += lam[c]
        lam_n += lam[c] * n[c]
        shared, on = n[c] > 1.0, lam[c] > 0.0
        n_shared += shared
        on_any = on_any or on
        if shared or on:
            g[c] = n[c] - 1.0
            gg += g[c] * g[c]
    return g, lam_sum, lam_n, gg, n_shared, on_any


#: Subgradient steps per node at most (DP runs), the first step's fraction of Polyak's step, and
#: how many steps without a better bound end a node's steps (each halves the step).
_LAG_STEPS, _LAG_THETA, _LAG_STALL = 8, 1.0, 3
#: A node takes subgradient steps when its relaxed optimum shares at least this many candidates
#: (or it inherited multipliers); one shared candidate is split at once.
_LAG_MIN_SHARED = 2


def _lagrangian_search(frame: _Frame, root: FrameResult, *, max_nodes: int, time_budget: float | None,
                       start: float, give_up: float = _INF) -> FrameResult:
    """Best-first branch and bound over the relaxation, its nodes bounded by Lagrangian duality.

    A node is a set of constraints (parts forced onto candidates, candidates forbidden to parts).
    For multipliers λ ≥ 0, one per candidate, every distinct labelling L of the node has

        cost(L) ≥ cost(L) + Σ_c λ_c (n_c(L) − 1) ≥ min_L' [relaxed cost of L' with λ_c added for
        every part that takes c] − Σ_c λ_c  =:  D(λ),

    n_c(L) the number of parts given candidate c (at most 1 when L is distinct); the min is one
    DP run with λ added to the candidates' columns. A node whose relaxed optimum shares two or
    more candidates raises D(λ) by projected subgradient steps, g_c = n_c − 1 (0 where λ_c = 0
    and n_c ≤ 1), step θ (U − D(λ)) / |g|² toward the best distinct labelling U known (Polyak;
    θ halves when the bound does not rise). A distinct optimum of the λ-relaxation is a labelling
    whose own cost is D(λ) + Σ_c λ_c (1 − n_c): it is optimal in its node when no multiplier
    sits on an unused candidate. A node still open is split on its most-shared candidate c of
    parts p_1..p_r into disjoint children — "p_k takes c and no other part does" for each k,
    and "none of them takes c" — each kept with its parent's bound and multipliers until it is
    expanded (best first), when its own DP run and steps start from them. (Solving every child
    at once, as before 2026-12-18, gave tighter bounds to the open nodes of a frame that runs
    out of budget but spent DP runs on children the incumbent closes unexpanded: with it the
    default model's components on their own views at m = 32 left 0.4% of recorded frames, and
    `bench_label.py`'s mixture at m = 32, K = 8, 0.8% over the budget, without it 0.0%; the
    heavier searches, one component for every view or m = 64, 1–4 points more.) The search
    ends when no open node's bound is below the best distinct labelling found, which is then
    optimal (exact; tested against brute force and against the search without steps). The
    budget counts DP runs (``max_nodes``) and wall time; out of it, the best distinct
    labelling found (or the root's repair) is returned with ``exact=False`` and the cheapest
    open bound.

    ``give_up`` (finite when a person-present threshold is given: the cost of a labelling that
    scores exactly the threshold) starts the search with a virtual labelling of that cost, so
    nodes that cannot beat it are closed and min-marginals prune against it: a frame whose best
    distinct labelling costs more ends as soon as that is proven, with an empty assignment
    (``exact=True``: whatever the search would find, the frame scores below the threshold).
    Where the optimum costs less, nothing closed could have held it, and the search returns it
    as without ``give_up``.

    Measured against the search before 2026-12-17 (plain splitting, every node bounded by its
    relaxed optimum alone, a greedy dive past three quarters of the budget, and the DP kernel
    before its fastmath inner loop), on frames recorded from the labeller: side views of real
    walkers at 0° (474 frames, m ≈ 20–30) solved exactly at 14 → 36 frames/s, and 70% → 43% of
    them over the default budget (mean excess of their cost over the optimum 7.0 → 4.7 nats);
    the default model's components on their own views at m = 32 (240 frames) 149 → 194
    frames/s, 10% → 4.6% over the budget; front views (4 DP runs a frame, median) unchanged.
    With the pruning (module docstring) and the DP skipping forbidden states, against the
    code just before (one sitting): the side views solved exactly at 42–45 → 78 frames/s,
    34.5% → 22.7% over the budget; the components on their own views 3.3–4.2% → 0.4%, and
    0.0% with the children solved when expanded.
    """
    m, parts_all = frame.m, frame.cm.parts
    nodes = 1
    tol = 1e-9

    def spent() -> bool:
        return nodes >= max_nodes or (bool(time_budget) and time.perf_counter() >= start + time_budget)

    # the best distinct labelling met (its own cost); an empty assignment: none cheaper than give_up yet
    best = FrameResult({}, give_up)

    def offer(assign: dict, cost: float) -> None:
        nonlocal best
        if cost < best.cost:
            best = FrameResult(dict(assign), cost)

    repaired = False  # whether a repair was offered (it may cost more than give_up)

    def offer_repair(res: FrameResult) -> FrameResult:
        """Offer ``res`` made distinct (`_distinct_repair` / `_assignment_repair`: one DP run);
        returns the repaired labelling."""
        nonlocal nodes, repaired
        repaired = True
        first = (_distinct_repair if frame.allow_missing else _assignment_repair)(frame, res, 0)
        nodes += 1
        offer(first.assignment, first.cost)
        return first

    def done(lo):
        """Whether bound(s) ``lo`` (a float or an array) cannot beat the best distinct labelling."""
        return lo >= best.cost - tol * max(1.0, abs(best.cost))

    def bound_node(forbid, force, lam, key, res=None):
        """One node: its relaxed optimum under the inherited multipliers, then, when it shares
        at least `_LAG_MIN_SHARED` candidates, subgradient steps. Returns (bound, multipliers,
        relaxed optimum, closed)."""
        nonlocal nodes
        theta, lo, keep, stall = _LAG_THETA, -_INF, None, 0
        for step_no in range(_LAG_STEPS + 1):
            if res is None:
                if spent():
                    break
                res = frame.solve(forbid, force, lam)
                nodes += 1
                if res is None:
                    return _INF, lam, None, True
            g, lam_sum, lam_n, gg, n_shared, on_any = _subgradient(res.states, lam)
            d = res.cost - lam_sum
            if d > lo + 1e-12:
                lo, keep, stall = d, (lam, res), 0  # lam is never changed in place
            else:
                stall += 1
                theta *= 0.5
            if not n_shared:
                own = res.cost - lam_n
                offer(res.assignment, own)
                if not gg > 0:  # complementary slackness: optimal in this node
                    return own, lam, res, True
            if step_no == 0 and not on_any and n_shared < _LAG_MIN_SHARED:
                break  # few shared candidates: branching resolves them
            if done(lo) or stall >= _LAG_STALL or step_no == _LAG_STEPS:
                break
            if not best.assignment and not repaired:  # Polyak's step needs a target: the repaired optimum
                offer_repair(res)
            step = theta * (best.cost - d) / gg
            lam = np.maximum(0.0, lam + step * g)
            res = None
        if keep is None:
            return key, lam, None, False
        return lo, keep[0], keep[1], False

    index = frame.index

    def children(forbid, force, res):
        """The constraints of the children split on the most-shared candidate (docstring above);
        ``forbid`` is the (n_parts, m) mask of forbidden (part, candidate) pairs."""
        ps, cand = _conflict(res.assignment)
        out = []
        for keep_p in ps:
            if keep_p in force or forbid[index[keep_p], cand]:
                continue
            f = forbid.copy()
            f[:, cand] = True
            f[index[keep_p], cand] = False
            fo = dict(force)
            fo[keep_p] = cand
            out.append((f, fo))
        f = forbid.copy()
        f[[index[p] for p in ps], cand] = True
        out.append((f, dict(force)))
        return out

    pruned_at = _INF  # the incumbent's cost at the last pruning

    def prune(lam: np.ndarray) -> None:
        """Forbid, for the rest of the search, every (part, state) whose min-marginal under the
        root's multipliers ``lam`` is no better than the best distinct labelling (module
        docstring; about two DP runs' work, counted as two)."""
        nonlocal nodes, pruned_at
        mm = min_marginals(frame.stack, frame.u, frame.p, frame.penalty(None, None, lam),
                           allow_missing=frame.allow_missing)
        nodes += 2
        frame.base = np.where(done(mm - float(lam.sum())), _INF, frame.base)
        pruned_at = best.cost

    heap = [(root.cost, 0, np.zeros((len(parts_all), m), bool), {}, np.zeros(m), root)]
    counter = 1
    lower = root.cost
    root_lam = None
    while heap:
        key, _, forbid, force, lam, known = heap[0]
        lower = key
        if done(key):
            heap.clear()
            break
        if spent():
            break
        heapq.heappop(heap)
        lo, lam, res, closed = bound_node(forbid, force, lam, key, known)
        lo = max(lo, key)
        if root_lam is None:
            root_lam = lam.copy()
        if best.assignment and best.cost < pruned_at and not (closed or done(lo) or spent()):
            prune(root_lam)
        if closed or done(lo):
            continue
        if res is None:  # out of budget before its first DP run: it stays open
            heapq.heappush(heap, (lo, counter, forbid, force, lam, None))
            counter += 1
            break
        if _conflict(res.assignment) is None:
            # distinct but a multiplier sits on an unused candidate: without multipliers a
            # distinct relaxed optimum is the node's optimum, else its conflict is split
            res = frame.solve(forbid, force)
            nodes += 1
            if res is None:
                continue
            if _conflict(res.assignment) is None:
                offer(res.assignment, res.cost)
                continue
        for f, fo in children(forbid, force, res):  # each solved when it is expanded
            heapq.heappush(heap, (lo, counter, f, fo, lam.copy(), None))
            counter += 1
    if heap and not best.assignment:  # out of budget before any distinct labelling
        first = offer_repair(root)
        if not best.assignment:  # the repair costs give_up or more: returned all the same
            best = FrameResult(dict(first.assignment), first.cost)
    out = FrameResult(best.assignment, best.cost, nodes)
    if heap:
        out.exact, out.bound = False, min(lower, best.cost)
    return out


_KERNELS_LOADED = False


def _load_kernels(cm: CompiledModel) -> None:
    """Load the search's compiled kernels once per process (from numba's cache: milliseconds),
    before any frame's clock starts, so that the first frame searched is not charged for it:
    the min-marginals, the tables and `_subgradient` (the DP itself is loaded by `none_cost`).
    Without the tables' kernel the first frame of a fresh process took 11.9 ms instead of
    3.2 ms (a walker at 0°, m = 32, one component)."""
    global _KERNELS_LOADED
    if not _KERNELS_LOADED:
        min_marginals(*_empty_frame(cm), allow_missing=True)
        frame_tables(cm.stacks[True], np.zeros((1, 4)))
        _subgradient(np.zeros(1, dtype=np.int64), np.zeros(1))
        _KERNELS_LOADED = True


def nobody(cm: CompiledModel, score: float) -> FrameResult:
    """The result of a frame judged to hold no person: every part missing, cost C_none, the
    frame's ``score`` kept."""
    return FrameResult({p: -1 for p in cm.parts}, none_cost(cm), 1, True, True, score, False)


def person_decisions(scores: np.ndarray, threshold: float, half: int) -> np.ndarray:
    """Whether each frame holds a person: the median of the person scores (nats per part) of
    the frames within ``half`` frames of it (the ends padded with the end frames' scores), at
    least ``threshold``. ``half = 0`` is each frame's own decision.

    The median of 2·half + 1 scores is at least the threshold exactly when half + 1 of them are,
    so the decision reads only which frames score at least the threshold (`solve_frames` uses
    this to leave out searches whose outcome no decision depends on).

    Parameters
    ----------
    scores : ndarray (T,), one window's scores (−inf for a frame that cannot be labelled)
    threshold : float
    half : int, frames either side

    Returns
    -------
    ndarray (T,) bool
    """
    scores = np.asarray(scores, float)
    if half <= 0 or len(scores) == 0:
        return scores >= threshold
    windows = np.lib.stride_tricks.sliding_window_view(np.pad(scores, half, mode="edge"), 2 * half + 1)
    return np.median(windows, axis=1) >= threshold


def check_whole(value, name: str, *, least: int, unit: str = "") -> None:
    """Raise `BiomotionError` (parameter ``name``) unless ``value`` is a whole number ≥ ``least``."""
    if int(value) != value or value < least:
        raise BiomotionError(f"{name} must be a whole number{unit}, {least} or more, got {value!r}", params=(name,))


def _majority(flags: np.ndarray, half: int) -> np.ndarray:
    """`person_decisions` of frames whose only known is whether each scores at least the
    threshold (``flags``, (T,) bool)."""
    return person_decisions(np.where(flags, 1.0, -1.0), 0.0, half)


#: Frames a thread takes at least (`solve_frames` ``threads``): fewer are labelled on one.
_MIN_RUN = 8

#: Tables (bytes) a window may keep for frames whose search waits on their neighbours
#: (`solve_frames` with ``person_smooth``); past it such a frame's tables are built again if
#: its search is needed (at m = 32 a frame's tables are 0.7 MB).
_DEFER_BYTES = 64 << 20


@dataclass(slots=True)
class _Deferred:
    """A frame whose relaxed optimum shares candidates and scores at least the threshold, its
    search left until the neighbours show whether any decision needs it: its candidates, prior
    penalty, tables (None past `_DEFER_BYTES`), relaxed optimum and seconds spent so far."""

    cands: np.ndarray
    pen: np.ndarray | None
    frame: "_Frame | None"
    root: FrameResult
    seconds: float


def solve_frames(cm: CompiledModel, frames: list, *, allow_missing: bool = False, max_nodes: int = 200,
                 time_budget: float | None = None, priors: list | None = None,
                 person_threshold: float | None = None, person_smooth: int = 0,
                 threads: int = 1, spent: list | None = None) -> list[FrameResult]:
    """Globally optimal labelling of each frame (every candidate used at most once).

    Parameters
    ----------
    cm : CompiledModel
    frames : list of ndarray (m_f, 4)
        Candidates (x, y, vx, vy) of each frame.
    allow_missing : bool
        Let parts be labelled missing.
    max_nodes : int
        Search budget per frame, in DP runs.
    time_budget : float, optional
        Search budget per frame, in seconds of wall time (None: nodes only).
    priors : list, optional
        For each frame None or a dict part -> (m_f + 1,) costs (nats) added when that part takes
        each candidate, the last when it is missing (the temporal labeller's priors); the results'
        costs include them.
    person_threshold : float, optional
        Frames whose person score (nats per part, module docstring) is below it are labelled all
        missing (``person=False``); None: every frame holds a person.
    person_smooth : int
        With a threshold, the decision compares with it the median of the scores of the frames
        within this many frames of each (`person_decisions`; 0: each frame's own score): a frame
        judged empty alone but not by its neighbours is searched and labelled, one judged a
        person alone is labelled all missing. A frame whose relaxed optimum scores at least the
        threshold but shares candidates is searched only when some decision depends on its
        outcome (below); otherwise it is labelled all missing with the relaxed optimum's score,
        an upper bound on its own.
    threads : int
        Threads the frames' relaxed DPs and searches run on (the compiled DP releases the GIL):
        the frames are cut into up to 4 · threads runs of at least 8, taken by the threads as
        they come free; a frame waits (below) only on frames of its own run. The decisions and labels do
        not depend on it (with ``time_budget``, only as much as on the machine's load).
    spent : list of float, optional
        Seconds of each frame's ``time_budget`` already used by an earlier labelling of it (a
        second opinion, `biomotion.label.run.SequenceLabeller`): its search gets what is left,
        and its ``seconds`` include them.

    Returns
    -------
    list of FrameResult, one per frame. A frame with fewer candidates than parts and no missing
    state is returned infeasible (all missing, cost inf). ``nodes`` and ``seconds`` count all
    the work done on the frame; one frame's work shares one ``time_budget``.

    Notes
    -----
    The smoothed decision of frame t is True exactly when half + 1 of the 2·half + 1 frames
    around it (`person_decisions`) score at least the threshold. The relaxed DP settles that for
    most frames: its score bounds the frame's from above, so a frame below the threshold is
    known to be below it, and a frame whose relaxed optimum uses every candidate once has its
    exact score. Only a frame whose relaxed optimum shares candidates needs the search. Such
    frames are searched at once when none of the ``half`` frames before them (in their run, on
    threads) is known to be below the threshold (inside a person). The others wait: while some frame's decision is
    open (it is True if the waiting frames score at least the threshold and False if they do
    not), the waiting frame in most open decisions is searched; a waiting frame whose
    decision is already True is searched for its labelling. The remaining waiting frames are
    judged empty whatever their searches would find, so the decisions are those of searching
    every frame. On clutter-only frames of the default model (m = 32), 63 of 254 such frames
    were searched (`benchmarks/bench_label.py`).
    """
    check_whole(threads, "threads", least=1)
    check_whole(person_smooth, "person_smooth", least=0, unit=" of frames")
    n_parts = len(cm.parts)
    c_ref = clutter_cost(cm)
    _load_kernels(cm)
    threshold = person_threshold
    half = int(person_smooth) if threshold is not None else 0

    def finish(frame: _Frame, root: FrameResult, start: float, thr: float | None) -> FrameResult:
        """The frame's labelling from its relaxed optimum ``root`` (counted in ``nodes``), its
        search timed from ``start``, judged against ``thr`` (None: a person)."""
        bound = (c_ref - root.cost) / n_parts
        if thr is not None and bound < thr:
            return nobody(cm, bound)
        res = root
        if _conflict(root.assignment) is not None:  # (the search prunes into frame.base: each
            give_up = _INF if thr is None else c_ref - thr * n_parts  # frame is searched once)
            res = _lagrangian_search(frame, root, max_nodes=max_nodes, time_budget=time_budget, start=start,
                                     give_up=give_up)
        if not res.assignment:  # proven to score below the threshold: scored just below it
            nodes = res.nodes
            res = nobody(cm, float(np.nextafter(thr, -_INF)))
            res.nodes = nodes
            return res
        res.score = (c_ref - (res.cost if res.exact else res.bound)) / n_parts
        if thr is not None and res.score < thr:
            nodes = res.nodes
            res = nobody(cm, res.score)
            res.nodes = nodes
        return res

    def root_of(b: int, cands: np.ndarray):
        """(frame, relaxed optimum, prior penalty) of frame ``b``."""
        pen = _prior_pen(cm, None if priors is None else priors[b], len(cands), allow_missing)
        frame = _Frame(cm, cands, allow_missing, pen)
        res = frame.solve(None)
        if res is None:  # pragma: no cover - every frame here has a feasible labelling
            res = FrameResult({p: -1 for p in cm.parts}, _INF, 1, True, False)
        return frame, res, pen

    frames = list(frames)  # any sequence of frames (each is read by index)
    n = len(frames)
    results: list = [None] * n
    own = np.zeros(n, np.int8)  # 1: scores at least the threshold, 0: below, -1: waiting (smoothed)

    def first_pass(lo: int, hi: int, room: int) -> dict:
        """Frames lo..hi−1: each relaxed DP, and the search of each frame that does not wait;
        returns the waiting frames (their tables kept while they take at most ``room`` bytes).
        A frame waits only on frames of its own run, so runs on threads do not race."""
        waiting, kept = {}, 0
        for b in range(lo, hi):
            start = time.perf_counter() - (0.0 if spent is None else float(spent[b]))
            cands = np.asarray(frames[b], float).reshape(-1, 4)
            if not allow_missing and len(cands) < n_parts:
                results[b] = FrameResult({p: -1 for p in cm.parts}, _INF, 0, True, False, -_INF, False)
                continue
            frame, root, pen = root_of(b, cands)
            if (half and np.isfinite(root.cost) and (c_ref - root.cost) / n_parts >= threshold
                    and _conflict(root.assignment) is not None and (own[max(lo, b - half):b] == 0).any()):
                size = frame.u.nbytes + frame.p.nbytes
                keep = kept + size <= room
                kept += keep * size
                waiting[b] = _Deferred(cands, pen, frame if keep else None, root, time.perf_counter() - start)
                own[b] = -1
                continue
            res = finish(frame, root, start, threshold)
            res.seconds = time.perf_counter() - start
            results[b] = res
            own[b] = res.person
        return waiting

    runs = min(4 * int(threads), n // _MIN_RUN) if threads > 1 else 1  # more runs than threads: they balance
    if runs > 1:  # the DP kernels release the GIL: runs of frames on threads
        edges = np.linspace(0, n, runs + 1).astype(int)
        with ThreadPoolExecutor(min(int(threads), runs)) as pool:
            parts = list(pool.map(lambda e: first_pass(int(e[0]), int(e[1]), _DEFER_BYTES // runs),
                                  zip(edges[:-1], edges[1:])))
        waiting = {b: w for part in parts for b, w in part.items()}
    else:
        waiting = first_pass(0, n, _DEFER_BYTES)

    def search(b: int, thr: float | None) -> FrameResult:
        """Search waiting frame ``b`` now (its budget less the time its relaxed DP took)."""
        w = waiting.pop(b)
        start = time.perf_counter()
        frame = w.frame if w.frame is not None else _Frame(cm, w.cands, allow_missing, w.pen)
        res = finish(frame, w.root, start - w.seconds, thr)
        res.seconds = w.seconds + time.perf_counter() - start
        own[b] = res.score >= threshold if thr is None else res.person
        results[b] = res
        return res

    while waiting:
        sure = _majority(own == 1, half)
        must = [b for b in waiting if sure[b]]
        if must:  # a person whatever the rest: its labelling is needed
            search(must[0], None)
            continue
        open_ = np.flatnonzero(sure != _majority(own != 0, half))
        if not len(open_):
            break
        depends = {b: int(((open_ >= b - half) & (open_ <= b + half)).sum()) for b in waiting}
        search(max(depends, key=lambda b: (depends[b], -b)), threshold)
    for b, w in waiting.items():  # no decision depends on them: empty, scored by the relaxed DP
        res = nobody(cm, (c_ref - w.root.cost) / n_parts)
        res.seconds = w.seconds
        results[b] = res
        own[b] = 0
    if not half:
        return results
    person = _majority(own == 1, half)
    for b in np.flatnonzero(person):
        res = results[b]
        if res.person or not res.feasible:
            continue
        start = time.perf_counter() - res.seconds  # the frame's work so far counts in its budget
        cands = np.asarray(frames[b], float).reshape(-1, 4)
        frame, root, _ = root_of(b, cands)
        found = finish(frame, root, start, None)
        found.nodes += res.nodes
        found.seconds = time.perf_counter() - start
        results[b] = found
    for b in np.flatnonzero(~person):
        res = results[b]
        if res.person:
            empty = nobody(cm, res.score)
            empty.nodes, empty.seconds = res.nodes, res.seconds
            results[b] = empty
    return results


def solve_frame(cm: CompiledModel, cands: np.ndarray, *, allow_missing: bool = False,
                max_nodes: int = 200) -> FrameResult:
    """Globally optimal labelling of one frame; raises `BiomotionError` when infeasible."""
    res = solve_frames(cm, [cands], allow_missing=allow_missing, max_nodes=max_nodes)[0]
    if not res.feasible:
        raise BiomotionError(f"{len(cands)} candidates for {len(cm.parts)} parts: cannot label without allow_missing",
                             params=("allow_missing",))
    return res
