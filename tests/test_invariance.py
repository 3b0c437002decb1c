"""New people, real cameras: units, derived joints, augmentation, scale search, camera motion, default model."""

import json

import numpy as np
import pytest

from biomotion.body import GRAPH_A, PART_INDEX, PARTS
from biomotion.camera import project_motion, subject_camera
from biomotion.corrupt import corrupt
from biomotion.label import compile_model, fit_model
from biomotion.label.default import default_model_path
from biomotion.label.mixture import load_labeller
from biomotion.label.run import label_candidates, training_truths
from biomotion.label.scale import estimate_scale
from biomotion.motion import Motion, load_motion, synthesize, write_motion_csv
from biomotion.errors import BiomotionError
from biomotion.motion.augment import BONES, arm_posture, augment_motion
from biomotion.motion.normalise import facing_directions
from biomotion.pipeline.evaluate import evaluate_labels
from biomotion.tracks import read_labels, read_truth, write_candidates, write_truth

from conftest import NO_MOCAP, run_cli


@pytest.fixture(scope="module")
def walkers():
    return [synthesize("walk", seed=s, n_frames=240) for s in range(11, 19)]


@pytest.fixture(scope="module")
def relative_model(walkers):
    return fit_model(training_truths(walkers, [35, 45, 55], px_per_m=200, dropout=0.02), GRAPH_A,
                     features="relative")


def _scaled_csv(tmp_path, factor, *, drop=()):
    m = synthesize("walk", seed=2, n_frames=60)
    pos = m.positions * factor
    for p in drop:
        pos[:, PART_INDEX[p]] = np.nan
    path = tmp_path / f"m{factor:g}.csv"
    write_motion_csv(Motion(pos, m.fps, m.parts, "x"), path)
    return path


@pytest.mark.parametrize("factor,unit", [(1 / 0.0254, "inch"), (100.0, "cm"), (1000.0, "mm")])
def test_unit_inferred_from_stature(tmp_path, factor, unit):
    path = _scaled_csv(tmp_path, factor)
    m = load_motion(str(path))
    assert 1.5 < m.stature() < 1.8
    assert unit in m.meta["unit_note"]
    code, out, err = run_cli("project", "--motion", path, "--azimuth", 45, "--px-per-m", 200, "--out", tmp_path / "t.csv")
    assert code == 0, err
    assert f"unit inferred as {unit}" in out
    assert read_truth(tmp_path / "t.csv").visible.mean() > 0.99
    # --scale overrides the inference (and must give a plausible person)
    code, _, err = run_cli("project", "--motion", path, "--azimuth", 45, "--scale", 1.0, "--out", tmp_path / "u.csv")
    assert code == 2 and "implausible stature" in err and not (tmp_path / "u.csv").exists()


@pytest.mark.parametrize("scale", ["0", "-1", "nan", "inf"])
def test_bad_scale(tmp_path, scale):
    code, _, err = run_cli("project", "--motion", _scaled_csv(tmp_path, 1.0), "--azimuth", 0, "--scale", scale,
                           "--out", tmp_path / "t.csv")
    assert code == 2 and err.count("\n") == 1 and "--scale must be a positive" in err
    assert not (tmp_path / "t.csv").exists()


def test_implausible_stature_refused(tmp_path):
    code, _, err = run_cli("project", "--motion", _scaled_csv(tmp_path, 7.0), "--azimuth", 0,
                           "--out", tmp_path / "t.csv")
    assert code == 2 and "implausible stature" in err and err.count("\n") == 1


def test_neck_derived_and_other_parts_refused(tmp_path):
    code, out, err = run_cli("project", "--motion", _scaled_csv(tmp_path, 1.0, drop=["neck"]), "--azimuth", 0,
                             "--out", tmp_path / "t.csv")
    assert code == 0 and "derived neck" in out
    t = read_truth(tmp_path / "t.csv")
    n, ls, rs = (PART_INDEX[p] for p in ("neck", "left_shoulder", "right_shoulder"))
    np.testing.assert_allclose(t.xy[:, n], (t.xy[:, ls] + t.xy[:, rs]) / 2, atol=2e-6)
    code, _, err = run_cli("project", "--motion", _scaled_csv(tmp_path, 1.0, drop=["left_foot", "neck", "left_shoulder"]),
                           "--azimuth", 0, "--out", tmp_path / "u.csv")
    assert code == 2 and "cannot be derived: neck, left_shoulder, left_foot" in err


def test_augmented_bones_keep_angles_and_vary_lengths(walkers):
    m = walkers[0]
    v = augment_motion(m, seed=3, bones=0.1, markers=0.0, speed=0.0)
    assert v.n_frames == m.n_frames
    factors = []
    for parent, child in BONES:
        if parent == "pelvis":
            continue
        a, b = PART_INDEX[parent], PART_INDEX[child]
        old = m.positions[:, b] - m.positions[:, a]
        new = v.positions[:, b] - v.positions[:, a]
        ratio = np.linalg.norm(new, axis=1) / np.linalg.norm(old, axis=1)
        assert np.ptp(ratio) < 1e-9  # one factor per bone, for every frame
        assert 0.9 - 1e-9 <= ratio[0] <= 1.1 + 1e-9
        np.testing.assert_allclose(new / np.linalg.norm(new, axis=1, keepdims=True),
                                   old / np.linalg.norm(old, axis=1, keepdims=True), atol=1e-9)  # same direction
        factors.append(ratio[0])
    assert np.std(factors) > 0.01
    # left and right bones of a pair share their factor
    lk = np.linalg.norm(v.part("left_knee") - v.part("left_hip"), axis=1) / np.linalg.norm(
        m.part("left_knee") - m.part("left_hip"), axis=1)
    rk = np.linalg.norm(v.part("right_knee") - v.part("right_hip"), axis=1) / np.linalg.norm(
        m.part("right_knee") - m.part("right_hip"), axis=1)
    assert abs(lk[0] - rk[0]) < 1e-9
    # speed changes the number of frames; markers move by a few centimetres
    fast = augment_motion(m, seed=4, bones=0.0, markers=0.0, speed=0.25)
    g = fast.meta["speed_factor"]
    assert 0.8 <= g <= 1.25 and abs(fast.n_frames - m.n_frames / g) <= 2
    skin = augment_motion(m, seed=5, bones=0.0, markers=0.02, speed=0.0)
    d = np.linalg.norm(skin.positions - m.positions, axis=2)
    assert 0.005 < np.median(d) < 0.06 and d.max() < 0.02 * 2.5 * np.sqrt(3) + 1e-9


def test_arm_posture_turns_the_chosen_arms_and_keeps_every_bone(walkers):
    m = walkers[1]
    v = arm_posture(m, seed=2, arms="right", flex=(100.0, 100.0), abduct=(30.0, 30.0))
    moved = np.abs(v.positions - m.positions).max(axis=(0, 2)) > 1e-9
    assert {PARTS[i] for i in np.flatnonzero(moved)} == {"right_elbow", "right_wrist"}
    for parent, child in BONES:
        if parent == "pelvis":
            continue
        a, b = PART_INDEX[parent], PART_INDEX[child]
        np.testing.assert_allclose(np.linalg.norm(v.positions[:, b] - v.positions[:, a], axis=1),
                                   np.linalg.norm(m.positions[:, b] - m.positions[:, a], axis=1), atol=1e-9)
    fwd = facing_directions(m)
    right = np.cross(fwd, [0.0, 1.0, 0.0])
    fore_old = m.part("right_wrist") - m.part("right_elbow")
    fore_new = v.part("right_wrist") - v.part("right_elbow")
    upper_old = m.part("right_elbow") - m.part("right_shoulder")
    upper_new = v.part("right_elbow") - v.part("right_shoulder")
    # a walker's wrist hangs below its elbow; flexed by 100 degrees it is above it and in front
    assert np.median(fore_old[:, 1]) < -0.15 and np.median(fore_new[:, 1]) > 0.0
    assert np.median(np.sum(fore_new * fwd, 1)) > 0.1
    # abducted by 30 degrees about the forward axis, the elbow moves out to the right by ~sin 30 of the arm
    out = np.sum(upper_new * right, 1) - np.sum(upper_old * right, 1)
    assert 0.5 * 0.3 * np.median(np.linalg.norm(upper_old, axis=1)) < np.median(out)
    assert v.meta["arm_posture"]["right"] == {"abduct_deg": 30.0, "flex_deg": 100.0}
    both = arm_posture(m, seed=3, arms="both")
    assert "left" in both.meta["arm_posture"] and "right" in both.meta["arm_posture"]
    assert both.meta["arm_posture"]["left"] != both.meta["arm_posture"]["right"]    # each arm its own angles
    np.testing.assert_array_equal(both.positions, arm_posture(m, seed=3, arms="both").positions)  # seeded
    with pytest.raises(BiomotionError, match="arms must be one of"):
        arm_posture(m, seed=0, arms="up")
    with pytest.raises(BiomotionError, match="flex must be"):
        arm_posture(m, seed=0, flex=(90.0, 10.0))


@pytest.mark.parametrize("ppm", [80.0, 130.0, 320.0, 500.0])
def test_scale_search_recovers_the_image_scale(relative_model, ppm):
    cm = compile_model(relative_model)
    test = synthesize("walk", seed=1, n_frames=120)
    cam, _ = subject_camera(test, azimuth=45, px_per_m=ppm, follow=True, width=1400, height=1000)
    cands, _, _ = corrupt(project_motion(test, cam), spurious=8, jitter=0.05, seed=1)
    s = estimate_scale(cm, cands.frames)
    assert abs(np.log(s / (ppm / 200))) < 0.03, s


@pytest.mark.parametrize("previous", [0.85, 1.15, 1.6, 4.0])
def test_scale_tracking_searches_less_and_falls_back_when_the_size_jumped(relative_model, monkeypatch, previous):
    """Near the previous window's scale (within one coarse step of 1.26x) the search runs the
    DP on a fraction of the frames the full search does and lands on the same scale; when the
    person's size moved further, it falls back to the full search."""
    import biomotion.label.scale as scale_mod

    cm = compile_model(relative_model)
    test = synthesize("walk", seed=1, n_frames=120)
    cam, _ = subject_camera(test, azimuth=45, px_per_m=320, follow=True, width=1400, height=1000)
    cands, _, _ = corrupt(project_motion(test, cam), spurious=8, jitter=0.05, seed=1)
    runs = []
    real = scale_mod.relaxed_costs
    monkeypatch.setattr(scale_mod, "relaxed_costs", lambda cm, frames, **kw: (runs.append(len(frames)),
                                                                               real(cm, frames, **kw))[1])
    every = scale_mod.ScaleSearch(screen=0)  # every coarse scale scored on every sampled frame
    _, full = scale_mod.choose_view_and_scale([cm], cands.frames, search=every)
    n_full, runs[:] = sum(runs), []
    _, tracked = scale_mod.choose_view_and_scale([cm], cands.frames, previous=(0, 1.6 * previous), search=every)
    n_tracked = sum(runs)
    assert abs(np.log(full / 1.6)) < 0.03 and abs(np.log(tracked / full)) < 0.01
    runs[:] = []
    scale_mod.choose_view_and_scale([cm], cands.frames, previous=(0, 1.6 * previous),
                                    search=scale_mod.ScaleSearch(track=False, screen=0))
    assert sum(runs) == n_full  # tracking off: every window searched in full
    if abs(np.log(previous)) < 0.2:
        assert n_tracked < 0.5 * n_full  # one component: the fine grid only (9 of 22 grid points)
    else:  # the fine grid's best point lay at its edge: searched in full as well
        assert n_tracked > n_full


def test_screening_ranks_every_choice_on_a_few_frames_and_the_best_on_all():
    """`_best_row` with ``screen``: every row (a component and scale) is scored on 3 evenly
    spaced sampled frames, the 4 best of them on the other 9 as well, and the answer is the
    best of those 4 by the same clipped total as the full search; without screening, or with as
    many kept as there are rows, it is the full search's argmin."""
    import biomotion.label.scale as scale_mod

    rng = np.random.default_rng(5)
    sample = [np.full((16, 4), float(i)) for i in range(12)]  # frame i: its column in the table
    asked = []
    for _ in range(200):
        table = rng.gamma(2.0, 10.0, size=(20, 12)) + rng.normal(0, 30, size=(20, 1))

        def costs(rows, frames, table=table):
            asked.append((len(rows), len(frames)))
            return table[np.ix_(rows, [int(f[0, 0]) for f in frames])]

        full = int(np.argmin(scale_mod._totals(table, 40.0)))
        assert scale_mod._best_row(costs, 20, sample, scale_mod.ScaleSearch(screen=0)) == full
        assert scale_mod._best_row(costs, 20, sample, scale_mod.ScaleSearch(screen=3, keep=20)) == full
        asked.clear()
        got = scale_mod._best_row(costs, 20, sample, scale_mod.ScaleSearch(screen=3, keep=4))
        assert asked == [(20, 3), (4, 9)]  # 96 DP runs' worth instead of 240
        first = [0, 6, 11]  # np.linspace(0, 11, 3) rounded
        kept = np.argsort(scale_mod._totals(table[:, first], 40.0), kind="stable")[:4]
        assert got in kept and got == kept[int(np.argmin(scale_mod._totals(table[kept], 40.0)))]
        if full in kept:
            assert got == full


def test_scale_search_on_a_motion_the_model_explains_poorly():
    """A dance seen from the front is explained poorly by the default model (many parts
    labelled missing); the search still finds its size (the old one, which charged every
    labelling the full dimension, ran to 0.79 on these clips)."""
    from biomotion.label.scale import choose_view_and_scale

    mix = load_labeller(default_model_path())
    cms = [compile_model(m) for m in mix.models]
    for seed in (1, 2, 3):
        test = synthesize("dance", seed=seed, n_frames=120)
        cam, _ = subject_camera(test, azimuth=90, px_per_m=200, follow=True)
        frames = corrupt(project_motion(test, cam), spurious=6, jitter=0.3, seed=1)[0].frames
        s = choose_view_and_scale(cms, frames)[1]
        assert abs(np.log(s)) < 0.05, (seed, s)


def test_a_person_never_seen_whole_still_gets_a_view_and_a_size():
    """When no frame of a window has as many candidates as the model has parts (two markers of
    every frame missing, no clutter), the view and scale are chosen from the frames with at
    least half as many, scored with missing parts allowed, and the window is labelled from its
    own side (before, the mixture's first component labelled it: the 0° side view for a walker
    seen at 60°); without missing parts, and with too few candidates, there is no choice, and
    a mixture that has never made one reports the view as unknown."""
    from biomotion.label.run import SequenceLabeller
    from biomotion.label.scale import choose_view_and_scale, sparse_least

    mix = load_labeller(default_model_path())
    cms = [compile_model(m) for m in mix.models]
    n_parts = len(cms[0].parts)
    test = synthesize("walk", seed=5, n_frames=120)
    cam, _ = subject_camera(test, azimuth=60, px_per_m=250, follow=True)
    cands, _, kept = corrupt(project_motion(test, cam), drop_per_frame=2, jitter=0.3, seed=1)
    assert max(len(f) for f in cands.frames) < n_parts
    assert choose_view_and_scale(cms, cands.frames) is None
    k, s = choose_view_and_scale(cms, cands.frames, allow_missing=True)
    assert mix.azimuths[k] in (60.0, 300.0)  # its own view or the mirror one (the same dots)
    assert s == pytest.approx(1.25, rel=0.05)
    labels, st = label_candidates(cms, cands, allow_missing=True, scale="auto", view_azimuths=mix.azimuths)
    assert st.views == [mix.azimuths[k]] and st.chosen_windows == 1
    assert evaluate_labels(labels, kept)["label_error_mod_swap"] < 0.05  # 22.6% by the 0° component
    few = [f[:sparse_least(n_parts) - 1] for f in cands.frames]
    assert choose_view_and_scale(cms, few, allow_missing=True) is None
    seq = SequenceLabeller(cms, allow_missing=True, view_azimuths=mix.azimuths, scale="auto")
    assert seq.label_window(few).view is None and seq.stats.views == [None] and seq.stats.chosen_windows == 0


def _two_views(first: float, second: float, *, frames: int = 120):
    """Candidates of a synthetic walker seen from ``first`` for ``frames`` frames, then from
    ``second`` for as many (6 spurious points a frame)."""
    from biomotion.tracks import Candidates

    test = synthesize("walk", seed=5, n_frames=frames)
    out = []
    for az in (first, second):
        cam, _ = subject_camera(test, azimuth=az, px_per_m=200, follow=True)
        out += corrupt(project_motion(test, cam), spurious=6, jitter=0.3, seed=int(az))[0].frames
    return Candidates(out)


def _hidden_side_walk(frames: int = 60):
    """Candidates of a synthetic walker seen from 30° with its left hip and left shoulder hidden
    in every frame (4 spurious points a frame), the truth with those parts marked not visible,
    and the projected truth: the 0° side component's relaxed optimum explains such frames by
    giving the near hip's and shoulder's blobs to both twins."""
    from biomotion.tracks import Candidates

    test = synthesize("walk", seed=7, n_frames=frames)
    cam, _ = subject_camera(test, azimuth=30, px_per_m=200, follow=True)
    truth = project_motion(test, cam)
    cands, source, kept = corrupt(truth, spurious=4, jitter=0.3, seed=2)
    gone = [PART_INDEX[p] for p in ("left_hip", "left_shoulder")]
    kept.visible[:, gone] = False
    seen = [~np.isin(s[:len(f)], gone) for f, s in zip(cands.frames, source)]
    return (Candidates([f[k] for f, k in zip(cands.frames, seen)], [tr[k] for tr, k in zip(cands.tracks, seen)]),
            kept, truth)


def test_relaxed_costs_count_the_parts_sharing_a_candidate():
    """`relaxed_costs` ``shares``: the relaxed optimum's present parts less the distinct
    candidates they take, as read from the same optimum's labelling (`dp_frame`); the costs are
    the same with and without the count."""
    from biomotion.label.scale import relaxed_costs
    from biomotion.label.search import dp_frame

    mix = load_labeller(default_model_path())
    frames = _hidden_side_walk(12)[0].frames
    seen = 0
    for az in (0.0, 30.0, 90.0):
        cm = compile_model(mix.models[mix.azimuths.index(az)])
        for allow_missing in (False, True):
            cost, shared = relaxed_costs(cm, frames, allow_missing=allow_missing, shares=True)
            assert np.array_equal(cost, relaxed_costs(cm, frames, allow_missing=allow_missing))
            for f, c, n in zip(frames, cost, shared):
                res = dp_frame(cm, f, allow_missing=allow_missing)
                used = [x for x in res.assignment.values() if x >= 0]
                assert n == len(used) - len(set(used)) and np.isclose(c, res.cost)
                seen += n > 0
    assert seen  # some relaxed optima share (else the count is not tested)


def test_the_labelling_view_charges_each_shared_candidate():
    """`choose_view_and_scale` ``charged``: at a known scale, without screening, the component
    of least Σ_frames min(cost + share_cost · shared − the frame's least, clip), from the costs
    and counts of `relaxed_costs` (missing parts allowed); the person decision's choice
    (uncharged) the least of the costs alone. On a walker seen from 30° with its near hip and
    shoulder hidden, the costs alone choose the 0° side view and the charged costs a view 30°
    from it (30° or its mirror image, 330°)."""
    from biomotion.label.scale import ScaleSearch, _totals, choose_view_and_scale, relaxed_costs

    mix = load_labeller(default_model_path())
    cms = [compile_model(m) for m in mix.models]
    frames = _hidden_side_walk()[0].frames
    search = ScaleSearch(screen=0)
    sample = [np.asarray(f, float) for f in frames[::5]]
    table = [relaxed_costs(cm, sample, allow_missing=True, shares=True) for cm in cms]
    plain = np.array([c for c, _ in table])
    charged = np.array([c + search.share_cost * n for c, n in table])
    search = ScaleSearch(screen=0, sample=len(sample))
    k0, _ = choose_view_and_scale(cms, frames, scale=1.0, allow_missing=True, search=search)
    k1, _ = choose_view_and_scale(cms, frames, scale=1.0, allow_missing=True, search=search, charged=True)
    assert k0 == int(np.argmin(_totals(plain, search.clip))) and mix.azimuths[k0] == 0.0
    assert k1 == int(np.argmin(_totals(charged, search.clip))) and mix.azimuths[k1] in (30.0, 330.0)
    assert choose_view_and_scale(cms, frames, scale=1.0, allow_missing=True, charged=True,
                                 search=ScaleSearch(screen=0, sample=len(sample), share_cost=0.0))[0] == k0


def test_choose_views_gives_both_choices_from_one_set_of_runs():
    """`choose_views`: the person decision's choice and the labelling's are those of
    `choose_view_and_scale` without and with ``charged`` (the runs they share are made once),
    in the full search and tracked from previous answers; with one component, one answer."""
    from biomotion.label.scale import choose_view_and_scale, choose_views

    mix = load_labeller(default_model_path())
    cms = [compile_model(m) for m in mix.models]
    frames = _hidden_side_walk()[0].frames
    for prev, prev_l in ((None, None), ((0, 1.1), (11, 0.9)), ((0, 1.0), (0, 1.0))):
        person, labelling = choose_views(cms, frames, previous=prev, previous_labelling=prev_l, allow_missing=True)
        assert person == choose_view_and_scale(cms, frames, previous=prev, allow_missing=True)
        assert labelling == choose_view_and_scale(cms, frames, previous=prev_l, allow_missing=True, charged=True)
        # tracked (missing parts allowed), the two differ here: 0° for the person, 30° or 330° to label
        assert prev is None or (mix.azimuths[person[0]] == 0.0 and mix.azimuths[labelling[0]] in (30.0, 330.0))
    one = choose_views(cms[:1], frames, allow_missing=True)
    assert one[0] == one[1] == choose_view_and_scale(cms[:1], frames, allow_missing=True)


def test_a_window_labelled_by_another_view_keeps_the_person_decisions():
    """Where the labelling's view choice (shared candidates charged) is not the person
    decision's, the frames judged to hold a person are labelled by the labelling's component and
    every decision and score stays the person component's: the same as with no charge, frame
    for frame. Here: two windows of a walker seen from 30° with its near hip and shoulder
    hidden (the first searched in full, where both choices are the 0° side view; the second
    tracked, where the charged one is 30° or its mirror, 330°), then a window of clutter; per
    frame and with the online temporal prior (which labels frames again, their decisions kept)."""
    from biomotion.label.run import SequenceLabeller
    from biomotion.label.scale import ScaleSearch
    from test_search import _clutter

    mix = load_labeller(default_model_path())
    cms = [compile_model(m) for m in mix.models]
    cands, _, truth = _hidden_side_walk(120)
    rng = np.random.default_rng(3)
    clutter = [_clutter(truth, t, 24, rng) for t in range(60)]
    windows = [(cands.frames[:60], cands.tracks[:60]), (cands.frames[60:], cands.tracks[60:]),
               (clutter, [np.arange(1000, 1024) for _ in clutter])]
    for temporal in ("off", "online"):
        wins, stats = {}, {}
        for share in (0.0, 6.0):
            seq = SequenceLabeller(cms, allow_missing=True, view_azimuths=mix.azimuths, scale="auto", widen=2.0,
                                   person_threshold="auto", search=ScaleSearch(share_cost=share), time_budget=None,
                                   temporal=temporal)
            wins[share] = [seq.label_window(list(w), list(tr)) for w, tr in windows]
            stats[share] = seq.stats
        for plain, charged in zip(wins[0.0], wins[6.0]):
            assert np.array_equal(plain.person, charged.person)
            if temporal == "off":  # (online, the frames the prior labels again take their new labelling's score)
                assert np.array_equal(plain.score, charged.score, equal_nan=True)
        assert [w.person.mean() for w in wins[0.0]] == [1.0, 1.0, 0.0]
        plain, charged = wins[0.0][1], wins[6.0][1]
        assert plain.view == 0.0 and plain.person_component == plain.component
        assert charged.view in (30.0, 330.0) and charged.view == mix.azimuths[charged.component]
        assert charged.person_component == plain.component
        assert not np.array_equal(plain.candidate, charged.candidate)
        assert stats[6.0].relabelled_frames == 60 and stats[0.0].relabelled_frames == 0
        assert stats[6.0].views == [0.0, charged.view, wins[0.0][2].view]
        assert (stats[6.0].temporal_resolved > 0) == (temporal == "online")


def test_mirror_views_pair_each_azimuth_with_its_mirror():
    """`mirror_views`: a at 360° − a (30° with 330°, 90° with 270°, several components at one
    azimuth all alike); the side views 0° and 180° are their own mirror and a component of
    unknown azimuth has none."""
    from biomotion.label.scale import mirror_views

    got = mirror_views([0.0, 30.0, 90.0, 180.0, 270.0, 330.0, 330.0, None, -30.0])
    assert got == [set(), {5, 6, 8}, {4}, set(), {2}, {1}, {1}, set(), {1}]  # -30° is 330°


def test_a_window_keeps_its_view_against_the_mirror_view_unless_that_is_clearly_better():
    """`ScaleSearch.switch_margin`: with the previous window's component and the mirror views
    given, the view changes to a mirror view of it only where that explains the sampled frames
    better by more than the margin (nats per sampled frame). Two copies of one component,
    called each other's mirror, explain every window equally: the search picks the first, but
    keeps the second when the previous window had it; with a margin of 0 (as before), or when
    they are not each other's mirror, it picks the first. A mirror view that is far better (a
    120° component labelling a walker seen from 30°) is taken, unless the margin is too large
    for it."""
    from biomotion.label.scale import ScaleSearch, choose_view_and_scale

    mix = load_labeller(default_model_path())
    at30 = compile_model(mix.models[mix.azimuths.index(30.0)])
    at120 = compile_model(mix.models[mix.azimuths.index(120.0)])
    frames = _two_views(30, 30, frames=60).frames
    pair, apart = [{1}, {0}], [set(), set()]
    k, s = choose_view_and_scale([at30, at30], frames)
    assert k == 0 and s == pytest.approx(1.0, rel=0.05)
    assert choose_view_and_scale([at30, at30], frames, previous=(1, s), mirrors=pair)[0] == 1
    assert choose_view_and_scale([at30, at30], frames, previous=(1, s), mirrors=pair, scale=1.0)[0] == 1
    assert choose_view_and_scale([at30, at30], frames, previous=(1, s), mirrors=pair,
                                 search=ScaleSearch(switch_margin=0))[0] == 0
    assert choose_view_and_scale([at30, at30], frames, previous=(1, s), mirrors=apart)[0] == 0
    assert choose_view_and_scale([at30, at30], frames, previous=(1, s))[0] == 0
    assert choose_view_and_scale([at30, at120], frames, previous=(1, s), mirrors=pair)[0] == 0
    assert choose_view_and_scale([at30, at120], frames, previous=(1, s), mirrors=pair,
                                 search=ScaleSearch(switch_margin=1e9))[0] == 1
    with pytest.raises(ValueError, match="switch_margin"):
        ScaleSearch(switch_margin=-1)


def test_the_labeller_keeps_a_view_against_its_mirror_and_changes_it_for_another():
    """Through `label_candidates`: a walker seen from 30° for one window and from 120° for the
    next, labelled by a 30° and a 120° component, changes view with the default margin. Called
    each other's mirror views (azimuths 30° and 330°), the two keep the first window's view
    when the margin is too large for any change, and change it with a margin of 0; called 30°
    and 120°, they change it whatever the margin (only a mirror view is held back)."""
    from biomotion.label.scale import ScaleSearch

    mix = load_labeller(default_model_path())
    cms = [compile_model(mix.models[mix.azimuths.index(a)]) for a in (30.0, 120.0)]
    cands = _two_views(30, 120)

    def views(azimuths, margin):
        _, st = label_candidates(cms, cands, allow_missing=True, scale="auto", view_azimuths=azimuths, chunk=120,
                                 search=ScaleSearch(switch_margin=margin), time_budget=None)
        return st.views

    assert views([30.0, 120.0], 1.0) == [30.0, 120.0]
    assert views([30.0, 330.0], 1e9) == [30.0, 30.0]
    assert views([30.0, 330.0], 0.0) == [30.0, 330.0]
    assert views([30.0, 120.0], 1e9) == [30.0, 120.0]


def test_a_view_is_kept_only_after_a_window_that_held_a_person():
    """The view kept against its mirror is a person's: after a window of clutter alone (judged
    to hold no person), the next window's view is chosen afresh. A walker seen from 30°, then
    clutter, then the walker seen from 120°, labelled by a 30° and a 120° component called each
    other's mirror views (30° and 330°) with a margin too large for any change: the third window
    still gets the 120° component, where keeping the view through the clutter would have held
    it at 30°."""
    from biomotion.label.scale import ScaleSearch
    from biomotion.tracks import Candidates
    from test_search import _clutter

    mix = load_labeller(default_model_path())
    cms = [compile_model(mix.models[mix.azimuths.index(a)]) for a in (30.0, 120.0)]
    person = _two_views(30, 120).frames
    test = synthesize("walk", seed=5, n_frames=120)
    cam, _ = subject_camera(test, azimuth=30, px_per_m=200, follow=True)
    truth, rng = project_motion(test, cam), np.random.default_rng(3)
    clutter = [_clutter(truth, t, 24, rng) for t in range(120)]
    _, st = label_candidates(cms, Candidates(person[:120] + clutter + person[120:]), allow_missing=True,
                             scale="auto", view_azimuths=[30.0, 330.0], chunk=120,
                             search=ScaleSearch(switch_margin=1e9), time_budget=None)
    assert st.empty_frames >= 60  # the clutter window held no person
    assert st.views[0] == 30.0 and st.views[2] == 330.0


def test_stage_dimensions_count_the_coordinates_each_stage_explains():
    """With relative features, k present parts that are joined explain 4(k − 1) image
    coordinates (their positions and velocities relative to one another): a stage adds its free
    part's 4 when the free part and one of its two neighbours are present, else nothing; the
    final triangle holds 4(k − 1) for k present; and the all-present sum is the model's dims."""
    from biomotion.label.compiled import pattern_index
    from biomotion.label.features import FULL, PATTERNS

    for m in load_labeller(default_model_path()).models[:2]:
        cm = compile_model(m)
        for allow_missing in (False, True):
            lay = cm.stacks[allow_missing].layout
            assert lay.dims[:, pattern_index(FULL)].sum() == m.dims == 4 * len(m.parts) - 4
        lay = cm.stacks[True].layout
        for pat in PATTERNS:
            g = pattern_index(pat)
            assert (lay.dims[:-1, g] == (4 if pat[0] and (pat[1] or pat[2]) else 0)).all(), pat
            assert lay.dims[-1, g] == 4 * max(sum(pat) - 1, 0), pat


def _labelled_error(cm, motion, *, ppm, follow, seed=0, **kw):
    cam, _ = subject_camera(motion, azimuth=45, px_per_m=ppm, follow=follow, width=4000, height=1000)
    cands, _, kept = corrupt(project_motion(motion, cam), spurious=8, drop_per_frame=1, jitter=0.05, seed=seed)
    labels, st = label_candidates(cm, cands, allow_missing=True, time_budget=None, **kw)  # the same on any load
    return evaluate_labels(labels, kept), labels, st


def test_static_and_following_camera_give_the_same_labels(relative_model):
    cm = compile_model(relative_model)
    test = synthesize("walk", seed=1, n_frames=120)
    a, la, _ = _labelled_error(cm, test, ppm=200, follow=True, scale=None)
    b, lb, _ = _labelled_error(cm, test, ppm=200, follow=False, scale=None)
    assert np.array_equal(la.candidate, lb.candidate)
    assert a["label_error"] < 0.02
    # the paper's features are not invariant: a static camera breaks a model trained following
    paper = compile_model(fit_model(training_truths([synthesize("walk", seed=s, n_frames=240) for s in (11, 12, 13)],
                                                    [35, 45, 55], px_per_m=200), GRAPH_A, features="paper"))
    c, _, _ = _labelled_error(paper, test, ppm=200, follow=False, scale=None)
    assert c["label_error"] > 0.3


def test_new_scale_labels_well_only_with_the_search(relative_model):
    cm = compile_model(relative_model)
    test = synthesize("walk", seed=1, n_frames=120)
    auto, _, st = _labelled_error(cm, test, ppm=500, follow=True, scale="auto")
    assert auto["label_error"] < 0.03 and abs(st.scale_median - 2.5) < 0.1
    fixed, _, st = _labelled_error(cm, test, ppm=500, follow=True, scale=2.5)
    assert fixed["label_error"] < 0.03 and st.scales == [2.5]


def test_cli_label_scale_flag_changes_the_result(tmp_path, relative_model):
    from biomotion.label import save_model

    save_model(relative_model, tmp_path / "m.json")
    test = synthesize("walk", seed=1, n_frames=60)
    cam, _ = subject_camera(test, azimuth=45, px_per_m=400, follow=True, width=1200, height=900)
    cands, _, kept = corrupt(project_motion(test, cam), spurious=4, seed=0)
    write_candidates(cands, tmp_path / "c.csv")
    write_truth(kept, tmp_path / "t.csv")
    errs = {}
    for scale in ("auto", "2", "none"):
        code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", tmp_path / "m.json",
                                 "--allow-missing", "--scale", scale, "--out", tmp_path / f"l{scale}.csv")
        assert code == 0, err
        errs[scale] = evaluate_labels(read_labels(tmp_path / f"l{scale}.csv"), kept)["label_error"]
    assert "x2 of the model's" in out.replace("x2.00", "x2") or "scale x" in out
    assert errs["auto"] < 0.03 and errs["2"] < 0.03 and errs["none"] > 0.3
    code, _, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", tmp_path / "m.json",
                           "--scale", "-2", "--out", tmp_path / "bad.csv")
    assert code == 2 and "bad --scale" in err and not (tmp_path / "bad.csv").exists()


def test_train_views_mixture_and_label_with_it(tmp_path):
    code, out, err = run_cli("train", "--motion", "walk", "--seeds", "11,12,13,14", "--frames", "150", "--views", "6",
                             "--azimuth=-15,0,15", "--px-per-m", 200, "--augment", 2, "--dropout", 0.02,
                             "--out", tmp_path / "mix.json")
    assert code == 0, err
    assert "6-view mixture" in out
    mix = load_labeller(tmp_path / "mix.json")
    assert mix.azimuths == [0.0, 60.0, 120.0, 180.0, 240.0, 300.0] and mix.features == "relative"
    test = synthesize("walk", seed=1, n_frames=120)
    # An orthographic view from azimuth a shows the same dots as one from 360 - a with left and
    # right swapped (the body mirrored through the image plane), so the chosen view is a's
    # sector or its mirror's, and the labels are right modulo a left/right swap.
    for az, want in ((125, (120, 240)), (235, (240, 120)), (65, (60, 300))):
        cam, _ = subject_camera(test, azimuth=az, px_per_m=200, follow=True)
        cands, _, kept = corrupt(project_motion(test, cam), spurious=6, seed=0)
        write_candidates(cands, tmp_path / "c.csv")
        code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", tmp_path / "mix.json",
                                 "--allow-missing", "--out", tmp_path / "l.csv")
        assert code == 0, err
        assert any(f"views used: {w:g} deg" in out for w in want), out
        r = evaluate_labels(read_labels(tmp_path / "l.csv"), kept)
        assert r["label_error_mod_swap"] < 0.03, (az, r["label_error_mod_swap"])


def test_default_model_is_shipped_and_used(tmp_path):
    path = default_model_path()
    assert path.is_file() and path.stat().st_size < 3_000_000
    doc = json.loads(path.read_text())
    assert doc["format"] == "biomotion-label-mixture" and len(doc["azimuths"]) == 12
    prov = doc["provenance"]
    assert "mocap.cs.cmu.edu" in prov["acknowledgement"]
    assert not any("bandai" in f.lower() or "dataset-1" in f for f in prov["cmu_files"])
    test = synthesize("walk", seed=1, n_frames=120)
    cam, _ = subject_camera(test, azimuth=60, px_per_m=130, follow=False, width=1000, height=480)
    cands, _, kept = corrupt(project_motion(test, cam), spurious=8, drop_per_frame=1, seed=0)
    write_candidates(cands, tmp_path / "c.csv")
    code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--allow-missing", "--out", tmp_path / "l.csv")
    assert code == 0, err
    assert "with the default model" in out
    r = evaluate_labels(read_labels(tmp_path / "l.csv"), kept)
    assert r["label_error"] < 0.05, r["label_error"]


def test_every_part_is_labelled(relative_model):
    assert set(relative_model.parts) == set(PARTS)


def test_default_model_command_builds_a_mixture(tmp_path):
    from biomotion.label.default import build_default_model, find_mocap

    mocap = find_mocap()
    if mocap is None:
        pytest.skip(NO_MOCAP)
    prov = build_default_model(tmp_path / "d.json", mocap=str(mocap), say=lambda *_: None,
                               settings={"views": 2, "augment": 0, "synthetic": {"walk": [101]}, "frames": 120})
    mix = load_labeller(tmp_path / "d.json")
    assert mix.azimuths == [0.0, 180.0] and [m.graph.name for m in mix.models] == ["c", "c"]
    # side components learn which hip the near one hides (0: the right side is seen)
    q = {p: min(t.presence[t.parts.index(p)] for t in mix.models[0].triangles if p in t.parts)
         for p in ("left_hip", "right_hip")}
    assert q["left_hip"] < 0.6 < q["right_hip"]
    assert prov["cmu_files"] and all(f.endswith(".amc") for f in prov["cmu_files"])


def test_fine_grid_falls_back_to_every_part_present_when_its_best_is_at_the_edge():
    """The fine grid allows missing parts; when that runs to the grid's edge (a poorly explained
    person made small), the same grid scored with every part present decides."""
    import biomotion.label.scale as scale_mod

    calls = []

    class FakeRuns:  # one frame whose cost is least at one scale with missing parts, another without
        def __init__(self, minimum_missing, minimum_present):
            self.best = {True: minimum_missing, False: minimum_present}

        def costs(self, k, sample, grid, *, allow_missing):
            calls.append(allow_missing)
            cost = ((np.log(grid) - np.log(self.best[allow_missing])) ** 2)[:, None] * 100.0
            return cost, np.zeros_like(cost)

    step = float(np.log(4.0 / 0.25) / 12)  # the default coarse step
    search = scale_mod.ScaleSearch()
    frame = [np.zeros((16, 4))]
    s, inside = scale_mod._refine(FakeRuns(0.3, 1.1), 0, frame, 1.0, step, search)  # missing: far below the grid
    assert calls == [True, False] and inside and s == pytest.approx(1.1, rel=1e-6)
    calls.clear()
    s, inside = scale_mod._refine(FakeRuns(0.95, 1.1), 0, frame, 1.0, step, search)  # missing: inside the grid
    assert calls == [True] and inside and s == pytest.approx(0.95, rel=1e-6)
    calls.clear()
    s, inside = scale_mod._refine(FakeRuns(0.3, 0.3), 0, frame, 1.0, step, search)  # both at the edge: flagged
    assert calls == [True, False] and not inside and s < 1.0


def test_widened_model_scales_the_covariances_and_the_missing_volumes(relative_model):
    from biomotion.label import widen_model

    wide = widen_model(relative_model, 2.0)
    assert widen_model(relative_model, 1.0) is relative_model
    for a, b in zip(relative_model.triangles, wide.triangles):
        assert np.allclose(b.cov, 2 * a.cov) and np.array_equal(b.mean, a.mean)
        assert np.array_equal(b.presence, a.presence)
        # the 99% ellipsoid of a 4-D (2-D) sub-vector grows by f^2 (f): log V by 2 log f (log f)
        assert np.allclose(b.log_vol4, a.log_vol4 + 2 * np.log(2.0))
        assert np.allclose(b.log_vol2, a.log_vol2 + np.log(2.0))
    assert np.allclose(relative_model.triangles[0].cov, widen_model(relative_model, 3.0).triangles[0].cov / 3)
    for bad in (0.5, 0.0, float("nan"), float("inf")):
        with pytest.raises(BiomotionError, match="widening"):
            widen_model(relative_model, bad)


def _posed(style, seed=1):
    test = synthesize(style, seed=seed, n_frames=120)
    cam, _ = subject_camera(test, azimuth=45, px_per_m=200, follow=True, width=4000, height=1000)
    return corrupt(project_motion(test, cam), spurious=8, drop_per_frame=1, jitter=0.05, seed=0)


def test_widening_labels_a_gait_the_model_has_not_seen_instead_of_leaving_it_missing(relative_model):
    """A model of walkers labels a happy walk (bouncier, arms higher) with many visible parts
    left missing; widened twice, far fewer, and fewer errors; on a walk it stays good."""
    cm = compile_model(relative_model)
    happy, _, happy_truth = _posed("happy-walk")
    walk, _, walk_truth = _posed("walk")
    err = {}
    for f in (1.0, 2.0):
        for name, cands, truth in (("happy", happy, happy_truth), ("walk", walk, walk_truth)):
            lab, _ = label_candidates(cm, cands, allow_missing=True, time_budget=None, scale=None, widen=f)
            err[name, f] = evaluate_labels(lab, truth)
    assert err["happy", 2.0]["false_accept_rate"] < err["happy", 1.0]["false_accept_rate"] - 0.01
    assert err["happy", 2.0]["label_error"] < err["happy", 1.0]["label_error"] - 0.03
    assert err["walk", 2.0]["label_error"] < 0.03


def test_widening_leaves_the_view_and_scale_choice_and_the_side_components_alone(relative_model):
    from biomotion.label.run import widened_components

    cm = compile_model(relative_model)
    side, front, unknown = widened_components([cm, cm, cm], [180.0, 90.0, None], 2.0)
    assert side is cm and front is not cm and unknown is not cm
    assert np.allclose(front.model.triangles[0].cov, 2 * relative_model.triangles[0].cov)
    assert widened_components([cm], [90.0], 1.0)[0] is cm
    test = synthesize("walk", seed=1, n_frames=120)
    cam, _ = subject_camera(test, azimuth=45, px_per_m=400, follow=True, width=4000, height=2000)
    cands, _, _ = corrupt(project_motion(test, cam), spurious=8, drop_per_frame=1, jitter=0.05, seed=0)
    scales = [label_candidates(cm, cands, allow_missing=True, time_budget=None, scale="auto", chunk=60,
                               widen=f)[1].scales for f in (1.0, 2.0)]
    assert scales[0] == scales[1] and abs(scales[0][0] - 2.0) < 0.1


def test_cli_widen_flag_changes_the_labels_and_refuses_a_factor_below_one(tmp_path, relative_model):
    from biomotion.label import save_model

    save_model(relative_model, tmp_path / "m.json")
    cands, _, truth = _posed("happy-walk")
    write_candidates(cands, tmp_path / "c.csv")
    errs = {}
    for f in ("1", "2"):
        code, _, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", tmp_path / "m.json",
                               "--allow-missing", "--scale", "none", "--time-budget", "0", "--widen", f,
                               "--out", tmp_path / f"l{f}.csv")
        assert code == 0, err
        errs[f] = evaluate_labels(read_labels(tmp_path / f"l{f}.csv"), truth)["label_error"]
    assert errs["2"] < errs["1"] - 0.03
    code, _, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", tmp_path / "m.json",
                           "--widen", "0.5", "--out", tmp_path / "bad.csv")
    assert code == 2 and err.count("\n") == 1 and "--widen" in err and "Traceback" not in err
    assert not (tmp_path / "bad.csv").exists()


def test_widening_changes_no_labels_when_every_part_must_be_present(relative_model):
    """Every stage's Mahalanobis term is divided by the same factor and its constant raised by
    the same amount, so without missing parts the cheapest labelling stays the cheapest."""
    cm = compile_model(relative_model)
    cands, _, _ = _posed("happy-walk")
    got = [label_candidates(cm, cands, allow_missing=False, time_budget=None, scale=None, person_threshold=None,
                            widen=f)[0].candidate for f in (1.0, 3.0)]
    assert np.array_equal(got[0], got[1])
    # with missing parts allowed it does change them (the test above measures how)
    wide = label_candidates(cm, cands, allow_missing=True, time_budget=None, scale=None, person_threshold=None,
                            widen=3.0)[0].candidate
    assert not np.array_equal(wide, label_candidates(cm, cands, allow_missing=True, time_budget=None, scale=None,
                                                     person_threshold=None)[0].candidate)


def test_default_person_threshold_follows_the_widening(relative_model):
    from biomotion.label.defaults import (DEFAULT_PERSON_THRESHOLD, WIDENED_PERSON_THRESHOLD,
                                          person_threshold_for)
    from biomotion.label.run import SequenceLabeller

    cm = compile_model(relative_model)
    assert SequenceLabeller(cm).person_threshold == DEFAULT_PERSON_THRESHOLD
    assert SequenceLabeller(cm, widen=2.0).person_threshold == pytest.approx(WIDENED_PERSON_THRESHOLD)
    assert SequenceLabeller(cm, widen=2.0, person_threshold=3.0).person_threshold == 3.0
    assert SequenceLabeller(cm, widen=2.0, person_threshold=None).person_threshold is None
    assert DEFAULT_PERSON_THRESHOLD < person_threshold_for(1.5) < WIDENED_PERSON_THRESHOLD
    with pytest.raises(BiomotionError, match="person_threshold"):
        SequenceLabeller(cm, person_threshold="high")
