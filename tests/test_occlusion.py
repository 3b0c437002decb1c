"""Markers the body hides: the farther of two twins too close together is labelled missing
(`biomotion.label.occlusion`)."""

import numpy as np
import pytest

from biomotion.body import GRAPH_C, LEFT_RIGHT_PAIRS, PART_INDEX, PARTS
from biomotion.camera import disc_coverage, hidden_markers
from biomotion.errors import BiomotionError
from biomotion.label import compile_model, fit_model
from biomotion.label.occlusion import (DEFAULT_MARKER_RADIUS_PX, HALF_COVER_RATIO, hide_covered_twins,
                                       marker_radius_px)
from biomotion.label.run import SequenceLabeller, label_candidates, training_truths
from biomotion.motion import synthesize
from biomotion.pipeline.evaluate import evaluate_labels
from biomotion.tracks import Candidates, Truth


def test_half_cover_ratio_is_where_one_disc_covers_half_the_other():
    """At 0.808 radii apart one of two equal discs covers half of the other, and the truth's
    rule (`hidden_markers`) calls the farther marker hidden just inside that distance and
    visible just outside it, at any radius."""
    assert float(disc_coverage(np.zeros(2), np.array(1.0), np.array([HALF_COVER_RATIO, 0.0]),
                               np.array(1.0))) == pytest.approx(0.5, abs=1e-9)
    for r in (3.0, 6.0, 12.5):
        for factor, hidden in ((0.99, True), (1.01, False)):
            xy = np.array([[[100.0, 100.0], [100.0 + factor * HALF_COVER_RATIO * r, 100.0]]])
            got = hidden_markers(xy, np.array([[0.0, 1.0]]), np.array([r, r]))
            assert got.tolist() == [[False, hidden]]


def _hips(gaps, *, left_missing=()):
    """Labels of len(gaps) frames: every part on its own candidate, the hips ``gaps`` px apart."""
    T = len(gaps)
    cand = np.tile(np.arange(16), (T, 1))
    vals = np.zeros((T, 16, 4))
    vals[:, :, 0] = 20.0 * np.arange(16)                       # every other part far from the rest
    l, r = PART_INDEX["left_hip"], PART_INDEX["right_hip"]
    vals[:, l, :2] = [500.0, 300.0]
    vals[:, r, :2] = np.c_[500.0 + np.asarray(gaps), np.full(T, 300.0)]
    for t in left_missing:
        cand[t, l], vals[t, l] = -1, np.nan
    return cand, vals


def test_the_farther_twin_on_a_too_close_candidate_is_labelled_missing():
    """Seen from the right side the left hip is the farther: where the two hips' candidates lie
    closer than 0.808 marker radii it is labelled missing (its values NaN) and the right one
    kept; from the left side the right hip goes; farther apart, with one already missing,
    nearer square to the left/right axis than 15°, or with no view, nothing changes."""
    l, r = PART_INDEX["left_hip"], PART_INDEX["right_hip"]
    within = HALF_COVER_RATIO * 6.0                              # 4.85 px
    gaps = [0.0, 3.0, within - 0.01, within + 0.01, 6.0, 3.0]
    for azimuth, far in ((0.0, l), (20.0, l), (180.0, r), (300.0, l), (240.0, r)):
        cand, vals = _hips(gaps, left_missing=[5])
        before = cand.copy()
        assert hide_covered_twins(cand, vals, azimuth=azimuth, radius_px=6.0, parts=PARTS) == 3
        assert (cand[:3, far] == -1).all() and np.isnan(vals[:3, far]).all()
        changed = cand != before
        changed[:3, far] = False
        assert not changed.any()                                 # nothing else moves
    for azimuth in (90.0, 75.0, 105.0, 270.0, None):             # square, or exactly 15 deg from it; unknown
        cand, vals = _hips(gaps)
        assert hide_covered_twins(cand, vals, azimuth=azimuth, radius_px=6.0, parts=PARTS) == 0
    cand, vals = _hips(gaps)
    assert hide_covered_twins(cand, vals, azimuth=0.0, radius_px=3.0, parts=PARTS) == 1  # within 2.42 px: 0 only
    assert hide_covered_twins(*_hips(gaps), azimuth=0.0, radius_px=0.0, parts=PARTS) == 0


def test_the_ankle_behind_the_toe_base_is_labelled_missing_from_the_front():
    """Seen from the front the toe base is ahead of the ankle, from the back behind it."""
    a, f = PART_INDEX["left_ankle"], PART_INDEX["left_foot"]
    for azimuth, far in ((90.0, a), (270.0, f)):
        cand = np.tile(np.arange(16), (1, 1))
        vals = np.zeros((1, 16, 4))
        vals[0, :, 0] = 30.0 * np.arange(16)
        vals[0, f, :2] = vals[0, a, :2] + [2.0, 1.0]
        assert hide_covered_twins(cand, vals, azimuth=azimuth, radius_px=6.0, parts=PARTS) == 1
        assert cand[0, far] == -1 and (cand[0, [a, f]] >= 0).sum() == 1


def test_marker_radius_comes_from_the_training_settings():
    assert marker_radius_px({"settings": {"px_per_m": 200.0, "side_occlusion_radius_m": 0.03}}) == pytest.approx(6.0)
    assert marker_radius_px({"px_per_m": 100.0, "occlusion_radius_m": 0.02}) == pytest.approx(2.0)
    assert marker_radius_px({"px_per_m": 250.0}) == pytest.approx(7.5)         # synth's 0.03 m spheres
    assert marker_radius_px({}) == DEFAULT_MARKER_RADIUS_PX                    # trained on truth files
    with pytest.raises(BiomotionError, match="marker_radius"):
        SequenceLabeller(compile_model(fit_model(training_truths([synthesize("walk", seed=3, n_frames=60)], [0.0],
                                                                  px_per_m=200), GRAPH_C)), marker_radius=-1.0)


@pytest.fixture(scope="module")
def side_view():
    """A side-view component (graph (c), walkers at -10..10 deg with the markers each view hides)
    and a new walker at 0 deg whose every marker, hidden ones too, is a candidate (as the
    detector splits two overlapping discs into two centroids), with its truth."""
    train = training_truths([synthesize("walk", seed=s, n_frames=240) for s in range(30, 36)], [-10.0, 0.0, 10.0],
                            px_per_m=200, occlusion_radius_m=0.03)
    cm = compile_model(fit_model(train, GRAPH_C, features="relative"))
    (test,) = training_truths([synthesize("walk", seed=78, n_frames=120)], [0.0], px_per_m=200,
                              occlusion_radius_m=0.03)
    feats = np.concatenate([test.xy, test.v], -1)
    cands = Candidates([f[np.isfinite(f[:, 0])] for f in feats])
    truth = Truth(test.xy, test.v, test.visible)
    return cm, cands, truth


def test_labeller_labels_the_covered_twin_missing(side_view):
    """Through `label_candidates` with the side view known: the step labels parts missing, and
    only that (every other label is the one the labeller gives without it), no two twins are
    left on candidates closer than 0.808 radii, the false rejects fall and the label error with
    them; without the view, without the full-body check or with no radius, nothing is hidden."""
    cm, cands, truth = side_view
    kw = dict(allow_missing=True, person_threshold=None, max_nodes=500, time_budget=None, scale=1.0)
    off, st_off = label_candidates(cm, cands, view_azimuths=[0.0], marker_radius=None, **kw)
    on, st_on = label_candidates(cm, cands, view_azimuths=[0.0], **kw)
    assert st_off.covered_hidden == 0 and st_on.covered_hidden > 10
    moved = on.candidate != off.candidate
    assert moved.sum() == st_on.covered_hidden and (on.candidate[moved] == -1).all()
    pairs = [(PART_INDEX[a], PART_INDEX[b]) for a, b in LEFT_RIGHT_PAIRS]
    for a, b in pairs:
        both = (on.candidate[:, a] >= 0) & (on.candidate[:, b] >= 0)
        gap = np.linalg.norm(on.values[both, a, :2] - on.values[both, b, :2], axis=1)
        assert (gap >= HALF_COVER_RATIO * DEFAULT_MARKER_RADIUS_PX).all()
    e_off, e_on = evaluate_labels(off, truth), evaluate_labels(on, truth)
    assert e_on["false_reject"] < e_off["false_reject"]
    assert e_on["label_error"] < e_off["label_error"]
    for extra in (dict(), dict(view_azimuths=[0.0], body_check=False)):
        _, st = label_candidates(cm, cands, **extra, **kw)
        assert st.covered_hidden == 0
