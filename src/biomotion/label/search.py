"""Distinct labellings: the search over the DP's relaxed optima, with a bounded budget per frame.

The DP (`biomotion.label.kernels`) enforces distinct candidates only inside each triangle, so
its optimum is a lower bound on the best labelling that gives each candidate to at most one
part. When parts p_1..p_r share a candidate c, a best-first branch and bound makes r + 1
disjoint children — "p_k takes c and no other part does" for each k (the DP with p_k forced to
c and c forbidden to every other part), and "none of p_1..p_r takes c" — and re-runs the DP in
each; the first distinct solution popped is the global optimum (exact, like the brute force it
is tested against). Each node's DP runs in compiled code on the one frame (`kernels.dp_single`).

The search has a budget per frame: ``max_nodes`` DP runs and ``time_budget`` seconds. Past
three quarters of it, the search dives from its best open node (always the cheapest child) to a
distinct labelling; past all of it, each contested candidate stays with one part and the others
are labelled missing (with the missing state) or moved to the nearest free candidates (without). Such a frame is reported ``exact=False``; no
labelling ever gives one candidate to two parts.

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
needed on clutter-only frames, where the search is slowest). A frame the search did not solve
exactly is scored from the tightest lower bound on C_best it proved (the cheapest open node's
relaxed cost), so its score is an upper bound on the best labelling's, while its ``cost`` is
that of the labelling returned.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass

import numpy as np

from ..errors import BiomotionError
from .compiled import CompiledModel
from .kernels import dp_single, frame_tables

__all__ = ["FrameResult", "solve_frame", "solve_frames", "dp_frame", "none_cost", "clutter_cost", "nobody"]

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


def none_cost(cm: CompiledModel) -> float:
    """C_none: the cost (nats) of labelling every part missing (no person; module docstring)."""
    if cm.none is None:
        stack = cm.stacks[True]
        n_u, n_p = stack.gu.shape[1], stack.qp.shape[1] // 4
        cm.none = float(dp_single(stack, np.zeros((n_u, 0)), np.zeros((n_p, 0, 0)), np.zeros((len(cm.parts), 1)),
                                  allow_missing=True)[0])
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

    def solve(self, forbid: dict, force: dict | None = None) -> FrameResult | None:
        """The relaxed optimum with ``forbid`` (part -> candidates it may not take) and ``force``
        (part -> the candidate it must take); None when infeasible."""
        pen = self.base
        if forbid or force:
            pen = pen.copy()
            for part, cs in forbid.items():
                pen[self.index[part], list(cs)] = _INF
            for part, c in (force or {}).items():
                row = pen[self.index[part]]
                keep = row[c]
                row[:] = _INF
                row[c] = keep
        cost, state = dp_single(self.stack, self.u, self.p, pen, allow_missing=self.allow_missing)
        if not np.isfinite(cost):
            return None
        return FrameResult({p: (int(v) if v < self.m else -1) for p, v in zip(self.cm.parts, state)}, float(cost))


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
    res = _Frame(cm, np.asarray(cands, float).reshape(-1, 4), allow_missing, None).solve(forbid or {})
    if res is None:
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


def _distinct_repair(frame: "_Frame", res: FrameResult, nodes: int) -> FrameResult:
    """Each contested candidate kept by its first part, the others labelled missing; the cost is
    that of the repaired labelling (the DP with it forced), not the relaxed optimum's."""
    seen: set = set()
    assign = {}
    for p, c in res.assignment.items():
        assign[p] = -1 if (c >= 0 and c in seen) else c
        if c >= 0:
            seen.add(c)
    forced = frame.solve({}, {p: (c if c >= 0 else frame.m) for p, c in assign.items()})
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
    forced = frame.solve({}, assign)
    cost = forced.cost if forced is not None else _INF
    return FrameResult(assign, cost, nodes + 1, False, True)


def _branch_and_bound(frame: _Frame, root: FrameResult, *, max_nodes: int, time_budget: float | None,
                      start: float) -> FrameResult:
    """Best-first search until the labelling gives each candidate to at most one part.

    A node whose relaxed optimum gives candidate c to parts p_1..p_r has r + 1 disjoint children
    (`children`). Every feasible labelling lies in one child, and a child's DP optimum is a lower
    bound on its labellings, so the first distinct optimum popped is the global one.
    """
    parts_all = frame.cm.parts

    def children(node, res):
        """Split on the most-shared candidate c of parts p_1..p_r into disjoint children: "p_k
        takes c (and no other part does)" for each k, and "none of p_1..p_r takes c"."""
        forbid, force = node
        parts, cand = _conflict(res.assignment)
        out = []
        for keep in parts:
            if keep in force:  # already forced elsewhere: it cannot take c
                continue
            f = {q: set(v) for q, v in forbid.items()}
            for p in parts_all:
                if p != keep:
                    f.setdefault(p, set()).add(cand)
            if cand in f.get(keep, ()):
                continue
            fo = dict(force)
            fo[keep] = cand
            child = frame.solve(f, fo)
            if child is not None:
                out.append(((f, fo), child))
        f = {q: set(v) for q, v in forbid.items()}
        for p in parts:
            f.setdefault(p, set()).add(cand)
        child = frame.solve(f, force)
        if child is not None:
            out.append(((f, dict(force)), child))
        return out

    def spent(frac: float, n_limit: int) -> bool:
        return nodes >= n_limit or (bool(time_budget) and time.perf_counter() >= start + frac * time_budget)

    heap = [(root.cost, 0, ({}, {}), root)]
    counter, nodes = 1, 1
    while heap:
        cost, _, node, res = heapq.heappop(heap)
        if _conflict(res.assignment) is None:
            res.nodes = nodes
            return res
        if spent(0.75, max_nodes):
            lower = cost  # the cheapest open node: no distinct labelling costs less
            # Out of budget: dive greedily from the best open node to a distinct labelling (feasible,
            # not proven optimal), within the rest of the budget; then repair what is left.
            while _conflict(res.assignment) is not None and not spent(1.0, 2 * max_nodes):
                kids = children(node, res)
                nodes += len(kids)
                if not kids:
                    break
                node, res = min(kids, key=lambda fr: fr[1].cost)
            if _conflict(res.assignment) is not None:
                res = _distinct_repair(frame, res, nodes) if frame.allow_missing else \
                    _assignment_repair(frame, res, nodes)
            else:
                res.nodes = nodes
            res.exact, res.bound = False, lower
            return res
        for f, child in children(node, res):
            nodes += 1
            heapq.heappush(heap, (child.cost, counter, f, child))
            counter += 1
    root.exact, root.nodes, root.bound = False, nodes, root.cost
    return root


def nobody(cm: CompiledModel, score: float) -> FrameResult:
    """The result of a frame judged to hold no person: every part missing, cost C_none, the
    frame's ``score`` kept."""
    return FrameResult({p: -1 for p in cm.parts}, none_cost(cm), 1, True, True, score, False)


def solve_frames(cm: CompiledModel, frames: list, *, allow_missing: bool = False, max_nodes: int = 200, time_budget: float | None = None, priors: list | None = None,
                 person_threshold: float | None = None) -> list[FrameResult]:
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

    Returns
    -------
    list of FrameResult, one per frame. A frame with fewer candidates than parts and no missing
    state is returned infeasible (all missing, cost inf).
    """
    n_parts = len(cm.parts)
    c_ref = clutter_cost(cm)
    results: list = []
    for b, cands in enumerate(frames):
        start = time.perf_counter()
        cands = np.asarray(cands, float).reshape(-1, 4)
        if not allow_missing and len(cands) < n_parts:
            results.append(FrameResult({p: -1 for p in cm.parts}, _INF, 0, True, False, -_INF, False))
            continue
        frame = _Frame(cm, cands, allow_missing, _prior_pen(cm, None if priors is None else priors[b], len(cands),
                                                            allow_missing))
        res = frame.solve({})
        if res is None:  # pragma: no cover - every frame here has a feasible labelling
            res = FrameResult({p: -1 for p in cm.parts}, _INF, 1, True, False)
        bound = (c_ref - res.cost) / n_parts
        if person_threshold is not None and bound < person_threshold:
            res = nobody(cm, bound)
        else:
            if _conflict(res.assignment) is not None:
                res = _branch_and_bound(frame, res, max_nodes=max_nodes, time_budget=time_budget, start=start)
            res.score = (c_ref - (res.cost if res.exact else res.bound)) / n_parts
            if person_threshold is not None and res.score < person_threshold:
                res = nobody(cm, res.score)
        res.seconds = time.perf_counter() - start
        results.append(res)
    return results


def solve_frame(cm: CompiledModel, cands: np.ndarray, *, allow_missing: bool = False,
                max_nodes: int = 200) -> FrameResult:
    """Globally optimal labelling of one frame; raises `BiomotionError` when infeasible."""
    res = solve_frames(cm, [cands], allow_missing=allow_missing, max_nodes=max_nodes)[0]
    if not res.feasible:
        raise BiomotionError(f"{len(cands)} candidates for {len(cm.parts)} parts: cannot label without allow_missing",
                             params=("allow_missing",))
    return res
