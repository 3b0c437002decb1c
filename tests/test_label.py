import json

import numpy as np
import pytest

from biomotion.body import GRAPH_A, GRAPH_B, PART_INDEX, PARTS, Graph, validate_graph
from biomotion.camera import OrthoCamera, project_motion
from biomotion.corrupt import corrupt
from biomotion.errors import BiomotionError
from biomotion.label import brute_force, compile_model, fit_model, load_model, save_model, solve_frame
from biomotion.label.bruteforce import assignment_costs, count_assignments
from biomotion.label.features import FULL, pattern_matrices, triangle_features
from biomotion.label.gaussian import fit_gaussian, neg_log_density
from biomotion.label.run import training_truths
from biomotion.motion import synthesize
from biomotion.tracks import read_labels

from conftest import run_cli


def random_graph(rng, n):
    names = [PARTS[i] for i in rng.choice(16, n, replace=False)]
    edges = [(names[0], names[1]), (names[1], names[2]), (names[0], names[2])]
    stages = []
    for v in names[3:]:
        a, b = edges[rng.integers(len(edges))]
        stages.append((v, (a, b)))
        edges += [(v, a), (v, b)]
    g = Graph("r", tuple(reversed(stages)), tuple(names[:3]))
    validate_graph(g, parts=tuple(names))
    return g


@pytest.fixture(scope="module")
def train_tracks():
    return training_truths([synthesize("walk", seed=s, n_frames=300) for s in (20, 21)], [0, 40, 90], dropout=0.05)


@pytest.fixture(scope="module")
def test_truth():
    return project_motion(synthesize("walk", seed=5, n_frames=300), OrthoCamera(azimuth=30, follow=True))


def test_features_linear_in_candidates():
    rng = np.random.default_rng(0)
    c = rng.normal(size=(3, 50, 4))
    x = triangle_features(c[0], c[1], c[2])
    a = pattern_matrices(FULL)
    np.testing.assert_allclose(x, c[0] @ a[0].T + c[1] @ a[1].T + c[2] @ a[2].T, atol=1e-12)
    # translation invariance: shifting every position leaves X unchanged
    shift = np.array([3.0, -7.0, 0, 0])
    np.testing.assert_allclose(triangle_features(c[0] + shift, c[1] + shift, c[2] + shift), x, atol=1e-12)


def test_missing_part_ellipsoid_holds_its_mass():
    """The missing-part density's ellipsoid (paper §5): its χ² radius is scipy's quantile to the
    last bit, and a Gaussian sample falls inside it with the stated probability."""
    from scipy import special, stats

    from biomotion.label.gaussian import log_ellipsoid_volume

    for d in (1, 2, 4, 7, 10):
        for mass in (0.9, 0.99):
            r2 = stats.chi2.ppf(mass, d)
            unit = d / 2 * np.log(np.pi) - special.gammaln(d / 2 + 1) + d / 2 * np.log(r2)
            assert log_ellipsoid_volume(np.eye(d), mass=mass) == unit
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6))
    cov = a @ a.T + np.eye(6)
    x = rng.multivariate_normal(np.zeros(6), cov, size=100_000)
    r2 = np.einsum("ni,ij,nj->n", x, np.linalg.inv(cov), x)
    # the volume is π^{d/2}/Γ(d/2+1) r^d √det Σ: recover r² from it and count the sample inside
    logv = log_ellipsoid_volume(cov, mass=0.99)
    radius2 = np.exp(2 / 6 * (logv - 3 * np.log(np.pi) + special.gammaln(4) - 0.5 * np.linalg.slogdet(cov)[1]))
    assert np.mean(r2 <= radius2) == pytest.approx(0.99, abs=0.002)


def test_gaussian_recovers_parameters():
    rng = np.random.default_rng(1)
    d = 10
    a = rng.normal(size=(d, d))
    cov = a @ a.T + 0.5 * np.eye(d)
    mu = rng.normal(size=d) * 5
    x = rng.multivariate_normal(mu, cov, size=200_000)
    m, c = fit_gaussian(x, var_floor=1e-9)
    assert np.abs(m - mu).max() < 0.05 * np.sqrt(np.diag(cov)).max()
    assert np.abs(c - cov).max() / np.abs(cov).max() < 0.02
    # the floor lifts small eigenvalues and nothing else
    m2, c2 = fit_gaussian(x, var_floor=1.0)
    lam = np.linalg.eigvalsh(c2)
    assert lam.min() >= 1.0 - 1e-9
    assert np.isclose(lam.max(), np.linalg.eigvalsh(c).max())
    # neg log density matches scipy
    from scipy.stats import multivariate_normal
    np.testing.assert_allclose(neg_log_density(x[:5], mu, cov), -multivariate_normal(mu, cov).logpdf(x[:5]))


def test_conditional_density_integrates_to_presence(train_tracks):
    """∫ p(i | j, k) dc_i over the free part's 4-D candidate vector = 1 (times its presence prior)."""
    model = fit_model(train_tracks, GRAPH_A)
    cm = compile_model(model)
    st = cm.stacks[False].stages[0]
    tri = model.triangles[0]
    rng = np.random.default_rng(2)
    # fixed j, k from a training frame
    f = train_tracks[0].features()[10]
    cj, ck = f[PART_INDEX[tri.parts[1]]], f[PART_INDEX[tri.parts[2]]]
    ucols, pcols, const = st.terms[FULL]
    stack = cm.stacks[False]
    q00 = stack.qu[:, 4 * ucols[0]:4 * ucols[0] + 4]
    g0 = stack.gu[:, ucols[0]]
    q01 = stack.qp[:, 4 * pcols[(0, 1)]:4 * pcols[(0, 1)] + 4]
    q02 = stack.qp[:, 4 * pcols[(0, 2)]:4 * pcols[(0, 2)] + 4]
    # cost(ci) = 0.5 ci'Q00 ci + (g0 + Q01 cj + Q02 ck)' ci + rest: Gaussian in ci
    lin = g0 + q01 @ cj + q02 @ ck
    centre = np.linalg.solve(q00, -lin)
    prop_cov = 4.0 * np.linalg.inv(q00)
    n = 400_000
    samples = rng.multivariate_normal(centre, prop_cov, size=n)
    cands = np.concatenate([samples, np.repeat(cj[None], n, 0), np.repeat(ck[None], n, 0)], 0)
    # evaluate the stage cost by the independent brute-force path (features + Gaussian densities)
    mu, cov = tri.pattern_gaussian(FULL)
    mmu, mcov = tri.pattern_gaussian((False, True, True))
    x = triangle_features(samples, np.repeat(cj[None], n, 0), np.repeat(ck[None], n, 0))
    cond = neg_log_density(x, mu, cov) - neg_log_density(x[:, [1, 2, 4, 5, 7, 9]], mmu, mcov)
    dens = np.exp(-cond)
    from scipy.stats import multivariate_normal
    q = multivariate_normal(centre, prop_cov).pdf(samples)
    integral = np.mean(dens / q)
    assert abs(integral - 1.0) < 0.01
    # and the DP's decomposed costs agree with the direct ones (up to the prior constant)
    del cands
    direct = cond[:20] + tri.extra_cost(FULL) - tri.extra_cost((False, True, True), roles=(1, 2))
    quad = 0.5 * np.einsum("ni,ij,nj->n", samples[:20], q00, samples[:20]) + samples[:20] @ lin
    rest = direct - quad
    np.testing.assert_allclose(rest, rest[0], atol=1e-7)


def _instances(rng, tracks, truth, n_instances):
    for inst in range(n_instances):
        n = int(rng.integers(4, 9))
        g = random_graph(rng, n)
        allow_missing = bool(inst % 2)
        model = fit_model(tracks, g, features="relative" if inst % 4 >= 2 else "paper")
        cands, src, _ = corrupt(truth, spurious=int(rng.integers(0, 5)), drop=0.25 if allow_missing else 0.0,
                                jitter=float(rng.uniform(0, 1)), seed=inst)
        t = int(rng.integers(truth.n_frames))
        s = src[t, :len(cands.frames[t])]
        idx = [PART_INDEX[p] for p in g.parts]
        real, fake = np.flatnonzero(np.isin(s, idx)), np.flatnonzero(s == -1)
        # keep brute force small (at most ~10k assignments): drop clutter first, then (only when
        # missing parts are allowed) real candidates
        while len(fake) and count_assignments(n, len(real) + len(fake), allow_missing=allow_missing) > 10_000:
            fake = fake[:-1]
        while allow_missing and count_assignments(n, len(real), allow_missing=True) > 10_000:
            real = real[:-1]
        order = rng.permutation(np.concatenate([real, fake]))
        c = cands.frames[t][order]
        if not allow_missing and len(c) < n:
            continue
        yield model, c, allow_missing


def test_dp_equals_brute_force(train_tracks, test_truth):
    rng = np.random.default_rng(7)
    checked = unique = with_missing = 0
    for model, c, allow_missing in _instances(rng, train_tracks, test_truth, 560):
        cm = compile_model(model)
        res = solve_frame(cm, c, allow_missing=allow_missing, max_nodes=1_000_000)
        assert res.exact
        best, cost, ties = brute_force(model, c, allow_missing=allow_missing)
        assert abs(res.cost - cost) <= 1e-9 * max(1.0, abs(cost)), (res.cost, cost)
        # the DP's reported cost is the true cost of the labelling it returns
        own = assignment_costs(model, c, np.array([[res.assignment[p] for p in model.parts]]))[0]
        assert abs(own - res.cost) <= 1e-9 * max(1.0, abs(cost))
        if ties == 1:
            assert res.assignment == best
            unique += 1
        with_missing += allow_missing
        checked += 1
    assert checked >= 500 and unique >= 450 and with_missing >= 200


def test_relative_features_ignore_a_common_velocity(train_tracks, test_truth):
    """Adding one velocity to every candidate (camera motion) changes no cost of relative features."""
    from biomotion.label.features import features_for_pattern, PATTERNS

    rng = np.random.default_rng(3)
    c = rng.normal(size=(3, 20, 4)) * 5
    shift = np.array([0.0, 0.0, 4.0, -2.5])
    for pat in PATTERNS:
        a = features_for_pattern(pat, *c, kind="relative")
        b = features_for_pattern(pat, *(c + shift), kind="relative")
        np.testing.assert_allclose(a, b, atol=1e-12)
        assert a.shape[-1] == 4 * (sum(pat) - 1 if any(pat) else 0)
    assert not np.allclose(features_for_pattern(FULL, *c), features_for_pattern(FULL, *(c + shift)))
    model = fit_model(train_tracks, GRAPH_A, features="relative")
    cm = compile_model(model)
    frame = test_truth.features()[40]
    for allow in (False, True):
        r0 = solve_frame(cm, frame, allow_missing=allow)
        r1 = solve_frame(cm, frame + shift, allow_missing=allow)
        assert r0.assignment == r1.assignment and abs(r0.cost - r1.cost) < 1e-6
    # the paper's features do see the camera's motion
    cmp = compile_model(fit_model(train_tracks, GRAPH_A))
    assert abs(solve_frame(cmp, frame).cost - solve_frame(cmp, frame + shift * 3).cost) > 1.0


@pytest.mark.parametrize("kind", ["paper", "relative"])
def test_every_pattern_has_the_same_dimension(train_tracks, kind):
    """Scaling all candidates by s changes every labelling's cost by dims·log s (dimension-consistent)."""
    from biomotion.label.bruteforce import enumerate_assignments

    rng = np.random.default_rng(4)
    g = random_graph(rng, 5)
    model = fit_model(train_tracks, g, features=kind)
    assert model.dims == 4 * 5 - (2 if kind == "paper" else 4)
    c = train_tracks[0].features()[30][[PART_INDEX[p] for p in g.parts]]
    assigns = enumerate_assignments(5, 5, allow_missing=True)[::7]
    s = 1.7
    # rescale the model (mean by s, covariance by s²) and the candidates together
    import copy
    big = copy.deepcopy(model)
    for t in big.triangles:
        t.__init__(t.parts, t.mean * s, t.cov * s * s, t.n_samples, t.presence, mass=t.mass, features=kind)
    d = assignment_costs(big, c * s, assigns) - assignment_costs(model, c, assigns)
    np.testing.assert_allclose(d, model.dims * np.log(s), atol=1e-8)


def test_batched_equals_single(train_tracks, test_truth):
    from biomotion.label import solve_frames
    model = fit_model(train_tracks, GRAPH_A)
    cm = compile_model(model)
    cands, _, _ = corrupt(test_truth, spurious=4, drop=0.1, jitter=0.5, seed=3)
    frames = cands.frames[:40]
    for am in (False, True):
        batched = solve_frames(cm, frames, allow_missing=am)
        for f, r in zip(frames, batched):
            if not r.feasible:
                assert not am and len(f) < 16
                continue
            single = solve_frame(cm, f, allow_missing=am)
            assert single.assignment == r.assignment and np.isclose(single.cost, r.cost)


def test_distinct_candidates_enforced(train_tracks, test_truth):
    """Two copies of one candidate: the DP relaxation may reuse it across triangles, the solver may not."""
    model = fit_model(train_tracks, GRAPH_A)
    cm = compile_model(model)
    rng = np.random.default_rng(0)
    for t in range(0, 300, 7):
        c = test_truth.features()[t]
        c = c[~np.isnan(c[:, 0])]
        # remove the left wrist, so some other part's candidate is tempting for it
        c = np.delete(c, PART_INDEX["left_wrist"], axis=0) if len(c) == 16 else c
        c = np.concatenate([c, c[rng.integers(len(c), size=1)] + 40.0])
        res = solve_frame(cm, c, allow_missing=True)
        used = [v for v in res.assignment.values() if v >= 0]
        assert len(used) == len(set(used))


def test_model_json_round_trip_and_graph_check(tmp_path, train_tracks, test_truth):
    model = fit_model(train_tracks, GRAPH_A, provenance={"note": "test"})
    save_model(model, tmp_path / "m.json")
    doc = json.loads((tmp_path / "m.json").read_text())
    assert doc["version"] == 2 and doc["graph"]["name"] == "a" and len(doc["triangles"]) == 14
    assert len(doc["triangles"][0]["marginal"]["mean"]) == 6 and doc["features"] == "paper"
    back = load_model(tmp_path / "m.json")
    c = test_truth.features()[3]
    a, b = solve_frame(compile_model(model), c), solve_frame(compile_model(back), c)
    assert a.assignment == b.assignment and np.isclose(a.cost, b.cost, rtol=1e-12)
    # a version-1 file (no "features" field) reads as paper features
    doc["version"] = 1
    del doc["features"]
    (tmp_path / "v1.json").write_text(json.dumps(doc))
    assert load_model(tmp_path / "v1.json").features == "paper"
    rel = fit_model(train_tracks, GRAPH_A, features="relative")
    save_model(rel, tmp_path / "r.json")
    back = load_model(tmp_path / "r.json")
    assert back.features == "relative"
    assert np.isclose(solve_frame(compile_model(rel), c).cost, solve_frame(compile_model(back), c).cost, rtol=1e-12)
    with pytest.raises(BiomotionError, match="fit for graph 'a'"):
        back.check_graph(GRAPH_B)


@pytest.mark.parametrize("content,match", [
    ("{", "invalid JSON"), ('{"format": "x"}', "not a biomotion"),
    ('{"format": "biomotion-label-model", "version": 99}', "version"),
    ('{"format": "biomotion-label-model", "version": 1, "graph": {"name": "a"}}', "malformed"),
])
def test_bad_model_file(tmp_path, content, match):
    (tmp_path / "m.json").write_text(content)
    with pytest.raises(BiomotionError, match=match):
        load_model(tmp_path / "m.json")


def _train_cli(tmp_path, *extra):
    code, out, err = run_cli("train", "--motion", "walk", "--seeds", "10,11", "--frames", "300", "--azimuth", "45",
                             "--out", tmp_path / "m.json", *extra)
    assert code == 0, err
    return tmp_path / "m.json"


def test_cli_train_label_eval(tmp_path):
    model = _train_cli(tmp_path)
    run_cli("project", "--motion", "walk", "--seed", "3", "--azimuth", "45", "--follow", "--out", tmp_path / "t.csv")
    run_cli("corrupt", tmp_path / "t.csv", "--spurious", "6", "--jitter", "0.3", "--out", tmp_path / "c.csv")
    code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", model, "--out", tmp_path / "l.csv")
    assert code == 0, err
    labels = read_labels(tmp_path / "l.csv")
    assert labels.n_frames == 300 and (labels.candidate >= 0).all()
    code, out, err = run_cli("eval", "--labels", tmp_path / "l.csv", "--truth", tmp_path / "t.csv",
                             "--json", tmp_path / "e.json")
    assert code == 0 and "label-by-label" in out and "left_wrist" in out
    res = json.loads((tmp_path / "e.json").read_text())
    assert res["label_error"] < 0.01
    # --graph b against a graph-a model is refused
    code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", model, "--graph", "b",
                             "--out", tmp_path / "l2.csv")
    assert code == 2 and "graph 'a'" in err and not (tmp_path / "l2.csv").exists()


def test_cli_allow_missing_changes_result(tmp_path):
    model = _train_cli(tmp_path)
    run_cli("project", "--motion", "walk", "--seed", "3", "--azimuth", "45", "--follow", "--out", tmp_path / "t.csv")
    run_cli("corrupt", tmp_path / "t.csv", "--drop-per-frame", "1", "--out", tmp_path / "c.csv",
            "--truth-out", tmp_path / "t2.csv")
    code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", model, "--out", tmp_path / "l.csv")
    # 15 candidates for 16 parts: documented per-frame result (all missing) and a warning
    assert code == 0 and "fewer candidates" in err
    assert (read_labels(tmp_path / "l.csv").candidate == -1).all()
    code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", model, "--allow-missing",
                             "--out", tmp_path / "l.csv")
    assert code == 0, err
    lab = read_labels(tmp_path / "l.csv")
    assert ((lab.candidate == -1).sum(1) >= 1).mean() > 0.9
    code, out, err = run_cli("eval", "--labels", tmp_path / "l.csv", "--truth", tmp_path / "t2.csv",
                             "--json", tmp_path / "e.json")
    assert json.loads((tmp_path / "e.json").read_text())["label_error"] < 0.03


@pytest.mark.parametrize("content,match", [
    ("frame,cand,x,y\n0,0,1,2\n", "not a candidates CSV"),
    ("frame,candidate,x,y,vx,vy\n", "no frames"),
    ("frame,candidate,x,y,vx,vy\n0,0,1,2,nan,4\n", "NaN"),
    ("", "empty"),
])
def test_cli_label_bad_candidates(tmp_path, content, match):
    model = _train_cli(tmp_path)
    (tmp_path / "c.csv").write_text(content)
    code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", model, "--out", tmp_path / "l.csv")
    assert code == 2 and match in err and "Traceback" not in err and err.count("\n") == 1
    assert not (tmp_path / "l.csv").exists()


def test_cli_label_frame_without_candidates(tmp_path):
    model = _train_cli(tmp_path)
    run_cli("project", "--motion", "walk", "--frames", "5", "--azimuth", "45", "--follow", "--out", tmp_path / "t.csv")
    run_cli("corrupt", tmp_path / "t.csv", "--out", tmp_path / "c.csv")
    lines = (tmp_path / "c.csv").read_text().splitlines()
    (tmp_path / "c.csv").write_text("\n".join([ln for ln in lines if not ln.startswith("2,")]) + "\n")
    code, out, err = run_cli("label", "--candidates", tmp_path / "c.csv", "--model", model, "--allow-missing",
                             "--out", tmp_path / "l.csv")
    assert code == 0, err
    lab = read_labels(tmp_path / "l.csv")
    assert (lab.candidate[2] == -1).all() and (lab.candidate[[0, 1, 3, 4]] >= 0).mean() > 0.9


def test_accuracy_clean_clutter_missing(train_tracks):
    """The paper's settings on synthetic walks (azimuth 45, where left and right are visible)."""
    tracks = training_truths([synthesize("walk", seed=100 + s, n_frames=300) for s in range(3)], [45])
    test = [project_motion(synthesize("walk", seed=s, n_frames=300), OrthoCamera(azimuth=45, follow=True))
            for s in range(2)]
    from biomotion.label.run import label_candidates
    from biomotion.pipeline.evaluate import evaluate_labels
    errs = {}
    for g in (GRAPH_A, GRAPH_B):
        cm = compile_model(fit_model(tracks, g))
        for name, kw, am in [("clean", {}, False), ("clutter", {"spurious": 10}, False),
                             ("drop1", {"drop_per_frame": 1}, True)]:
            e = []
            for i, t in enumerate(test):
                cands, _, kept = corrupt(t, seed=i, **kw)
                lab, _ = label_candidates(cm, cands, allow_missing=am)
                e.append(evaluate_labels(lab, kept)["label_error"])
            errs[(g.name, name)] = float(np.mean(e))
    assert errs[("a", "clean")] <= 0.001
    assert errs[("a", "clutter")] <= 0.02
    assert errs[("a", "drop1")] <= 0.03
    assert errs[("a", "clutter")] < errs[("b", "clutter")]
    assert errs[("a", "drop1")] < errs[("b", "drop1")]


def test_no_candidate_used_twice_when_the_search_runs_out(train_tracks, test_truth):
    """Past its budget the search still returns a labelling that uses each candidate once."""
    from biomotion.label import solve_frames

    cm = compile_model(fit_model(train_tracks, GRAPH_A))
    rng = np.random.default_rng(9)
    frames = []
    for t in range(0, 60, 6):
        f = test_truth.features()[t]
        f = f[~np.isnan(f[:, 0])]
        # a few real points and their near copies: many parts want the same few candidates
        keep = f[rng.choice(len(f), 5, replace=False)]
        frames.append(np.concatenate([keep + rng.normal(0, 0.3, keep.shape) for _ in range(2)]))
    res = solve_frames(cm, frames, allow_missing=True, max_nodes=2)
    assert any(not r.exact for r in res)
    for r in res:
        used = [c for c in r.assignment.values() if c >= 0]
        assert len(used) == len(set(used))
        assert r.nodes <= 2 * 2 + 16  # bounded: the budget, the dive's budget, one last set of children


def test_frames_without_candidates_are_all_missing():
    """A batch made only of empty frames (a long stretch with nothing detected) labels them all missing."""
    from biomotion.label.dp import solve_frames
    from biomotion.label.run import label_candidates
    from biomotion.tracks import Candidates

    model = fit_model([project_motion(synthesize("walk", seed=3, n_frames=60), OrthoCamera(azimuth=60, follow=True))],
                      GRAPH_A)
    cm = compile_model(model)
    res = solve_frames(cm, [np.zeros((0, 4))] * 300, allow_missing=True)
    assert all(r.feasible and r.exact and set(r.assignment.values()) == {-1} and np.isfinite(r.cost) for r in res)
    labels, st = label_candidates(cm, Candidates([np.zeros((0, 4))] * 5), allow_missing=True, scale="auto")
    assert (labels.candidate == -1).all() and st.frames == 5


@pytest.mark.parametrize("azimuth", [0, 60, 180])
def test_training_occlusion_matches_the_rendered_truth(azimuth):
    """Training tracks with an occlusion radius hide exactly the markers the renderer's truth
    hides (no distractors, no drop-outs, every marker inside the image)."""
    from biomotion.camera import subject_camera
    from biomotion.render.synth import SynthSettings, SyntheticVideo

    motion = synthesize("walk", seed=3, n_frames=120)
    cam, _ = subject_camera(motion, azimuth=azimuth, px_per_m=150, follow=True)
    rendered = SyntheticVideo(motion, cam, SynthSettings(distractors=0, dropout=0.0, radius_m=0.03)).truth
    plain, occluded = (training_truths([motion], [azimuth], px_per_m=150, occlusion_radius_m=r)[0]
                       for r in (None, 0.03))
    assert plain.visible.all()
    assert np.array_equal(occluded.visible, rendered.visible)
    hidden = (~occluded.visible).mean()
    assert (hidden > 0.05) if azimuth in (0, 180) else (hidden < 0.05)  # side views hide the far side


def test_training_occlusion_radius_must_be_positive():
    with pytest.raises(BiomotionError, match="occlusion radius"):
        training_truths([synthesize("walk", n_frames=10)], [0], occlusion_radius_m=0.0)
