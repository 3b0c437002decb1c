import numpy as np
import pytest

from biomotion.detect import BlobParams, TrackParams, detect_blobs, detect_video
from biomotion.detect.blobs import two_disc_moments
from biomotion.pipeline.evaluate import evaluate_detections
from biomotion.tracks import read_candidates, read_truth

from conftest import run_cli


def _disc_image(centres, r=5.0, size=(120, 160), level=200, bg=20, ss=8):
    """Anti-aliased discs by supersampling: exact centroids are the centres (``r``: one radius
    for all, or one per disc)."""
    h, w = size
    yy, xx = np.mgrid[0:h * ss, 0:w * ss]
    xx = (xx + 0.5) / ss
    yy = (yy + 0.5) / ss
    cov = np.zeros((h * ss, w * ss))
    radii = np.broadcast_to(np.asarray(r, float), (len(centres),))
    for (cx, cy), rk in zip(centres, radii):
        cov = np.maximum(cov, ((xx - cx) ** 2 + (yy - cy) ** 2 <= rk * rk))
    cov = cov.reshape(h, ss, w, ss).mean((1, 3))
    return np.clip(bg + cov * (level - bg), 0, 255).astype(np.uint8)


def test_subpixel_centroids_on_known_discs():
    rng = np.random.default_rng(0)
    centres = [(20 + 30 * i + rng.uniform(0, 1), 30 + 50 * j + rng.uniform(0, 1)) for i in range(4) for j in range(2)]
    img = _disc_image(centres)
    xy, _ = detect_blobs(img, BlobParams(noise_sigma=1.0))
    assert len(xy) == len(centres)
    d = np.min(np.linalg.norm(xy[:, None] - np.array(centres)[None], axis=2), axis=0)
    assert d.max() < 0.05


def test_touching_markers_are_split():
    img = _disc_image([(50.3, 60.2), (61.6, 60.9)])  # 11.3 px apart, r 5: they touch
    xy, _ = detect_blobs(img, BlobParams(noise_sigma=1.0))
    assert len(xy) == 2


def test_two_disc_moments_match_a_rasterised_union():
    rho, f1, f2 = two_disc_moments()
    yy, xx = np.mgrid[-2.0:2.0:0.004, -3.0:3.0:0.004]
    for p in (0.0, 0.8, 1.5, 2.0, 2.6):
        m = ((xx - p / 2) ** 2 + yy ** 2 <= 1) | ((xx + p / 2) ** 2 + yy ** 2 <= 1)
        assert np.interp(p, rho, f1) == pytest.approx((xx[m] ** 2).mean(), rel=2e-3)
        assert np.interp(p, rho, f2) == pytest.approx((yy[m] ** 2).mean(), rel=2e-3)
    assert np.interp(2.0, rho, f1 / f2) == pytest.approx(5.0, rel=1e-3)


@pytest.mark.parametrize("rho", [0.85, 1.0, 1.3, 1.7, 1.95])
@pytest.mark.parametrize("r", [4.0, 6.0])
def test_overlapping_markers_are_both_found(rho, r):
    """Two discs overlapping in one blob (the far one less than half covered) -> two centres."""
    rng = np.random.default_rng(int(rho * 100 + r))
    for _ in range(4):
        ang = rng.uniform(0, np.pi)
        c = np.array([80.0, 60.0]) + rng.uniform(0, 1, 2)
        e = rho * r / 2 * np.array([np.cos(ang), np.sin(ang)])
        centres = np.array([c + e, c - e])
        xy, _ = detect_blobs(_disc_image(centres, r=r), BlobParams(noise_sigma=1.0))
        assert len(xy) == 2
        d = np.linalg.norm(xy[:, None] - centres[None], axis=2)
        assert d.min(axis=0).max() < 0.1 and d.min(axis=1).max() < 0.1


def test_single_discs_of_any_size_are_not_split():
    centres = [(30.4, 40.2), (90.7, 35.5), (60.1, 90.9)]
    for r in (2.5, 4.0, 7.0, 11.0):
        xy, _ = detect_blobs(_disc_image(centres, r=r), BlobParams(noise_sigma=1.0))
        assert len(xy) == 3, r


def test_three_touching_markers_are_split():
    centres = np.array([(50.2, 60.1), (60.6, 60.3), (55.5, 69.4)])  # ~10.4 px apart, r 5
    xy, _ = detect_blobs(_disc_image(centres), BlobParams(noise_sigma=1.0))
    assert len(xy) == 3
    assert np.linalg.norm(xy[:, None] - centres[None], axis=2).min(axis=0).max() < 1.0


@pytest.mark.parametrize("spacing", [1.0, 1.3, 1.6])
def test_cluster_fit_separates_a_chain_of_three(spacing):
    r = 5.0
    d = spacing * r
    centres = np.array([(50.3, 60.2), (50.3 + d, 60.6), (50.3 + 2 * d, 61.0 + 0.5 * d)])
    img = _disc_image(centres, r=r)
    plain, _ = detect_blobs(img, BlobParams(noise_sigma=1.0, cluster_fit=False))
    fitted, _ = detect_blobs(img, BlobParams(noise_sigma=1.0))  # the fit is on by default
    assert len(plain) == 2  # the two-disc model alone cannot see the middle one
    assert len(fitted) == 3
    assert np.linalg.norm(fitted[:, None] - centres[None], axis=2).min(axis=0).max() < 0.15


def test_cluster_fit_leaves_explained_blobs_alone():
    """Single discs keep their centroids; an equal pair is refitted (a radius each) to no worse
    than the moments' split, and gets no third disc."""
    centres = np.array([(30.4, 40.2), (90.7, 35.5), (60.1, 90.9), (64.0, 93.2)])  # three singles and a pair
    a, _ = detect_blobs(_disc_image(centres), BlobParams(noise_sigma=1.0, cluster_fit=False))
    b, _ = detect_blobs(_disc_image(centres), BlobParams(noise_sigma=1.0, cluster_fit=True))
    assert len(a) == len(b) == 4
    err_a = np.linalg.norm(a[:, None] - centres[None], axis=2).min(axis=0)
    err_b = np.linalg.norm(b[:, None] - centres[None], axis=2).min(axis=0)
    assert np.allclose(err_a[:2], err_b[:2], atol=1e-9)  # the two lone discs: untouched
    assert err_b[2:].max() <= err_a[2:].max() + 1e-3 and err_b[2:].max() < 0.05


@pytest.mark.parametrize("r2, apart", [(3.5, 0.8), (7.0, 0.7), (7.5, 0.85)])
def test_a_pair_of_unequal_discs_is_fitted_with_a_radius_each(r2, apart):
    """Two discs of radii 5 and r2 overlapping (centres ``apart`` times r1 + r2 apart; a marker and a distractor, or a marker partly
    behind a larger sphere): the equal-disc split of the moments misplaces both centres by a
    pixel or more; the fit with a radius each puts them within 0.15 px."""
    r1 = 5.0
    c1 = np.array([60.3, 50.6])
    c2 = c1 + apart * (r1 + r2) * np.array([0.8, 0.6])
    centres = np.array([c1, c2])
    img = _disc_image(centres, r=[r1, r2])
    plain, _ = detect_blobs(img, BlobParams(noise_sigma=1.0, cluster_fit=False))
    fitted, _ = detect_blobs(img, BlobParams(noise_sigma=1.0))
    assert len(plain) == len(fitted) == 2
    err_plain = np.linalg.norm(plain[:, None] - centres[None], axis=2).min(axis=0)
    err_fit = np.linalg.norm(fitted[:, None] - centres[None], axis=2).min(axis=0)
    assert err_plain.max() > 0.5  # the case is one the equal-disc split gets wrong
    assert err_fit.max() < 0.15


def test_normal_equations_match_finite_differences():
    from biomotion.detect.blobs import _disc_model, _normal_equations

    # three discs (x, y, r each); no pixel centre exactly on a kink of the clip (where the derivative jumps)
    theta = np.array([20.31, 21.13, 4.61, 27.82, 22.41, 4.13, 24.03, 28.92, 5.07])
    gy, gx = np.mgrid[10:40, 10:40] + 0.5
    gx, gy = gx.ravel().astype(float), gy.ravel().astype(float)
    obs = np.clip(np.random.default_rng(5).normal(0.5, 0.4, len(gx)), 0, 1)
    model = np.empty(len(gx))
    _disc_model(theta, gx, gy, model)
    assert 0 < ((model > 0) & (model < 1)).sum() < len(gx)  # some pixels lie on the ramp
    jtj, g = np.empty((9, 9)), np.empty(9)
    cost = _normal_equations(theta, gx, gy, obs, jtj, g)
    assert cost == pytest.approx(float(((model - obs) ** 2).sum()))
    eps = 1e-6
    num = np.empty((len(gx), len(theta)))  # the Jacobian by central differences
    for c in range(len(theta)):
        up, down = theta.copy(), theta.copy()
        up[c] += eps
        down[c] -= eps
        mu, md = np.empty(len(gx)), np.empty(len(gx))
        _disc_model(up, gx, gy, mu)
        _disc_model(down, gx, gy, md)
        num[:, c] = (mu - md) / (2 * eps)
    assert np.allclose(g, num.T @ (model - obs), atol=1e-4)
    assert np.allclose(jtj, num.T @ num, atol=1e-4)


def test_levenberg_marquardt_recovers_three_discs_from_their_coverage():
    from biomotion.detect.blobs import _disc_model, _levenberg_marquardt

    truth = np.array([30.2, 30.7, 4.0, 36.9, 31.3, 3.6, 33.1, 37.6, 4.4])  # (x, y, r) of three discs
    gy, gx = np.mgrid[20:48, 20:48] + 0.5
    gx, gy = gx.ravel().astype(float), gy.ravel().astype(float)
    obs = np.empty(len(gx))
    _disc_model(truth, gx, gy, obs)
    start = truth + np.array([0.8, -0.6, -0.4, -0.7, 0.5, 0.3, 0.6, -0.9, -0.3])
    got, rms = _levenberg_marquardt(start, gx, gy, obs, 30)
    assert rms < 0.01
    assert np.abs(got - truth).max() < 0.05


def test_threaded_detection_equals_single_thread():
    frames = [_disc_image([(30 + 2.5 * t, 40 + 1.0 * t), (100 - 1.5 * t, 80), (60, 20 + 3 * t)]) for t in range(12)]
    a, _ = detect_video(frames, threaded=True)
    b, _ = detect_video(frames, threaded=False)
    assert all(np.array_equal(x, y) for x, y in zip(a.frames, b.frames))


def test_prefetch_keeps_order_passes_errors_and_stops():
    import threading

    from biomotion.threads import prefetch

    assert list(prefetch(range(50), lambda x: x * x, depth=3)) == [x * x for x in range(50)]

    def boom():
        yield 1
        raise ValueError("bad frame")

    it = prefetch(boom())
    assert next(it) == 1
    with pytest.raises(ValueError, match="bad frame"):
        next(it)
    before = threading.active_count()
    gen = prefetch(iter(range(10 ** 9)), depth=2)
    assert next(gen) == 0
    gen.close()  # the producer thread must end, not run through 1e9 items
    assert threading.active_count() <= before


def test_empty_and_border_frames():
    blank = np.full((60, 80), 20, np.uint8)
    xy, _ = detect_blobs(blank, BlobParams(noise_sigma=1.0))
    assert xy.shape == (0, 2)
    # a marker moving off the image: no crash, velocities for what is seen
    frames = [_disc_image([(150 + 4 * t, 60)], size=(120, 160)) for t in range(6)]
    cands, st = detect_video(frames + [blank[:0].reshape(0, 0)] if False else frames)
    assert cands.n_frames == 6 and all(len(c) <= 1 for c in cands.frames)
    frames = [blank] * 3
    cands, st = detect_video(frames)
    assert cands.n_frames == 3 and st.detections == 0


def test_velocities_lk_and_nn():
    frames = [_disc_image([(30 + 2.5 * t, 40 + 1.0 * t), (100 - 1.5 * t, 80)]) for t in range(8)]
    for use_lk in (True, False):
        cands, st = detect_video(frames, blob=BlobParams(noise_sigma=1.0), track=TrackParams(use_lk=use_lk))
        v = np.concatenate(cands.frames)[:, 2:]
        exp = np.array([[2.5, 1.0], [-1.5, 0.0]])
        d = np.min(np.linalg.norm(v[:, None] - exp[None], axis=2), axis=1)
        assert d.max() < 0.05
        assert (st.lk_tracked > 0) == use_lk


def _velocity_misses(cands, lanes):
    """Candidates whose velocity is more than 0.5 px/frame off that of their lane (y, v)."""
    bad = 0
    for c in cands.frames:
        for x, y, vx, vy in c:
            _, v = min(lanes, key=lambda lane: abs(y - lane[0]))
            bad += np.hypot(vx - v, vy) > 0.5
    return bad


def test_predicted_links_keep_crossing_markers_apart():
    # A fast marker passes a slower one going the other way, 8 px above it (their discs overlap
    # as they cross). Lucas-Kanade alone takes the wrong one in some frames (it tracks by
    # appearance, and the nearer disc in the frame before is the other marker); the
    # constant-velocity prediction does not.
    frames = [_disc_image([(10 + 10 * t, 60.0), (120 - 4 * t, 68.0)], size=(120, 200)) for t in range(16)]
    lanes = [(60.0, 10.0), (68.0, -4.0)]
    cands, st = detect_video(frames, blob=BlobParams(noise_sigma=1.0))
    assert st.predicted > 0.8 * st.detections
    assert _velocity_misses(cands, lanes) == 0
    # tracks follow the markers: two tracks, each of one lane
    lane_ids = _lane_tracks(cands, lambda t, x, y: next((ln for ln in (60.0, 68.0) if abs(y - ln) < 2), None))
    assert len(lane_ids) == 2 and all(len(ids) == 1 for ids in lane_ids.values())
    off, st0 = detect_video(frames, blob=BlobParams(noise_sigma=1.0), track=TrackParams(predict_gate_px=0))
    assert st0.predicted == 0 and _velocity_misses(off, lanes) > 0


def _lane_tracks(cands, lane_of) -> dict:
    """Track ids seen in each lane: lane_of(t, x, y) names the lane of a candidate (None: skip)."""
    out: dict = {}
    for t, (c, trs) in enumerate(zip(cands.frames, cands.tracks)):
        for (x, y, _, _), tr in zip(c, trs):
            lane = lane_of(t, x, y)
            if lane is not None:
                out.setdefault(lane, set()).add(int(tr))
    return out


def test_lost_tracks_are_resumed_after_a_merge_or_a_gap():
    def head_on(t, x, y):  # A goes down, B up the same column; they merge into one blob at t = 13
        a, b = abs(y - (20 + 3 * t)) < 2, abs(y - (100 - 3 * t)) < 2
        return "A" if a and not b else ("B" if b and not a else None)

    frames = [_disc_image([(60.0, 20 + 3 * t), (61.0, 100 - 3 * t)], size=(120, 120)) for t in range(26)]
    # B is not drawn in frames 8 and 9, then comes back where it was going
    gap = [_disc_image([(40.0, 30 + 2 * t)] + ([] if t in (8, 9) else [(90.0, 30 + 3 * t)]), size=(120, 140))
           for t in range(20)]
    for coast in (3, 0):
        cands, st = detect_video(frames, blob=BlobParams(noise_sigma=1.0), track=TrackParams(coast_frames=coast))
        assert min(len(c) for c in cands.frames) == 1  # the merge happened
        lanes = _lane_tracks(cands, head_on)
        after, st_gap = detect_video(gap, blob=BlobParams(noise_sigma=1.0), track=TrackParams(coast_frames=coast))
        b_lane = _lane_tracks(after, lambda t, x, y: "A" if x < 65 else "B")["B"]
        vb = [float(c[c[:, 0] > 65, 3][0]) for c in after.frames if (c[:, 0] > 65).any()]
        if coast:
            assert lanes == {"A": lanes["A"], "B": lanes["B"]} and len(lanes["A"]) == len(lanes["B"]) == 1
            assert len(b_lane) == 1 and st_gap.resumed == 1
            assert np.allclose(vb, 3.0, atol=0.05)  # its velocity after the gap too: (p − p_last) / 3 frames
        else:  # without coasting one of the two comes out of the merge on a new track, and B after its gap
            assert len(lanes["A"]) + len(lanes["B"]) == 3
            assert len(b_lane) == 2 and st_gap.resumed == 0 and min(vb) == 0.0


def test_motion_distances_grow_with_the_markers():
    # A large marker (30 px across, a person at ~500 px/m) swinging fast: its constant-velocity
    # prediction misses by up to 9 px, inside the gate scaled to its size (5 px x 30/13) but
    # outside the 5 px the defaults were chosen for at 13 px markers.
    lanes = (20.0, 60.0, 100.0)  # three markers (the size is measured on a frame of three or more)
    xs = [100 + 40 * np.sin(0.5 * t) for t in range(30)]
    big = [_disc_image([(x, y) for y in lanes], r=15.0, size=(120, 200), ss=2) for x in xs]
    cands, st = detect_video(big, blob=BlobParams(noise_sigma=1.0))
    assert st.marker_px == pytest.approx(30.0, abs=1.0)
    assert st.motion_scale == pytest.approx(st.marker_px / 13.0)
    assert st.predicted >= 0.9 * (st.detections - 2)  # every frame after the first two
    truth_v = np.diff(xs)
    assert all(len(c) == 3 and np.abs(c[:, 2] - truth_v[t - 1]).max() < 0.1 for t, c in enumerate(cands.frames) if t)
    fixed, st_fixed = detect_video(big, blob=BlobParams(noise_sigma=1.0), track=TrackParams(marker_px=0))
    assert st_fixed.motion_scale == 1.0 and st_fixed.predicted < 0.7 * st.predicted
    # markers no larger than the reference keep the settings as given
    small = [_disc_image([(x, y) for y in lanes], r=5.0, size=(120, 200)) for x in xs]
    _, st_small = detect_video(small, blob=BlobParams(noise_sigma=1.0))
    assert st_small.marker_px == pytest.approx(10.0, abs=1.0) and st_small.motion_scale == 1.0


def test_lucas_kanade_reaches_further_for_larger_markers(monkeypatch):
    # Three 30 px markers (a person at ~500 px/m) moving 38 px a frame from the first frame on,
    # as a foot in swing that enters the picture: no earlier velocity to predict from, further
    # than the nearest-neighbour gate (12 px x 30/13), and beyond what Lucas-Kanade follows with
    # the pyramid of 13 px markers. With it, every velocity is 0 and stays so (each frame's
    # prediction is the last position); with one more pyramid level, every one is right.
    import biomotion.detect.tracking as tracking

    assert [tracking.lk_levels(1, s) for s in (0.5, 1.0, 1.4, 1.5, 2.3, 2.9, 4.0)] == [1, 1, 1, 2, 2, 3, 3]
    speed, lanes = 38.0, (30.0, 90.0, 150.0)
    xs = [40 + speed * t for t in range(9)]
    big = [_disc_image([(x, y) for y in lanes], r=15.0, size=(180, 420), ss=2) for x in xs]
    cands, st = detect_video(big, blob=BlobParams(noise_sigma=1.0))
    assert st.motion_scale == pytest.approx(30.0 / 13, abs=0.05) and st.lk_levels == TrackParams().levels + 1
    assert all(np.abs(c[:, 2] - speed).max() < 0.1 for c in cands.frames)
    monkeypatch.setattr(tracking, "lk_levels", lambda levels, scale: levels)
    same, st_same = detect_video(big, blob=BlobParams(noise_sigma=1.0))
    assert st_same.lk_levels == TrackParams().levels and st_same.untracked == st_same.detections
    assert all(np.abs(c[:, 2:]).max() == 0 for c in same.frames)


def test_predicted_links_are_the_least_total_distance_matching():
    from biomotion.detect.tracking import _predicted_links

    rng = np.random.default_rng(3)
    for _ in range(200):
        n, k = rng.integers(0, 5), rng.integers(0, 5)
        pts, pred = rng.uniform(0, 8, (n, 2)), rng.uniform(0, 8, (k, 2))
        gate = rng.uniform(1, 6)
        link = _predicted_links(pts, pred, gate)
        d = np.linalg.norm(pts[:, None] - pred[None], axis=-1) if n and k else np.zeros((n, k))
        used = link[link >= 0]
        assert len(set(used.tolist())) == len(used)                      # one to one
        assert all(d[i, j] <= gate for i, j in enumerate(link) if j >= 0)  # within the gate

        def score(assign):  # as many links as possible, then the least total distance
            pairs = [(i, j) for i, j in enumerate(assign) if j >= 0]
            return (-len(pairs), sum(d[i, j] for i, j in pairs))

        best = min(score(a) for a in _all_assignments(d, gate))
        assert score(link) == pytest.approx(best)


def test_predicted_links_by_component_match_the_dense_optimum(monkeypatch):
    """Above DENSE_LINK_PAIRS the matching is solved per connected component of the
    within-gate pairs: as many links and the same least total distance as the dense problem."""
    import biomotion.detect.tracking as tracking

    rng = np.random.default_rng(5)
    for trial in range(30):
        n, k = rng.integers(60, 200), rng.integers(60, 200)
        pts, pred = rng.uniform(0, 120, (n, 2)), rng.uniform(0, 120, (k, 2))
        gate = rng.uniform(2, 9, k) if trial % 2 else rng.uniform(2, 9)  # one gate, or one per prediction
        assert n * k > tracking.DENSE_LINK_PAIRS
        split = tracking._predicted_links(pts, pred, gate)
        monkeypatch.setattr(tracking, "DENSE_LINK_PAIRS", 10 ** 9)
        dense = tracking._predicted_links(pts, pred, gate)
        monkeypatch.undo()
        g = np.broadcast_to(np.asarray(gate, float), (k,))
        for link in (split, dense):
            used = link[link >= 0]
            assert len(set(used.tolist())) == len(used)
            assert all(np.linalg.norm(pts[i] - pred[j]) <= g[j] for i, j in enumerate(link) if j >= 0)

        def score(link):
            ok = link >= 0
            return ok.sum(), np.linalg.norm(pts[ok] - pred[link[ok]], axis=1).sum()

        assert score(split)[0] == score(dense)[0]
        assert score(split)[1] == pytest.approx(score(dense)[1], rel=1e-9)


def _all_assignments(d, gate):
    """Every one-to-one partial matching of rows to columns within the gate (brute force)."""
    n, k = d.shape

    def rec(i, used):
        if i == n:
            yield []
            return
        for rest in rec(i + 1, used):
            yield [-1] + rest
        for j in range(k):
            if j not in used and d[i, j] <= gate:
                for rest in rec(i + 1, used | {j}):
                    yield [j] + rest

    yield from rec(0, frozenset())


@pytest.fixture(scope="module")
def noisy_video(tmp_path_factory):
    d = tmp_path_factory.mktemp("v")
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "60", "--azimuth", "45", "--follow",
                           "--px-per-m", "200", "--noise", "10", "--texture", "--distractors", "10",
                           "--out", d / "n.mkv")
    assert code == 0, err
    return d


def test_detect_cli_on_synthetic_video(noisy_video):
    d = noisy_video
    code, out, err = run_cli("detect", d / "n.mkv", "--out", d / "c.csv")
    assert code == 0, err
    truth = read_truth(d / "n.truth.csv")
    r = evaluate_detections(read_candidates(d / "c.csv"), truth)
    assert r["recall"] >= 0.99 and r["position_error_median_px"] <= 0.3
    assert r["velocity_error_median_px_per_frame"] <= 0.3
    assert r["spurious_per_frame"] > 3  # the distractors show up as clutter
    code, out, err = run_cli("eval-detect", "--candidates", d / "c.csv", "--truth", d / "n.truth.csv")
    assert code == 0 and "recall" in out and "spurious per frame" in out
    assert f"lowest label error any labelling can reach {r['label_error_floor']:.3%}" in out


def test_k_sigma_flag_changes_detections(noisy_video):
    d = noisy_video
    run_cli("detect", d / "n.mkv", "--out", d / "lo.csv", "--k-sigma", "1", "--min-contrast", "1")
    run_cli("detect", d / "n.mkv", "--out", d / "hi.csv")
    assert read_candidates(d / "lo.csv").counts().sum() > 3 * read_candidates(d / "hi.csv").counts().sum()


def test_elongation_flag_turns_pair_splitting_off(tmp_path):
    import cv2
    w = cv2.VideoWriter(str(tmp_path / "pair.mkv"), cv2.VideoWriter_fourcc(*"FFV1"), 30, (160, 120))
    for t in range(6):  # two discs of radius 5, 6 px apart (overlapping), drifting right
        w.write(cv2.cvtColor(_disc_image([(60 + t, 60.3), (66 + t, 61.1)]), cv2.COLOR_GRAY2BGR))
    w.release()
    for flag, per_frame in ((), 2), (("--elongation", "0"), 1):
        code, _, err = run_cli("detect", tmp_path / "pair.mkv", "--out", tmp_path / "c.csv", *flag)
        assert code == 0, err
        assert (read_candidates(tmp_path / "c.csv").counts() == per_frame).all(), flag


def test_no_markers_gives_empty_valid_file(tmp_path):
    import cv2
    w = cv2.VideoWriter(str(tmp_path / "blank.mkv"), cv2.VideoWriter_fourcc(*"FFV1"), 30, (64, 48))
    for _ in range(5):
        w.write(np.full((48, 64, 3), 30, np.uint8))
    w.release()
    code, out, err = run_cli("detect", tmp_path / "blank.mkv", "--out", tmp_path / "c.csv")
    assert code == 0, err
    # every frame survives, empty ones as a frame-number-only row
    assert (tmp_path / "c.csv").read_text() == "frame,candidate,x,y,vx,vy,track\n" + "".join(f"{t},,,,,,\n" for t in range(5))
    cands = read_candidates(tmp_path / "c.csv")
    assert cands.n_frames == 5 and (cands.counts() == 0).all()


@pytest.mark.parametrize("make,match", [
    (lambda p: None, "no such file"),
    (lambda p: p.write_bytes(b""), "zero length"),
    (lambda p: p.write_text("this is not a video"), "not a readable video"),
    (lambda p: p.write_bytes(b"\x1aE\xdf\xa3" + bytes(200)), "not a readable video"),
])
def test_bad_videos(tmp_path, make, match):
    f = tmp_path / "v.mkv"
    make(f)
    code, out, err = run_cli("detect", f, "--out", tmp_path / "c.csv")
    assert code == 2 and match in err and "Traceback" not in err and err.count("\n") == 1
    assert not (tmp_path / "c.csv").exists()


def test_a_diverged_cluster_fit_is_not_kept(monkeypatch):
    """A least-squares fit that leaves the blob (or returns NaN) must not put a candidate off
    the image (the tracker's crop around it would be empty)."""
    import biomotion.detect.blobs as blobs_mod

    r = 5.0
    centres = np.array([(50.3, 60.2), (55.3, 60.6), (60.3, 63.5)])  # a chain of three
    img = _disc_image(centres, r=r)
    plain, _ = detect_blobs(img, BlobParams(noise_sigma=1.0, cluster_fit=False))
    # the compiled fit's Python source, so that it calls the diverging stand-in below
    monkeypatch.setattr(blobs_mod, "_fit_discs", blobs_mod._fit_discs.py_func)
    for wild in (1e6, np.nan, -40.0):
        def diverged(theta, gx, gy, obs, iterations=15, wild=wild):
            out = theta.copy()
            out[-3:-1] = wild  # the new disc's centre (x, y of the last x, y, r) far away (or NaN)
            return out, 0.0  # and a perfect RMS, so only the position check can refuse it
        monkeypatch.setattr(blobs_mod, "_levenberg_marquardt", diverged)
        got, _ = detect_blobs(img, BlobParams(noise_sigma=1.0))
        assert np.isfinite(got).all() and len(got) == len(plain)
        assert np.allclose(np.sort(got, 0), np.sort(plain, 0))


def test_blob_sums_are_the_per_label_sums_over_the_crops_pixels():
    """The compiled one-pass sums (count, light moments, border contact, box) equal numpy's
    per-label sums over the foreground pixels of a crop placed at (x0, y0) in a (w, h) image."""
    import cv2

    from biomotion.detect.blobs import _blob_sums

    rng = np.random.default_rng(3)
    resid = rng.integers(0, 256, size=(37, 51)).astype(np.uint8)
    mask = ((rng.random((37, 51)) < 0.35) * 255).astype(np.uint8)
    n, labels = cv2.connectedComponents(mask, connectivity=8, ltype=cv2.CV_32S)
    x0, y0, w, h = 13, 0, 64, 50  # the crop touches the image's top row only
    count, sums, touching, box = _blob_sums(resid, labels, n, x0, y0, w, h)
    rows, cols = np.nonzero(labels)
    lab, r = labels[rows, cols], resid[rows, cols].astype(float)
    x, y = cols + x0 + 0.5, rows + y0 + 0.5
    want = [np.bincount(lab, v, minlength=n) for v in (r, x, y, r * x, r * y, r * x * x, r * y * y, r * x * y)]
    assert np.array_equal(count, np.bincount(lab, minlength=n))
    assert np.allclose(sums, np.array(want), rtol=1e-12, atol=0)
    edge = np.zeros(n, bool)
    edge[lab[(rows + y0 == 0) | (rows + y0 == h - 1) | (cols + x0 == 0) | (cols + x0 == w - 1)]] = True
    assert np.array_equal(touching, edge) and touching[1:].any() and not touching[1:].all()
    for k in range(1, n):
        rr, cc = np.nonzero(labels == k)
        assert list(box[:, k]) == [cc.min(), rr.min(), cc.max(), rr.max()]


def test_label_error_floor_counts_the_markers_no_labelling_can_get_right():
    """The floor of `evaluate_detections`: zero when every visible marker has its own candidate;
    one per marker that has none or shares the only near one; reached by the labelling that
    takes a maximum matching; never above a real labelling's error."""
    from biomotion.pipeline.evaluate import evaluate_labels
    from biomotion.tracks import Candidates, Labels, Truth

    rng = np.random.default_rng(0)
    xy = rng.uniform(50, 400, (3, 16, 2))
    visible = np.ones((3, 16), bool)
    visible[0, 5] = False                      # hidden: it can be said missing, no cost
    xy[1, 1] = xy[1, 0] + [1.0, 0.5]           # two markers on one blob: one of them must be wrong
    xy[2, 3] = xy[2, 2] + [2.0, 0.0]           # two near markers with two candidates: both can be right
    truth = Truth(xy, np.zeros_like(xy), visible)
    clutter = rng.uniform(500, 600, (4, 2))
    frames = []
    for t in range(3):
        keep = [n for n in range(16) if visible[t, n] and not (t == 1 and n in (0, 1, 7))]  # frame 1: 7 not found
        pts = np.concatenate([xy[t, keep] + [0.4, -0.3], clutter])
        if t == 1:
            pts = np.concatenate([pts, [(xy[1, 0] + xy[1, 1]) / 2]])  # the merged blob
        frames.append(np.hstack([pts, np.zeros((len(pts), 2))]))
    r = evaluate_detections(Candidates(frames), truth)
    assert r["unservable_markers"] == 2  # frame 1: marker 7 not found, 0 and 1 share a blob
    assert r["label_error_floor"] == pytest.approx(2 / 48)
    # the labelling that takes a maximum matching reaches the floor
    from scipy.optimize import linear_sum_assignment

    cand = np.full((3, 16), -1)
    values = np.full((3, 16, 4), np.nan)
    for t, f in enumerate(frames):
        vis = np.flatnonzero(visible[t])
        near = np.linalg.norm(xy[t, vis][:, None] - f[None, :, :2], axis=2) <= 3.0
        rows, cols = linear_sum_assignment(near, maximize=True)
        for i, j in zip(rows, cols):
            if near[i, j]:
                cand[t, vis[i]], values[t, vis[i]] = j, f[j]
    assert evaluate_labels(Labels(cand, values), truth)["label_error"] == pytest.approx(r["label_error_floor"])
    # and exchanging two parts' candidates does worse
    cand[0, [2, 3]], values[0, [2, 3]] = cand[0, [3, 2]], values[0, [3, 2]]
    assert evaluate_labels(Labels(cand, values), truth)["label_error"] > r["label_error_floor"]
