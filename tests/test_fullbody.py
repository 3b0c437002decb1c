"""The full-body Gaussian and its leg check (`biomotion.label.fullbody`)."""

import json

import numpy as np
import pytest
from scipy import stats

from biomotion.body import GRAPH_A, GRAPH_C, PART_INDEX, PARTS
from biomotion.camera import subject_camera, project_motion
from biomotion.corrupt import corrupt
from biomotion.errors import BiomotionError
from biomotion.label import compile_model, fit_model, load_model, save_model
from biomotion.label.fullbody import (HIP_PAIRS, LEG_PAIRS, SWAP_CHECKS, SWAP_PLAUSIBILITY, FullBodyGaussian, check_pair_swaps, fit_full_body,
                                      give_merged_blobs_to_nearer, nearer_pairs, pair_swap)
from biomotion.label.run import label_candidates, training_truths
from biomotion.motion import synthesize
from biomotion.pipeline.evaluate import evaluate_labels


def _random_body(rng, n=4):
    d = 4 * (n - 1)
    a = rng.normal(size=(d, d))
    return FullBodyGaussian(tuple(PARTS[:n]), rng.normal(size=d) * 3, a @ a.T + 0.5 * np.eye(d), 100)


@pytest.mark.parametrize("present", [(True, True, True, True), (False, True, True, False), (True, False, True, True)])
def test_marginal_density_matches_sampled_differences(present):
    """The density of the present parts relative to the first present one, built from the
    stored Gaussian, agrees with a Gaussian fit on sampled bodies (Monte Carlo)."""
    rng = np.random.default_rng(0)
    body = _random_body(rng)
    z = rng.multivariate_normal(body.mean, body.cov, size=200_000)          # parts 1..3 relative to part 0
    x = np.concatenate([np.zeros((len(z), 1, 4)), z.reshape(len(z), 3, 4)], 1)  # (S, 4 parts, 4)
    idx = np.flatnonzero(present)
    y = (x[:, idx[1:]] - x[:, idx[:1]]).reshape(len(z), -1)
    mc = stats.multivariate_normal(y.mean(0), np.cov(y, rowvar=False))
    values = x[123] + rng.normal(size=(4, 4)) * 0.1                              # a body near the sample
    values[~np.array(present)] = 1e6                                             # absent parts are ignored
    got = body.log_density(values, np.array(present))
    want = mc.logpdf((values[idx[1:]] - values[idx[:1]]).reshape(-1))
    assert got == pytest.approx(want, abs=0.05)


def test_density_needs_two_parts_and_rejects_bad_shapes():
    rng = np.random.default_rng(1)
    body = _random_body(rng)
    assert body.log_density(np.zeros((4, 4)), np.array([False, True, False, False])) == 0.0
    with pytest.raises(BiomotionError, match="bad shapes"):
        FullBodyGaussian(tuple(PARTS[:4]), np.zeros(5), np.eye(5), 10)
    with pytest.raises(BiomotionError, match="positive definite"):
        FullBodyGaussian(tuple(PARTS[:4]), np.zeros(12), -np.eye(12), 10)


@pytest.mark.parametrize("present", [(True, True, False, True), (False, True, True, False), (False, True, False, True)])
def test_conditional_position_is_the_regression_of_sampled_bodies(present):
    """E[(x, y) of a missing part | the present ones] equals the least-squares regression of
    that part's position, relative to the first present part, on the present parts'
    differences, fitted on bodies sampled from the Gaussian (Monte Carlo)."""
    rng = np.random.default_rng(2)
    body = _random_body(rng)
    z = rng.multivariate_normal(body.mean, body.cov, size=200_000)
    x = np.concatenate([np.zeros((len(z), 1, 4)), z.reshape(len(z), 3, 4)], 1)
    x = x + rng.normal(size=(len(z), 1, 4)) * 5.0                   # anywhere in the image: only differences matter
    present = np.array(present)
    idx = np.flatnonzero(present)
    target = int(np.flatnonzero(~present)[0])
    y = np.concatenate([(x[:, idx[1:]] - x[:, idx[:1]]).reshape(len(z), -1), np.ones((len(z), 1))], 1)
    w = x[:, target, :2] - x[:, idx[0], :2]
    coef, *_ = np.linalg.lstsq(y, w, rcond=None)
    values = x[7].copy()
    values[~present] = 1e6                                            # absent parts are ignored
    want = values[idx[0], :2] + np.append((values[idx[1:]] - values[idx[:1]]).reshape(-1), 1.0) @ coef
    got, cov = body.conditional_position(values, present, target)
    np.testing.assert_allclose(got, want, atol=0.05)
    resid = w - y @ coef                                              # the regression's residual covariance
    np.testing.assert_allclose(cov, np.cov(resid, rowvar=False), rtol=0.02, atol=0.02)
    assert np.isnan(body.conditional_position(values, present, int(idx[0]))[0]).all()  # a present target


def _walkers(azimuth: float, seed: int):
    """Tracks of 6 synthetic walkers at ``azimuth`` ± 10° (relative to the subject) and of a new
    walker (``seed``) at ``azimuth``, 200 px/m."""
    train = training_truths([synthesize("walk", seed=s, n_frames=240) for s in range(30, 36)],
                            [azimuth - 10, azimuth, azimuth + 10], px_per_m=200)
    m = synthesize("walk", seed=seed, n_frames=120)
    cam, _ = subject_camera(m, azimuth=azimuth, px_per_m=200, follow=True)
    return train, project_motion(m, cam)


@pytest.fixture(scope="module")
def walkers_front():
    """A front view: training walkers at 80–100°, a new walker at 90°."""
    return _walkers(90, 78)


def test_a_blob_two_parts_share_goes_to_the_nearer_one(walkers_front):
    """Seen from the front the toe base is ahead of the ankle, so nearer the camera: a frame that
    puts the ankle on the candidate where the two coincide and leaves the foot missing gets the
    foot there instead; seen from the back (or with the ankle elsewhere, or from the side, or
    with no view) nothing changes."""
    train, test = walkers_front
    body = fit_full_body(train, PARTS)
    a, f = PART_INDEX["left_ankle"], PART_INDEX["left_foot"]
    gap = np.linalg.norm(test.xy[:, a] - test.xy[:, f], axis=1)
    close = np.flatnonzero(gap < 2.0)
    assert len(close) >= 10                                           # the two coincide in many frames
    T = test.n_frames
    base = np.concatenate([test.xy, test.v], -1)

    def merged():
        cand = np.tile(np.arange(16), (T, 1))
        vals = base.copy()
        cand[close, f] = -1                                           # the shared blob given to the ankle
        vals[close, f] = np.nan
        return cand, vals

    cand, vals = merged()
    assert give_merged_blobs_to_nearer(body, cand, vals, azimuth=90.0) == len(close)
    assert (cand[close, f] == a).all() and (cand[close, a] == -1).all()
    np.testing.assert_allclose(vals[close, f], base[close, a])
    assert np.isnan(vals[close, a]).all()
    for azimuth in (270.0, 0.0, 180.0, None):                         # the ankle nearer, a side view, unknown
        cand, vals = merged()
        assert give_merged_blobs_to_nearer(body, cand, vals, azimuth=azimuth) == 0
    cand, vals = merged()
    vals[close, a, :2] += 40.0                                        # the ankle's candidate is not where the foot would be
    assert give_merged_blobs_to_nearer(body, cand, vals, azimuth=90.0) == 0
    cand, vals = merged()
    vals[:, :, :2] *= 2.5                                             # shown 2.5x larger: divided by the scale first
    assert give_merged_blobs_to_nearer(body, cand, vals, scale=2.5, azimuth=90.0) == len(close)


def test_which_twin_is_nearer_by_the_view():
    def named(azimuth):
        return {(PARTS[a], PARTS[b]) for a, b in nearer_pairs(PARTS, azimuth)}

    fore = {("left_foot", "left_ankle"), ("right_foot", "right_ankle")}
    right = {("right_" + p[5:], p) for p in PARTS if p.startswith("left_")}
    assert named(90.0) == fore and named(270.0) == {(b, a) for a, b in fore}       # front, back
    assert named(0.0) == right and named(180.0) == {(b, a) for a, b in right}     # right side, left side
    assert named(45.0) == fore | right and named(225.0) == {(b, a) for a, b in fore | right}
    for azimuth in (30.0, 150.0):                                                 # exactly 30 deg from the side: no fore-aft
        assert not named(azimuth) & (fore | {(b, a) for a, b in fore})
    for azimuth in (60.0, 120.0, 240.0, 300.0):                                   # exactly 30 deg from the front or back
        assert not named(azimuth) & (right | {(b, a) for a, b in right})
    assert named(None) == set()


def test_a_blob_the_far_twin_took_goes_to_the_near_one():
    """Seen obliquely from the right (45°) the right knee is the nearer: a frame that gives the
    right knee's candidate to the left knee and leaves the right one missing gets it back; seen
    from the left, from the front, or with no view, nothing changes."""
    train, test = _walkers(45, 79)
    body = fit_full_body(train, PARTS)
    left, right = PART_INDEX["left_knee"], PART_INDEX["right_knee"]
    close = np.flatnonzero(np.linalg.norm(test.xy[:, left] - test.xy[:, right], axis=1) < 6.0)
    assert len(close) >= 8
    base = np.concatenate([test.xy, test.v], -1)

    def taken():
        cand = np.tile(np.arange(16), (test.n_frames, 1))
        vals = base.copy()
        cand[close, left], vals[close, left] = right, base[close, right]
        cand[close, right], vals[close, right] = -1, np.nan
        return cand, vals

    for azimuth, moved in ((45.0, True), (0.0, True), (315.0, True), (135.0, False), (225.0, False),
                           (90.0, False), (None, False)):
        cand, vals = taken()
        assert give_merged_blobs_to_nearer(body, cand, vals, azimuth=azimuth) == (len(close) if moved else 0)
        if moved:
            assert (cand[close, right] == right).all() and (cand[close, left] == -1).all()
            np.testing.assert_allclose(vals[close, right], base[close, right])


def test_labeller_gives_coinciding_blobs_to_the_nearer_part_when_it_knows_the_view(walkers_front):
    """Through `label_candidates`: a front-view walker whose far markers are hidden behind nearer
    ones (as rendered) is labelled with fewer errors when the component's view is known, and
    the stats count the blobs given; without the view, or without the full-body check, none."""
    train, _ = walkers_front
    cm = compile_model(fit_model(train, GRAPH_A, features="relative"))
    m = synthesize("walk", seed=78, n_frames=120)
    (test,) = training_truths([m], [90], px_per_m=200, occlusion_radius_m=0.03)
    cands, _, kept = corrupt(test)
    runs = {}
    for name, kw in (("view", dict(view_azimuths=[90.0])), ("none", {}),
                     ("off", dict(view_azimuths=[90.0], body_check=False))):
        lab, st = label_candidates(cm, cands, allow_missing=True, person_threshold=None, max_nodes=500,
                                   time_budget=None, **kw)
        runs[name] = (evaluate_labels(lab, kept)["label_error"], st.blobs_to_nearer)
    assert runs["view"][1] > 0 and runs["none"][1] == 0 and runs["off"][1] == 0
    assert runs["view"][0] < runs["none"][0]


def test_leg_swap_exchanges_knee_ankle_and_foot():
    perm = pair_swap(PARTS)
    moved = {PARTS[i]: PARTS[j] for i, j in enumerate(perm) if i != j}
    assert moved == {"left_knee": "right_knee", "right_knee": "left_knee", "left_ankle": "right_ankle",
                     "right_ankle": "left_ankle", "left_foot": "right_foot", "right_foot": "left_foot"}
    assert pair_swap(tuple(p for p in PARTS if p != "left_foot")) is None


def test_hip_swap_exchanges_the_hips_alone_and_is_checked_after_the_legs():
    perm = pair_swap(PARTS, HIP_PAIRS)
    assert {PARTS[i]: PARTS[j] for i, j in enumerate(perm) if i != j} == {"left_hip": "right_hip",
                                                                          "right_hip": "left_hip"}
    assert [name for name, *_ in SWAP_CHECKS] == ["legs", "hips"]


@pytest.fixture(scope="module")
def walkers_side():
    """A side-view component's training walkers (170–190°) and a new walker at 165° and 180°."""
    train, at_180 = _walkers(180, 79)
    m = synthesize("walk", seed=79, n_frames=120)
    cam, _ = subject_camera(m, azimuth=165, px_per_m=200, follow=True)
    return train, {165: project_motion(m, cam), 180: at_180}


def test_hip_check_puts_exchanged_hips_back_beside_a_side_view(walkers_side):
    """Trained at 170–190°, where the hips' order across the image changes sign with the view,
    the full-body Gaussian still knows it from the rest of the body: a new walker seen at 165°
    (the hips 7–11 px apart) with its hips exchanged in every other frame gets them all back,
    and the right frames are left alone. (At 180° itself the order is the pelvis's turn, and
    the full-body density alone is not sure of it: on this walker it put back 49 of 60 and
    exchanged 10 right frames; in the labeller a swap must also beat the triangles' cost.)"""
    train, tests = walkers_side
    test = tests[165]
    body = fit_full_body(train, PARTS)
    T = test.n_frames
    perm = pair_swap(PARTS, HIP_PAIRS)
    right = np.concatenate([test.xy, test.v], -1)
    bad = np.arange(T) % 2 == 1
    cand = np.tile(np.arange(16), (T, 1))
    vals = right.copy()
    cand[bad], vals[bad] = cand[bad][:, perm], vals[bad][:, perm]
    changed = check_pair_swaps(body, cand, vals, pairs=HIP_PAIRS)
    restored = (cand == np.arange(16)).all(1)
    assert changed == restored[bad].sum() == bad.sum()
    assert restored[~bad].all()                                    # the right frames left alone
    np.testing.assert_allclose(vals[restored], right[restored])
    # nothing more to do: the legs are right, and the hips it kept are preferred as they are
    assert check_pair_swaps(body, cand, vals) == 0
    assert check_pair_swaps(body, cand, vals, pairs=HIP_PAIRS) == 0


def test_squared_distances_of_drawn_bodies_follow_chi_square():
    """`FullBodyGaussian.scores`: for bodies drawn from the Gaussian, d² has the mean k of a
    χ²_k (k the coordinates scored, fewer with a part missing) and the log density is the
    normaliser less d²/2."""
    rng = np.random.default_rng(5)
    body = _random_body(rng, n=5)
    z = rng.multivariate_normal(body.mean, body.cov, size=4000)
    values = np.concatenate([np.zeros((len(z), 1, 4)), z.reshape(len(z), 4, 4)], 1)
    for present in (np.ones(5, bool), np.array([True, True, False, True, True])):
        logp, d2, dims = body.scores(values, np.tile(present, (len(z), 1)))
        k = 4 * (present.sum() - 1)
        assert (dims == k).all()
        assert abs(d2.mean() / k - 1) < 0.05
        assert stats.kstest(d2, stats.chi2(k).cdf).pvalue > 1e-3
        np.testing.assert_allclose(logp, body._marginal(present)[2] - d2 / 2)


def test_hip_check_keeps_the_labels_of_a_body_it_cannot_have_drawn(walkers_side):
    """With ``plausibility``, the hips of a frame are judged only where the better of its
    labelling and the swap lies within the χ² quantile: the same exchanged hips with the arms
    thrown 60 px from where a walker holds them are left as they are; without it, the full-body
    density's preference between two implausible bodies is followed."""
    train, tests = walkers_side
    test = tests[165]
    body = fit_full_body(train, PARTS)
    T = test.n_frames
    perm = pair_swap(PARTS, HIP_PAIRS)

    def exchanged():
        vals = np.concatenate([test.xy, test.v], -1)
        vals[:, [PART_INDEX[p] for p in ("left_elbow", "left_wrist", "right_elbow", "right_wrist")], 1] -= 60.0
        return np.tile(np.arange(16), (T, 1))[:, perm], vals[:, perm]

    cand, vals = exchanged()
    assert check_pair_swaps(body, cand, vals, pairs=HIP_PAIRS, plausibility=SWAP_PLAUSIBILITY) == 0
    np.testing.assert_array_equal(cand, np.tile(np.arange(16), (T, 1))[:, perm])
    cand, vals = exchanged()
    assert check_pair_swaps(body, cand, vals, pairs=HIP_PAIRS) > 0
    # a walker's own body lies within it: the gate changes nothing there
    cand = np.tile(np.arange(16), (T, 1))[:, perm]
    vals = np.concatenate([test.xy, test.v], -1)[:, perm]
    assert check_pair_swaps(body, cand, vals, pairs=HIP_PAIRS, plausibility=SWAP_PLAUSIBILITY) == T


def test_labeller_puts_the_hips_in_order_beside_a_side_view(walkers_side):
    """Through `label_candidates`: a side-view component (graph (c), trained at 170–190°) labels a
    new walker seen at 165° with 4 spurious points a frame; the DP gives the hips, 7–11 px
    apart, in the wrong order in some frames, the hip check puts them back (counted in the
    stats), and the error modulo left/right drops; without the full-body check, nothing is
    exchanged."""
    train, tests = walkers_side
    cm = compile_model(fit_model(train, GRAPH_C, features="relative"))
    cands, _, kept = corrupt(tests[165], spurious=4, seed=3)
    got = {}
    for check in (True, False):
        lab, st = label_candidates(cm, cands, allow_missing=True, person_threshold=None, time_budget=None,
                                   body_check=check, view_azimuths=[180.0])
        got[check] = (evaluate_labels(lab, kept)["label_error_mod_swap"], st.hips_exchanged)
    assert got[True][1] > 0 and got[False][1] == 0
    assert got[True][0] < got[False][0]


@pytest.fixture(scope="module")
def walkers_150():
    """An oblique back view: training walkers at 140–160°, a new walker at 150°."""
    return _walkers(150, 77)


def test_check_puts_exchanged_legs_back_and_leaves_right_ones(walkers_150):
    train, test = walkers_150
    body = fit_full_body(train, PARTS)
    T = test.n_frames
    cand = np.tile(np.arange(16), (T, 1))
    vals = np.concatenate([test.xy, test.v], -1).copy()
    perm = pair_swap(PARTS)
    bad = np.arange(T) % 2 == 1                    # every other frame: the legs exchanged
    cand[bad] = cand[bad][:, perm]
    vals[bad] = vals[bad][:, perm]
    cand[5, PART_INDEX["head"]] = -1               # a frame with a part missing still works
    changed = check_pair_swaps(body, cand, vals)
    assert changed == bad.sum()
    want = np.tile(np.arange(16), (T, 1))
    want[5, PART_INDEX["head"]] = -1
    np.testing.assert_array_equal(cand, want)
    np.testing.assert_allclose(vals[:, 2:], np.concatenate([test.xy, test.v], -1)[:, 2:])


def test_a_swap_must_gain_more_by_the_full_body_than_it_costs_the_triangles(walkers_150):
    """With the triangles' cost of each swap given, a frame's legs are exchanged only where the
    full-body log density gains more than that: the two experts' log likelihoods summed; the
    callable is asked about the frames the full body would swap, with their swapped labels."""
    train, test = walkers_150
    body = fit_full_body(train, PARTS)
    T = test.n_frames
    perm = pair_swap(PARTS)
    want = np.tile(np.arange(16), (T, 1))
    vals0 = np.concatenate([test.xy, test.v], -1)
    bad = np.arange(T) % 2 == 1
    cand0, vals_bad = want.copy(), vals0.copy()
    cand0[bad], vals_bad[bad] = want[bad][:, perm], vals0[bad][:, perm]
    gain = body.log_densities(vals_bad[:, perm], np.ones((T, 16), bool)) - body.log_densities(vals_bad, np.ones((T, 16), bool))
    asked = []

    def increase(frames, swapped):
        asked.append(frames.copy())
        np.testing.assert_array_equal(swapped, want[frames])  # the labels put back
        return np.where(frames % 4 == 1, gain[frames] + 1.0, gain[frames] - 1.0)  # frames 1, 5, 9, ...: too costly

    cand, vals = cand0.copy(), vals_bad.copy()
    changed = check_pair_swaps(body, cand, vals, triangle_cost_increase=increase)
    np.testing.assert_array_equal(asked[0], np.flatnonzero(bad))
    kept = bad & (np.arange(T) % 4 == 1)
    assert changed == bad.sum() - kept.sum() > 0
    np.testing.assert_array_equal(cand[~kept], want[~kept])
    np.testing.assert_array_equal(cand[kept], cand0[kept])
    # a cost increase of nothing is the full body's decision alone
    cand, vals = cand0.copy(), vals_bad.copy()
    assert check_pair_swaps(body, cand, vals, triangle_cost_increase=lambda f, s: np.zeros(len(f))) == bad.sum()


def test_check_scales_values_like_the_dp(walkers_150):
    """Shown 2.5x larger, the frames are checked after dividing by the scale."""
    train, test = walkers_150
    body = fit_full_body(train, PARTS)
    perm = pair_swap(PARTS)
    cand = np.tile(np.arange(16), (test.n_frames, 1))[:, perm]
    vals = (np.concatenate([test.xy, test.v], -1) * 2.5)[:, perm]
    assert check_pair_swaps(body, cand, vals, scale=2.5) == test.n_frames


def test_model_keeps_its_full_body_and_old_files_label_without_it(tmp_path, walkers_150):
    train, test = walkers_150
    model = fit_model(train, GRAPH_A, features="relative")
    assert model.full_body is not None and model.full_body.parts == model.parts
    assert fit_model(train, GRAPH_A, full_body=False).full_body is None
    path = tmp_path / "m.json"
    save_model(model, path)
    back = load_model(path)
    np.testing.assert_allclose(back.full_body.cov, model.full_body.cov)
    doc = json.loads(path.read_text())
    del doc["full_body"]                                   # a model written before the check existed
    (tmp_path / "old.json").write_text(json.dumps(doc))
    old = load_model(tmp_path / "old.json")
    assert old.full_body is None
    cands, _, kept = corrupt(test, spurious=4, seed=3)
    lab_old, st_old = label_candidates(compile_model(old), cands, allow_missing=True, person_threshold=None,
                                       time_budget=None)
    lab_off, st_off = label_candidates(compile_model(back), cands, allow_missing=True, person_threshold=None,
                                       body_check=False, time_budget=None)
    assert st_old.legs_exchanged == st_off.legs_exchanged == 0
    np.testing.assert_array_equal(lab_old.candidate, lab_off.candidate)
    doc["full_body"] = {"parts": list(model.parts), "mean": [0.0], "cov": [[1.0]], "n_samples": 1}
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(BiomotionError, match="bad.json: full-body Gaussian: bad shapes"):
        load_model(tmp_path / "bad.json")


def test_prior_costs_sum_each_labelling_s_choices():
    """`prior_costs`: the prior's cost of a labelling is the sum over its parts of the chosen
    option's cost, the last entry for a part labelled missing; a frame without a prior adds 0."""
    from biomotion.label.temporal import PartCosts, prior_costs, priors_from_shares

    shares = np.zeros((3, len(PARTS) + 1))
    shares[0, PART_INDEX["head"]], shares[1, PART_INDEX["neck"]], shares[2, PART_INDEX["head"]] = 1.0, 0.5, 0.25
    prior = priors_from_shares(shares, ("head", "neck"), 2.0)          # -2 * share per candidate, 0 missing
    assert isinstance(prior, PartCosts)
    labels = np.full((3, 16), -1)
    labels[0, PART_INDEX["head"]], labels[0, PART_INDEX["neck"]] = 0, 1   # -2 - 1
    labels[1, PART_INDEX["head"]] = 2                                     # -0.5, the neck missing: 0
    labels[2, PART_INDEX["left_knee"]] = 0                                # not in the prior: 0
    np.testing.assert_allclose(prior_costs(prior, labels), [-3.0, -0.5, 0.0])
    np.testing.assert_allclose(prior_costs(dict(prior), labels), [-3.0, -0.5, 0.0])  # a plain dict alike
    np.testing.assert_allclose(prior_costs(None, labels), 0.0)


def test_frames_labelled_again_with_the_temporal_prior_are_checked_again(walkers_150):
    """`SequenceLabeller.apply_prior` labels frames again under a prior and then runs the
    full-body checks on them once more, a swap now paying its cost under the prior too: after
    it, no frame labelled again has a leg swap that the full body prefers by more than the
    swap costs the triangles and the prior together. Here the prior pushes every frame's legs
    towards the exchanged labelling; the DP, labelling again, exchanges some, and the check
    puts back those where the full body outweighs the prior (before, the check ran only
    before the prior, and the exchanged legs stayed). With a prior far stronger than any
    full-body gain, every frame keeps the legs the prior gave (a check blind to the prior's
    cost would put them all back)."""
    from biomotion.label.run import SequenceLabeller
    from biomotion.label.temporal import PartCosts, prior_costs

    train, test = walkers_150
    cm = compile_model(fit_model(train, GRAPH_A, features="relative"))
    frames = corrupt(test, spurious=0, seed=1)[0].frames
    seq = SequenceLabeller(cm, allow_missing=True, person_threshold=None, time_budget=None)
    win = seq.label_window(frames)
    perm = pair_swap(PARTS)
    legs = [PART_INDEX[p] for pair in LEG_PAIRS for p in pair]
    priors = []
    for t, f in enumerate(frames):
        table = np.zeros((len(legs), len(f) + 1))
        for row, part in enumerate(legs):
            other = win.candidate[t, perm[part]]                      # the other leg's candidate
            if other >= 0:
                table[row, other] = -4.0
        pr = PartCosts((PARTS[p], table[i]) for i, p in enumerate(legs))
        pr.table, pr.cols = table, np.array(legs)
        priors.append(pr)
    before = seq.stats.legs_exchanged
    seq.apply_prior(win, frames, priors)
    assert seq.stats.temporal_resolved > 0 and seq.stats.legs_exchanged > before
    redone = np.arange(len(frames))
    body = cm.model.full_body
    cand, vals = win.candidate.copy(), win.values.copy()

    def increase(ts, swapped):
        tri = seq._cost_increase(0, [frames[t] for t in ts], cand[ts], swapped)
        return tri + np.array([np.diff(prior_costs(priors[t], np.stack([cand[t], s])))[0] for t, s in zip(ts, swapped)])

    assert check_pair_swaps(body, cand[redone], vals[redone], triangle_cost_increase=increase) == 0
    # a prior far stronger than any full-body gain: every frame keeps the exchanged legs it gave
    seq = SequenceLabeller(cm, allow_missing=True, person_threshold=None, time_budget=None)
    win = seq.label_window(frames)
    for pr in priors:
        pr.table *= 100.0
        for i, p in enumerate(legs):
            pr[PARTS[p]] = pr.table[i]
    first = win.candidate.copy()
    seq.apply_prior(win, frames, priors)
    assert seq.stats.legs_exchanged == 0
    np.testing.assert_array_equal(win.candidate[:, legs], first[:, perm[legs]])   # the prior's choice, everywhere
