"""The temporal labeller: candidate tracks from detection, priors in the exact DP, and what they fix."""

import numpy as np
import pytest

from biomotion.body import GRAPH_A, PART_INDEX, PARTS
from biomotion.camera import OrthoCamera, project_motion
from biomotion.corrupt import corrupt
from biomotion.errors import BiomotionError
from biomotion.label import compile_model, fit_model
from biomotion.label.bruteforce import assignment_costs, enumerate_assignments
from biomotion.label.dp import solve_frames
from biomotion.label.run import label_candidates, training_truths
from biomotion.label.temporal import (PartCosts, TemporalSettings, TrackVotes, frames_to_resolve, motion_priors,
                                      priors_from_shares, track_shares)
from biomotion.motion import synthesize
from biomotion.pipeline.evaluate import evaluate_labels
from biomotion.tracks import Candidates, read_candidates, write_candidates

from conftest import run_cli


# This small model's person scores are not calibrated for the default person-present threshold
# (set for the default model): labelled with it, most frames were judged empty. The temporal
# labeller is tested with a person in every frame (person_threshold=None).
@pytest.fixture(scope="module")
def model():
    train = [synthesize("walk", seed=s, n_frames=200) for s in range(11, 17)]
    return fit_model(training_truths(train, [55, 60, 65], dropout=0.02), GRAPH_A)


def _truth(seed=41, frames=240):
    return project_motion(synthesize("walk", seed=seed, n_frames=frames), OrthoCamera(azimuth=60, follow=True))


def test_dp_with_priors_equals_brute_force_with_priors():
    small = [synthesize("walk", seed=s, n_frames=60) for s in (1, 2)]
    from biomotion.body import Graph

    graph = Graph("tiny", (("left_wrist", ("left_elbow", "left_shoulder")),), ("left_elbow", "left_shoulder", "neck"))
    model = fit_model(training_truths(small, [60], dropout=0.1), graph)
    cm = compile_model(model)
    rng = np.random.default_rng(0)
    truth = _truth(3, 20)
    for trial in range(40):
        t = trial % 20
        cols = [PART_INDEX[p] for p in model.parts]
        c = np.concatenate([truth.xy[t, cols], truth.v[t, cols]], 1)
        cands = np.concatenate([c, c[:2] + rng.normal(0, 3, (2, 4))])[rng.permutation(6)]
        am = trial % 2 == 0
        prior = {p: rng.normal(0, 5, len(cands) + 1) for p in model.parts if rng.random() < 0.7}
        res = solve_frames(cm, [cands], allow_missing=am, priors=[prior])[0]
        assigns = enumerate_assignments(len(model.parts), len(cands), allow_missing=am)
        costs = assignment_costs(model, cands, assigns)
        for n, p in enumerate(model.parts):
            if p in prior:
                costs = costs + np.where(assigns[:, n] >= 0, prior[p][np.maximum(assigns[:, n], 0)], prior[p][-1])
        assert res.cost == pytest.approx(costs.min(), abs=1e-6)


def test_detected_tracks_follow_the_markers(tmp_path):
    code, _, err = run_cli("synth", "--motion", "walk", "--frames", "60", "--azimuth", "60", "--px-per-m", "150",
                           "--size", "400x400", "--follow", "--noise", "3", "--out", tmp_path / "v.mkv")
    assert code == 0, err
    code, _, err = run_cli("detect", tmp_path / "v.mkv", "--out", tmp_path / "c.csv")
    assert code == 0, err
    cands = read_candidates(tmp_path / "c.csv")
    from biomotion.tracks import read_truth

    truth = read_truth(tmp_path / "v.truth.csv")
    assert cands.tracks is not None
    same = total = 0
    for t in range(1, truth.n_frames):
        for n in range(16):
            if not (truth.visible[t, n] and truth.visible[t - 1, n]):
                continue
            ids = []
            for s in (t - 1, t):
                d = np.hypot(*(cands.frames[s][:, :2] - truth.xy[s, n]).T)
                ids.append(cands.tracks[s][d.argmin()] if d.min() < 2 else -2)
            total += 1
            same += ids[0] == ids[1] and ids[0] >= 0
    assert total > 500 and same / total > 0.9, same / total


def test_candidates_csv_keeps_tracks_and_reads_old_files(tmp_path):
    frames = [np.array([[1.0, 2, 0, 0], [3, 4, 1, 1]]), np.zeros((0, 4)), np.array([[5.0, 6, 0, 0]])]
    write_candidates(Candidates(frames, [np.array([7, 8]), np.zeros(0, int), np.array([7])]), tmp_path / "c.csv")
    assert (tmp_path / "c.csv").read_text().splitlines()[:3] == ["frame,candidate,x,y,vx,vy,track",
                                                                  "0,0,1.000000,2.000000,0.000000,0.000000,7",
                                                                  "0,1,3.000000,4.000000,1.000000,1.000000,8"]
    back = read_candidates(tmp_path / "c.csv")
    assert [list(t) for t in back.tracks] == [[7, 8], [], [7]]
    (tmp_path / "old.csv").write_text("frame,candidate,x,y,vx,vy\n0,0,1,2,0,0\n1,,,,,\n")
    old = read_candidates(tmp_path / "old.csv")
    assert old.tracks is None and list(old.counts()) == [1, 0]
    (tmp_path / "bad.csv").write_text("frame,candidate,x,y,vx,vy,track\n0,0,1,2,0,0,x\n")
    with pytest.raises(BiomotionError, match="bad track"):
        read_candidates(tmp_path / "bad.csv")


def _candidates(truth, *, seed, spurious=8, jitter=0.4, drop=0.02):
    cands, _, kept = corrupt(truth, spurious=spurious, jitter=jitter, drop=drop, seed=seed)
    return cands, kept


def test_temporal_labelling_is_not_worse_and_fixes_frames(model):
    cm = compile_model(model)
    truth = _truth(41, 300)
    cands, kept = _candidates(truth, seed=5, spurious=12, jitter=0.8)
    res = {}
    for mode in ("off", "online", "offline"):
        lab, st = label_candidates(cm, cands, allow_missing=True, temporal=mode, person_threshold=None)
        res[mode] = evaluate_labels(lab, kept)
        assert st.temporal == mode
    assert res["off"]["frame_error"] > 0.02  # there is something to fix
    for mode in ("online", "offline"):
        assert res[mode]["label_error"] <= res["off"]["label_error"] + 1e-9, (mode, res)
    assert res["offline"]["frame_error"] < res["off"]["frame_error"], res


def test_a_hidden_arm_comes_back_within_five_frames(model):
    cm = compile_model(model)
    truth = _truth(42, 240)
    arm = [PART_INDEX[p] for p in ("left_elbow", "left_wrist")]
    truth.visible[100:130, arm] = False  # a 30-frame full occlusion of one arm
    cands, kept = _candidates(truth, seed=6, spurious=6, drop=0.05)  # and 5% of the markers dropped at random
    for mode in ("online", "offline"):
        lab, _ = label_candidates(cm, cands, allow_missing=True, temporal=mode, person_threshold=None)
        for n in arm:
            d = np.hypot(*(lab.values[130:, n, :2] - kept.xy[130:, n]).T)
            ok = (d <= 3) | ~kept.visible[130:, n]
            back = int(np.argmax(ok & np.r_[ok[1:], True]))  # first frame from which it holds
            assert back <= 5, (mode, PARTS[n], back)
            assert ok[:60].mean() > 0.9


def test_a_bad_start_does_not_poison_the_rest(model):
    cm = compile_model(model)
    truth = _truth(43, 300)
    clean, kept = _candidates(truth, seed=7, spurious=6)
    noisy, _, _ = corrupt(truth, spurious=30, jitter=0.4, drop=0.0, seed=8)
    frames = [noisy.frames[t] if t < 30 else clean.frames[t] for t in range(truth.n_frames)]
    tracks = [noisy.tracks[t] + 10 ** 6 if t < 30 else clean.tracks[t] for t in range(truth.n_frames)]
    bad = Candidates(frames, tracks)
    rest = slice(30, None)
    for mode in ("online", "offline"):
        a, _ = label_candidates(cm, clean, allow_missing=True, temporal=mode, person_threshold=None)
        b, _ = label_candidates(cm, bad, allow_missing=True, temporal=mode, person_threshold=None)
        from biomotion.tracks import Labels

        ea = evaluate_labels(Labels(a.candidate[rest], a.values[rest], labelled=a.labelled),
                             type(kept)(kept.xy[rest], kept.v[rest], kept.visible[rest]))
        eb = evaluate_labels(Labels(b.candidate[rest], b.values[rest], labelled=b.labelled),
                             type(kept)(kept.xy[rest], kept.v[rest], kept.visible[rest]))
        assert eb["label_error"] <= ea["label_error"] + 0.005, (mode, ea["label_error"], eb["label_error"])


def test_priors_and_resolve_rule():
    frames = [np.array([[0.0, 0, 1, 0], [10, 0, 0, 0]]), np.array([[1.0, 0, 1, 0], [10, 0, 0, 0]])]
    values = np.full((2, 16, 4), np.nan)
    values[0, 0] = frames[0][0]
    values[1, 0] = frames[1][1]  # frame 1 gave the head the far candidate
    labels = np.full((2, 16), -1)
    labels[0, 0], labels[1, 0] = 0, 1
    pr = motion_priors(values, frames, ["head"], mode="online", settings=TemporalSettings(motion_weight=16.0))
    assert pr[0] is None  # nothing before frame 0
    assert pr[1]["head"][0] < pr[1]["head"][1] and pr[1]["head"][0] < -7  # the candidate where the head went
    assert list(frames_to_resolve(labels, pr, ["head"])) == [1]
    shares = track_shares(labels, [np.array([3, 4]), np.array([3, 4])], mode="offline", settings=TemporalSettings())
    assert shares[1][0, 0] > 0.4 and shares[1][1, 0] == pytest.approx(0.0)  # track 3 was the head at frame 0
    with pytest.raises(BiomotionError, match="sigma_px"):
        TemporalSettings(sigma_px=0)


def test_temporal_needs_tracks(model):
    cm = compile_model(model)
    with pytest.raises(BiomotionError, match="track column"):
        label_candidates(cm, Candidates([np.zeros((3, 4))]), temporal="offline")


def test_cli_temporal_modes(tmp_path, model):
    from biomotion.label import save_model

    save_model(model, tmp_path / "m.json")
    truth = _truth(44, 120)
    cands, kept = _candidates(truth, seed=9)
    write_candidates(cands, tmp_path / "c.csv")
    outs = {}
    for mode in ("off", "online", "offline"):
        code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", tmp_path / "m.json",
                                 "--allow-missing", "--temporal", mode, "--time-budget", "0",
                                 "--out", tmp_path / f"{mode}.csv")
        assert code == 0, err
        outs[mode] = out
    assert "temporal online:" in outs["online"] and "temporal offline:" in outs["offline"]
    assert "labelled again" not in outs["off"]
    (tmp_path / "old.csv").write_text("frame,candidate,x,y,vx,vy\n" + "".join(
        f"{t},{i},{x:.3f},{y:.3f},{vx:.3f},{vy:.3f}\n" for t, f in enumerate(cands.frames) for i, (x, y, vx, vy) in enumerate(f)))
    code, _, err = run_cli("label", "--candidates", tmp_path / "old.csv", "--model", tmp_path / "m.json",
                           "--temporal", "online", "--out", tmp_path / "x.csv")
    assert code == 2 and "track column" in err and not (tmp_path / "x.csv").exists()
    code, out, err = run_cli("label", "--candidates", tmp_path / "old.csv", "--model", tmp_path / "m.json",
                             "--allow-missing", "--out", tmp_path / "y.csv")
    assert code == 0, err  # an old file still labels without the temporal prior, and says so
    assert "no track column" in out and "labelled again" not in out
    code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", tmp_path / "m.json",
                             "--allow-missing", "--time-budget", "0", "--out", tmp_path / "z.csv")
    assert code == 0, err
    assert "temporal offline:" in out  # the default with tracks
    assert (tmp_path / "z.csv").read_text() == (tmp_path / "offline.csv").read_text()


def test_run_temporal_online(tmp_path):
    code, _, err = run_cli("synth", "--motion", "walk", "--seed", "5", "--frames", "60", "--azimuth", "60",
                           "--px-per-m", "120", "--size", "320x320", "--follow", "--out", tmp_path / "v.mp4")
    assert code == 0, err
    import json

    code, _, err = run_cli("run", tmp_path / "v.mp4", "--out", tmp_path / "o", "--no-overlay", "--allow-missing",
                           "--temporal", "online")
    assert code == 0, err
    rec = json.loads((tmp_path / "o" / "run.json").read_text())
    assert rec["settings"]["temporal"] == "online" and rec["label"]["temporal"] == "online"
    assert rec["eval"]["label_error"] < 0.05
    assert read_candidates(tmp_path / "o" / "candidates.csv").tracks is not None
    code, _, err = run_cli("run", tmp_path / "v.mp4", "--out", tmp_path / "p", "--temporal", "offline")
    assert code == 2 and "invalid choice" in err
    for flags, mode in (((), "online"), (("--temporal", "off"), "off")):  # online is run's default
        code, _, err = run_cli("run", tmp_path / "v.mp4", "--out", tmp_path / f"d{mode}", "--no-overlay",
                               "--allow-missing", *flags)
        assert code == 0, err
        rec = json.loads((tmp_path / f"d{mode}" / "run.json").read_text())
        assert rec["settings"]["temporal"] == mode == rec["label"]["temporal"]


def test_track_votes_carried_across_windows_equal_one_pass():
    # the online state handed from one window to the next gives the shares of a single pass
    rng = np.random.default_rng(5)
    T, labels, tracks, prev, nid = 90, np.full((90, 16), -1), [], [], 0
    for t in range(T):
        m = int(rng.integers(0, 22))
        ids = []
        for _ in range(m):
            if prev and rng.random() < 0.85:
                ids.append(prev.pop(int(rng.integers(len(prev)))))
            else:
                ids.append(nid)
                nid += 1
        if m and rng.random() < 0.1:
            ids[0] = -1  # a candidate with no track
        tracks.append(np.array(ids, dtype=np.int64))
        prev = [i for i in ids if i >= 0]
        for p, c in enumerate(rng.permutation(m)[:16]):
            labels[t, p] = c if rng.random() < 0.9 else -1
    ts = TemporalSettings(half_life=7.0)
    whole = track_shares(labels, tracks, mode="online", settings=ts)
    state = TrackVotes(ts.decay)
    parts = []
    for a, b in ((0, 25), (25, 26), (26, 90)):
        parts += track_shares(labels[a:b], tracks[a:b], mode="online", settings=ts, state=state, start=a)
    assert all(np.allclose(x, y) for x, y in zip(whole, parts))
    assert whole[0].shape == (len(tracks[0]), 16) and (whole[0] == 0).all()  # nothing before frame 0
    assert all((w >= 0).all() and (w.sum(1) < 1).all() for w in whole)     # shares, κ > 0 in the sum
    assert max(float(w.max()) for w in whole if w.size) > 0.5               # and tracks do carry votes


def test_track_shares_match_the_faded_sums_by_their_definition():
    """Each candidate's shares from the sums over the other frames' votes of its track, weighted
    decay^|t − s| (online: earlier frames; offline: all others), computed term by term."""
    from biomotion.body import PARTS

    rng = np.random.default_rng(11)
    T, labels, tracks = 40, np.full((40, 16), -1), []
    for t in range(T):
        m = int(rng.integers(0, 9))
        tracks.append(rng.permutation(12)[:m].astype(np.int64) - (rng.random(m) < 0.1) * 100)  # some −1xx: none
        tracks[-1][tracks[-1] < 0] = -1
        for p, c in enumerate(rng.permutation(m)[:16]):
            labels[t, p] = c if rng.random() < 0.8 else -1
    ts = TemporalSettings(half_life=5.0, kappa=0.5)
    lam = ts.decay

    def vote(t, c):
        v = np.zeros(17)
        parts = np.flatnonzero(labels[t] == c)
        v[parts if len(parts) else 16] = 1.0
        return v

    for mode in ("online", "offline"):
        got = track_shares(labels, tracks, mode=mode, settings=ts)
        for t in range(T):
            for c, tr in enumerate(tracks[t]):
                acc = np.zeros(17)
                if tr >= 0:
                    for s in range(T):
                        if s == t or (mode == "online" and s > t):
                            continue
                        for c2 in np.flatnonzero(tracks[s] == tr):
                            acc += lam ** abs(t - s) * vote(s, c2)
                want = acc[:len(PARTS)] / (acc.sum() + ts.kappa)
                np.testing.assert_allclose(got[t][c], want, rtol=1e-12, atol=1e-15)


def test_track_priors_carry_their_table_and_resolve_as_plain_dicts_do():
    """`priors_from_shares` gives a `PartCosts`: the same part -> costs as a dict, with the rows as
    one array, and `frames_to_resolve` reads it (fast path) as it reads the plain dict."""
    rng = np.random.default_rng(4)
    parts = ["head", "neck", "left_shoulder"]
    labels = np.full((6, 16), -1)
    priors, plain = [], []
    for t in range(6):
        m = int(rng.integers(2, 6))
        shares = rng.random((m, 16)) * (rng.random((m, 16)) < 0.5)
        pr = priors_from_shares(shares, parts, 16.0)
        assert isinstance(pr, PartCosts) and pr.table.shape == (3, m + 1)
        for i, p in enumerate(parts):
            assert np.array_equal(pr[p], pr.table[i]) and pr[p][-1] == 0.0
            labels[t, PART_INDEX[p]] = int(np.argmin(pr[p][:-1])) if t % 2 else int(rng.integers(-1, m))
        priors.append(pr)
        plain.append({p: pr[p].copy() for p in parts})
    got = frames_to_resolve(labels, priors, parts)
    assert list(got) == list(frames_to_resolve(labels, plain, parts))
    assert len(got) > 0 and not set(got) & {1, 3, 5}  # odd frames take each prior's best already
