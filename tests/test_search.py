"""The compiled DP kernel, the bounded search and the person-present decision (label/kernels.py,
label/search.py), and the options that set them (`label --frames-out`, `--time-budget`,
`--person-threshold`, `--always-person`)."""

import csv
import json

import numpy as np
import pytest

from biomotion.body import GRAPH_A, GRAPH_B, PART_INDEX
from biomotion.camera import OrthoCamera, project_motion
from biomotion.corrupt import corrupt
from biomotion.label import compile_model, fit_model, solve_frames
from biomotion.label.bruteforce import assignment_costs
from biomotion.label.default import default_model_path
from biomotion.label.kernels import batch_tables, dp_batch, dp_single, frame_tables, min_marginals
from biomotion.label.mixture import load_labeller
from biomotion.errors import BiomotionError
from biomotion.label.defaults import DEFAULT_WIDEN, WIDENED_PERSON_THRESHOLD
from biomotion.label.run import DEFAULT_PERSON_SMOOTH, DEFAULT_PERSON_THRESHOLD, SequenceLabeller, person_decisions
from biomotion.label.search import clutter_cost, none_cost
from biomotion.motion import synthesize
from biomotion.tracks import write_candidates

from conftest import run_cli


@pytest.fixture(scope="module")
def walk_truth():
    return project_motion(synthesize("walk", seed=21, n_frames=120),
                          OrthoCamera(azimuth=60, follow=True, px_per_m=200))  # the default model's scale


@pytest.fixture(scope="module", params=["a", "b"])
def compiled(request):
    graph = GRAPH_A if request.param == "a" else GRAPH_B
    tracks = [project_motion(synthesize("walk", seed=s, n_frames=120),
                             OrthoCamera(azimuth=60, follow=True, px_per_m=200)) for s in (1, 2)]
    return compile_model(fit_model(tracks, graph))


@pytest.fixture(scope="module")
def default_components():
    mix = load_labeller(default_model_path())
    return [compile_model(m) for m in mix.models], mix.azimuths


def _clutter(truth, t, n, rng):
    """n points spread over (and a quarter beyond) the body's box, moving like body parts."""
    ref = truth.xy[t][~np.isnan(truth.xy[t, :, 0])]
    lo, hi = ref.min(0), ref.max(0)
    pad = 0.25 * (hi - lo)
    pos = rng.uniform(lo - pad, hi + pad, (n, 2))
    vel = truth.v[t][rng.integers(0, len(truth.v[t]), n)] + rng.normal(0, 0.7, (n, 2))
    return np.concatenate([pos, vel], 1)


def _forced_cost(cm, cands, assignment: dict) -> float:
    """The cost (nats) of one labelling of a frame: the DP with every part forced onto its state
    (a candidate index, or len(cands) for missing)."""
    u, p = frame_tables(cm.stacks[True], cands)
    pen = np.full((len(cm.parts), len(cands) + 1), np.inf)
    for i, part in enumerate(cm.parts):
        pen[i, assignment[part]] = 0.0
    return float(dp_single(cm.stacks[True], u, p, pen, allow_missing=True)[0])


def _crowded(truth, times, rng, *, keep: int, copies: int, jitter: float) -> list:
    """Frames of ``keep`` of a walker's points, each with ``copies`` jittered copies (σ
    ``jitter`` px): many parts want the same few candidates."""
    frames = []
    for t in times:
        f = truth.features()[t]
        f = f[~np.isnan(f[:, 0])]
        kept = f[rng.choice(len(f), keep, replace=False)]
        frames.append(np.concatenate([kept + rng.normal(0, jitter, kept.shape) for _ in range(copies)]))
    return frames


@pytest.mark.parametrize("allow_missing", [False, True])
def test_compiled_kernel_equals_the_numpy_dp(compiled, walk_truth, allow_missing):
    """Same relaxed optimum (cost and a labelling of that cost) as the batched numpy DP, with
    random per-part added costs and forbidden candidates, from 1 to 24 candidates."""
    rng = np.random.default_rng(3)
    stack = compiled.stacks[allow_missing]
    n = len(compiled.parts)
    for trial in range(24):
        m = int(rng.integers(1 if allow_missing else n, 25))  # (m = 0: test_none_cost_is_the_all_missing_labelling)
        f = walk_truth.features()[trial]
        f = f[~np.isnan(f[:, 0])]
        cands = np.concatenate([f, _clutter(walk_truth, trial, max(m - len(f), 0), rng)])[:m]
        rng.shuffle(cands)
        k = m + 1 if allow_missing else m
        pen = rng.normal(0, 2, (n, k))
        pen[rng.random((n, k)) < 0.1] = np.inf
        if not allow_missing:
            pen[:, :] = np.where(np.isinf(pen), 0.0, pen)
        u, p = frame_tables(stack, cands)
        batch = batch_tables(stack, [cands])
        assert np.allclose(np.where(np.isinf(u), 0, u), np.where(np.isinf(batch.u[0]), 0, batch.u[0]))
        cost, state = dp_single(stack, u, p, pen, allow_missing=allow_missing)
        ref, _ = dp_batch(stack, batch, {part: pen[i:i + 1] for i, part in enumerate(compiled.parts)},
                          allow_missing=allow_missing)
        assert cost == pytest.approx(ref[0], rel=1e-9, abs=1e-7)
        if np.isfinite(cost):  # the labelling it returns costs what it says
            forced = np.full_like(pen, np.inf)
            forced[np.arange(n), state] = pen[np.arange(n), state]
            again, _ = dp_single(stack, u, p, forced, allow_missing=allow_missing)
            assert again == pytest.approx(cost, rel=1e-9, abs=1e-7)


def test_the_best_candidate_forbidden_to_its_part_is_never_taken(compiled, walk_truth):
    """A part with one state forbidden runs over all its states (`kernels._allowed_states`);
    forbidding each part's own true candidate in turn (every other state allowed) still gives
    the numpy DP's optimum, and never that candidate for that part."""
    rng = np.random.default_rng(8)
    stack = compiled.stacks[True]
    n = len(compiled.parts)
    f = walk_truth.features()[7]
    f = f[~np.isnan(f[:, 0])]
    cands = np.concatenate([f, _clutter(walk_truth, 7, 16, rng)])
    m = len(cands)
    u, p = frame_tables(stack, cands)
    batch = batch_tables(stack, [cands])
    free = dp_single(stack, u, p, np.zeros((n, m + 1)), allow_missing=True)[1]
    moved = 0
    for i in range(n):
        if free[i] >= m:
            continue
        pen = np.zeros((n, m + 1))
        pen[i, free[i]] = np.inf  # the state the unconstrained optimum gave part i
        cost, state = dp_single(stack, u, p, pen, allow_missing=True)
        ref, _ = dp_batch(stack, batch, {part: pen[j:j + 1] for j, part in enumerate(compiled.parts)},
                          allow_missing=True)
        assert cost == pytest.approx(ref[0], rel=1e-9, abs=1e-7)
        assert state[i] != free[i]
        moved += 1
    assert moved >= n // 2


@pytest.mark.parametrize("allow_missing", [False, True])
def test_frame_tables_hold_the_free_parts_pairs_transposed(compiled, walk_truth, allow_missing):
    """The one-frame tables are the batched ones, except that a stage's (free, ·) pair tables
    (`KernelLayout.free_last`, and only those) hold the free part last: the transpose, entry for
    entry; every diagonal is +inf (one candidate cannot take two parts of a triangle)."""
    stack = compiled.stacks[allow_missing]
    lay = stack.layout
    assert lay.free_last.shape == (stack.qp.shape[1] // 4,)
    roles = lay.pcol[:, :, :2]
    assert set(np.flatnonzero(lay.free_last)) == set(roles[roles >= 0].tolist())
    assert not lay.free_last[lay.pcol[:, :, 2][lay.pcol[:, :, 2] >= 0]].any()
    f = walk_truth.features()[7]
    cands = np.concatenate([f[~np.isnan(f[:, 0])], _clutter(walk_truth, 7, 6, np.random.default_rng(1))])
    given = cands.copy()
    u, p = frame_tables(stack, cands)
    assert np.array_equal(cands, given)  # the positions are centred on a copy
    batch = batch_tables(stack, [cands])
    ref = batch.p[0]
    off = ~np.eye(len(cands), dtype=bool)
    for r in range(len(p)):
        want = ref[r].T if lay.free_last[r] else ref[r]
        assert np.allclose(p[r][off], want[off], rtol=1e-12, atol=1e-9)
        assert np.isinf(np.diag(p[r])).all()
    assert np.allclose(u, batch.u[0], rtol=1e-12, atol=1e-9)
    # centred: the same tables wherever the frame lies in the image
    moved = cands + np.array([317.25, -141.5, 0.0, 0.0])
    u2, p2 = frame_tables(stack, moved)
    assert np.allclose(u2, u, rtol=1e-9, atol=1e-6) and np.allclose(p2[:, off], p[:, off], rtol=1e-9, atol=1e-6)


def test_none_cost_is_the_all_missing_labelling(compiled, walk_truth):
    """C_none is what the DP gives a frame with no candidates (every part missing)."""
    res = solve_frames(compiled, [np.zeros((0, 4))], allow_missing=True)[0]
    assert all(c == -1 for c in res.assignment.values())
    assert res.cost == pytest.approx(none_cost(compiled))
    assert res.score == pytest.approx(0.0, abs=1e-12)


def test_never_a_candidate_twice_whatever_the_budget(compiled, walk_truth):
    """Crowded frames (near-coincident copies of a few points, 32 candidates) under a budget of one
    DP run or a microsecond: each candidate goes to one part at most, the frames that ran out are
    marked inexact, and with no budget at all the same frames are solved exactly."""
    rng = np.random.default_rng(5)
    frames = _crowded(walk_truth, range(0, 120, 12), rng, keep=4, copies=8, jitter=0.05)
    for kw in ({"max_nodes": 1}, {"time_budget": 1e-6}):
        for am in (False, True):
            res = solve_frames(compiled, frames, allow_missing=am, **kw)
            assert any(not r.exact for r in res)
            for r, f in zip(res, frames):
                used = [c for c in r.assignment.values() if c >= 0]
                assert len(used) == len(set(used))
                assert r.feasible
                # the reported cost is the returned labelling's own, not the relaxed optimum's
                own = assignment_costs(compiled.model, f, np.array([[r.assignment[p] for p in compiled.parts]]))[0]
                assert own == pytest.approx(r.cost, rel=1e-9)
                if not r.exact:  # scored from a proven lower bound on the best labelling's cost
                    assert r.bound <= r.cost + 1e-9 and r.score == pytest.approx((none_cost(compiled) - r.bound) / len(compiled.parts))
    exact = solve_frames(compiled, frames[:3], allow_missing=True, max_nodes=100000)
    assert all(r.exact for r in exact)
    # the bound an inexact frame is scored from is a true lower bound on the best labelling
    for r, best in zip(solve_frames(compiled, frames[:3], allow_missing=True, max_nodes=3), exact):
        assert (r.cost if r.exact else r.bound) <= best.cost + 1e-9 <= r.cost + 2e-9
    for r in exact:
        used = [c for c in r.assignment.values() if c >= 0]
        assert len(used) == len(set(used))


def test_lagrangian_bounds_find_the_same_optimum_as_plain_splitting(compiled, walk_truth, monkeypatch):
    """Frames where many parts share candidates (a few of a walker's points, tripled): the
    search with subgradient steps on the multipliers finds labellings of the same cost as the
    search without them (every node bounded by its relaxed optimum alone), each distinct and of
    its reported cost. (On such copies the steps cost more DP runs than they save; on frames
    recorded from the labeller they save: `_lagrangian_search`.)"""
    import biomotion.label.search as search

    rng = np.random.default_rng(17)
    frames = _crowded(walk_truth, range(0, 120, 30), rng, keep=6, copies=3, jitter=0.3)  # 18 candidates
    runs, default = {}, search._LAG_STEPS
    for steps in (default, 0):
        monkeypatch.setattr(search, "_LAG_STEPS", steps)
        res = solve_frames(compiled, frames, allow_missing=True, max_nodes=100000)
        runs[steps] = res
        for r, f in zip(res, frames):
            assert r.exact
            used = [c for c in r.assignment.values() if c >= 0]
            assert len(used) == len(set(used))
            own = assignment_costs(compiled.model, f, np.array([[r.assignment[p] for p in compiled.parts]]))[0]
            assert own == pytest.approx(r.cost, rel=1e-9)
    with_steps, plain = runs[default], runs[0]
    assert [r.cost for r in with_steps] == pytest.approx([r.cost for r in plain], rel=1e-9, abs=1e-7)
    assert [r.nodes for r in with_steps] != [r.nodes for r in plain]  # the steps ran


@pytest.mark.parametrize("allow_missing", [False, True])
def test_min_marginals_are_the_dp_with_each_part_forced(compiled, walk_truth, allow_missing):
    """Entry (q, x) of the min-marginals is the relaxed optimum with part q forced to state x
    (one DP run each), +inf exactly where that is infeasible; random added costs, some forbidden."""
    rng = np.random.default_rng(8)
    stack = compiled.stacks[allow_missing]
    n = len(compiled.parts)
    for trial in range(4):
        m = int(rng.integers(1 if allow_missing else n, 21))
        f = walk_truth.features()[trial * 7]
        f = f[~np.isnan(f[:, 0])]
        cands = np.concatenate([f, _clutter(walk_truth, trial, 12, rng)])[:m]
        rng.shuffle(cands)
        k = m + 1 if allow_missing else m
        pen = rng.normal(0, 2, (n, k))
        pen[rng.random((n, k)) < 0.1] = np.inf
        u, p = frame_tables(stack, cands)
        got = min_marginals(stack, u, p, pen, allow_missing=allow_missing)
        want = np.full((n, k), np.inf)
        for q in range(n):
            for x in range(k):
                forced = pen.copy()
                forced[q] = np.inf
                forced[q, x] = pen[q, x]
                want[q, x] = dp_single(stack, u, p, forced, allow_missing=allow_missing)[0]
        assert (np.isfinite(got) == np.isfinite(want)).all()
        fin = np.isfinite(want)
        np.testing.assert_allclose(got[fin], want[fin], rtol=1e-9, atol=1e-7)


def test_pruning_by_min_marginals_keeps_the_optimum(compiled, walk_truth, monkeypatch):
    """Crowded frames searched to the end with and without the pruning (min-marginals replaced by
    −inf, which cut nothing): the same optimal costs, each labelling distinct; the pruning cut."""
    import biomotion.label.search as search

    rng = np.random.default_rng(23)
    times = range(5, 120, 25)
    frames = [np.concatenate([f, _clutter(walk_truth, t, 6, rng)])
              for t, f in zip(times, _crowded(walk_truth, times, rng, keep=7, copies=3, jitter=0.4))]
    cut = []

    def counting(stack, u, p, pen, *, allow_missing):
        got = min_marginals(stack, u, p, pen, allow_missing=allow_missing)
        cut.append(got)
        return got

    monkeypatch.setattr(search, "min_marginals", counting)
    pruned = solve_frames(compiled, frames, allow_missing=True, max_nodes=100000)
    assert cut  # the searches pruned
    monkeypatch.setattr(search, "min_marginals", lambda stack, u, p, pen, allow_missing: np.full(pen.shape, -np.inf))
    plain = solve_frames(compiled, frames, allow_missing=True, max_nodes=100000)
    assert [r.cost for r in pruned] == pytest.approx([r.cost for r in plain], rel=1e-9, abs=1e-7)
    for r in pruned:
        assert r.exact
        used = [c for c in r.assignment.values() if c >= 0]
        assert len(used) == len(set(used))


def test_person_score_reference_does_not_depend_on_the_presence_priors(compiled, walk_truth):
    """C_clutter is C_none without the presence priors' say: equal to C_none for a model that
    expects every part seen (priors at 1 - floor), and the same whatever the priors (a side
    view's far parts at 0.5), while C_none itself moves by the priors' terms."""
    import dataclasses

    model = compiled.model
    assert all(np.allclose(t.presence, 1 - model.presence_floor) for t in model.triangles)
    assert clutter_cost(compiled) == pytest.approx(none_cost(compiled), abs=1e-9)
    hidden = {"left_hip", "left_shoulder", "left_knee"}
    tris = [dataclasses.replace(t, presence=np.array([0.5 if p in hidden else q for p, q in zip(t.parts, t.presence)]))
            for t in model.triangles]
    side = compile_model(dataclasses.replace(model, triangles=tris))
    free = [t.parts[0] for t in model.triangles[:-1]] + list(model.triangles[-1].parts)
    shift = sum(np.log(0.5) - np.log(model.presence_floor) for p in free if p in hidden)  # -log(1-q) falls by this
    assert none_cost(side) == pytest.approx(none_cost(compiled) - shift, abs=1e-6)
    assert clutter_cost(side) == pytest.approx(clutter_cost(compiled), abs=1e-6)
    # a frame's score is its best labelling's cost against C_clutter
    cands, _, _ = corrupt(walk_truth, spurious=4, seed=3)
    a, b = (solve_frames(cm, cands.frames[:3], allow_missing=True)[0] for cm in (compiled, side))
    n = len(compiled.parts)
    assert a.score == pytest.approx((clutter_cost(compiled) - a.cost) / n)
    assert b.score == pytest.approx((clutter_cost(side) - b.cost) / n)


def test_person_present_decision(default_components, walk_truth):
    """With the default model and threshold, at the model's scale (200 px/m): clutter-only frames
    (16–32 points) are judged empty and labelled all missing; frames of a walker the model never
    saw, with 8 spurious points, are judged to hold a person. (The ROC over views and walkers:
    benchmarks/person_present.py.)"""
    cms, azimuths = default_components
    rng = np.random.default_rng(11)
    cands, _, _ = corrupt(walk_truth, spurious=8, jitter=0.5, seed=2)
    clutter = [_clutter(walk_truth, t, int(rng.integers(16, 33)), rng) for t in range(60)]
    # the search bounded by DP runs only: a frame that ends over the budget is scored from a
    # bound, and with a time budget that bound (so the scores asserted) would follow the load
    seq = SequenceLabeller(cms, allow_missing=True, view_azimuths=azimuths, scale=None, time_budget=None)
    person = seq.label_window(cands.frames[:60])
    empty = seq.label_window(clutter)
    assert person.person.mean() >= 0.95
    assert (~empty.person).mean() >= 0.8
    assert (empty.candidate[~empty.person] == -1).all()
    # each frame's decision is that of the median of the exact scores of every frame; a frame
    # left unsearched because no decision needed it records its relaxed optimum's score, above
    # its exact one
    # (by the component that judged them: the labelling's view choice may be another, `choose_views`)
    exact = np.array([r.score for r in solve_frames(cms[empty.person_component], clutter, allow_missing=True,
                                                    max_nodes=100_000)])
    np.testing.assert_array_equal(empty.person, person_decisions(exact, DEFAULT_PERSON_THRESHOLD,
                                                                 DEFAULT_PERSON_SMOOTH))
    assert (empty.score >= exact - 1e-9).all()
    assert np.median(person.score) > np.median(empty.score) + 1.0
    assert seq.stats.empty_frames == int((~person.person).sum() + (~empty.person).sum())
    off = SequenceLabeller(cms, allow_missing=True, view_azimuths=azimuths, scale=None, person_threshold=None)
    assert off.label_window(clutter).person.all()


def test_second_opinion_makes_a_person_of_what_either_model_judges_one(default_components):
    """With widening, the frames the widened labelling judges empty are judged again by the
    fitted model: each decision is the smoothed widened decision OR the smoothed fitted one (of
    the exact scores of every frame), and every frame judged a person gets the widened labelling;
    without the second opinion, the widened decision alone."""
    from biomotion.label.run import widened_components

    cms, azimuths = default_components
    cm = cms[azimuths.index(60.0)]
    wide = widened_components([cm], [60.0], 2.0)[0]
    truth = project_motion(synthesize("happy-walk", seed=21, n_frames=60),
                           OrthoCamera(azimuth=60, follow=True, px_per_m=200))
    rng = np.random.default_rng(11)
    cands, _, _ = corrupt(truth, spurious=8, drop=0.1, jitter=0.5, seed=2)
    frames = list(cands.frames[:30]) + [_clutter(truth, t, int(rng.integers(16, 33)), rng) for t in range(30)] \
        + list(cands.frames[30:60])
    exact = {name: solve_frames(c, frames, allow_missing=True, max_nodes=100_000) for name, c in
             (("wide", wide), ("fitted", cm))}
    scores = {name: np.array([r.score for r in res]) for name, res in exact.items()}
    high = 6.3  # above many of this happy walker's widened scores: the second opinion has work
    by_wide = person_decisions(scores["wide"], high, DEFAULT_PERSON_SMOOTH)
    by_fitted = person_decisions(scores["fitted"], DEFAULT_PERSON_THRESHOLD, DEFAULT_PERSON_SMOOTH)
    only_fitted = by_fitted & ~by_wide
    assert by_wide.sum() >= 10 and only_fitted.sum() >= 10 and (~by_wide & ~by_fitted).sum() >= 20
    kw = dict(allow_missing=True, view_azimuths=[60.0], scale=None, time_budget=None, max_nodes=100_000,
              body_check=False, widen=2.0, person_threshold=high)
    seq = SequenceLabeller([cm], fitted_threshold=DEFAULT_PERSON_THRESHOLD, **kw)
    win = seq.label_window(frames)
    np.testing.assert_array_equal(win.person, by_wide | by_fitted)
    assert seq.stats.second_opinion_frames == only_fitted.sum()
    cols = [PART_INDEX[p] for p in cm.parts]
    for t in np.flatnonzero(win.person):
        assert list(win.candidate[t, cols]) == [exact["wide"][t].assignment[p] for p in cm.parts], t
    assert (win.candidate[~win.person] == -1).all()
    # a threshold given comes without the second opinion ("auto" brings it)
    alone = SequenceLabeller([cm], **kw)
    assert alone.fitted_threshold is None
    np.testing.assert_array_equal(alone.label_window(frames).person, by_wide)
    assert SequenceLabeller([cm], widen=2.0).fitted_threshold == DEFAULT_PERSON_THRESHOLD
    assert SequenceLabeller([cm], widen=1.0).fitted_threshold is None
    # a component that is not widened (a side view's) is judged by the fitted threshold alone
    side = SequenceLabeller([cm], fitted_threshold=DEFAULT_PERSON_THRESHOLD,
                            **{**kw, "view_azimuths": [180.0]}).label_window(frames)
    np.testing.assert_array_equal(side.person, by_fitted)
    assert SequenceLabeller([cm], fitted_threshold=DEFAULT_PERSON_THRESHOLD,
                            **{**kw, "widen": 1.0}).label_window(frames).person.sum() == \
        person_decisions(scores["fitted"], high, DEFAULT_PERSON_SMOOTH).sum()
    with pytest.raises(BiomotionError, match="fitted_threshold"):
        SequenceLabeller([cm], fitted_threshold="low")


def test_seconds_already_spent_on_a_frame_come_off_its_search_budget(default_components, walk_truth):
    """``spent``: a frame labelled before (a second opinion) has that much less of its time
    budget; out of it, a search stops at once (inexact, far fewer DP runs), and the frame's
    seconds count the earlier work."""
    cms, azimuths = default_components
    cm = cms[azimuths.index(60.0)]
    cands, _, _ = corrupt(walk_truth, spurious=16, jitter=0.5, seed=2)
    frames = list(cands.frames[:30])
    fresh = solve_frames(cm, frames, allow_missing=True, time_budget=0.015)
    late = solve_frames(cm, frames, allow_missing=True, time_budget=0.015, spent=[10.0] * len(frames))
    assert min(r.seconds for r in late) >= 10.0
    assert sum(r.nodes for r in late) < sum(r.nodes for r in fresh) / 2
    assert sum(not r.exact for r in late) > sum(not r.exact for r in fresh)
    assert all(len(set(c for c in r.assignment.values() if c >= 0)) == sum(c >= 0 for c in r.assignment.values())
               for r in late)  # still distinct


def test_a_labellings_cost_is_the_brute_force_sum_of_its_stages(compiled):
    """`labelling_costs` (the DP forced onto each labelling) equals the exhaustive reference's
    cost of the same labellings, with and without missing parts; a candidate shared within a
    triangle, or a part missing without the missing state, is not allowed (inf)."""
    from biomotion.label.search import labelling_costs

    rng = np.random.default_rng(3)
    truth = project_motion(synthesize("walk", seed=5, n_frames=10), OrthoCamera(azimuth=60, follow=True, px_per_m=200))
    cands = corrupt(truth, spurious=4, jitter=0.5, seed=1)[0].frames
    n = len(compiled.parts)
    for f in cands[:5]:
        labellings = np.array([rng.permutation(len(f))[:n] for _ in range(3)])
        with_missing = np.where(rng.random(labellings.shape) < 0.3, -1, labellings)
        for labs, am in ((labellings, False), (with_missing, True)):
            np.testing.assert_allclose(labelling_costs(compiled, f, labs, allow_missing=am),
                                       assignment_costs(compiled.model, f, labs), atol=1e-6)
        np.testing.assert_array_equal(labelling_costs(compiled, f, with_missing, allow_missing=False) == np.inf,
                                      (with_missing < 0).any(1))
    tri = compiled.model.triangles[0].parts
    shared = np.arange(n)
    shared[list(compiled.parts).index(tri[1])] = shared[list(compiled.parts).index(tri[0])]
    assert labelling_costs(compiled, cands[0], shared[None])[0] == np.inf
    with pytest.raises(BiomotionError):
        labelling_costs(compiled, cands[0], np.arange(n - 1)[None])


def test_no_labelling_scores_higher_by_the_fitted_model_than_by_the_widened_one(default_components, monkeypatch):
    """Widening Σ → f·Σ divides every labelling's Mahalanobis terms by f and adds the same
    K·log f to every labelling's cost (the missing parts' volumes grow as the Gaussians'
    normalisers do), C_none and C_clutter included, so cost_f(L) − cost_w(L) + K·log f ≥ 0 for
    every labelling L and no frame scores higher by the fitted model. The second opinion uses
    this to judge again only the frames whose widened scores could pass the fitted threshold:
    the same decisions and labels as judging every frame the widened labelling judges empty."""
    import biomotion.label.run as run
    from biomotion.label.model import widen_model

    cms, azimuths = default_components
    cm = cms[azimuths.index(90.0)]
    wide = compile_model(widen_model(cm.model, 2.0))
    shift = clutter_cost(wide) - clutter_cost(cm)
    assert shift > 0 and none_cost(wide) - none_cost(cm) == pytest.approx(shift, abs=1e-9)
    rng = np.random.default_rng(5)
    front = project_motion(synthesize("happy-walk", seed=21, n_frames=60),
                           OrthoCamera(azimuth=90, follow=True, px_per_m=200))
    cands, _, _ = corrupt(front, spurious=8, drop=0.1, jitter=0.5, seed=3)
    # sparse clutter (8-12 points), most of whose relaxed widened scores already fall below 4.7,
    # and dense clutter (16-32), whose do not
    frames = list(cands.frames[:30]) + [_clutter(front, t, int(rng.integers(8, 13)), rng) for t in range(30)] \
        + [_clutter(front, t, int(rng.integers(16, 33)), rng) for t in range(30)] + list(cands.frames[30:])
    fitted = solve_frames(cm, frames, allow_missing=True, max_nodes=100_000)
    widened = solve_frames(wide, frames, allow_missing=True, max_nodes=100_000)
    assert all(r.exact for r in fitted + widened)
    for f, w, cands_t in zip(fitted, widened, frames):
        assert f.score <= w.score + 1e-12
        n = len(cm.parts)
        random = []
        for _ in range(20):  # distinct candidates, some parts missing
            lab = np.concatenate([rng.permutation(len(cands_t)), np.full(n, -1)])[:n]
            rng.shuffle(lab)
            random.append(np.where(rng.random(n) < 0.3, -1, lab))
        labellings = np.array([[r.assignment[p] for p in cm.parts] for r in (f, w)] + random)
        gap = assignment_costs(cm.model, cands_t, labellings) - assignment_costs(wide.model, cands_t, labellings)
        assert (gap + shift >= -1e-9).all()  # 0 only for a labelling with no Mahalanobis term (all missing)
        np.testing.assert_allclose(assignment_costs(cm.model, cands_t, labellings[:1]), f.cost, atol=1e-6)
    # the second opinion, judging again only the frames it may judge a person, against judging
    # every frame the widened labelling judges empty (no bound: infinite slack)
    kw = dict(allow_missing=True, view_azimuths=[90.0], scale=None, time_budget=None, max_nodes=100_000,
              body_check=False, widen=2.0, person_threshold=6.3, fitted_threshold=DEFAULT_PERSON_THRESHOLD)
    judged = []
    real = run.solve_frames

    def counting(model, shown, **options):
        if model is cm:
            judged.append(len(shown))
        return real(model, shown, **options)

    monkeypatch.setattr(run, "solve_frames", counting)
    wins = {}
    for slack in (run._SCORE_SLACK, np.inf):
        monkeypatch.setattr(run, "_SCORE_SLACK", slack)
        judged.clear()
        seq = SequenceLabeller([cm], **kw)
        wins[slack] = (seq.label_window(frames), sum(judged), seq.stats.second_opinion_frames)
    (bounded, n_bounded, so_bounded), (every, n_every, so_every) = wins.values()
    np.testing.assert_array_equal(bounded.person, every.person)
    np.testing.assert_array_equal(bounded.candidate, every.candidate)
    assert so_bounded == so_every
    # the second opinion had work (persons the high widened threshold rejects), and the bound
    # spared it most of the sparse clutter (30 frames, less the smoothing's context)
    assert so_every >= 20 and n_every - n_bounded >= 20


def test_second_opinion_reads_each_decision_over_the_frames_it_needs():
    """The ranges the second opinion labels cover every flagged frame with the smoothing's
    frames either side, so a decision read inside a range is the whole window's."""
    from biomotion.label.run import _with_context

    assert _with_context(np.array([1, 0, 0, 0, 0, 0, 0, 1], bool), 1) == [(0, 2), (6, 8)]
    assert _with_context(np.array([0, 1, 0, 0, 1, 0], bool), 1) == [(0, 6)]
    assert _with_context(np.zeros(5, bool), 2) == []
    rng = np.random.default_rng(0)
    for _ in range(200):
        n, half = int(rng.integers(1, 40)), int(rng.integers(0, 4))
        flags, scores = rng.random(n) < 0.3, rng.normal(0, 1, n)
        whole = person_decisions(scores, 0.0, half)
        for lo, hi in _with_context(flags, half):
            inside = person_decisions(scores[lo:hi], 0.0, half)
            np.testing.assert_array_equal(inside[flags[lo:hi]], whole[lo:hi][flags[lo:hi]])
        assert sum(hi - lo for lo, hi in _with_context(flags, half)) <= n


def test_search_stops_once_a_frame_is_proven_below_the_person_threshold(default_components, walk_truth):
    """With a person threshold the search starts from "no person" as a labelling that scores the
    threshold: a frame whose labellings all score below it ends as soon as its bounds prove it,
    with the decision the full search would make, and fewer DP runs; a frame that holds a
    person gets the same labelling and cost as with no threshold."""
    cms, azimuths = default_components
    cm = cms[azimuths.index(60.0)]
    rng = np.random.default_rng(11)
    cands, _, _ = corrupt(walk_truth, spurious=8, jitter=0.5, seed=2)
    frames = list(cands.frames[:20]) + [_clutter(walk_truth, t, int(rng.integers(16, 33)), rng) for t in range(40)]
    got = solve_frames(cm, frames, allow_missing=True, max_nodes=100_000, person_threshold=DEFAULT_PERSON_THRESHOLD)
    full = solve_frames(cm, frames, allow_missing=True, max_nodes=100_000, person_threshold=None)
    assert all(r.exact for r in got + full)
    stopped = ties = 0
    for i, (g, f) in enumerate(zip(got, full)):
        assert g.person == (f.score >= DEFAULT_PERSON_THRESHOLD)
        if g.person:
            assert g.cost == pytest.approx(f.cost, abs=1e-9)
            if g.assignment != f.assignment:  # only another optimum: distinct, and as cheap when forced
                used = [c for c in g.assignment.values() if c >= 0]
                assert len(used) == len(set(used))
                forced = {p: (c if c >= 0 else len(frames[i])) for p, c in g.assignment.items()}
                assert _forced_cost(cm, frames[i], forced) == pytest.approx(f.cost, abs=1e-9)
                ties += 1
        else:
            assert all(c == -1 for c in g.assignment.values())
            assert f.score <= g.score < DEFAULT_PERSON_THRESHOLD  # the score recorded bounds the best labelling's
            stopped += 1 < g.nodes < f.nodes  # searched, and stopped before the full search's end
    assert sum(g.person for g in got[:20]) == 20 and sum(not g.person for g in got[20:]) >= 30
    assert stopped >= 3 and ties <= 2
    assert sum(g.nodes for g in got) < 0.5 * sum(f.nodes for f in full)


def test_smoothed_decisions_search_only_the_frames_a_decision_needs(default_components, walk_truth, monkeypatch):
    """With ``person_smooth`` the decisions, labellings and costs are those of searching every
    frame and taking the median of the exact scores, while frames whose search no decision
    needs are left unsearched (one DP run), judged empty and scored by their relaxed optimum,
    an upper bound on their own score; the same when no tables may be kept for later."""
    import biomotion.label.search as search

    cms, azimuths = default_components
    cm = cms[azimuths.index(60.0)]
    rng = np.random.default_rng(21)
    cands, _, _ = corrupt(walk_truth, spurious=8, jitter=0.5, seed=4)
    walker = list(cands.frames)
    frames = (walker[:20] + [_clutter(walk_truth, t, int(rng.integers(16, 33)), rng) for t in range(50)]
              + walker[40:52] + [_clutter(walk_truth, 52, 24, rng)] + walker[53:60])
    kw = dict(allow_missing=True, max_nodes=100_000)
    full = solve_frames(cm, frames, **kw)
    scores = np.array([r.score for r in full])
    want = person_decisions(scores, DEFAULT_PERSON_THRESHOLD, 2)
    assert want[:20].all() and not want[25:65].any() and want[70:].all()  # the lone clutter frame 82 outvoted
    runs = {}
    for keep in (search._DEFER_BYTES, 0):
        monkeypatch.setattr(search, "_DEFER_BYTES", keep)
        got = solve_frames(cm, frames, person_threshold=DEFAULT_PERSON_THRESHOLD, person_smooth=2, **kw)
        assert all(r.exact for r in got)
        np.testing.assert_array_equal([r.person for r in got], want)
        for g, f in zip(got, full):
            if g.person:
                assert g.cost == pytest.approx(f.cost, abs=1e-9)
                used = [c for c in g.assignment.values() if c >= 0]
                assert len(used) == len(set(used))
            else:
                assert all(c == -1 for c in g.assignment.values())
                assert g.score >= f.score - 1e-9
        # judged empty on one DP run though the relaxed optimum scores above the threshold:
        # a search (more DP runs, as every frame's exact score took) was left out
        left = [not g.person and g.nodes == 1 and g.score >= DEFAULT_PERSON_THRESHOLD for g in got]
        assert sum(left) >= 3, "no search was left out"
        assert all(f.nodes > 1 for f, l in zip(full, left) if l)
        runs[keep] = [(r.assignment, r.cost, r.person, r.nodes) for r in got]
    assert runs[0] == runs[search._DEFER_BYTES]
    # on threads (runs of frames, each waiting on its own frames only): the same labels and decisions
    monkeypatch.setattr(search, "_DEFER_BYTES", keep)
    threaded = solve_frames(cm, frames, person_threshold=DEFAULT_PERSON_THRESHOLD, person_smooth=2, threads=3, **kw)
    assert [(r.assignment, r.cost, r.person) for r in threaded] == [r[:3] for r in runs[0]]
    once = solve_frames(cm, iter(frames), person_threshold=DEFAULT_PERSON_THRESHOLD, person_smooth=2, **kw)
    assert [(r.assignment, r.cost, r.person, r.nodes) for r in once] == runs[0]  # frames from an iterator
    with pytest.raises(BiomotionError, match="person_smooth"):
        solve_frames(cm, frames[:2], person_smooth=1.5)
    with pytest.raises(BiomotionError, match="threads"):
        solve_frames(cm, frames[:2], threads=0)


def test_person_decisions_follow_the_median_of_neighbouring_scores():
    scores = np.array([5, 5, 1, 5, 5, 1, 1, 5, 1, 1, 1.0])
    np.testing.assert_array_equal(person_decisions(scores, 4.1, 0), scores >= 4.1)  # each frame alone
    got = person_decisions(scores, 4.1, 1)  # a median of 3: a lone dip or spike is outvoted
    np.testing.assert_array_equal(got, [1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0])
    assert person_decisions(np.zeros(0), 4.1, 2).shape == (0,)
    assert not person_decisions(np.array([-np.inf, 5.0, -np.inf]), 4.1, 1)[1]


def test_a_lone_frame_takes_its_neighbours_person_decision(default_components, walk_truth):
    """A clutter frame among a walker's frames is judged a person, and searched and labelled,
    with the smoothed decision (`person_smooth`), and judged empty alone; a walker's frame among
    clutter frames is labelled all missing with it. The stats count the decisions made."""
    cms, azimuths = default_components
    rng = np.random.default_rng(12)
    cands, _, _ = corrupt(walk_truth, spurious=8, jitter=0.5, seed=3)
    walker = list(cands.frames[:20])
    clutter = [_clutter(walk_truth, t, 24, rng) for t in range(20)]
    dip = walker[:10] + [clutter[10]] + walker[11:]
    spike = clutter[:10] + [walker[10]] + clutter[11:]
    for smooth, want_dip, want_spike in ((0, False, True), (2, True, False)):
        # the walker's own view (one component): each window's view does not hang on its clutter;
        # the search bounded by DP runs only, as above (a clutter frame over a time budget is
        # scored from a bound, which would follow the machine's load)
        seq = SequenceLabeller(cms[azimuths.index(60.0)], allow_missing=True, scale=None, person_smooth=smooth,
                               time_budget=None)
        a, b = seq.label_window(dip), seq.label_window(spike)
        assert a.person[10] == want_dip and b.person[10] == want_spike, smooth
        assert (a.candidate[10] >= 0).any() == want_dip and (b.candidate[10] >= 0).any() == want_spike
        assert seq.stats.empty_frames == int((~a.person).sum() + (~b.person).sum())
        assert (b.candidate[~b.person] == -1).all()
    with pytest.raises(BiomotionError, match="person_smooth"):
        SequenceLabeller(cms, person_smooth=-1)


def _write_mixed(tmp_path, walk_truth):
    """Candidates: 30 frames of a walker with 4 spurious points, then 30 of clutter only."""
    from biomotion.tracks import Candidates

    rng = np.random.default_rng(4)
    cands, _, _ = corrupt(walk_truth, spurious=4, jitter=0.3, seed=1)
    frames = list(cands.frames[:30]) + [_clutter(walk_truth, t, 20, rng) for t in range(30)]
    path = tmp_path / "mixed.c.csv"
    write_candidates(Candidates(frames), path)
    return path


def _frames_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_cli_frames_out_and_person_options(tmp_path, walk_truth):
    """`--frames-out` writes one row per frame with the documented columns; `--always-person`
    judges every frame a person; `--person-threshold` moves the decision; `--time-budget`
    is checked."""
    cpath = _write_mixed(tmp_path, walk_truth)
    common = ["label", "--candidates", cpath, "--allow-missing", "--scale", "none", "--out"]
    code, out, err = run_cli(*common, tmp_path / "l.csv", "--frames-out", tmp_path / "f.csv")
    assert code == 0, err
    rows = _frames_csv(tmp_path / "f.csv")
    assert list(rows[0]) == ["frame", "score", "person", "view", "exact", "cost", "candidates", "scale"]
    assert [int(r["frame"]) for r in rows] == list(range(60))
    person = np.array([int(r["person"]) for r in rows])
    assert person[:30].mean() >= 0.9 and person[30:].mean() <= 0.2
    assert {r["exact"] for r in rows} <= {"0", "1"} and all(float(r["view"]) % 30 == 0 for r in rows)
    assert "judged to hold no person" in out + err

    code, _, err = run_cli(*common, tmp_path / "l2.csv", "--frames-out", tmp_path / "f2.csv", "--always-person")
    assert code == 0, err
    assert all(r["person"] == "1" for r in _frames_csv(tmp_path / "f2.csv"))

    code, _, err = run_cli(*common, tmp_path / "l3.csv", "--frames-out", tmp_path / "f3.csv",
                           "--person-threshold", "100", "--time-budget", "0")
    assert code == 0, err
    assert all(r["person"] == "0" for r in _frames_csv(tmp_path / "f3.csv"))
    with open(tmp_path / "l3.csv", newline="") as fh:
        assert all(r["candidate"] == "" for r in csv.DictReader(fh))

    code, _, err = run_cli(*common, tmp_path / "l4.csv", "--time-budget", "-1")
    assert code != 0 and err.count("\n") == 1 and "--time-budget" in err and "Traceback" not in err
    assert not (tmp_path / "l4.csv").exists()
    code, _, err = run_cli(*common, tmp_path / "l5.csv", "--frames-out", cpath)
    assert code != 0 and "overwrite" in err


def test_cli_label_threads_change_the_threads_not_the_labels(tmp_path, walk_truth):
    """`label --threads N` labels each window's frames on N threads and says so; the labels and
    frame records are those of one thread (the search bounded by DP runs only, so that neither
    follows the machine's load); a count below 1 is one clear error."""
    cpath = _write_mixed(tmp_path, walk_truth)
    common = ["label", "--candidates", cpath, "--allow-missing", "--scale", "none", "--time-budget", "0", "--out"]
    got = {}
    for n in (1, 3):
        code, out, err = run_cli(*common, tmp_path / f"l{n}.csv", "--frames-out", tmp_path / f"f{n}.csv",
                                 "--threads", n)
        assert code == 0, err
        assert ("on 3 threads" in out + err) == (n == 3)
        rows = [{k: v for k, v in r.items()} for r in _frames_csv(tmp_path / f"f{n}.csv")]
        got[n] = ((tmp_path / f"l{n}.csv").read_text(), [(r["frame"], r["person"], r["cost"]) for r in rows])
    assert got[1] == got[3]
    code, _, err = run_cli(*common, tmp_path / "l0.csv", "--threads", "0")
    assert code != 0 and err.count("\n") == 1 and "--threads" in err and "Traceback" not in err
    assert not (tmp_path / "l0.csv").exists()


def test_run_and_batch_write_the_frame_record(tmp_path):
    """`run` writes frames.csv beside labels.csv; `--always-person`, `--person-threshold` and
    `--time-budget` reach it through `run` and `batch` alike."""
    video = tmp_path / "w.mp4"
    code, _, err = run_cli("synth", "--motion", "walk", "--seed", "5", "--frames", "30", "--azimuth", "60",
                           "--px-per-m", "120", "--size", "320x320", "--follow", "--out", video)
    assert code == 0, err
    code, _, err = run_cli("run", video, "--out", tmp_path / "r", "--no-overlay", "--allow-missing",
                           "--person-threshold", "100", "--time-budget", "50")
    assert code == 0, err
    assert all(r["person"] == "0" for r in _frames_csv(tmp_path / "r" / "frames.csv"))
    code, _, err = run_cli("batch", video, "--out", tmp_path / "b", "--no-overlay", "--allow-missing",
                           "--always-person", "--workers", "1")
    assert code == 0, err
    rows = _frames_csv(tmp_path / "b" / "w" / "frames.csv")
    assert len(rows) == 30 and all(r["person"] == "1" for r in rows)
    # the widening and the threshold it implies reach run.json; a factor below 1 is refused
    settings = json.loads((tmp_path / "b" / "w" / "run.json").read_text())["settings"]
    assert settings["widen"] == DEFAULT_WIDEN and settings["person_threshold"] is None
    assert settings["fitted_threshold"] is None
    settings = json.loads((tmp_path / "r" / "run.json").read_text())["settings"]
    assert settings["widen"] == DEFAULT_WIDEN and settings["person_threshold"] == 100.0
    assert settings["fitted_threshold"] is None  # a threshold given is the decision's alone
    for f, threshold, second in (("2", WIDENED_PERSON_THRESHOLD, DEFAULT_PERSON_THRESHOLD),
                                 ("1", DEFAULT_PERSON_THRESHOLD, None)):
        code, _, err = run_cli("run", video, "--out", tmp_path / f"r{f}", "--no-overlay", "--widen", f)
        assert code == 0, err
        settings = json.loads((tmp_path / f"r{f}" / "run.json").read_text())["settings"]
        assert settings["widen"] == float(f) and settings["person_threshold"] == threshold
        assert settings["fitted_threshold"] == second
    code, _, err = run_cli("batch", video, "--out", tmp_path / "b2", "--no-overlay", "--widen", "0.9")
    assert code == 2 and "--widen" in err and "Traceback" not in err
