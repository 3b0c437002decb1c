"""The paper's experiments (Song, Goncalves, Di Bernardo & Perona, ICCV 1999, §4–§5), re-run.

Each experiment trains on clean orthographic projections of 3-D motion, as the paper did, and
tests either on clean projections (the paper's setting) or, with ``from_pixels``, on candidates
detected in rendered video (noise 10) of the test motion. Data (docs/RESULTS.md says why):

* **synthetic** subject (always available): one synthetic walker (seed 7). W1 and W2 are the
  two halves of one long walk, W3 ``walk-turns``, HW ``happy-walk``, DA ``dance``.
* **bandai** subject (the Bandai-Namco actor, from ``BIOMOTION_MOCAP=DIR/bandai-namco-1``;
  30 Hz resampled to 60): W1 the first takes of the 15 walk styles other than happy, W2 their
  second takes, W3 the straight walks to the left and right and the two normal walks (this
  actor has no walk with turns), HW the four happy walks, DA the short dance.

The protocols (paper §4.1–§5):

* ``fig5`` — for each triangle, how often the correct triplet of markers does not maximise the
  triangle's joint density among all ordered triplets (a), and the correct marker of the
  triangle's free part does not maximise the conditional density given the correct other two
  (b); trained on W1, tested on W2, at 45°, graphs (a) and (b).
* ``table1`` — graph (a) against graph (b), trained on W1 and tested on W2 at 45°.
* ``fig7`` — viewpoint: trained at 90°, tested 0–180° in 10° steps; trained at 0°, tested −90°
  to 90°; trained on 30°, 90° and 150° together, tested 0–180°; strict and modulo left/right.
* ``table2`` (with Fig. 8) — W3, HW and DA each cut into four segments; each segment is tested
  with a model from the other eleven; errors per sequence and per part.
* ``table3`` (with Fig. 9) — the same, with the missing-part state allowed.
* ``table4`` — the same with missing allowed, once with every part present and once with each
  of the 16 parts removed in turn (tested on every sixth frame, to keep the 17 runs short);
  false accept, false reject and wrong label per part.

Azimuths are relative to the subject's facing at its first frame (0 = right side, 90 = front);
the camera follows the pelvis (a 7,000-frame walk leaves any static image); features are the
paper's (absolute velocities); the scale is known (no scale search) and every frame is assumed
to hold a person. ``quick`` shortens every sequence so that an experiment runs in under a minute.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .body import PARTS, get_graph
from .errors import BiomotionError
from .tracks import Candidates, Truth

__all__ = ["EXPERIMENTS", "PAPER", "Sequence", "subject_sequences", "run_experiment", "SUBJECTS"]

EXPERIMENTS = ("fig5", "table1", "fig7", "table2", "table3", "table4")
SUBJECTS = ("synthetic", "bandai")
TEST_AZIMUTH = 45.0
PX_PER_M = 100.0
SEGMENTS = 4

#: The paper's numbers (label-by-label / frame-by-frame error, %), for the tables beside ours.
PAPER = {
    "table1": {"a": (0.06, 0.27), "b": (1.61, 13.13)},
    "table2": {"ALL": (0.69, 6.81), "W3": (0.38, 3.02), "HW": (0.50, 4.49), "DA": (1.45, 15.95)},
    "table3": {"ALL": (2.25, 15.75), "W3": (0.48, 3.8), "HW": (0.83, 8.89), "DA": (7.04, 43.84)},
    "table4": {"ALL": (2.28, 16.32), "W3": (0.7, 5.87), "HW": (0.97, 9.63), "DA": (6.61, 42.01)},
}


@dataclass
class Sequence:
    """One named sequence of a subject: its motions (takes), each a `Motion` at 60 Hz."""

    name: str
    motions: list = field(default_factory=list)
    source: str = ""


def _bandai_dir() -> Path | None:
    from .label.default import find_mocap

    root = find_mocap(None)
    d = None if root is None else Path(root) / "bandai-namco-1"
    return d if d is not None and d.is_dir() else None


def subject_sequences(subject: str, *, quick: bool = False) -> dict[str, Sequence]:
    """W1, W2, W3, HW and DA of ``subject`` (``synthetic`` or ``bandai``); see the module docstring."""
    from .motion import load_motion, synthesize

    if subject == "synthetic":
        n = 400 if quick else 3000
        walk = synthesize("walk", seed=7, n_frames=2 * n, fps=60.0)
        seqs = {"W1": Sequence("W1", [walk.slice(0, n)], "walk seed 7, first half"),
                "W2": Sequence("W2", [walk.slice(n, 2 * n)], "walk seed 7, second half")}
        for name, style in (("W3", "walk-turns"), ("HW", "happy-walk"), ("DA", "dance")):
            seqs[name] = Sequence(name, [synthesize(style, seed=7, n_frames=n // 2 if quick else n, fps=60.0)],
                                  f"{style} seed 7")
        return seqs
    if subject != "bandai":
        raise BiomotionError(f"unknown subject {subject!r}; choose one of {', '.join(SUBJECTS)}", params=("subject",))
    d = _bandai_dir()
    if d is None:
        raise BiomotionError("the bandai subject needs the Bandai-Namco motion capture: set BIOMOTION_MOCAP=DIR "
                             "(a folder holding bandai-namco-1/)",
                             params=("subject",))
    styles = ["active", "angry", "childish", "chimpira", "feminine", "giant", "masculinity", "musical", "normal",
              "not-confident", "old", "proud", "sad", "tired"]
    files = {
        "W1": [f"dataset-1_walk_{s}_001.bvh" for s in styles],
        "W2": [f"dataset-1_walk_{s}_002.bvh" for s in styles],
        "W3": ["dataset-1_walk-left_normal_001.bvh", "dataset-1_walk-right_normal_001.bvh",
               "dataset-1_walk_normal_001.bvh", "dataset-1_walk_normal_002.bvh"],
        "HW": ["dataset-1_walk_happy_001.bvh", "dataset-1_walk_happy_002.bvh", "dataset-1_walk-left_happy_001.bvh",
               "dataset-1_walk-right_happy_001.bvh"],
        "DA": ["dataset-1_dance-short_normal_001.bvh"],
    }
    out = {}
    for name, names in files.items():
        if quick:
            names = names[:2] if name in ("W1", "W2") else names
        motions = [load_motion(str(d / f), fps=60.0) for f in names]
        if quick:
            motions = [m.slice(0, 200 if name != "DA" else 400) for m in motions]
        out[name] = Sequence(name, motions, ", ".join(names))
    return out


# ------------------------------------------------------------------ data: clean or from pixels

def _concat(truths: list[Truth]) -> Truth:
    return Truth(np.concatenate([t.xy for t in truths]), np.concatenate([t.v for t in truths]),
                 np.concatenate([t.visible for t in truths]))


def project_sequence(seq: Sequence, azimuths) -> Truth:
    """Clean orthographic tracks of every take at every azimuth, concatenated (training data)."""
    from .label.run import training_truths

    return _concat(training_truths(seq.motions, list(azimuths), px_per_m=PX_PER_M, follow=True))


def evaluation_data(seq: Sequence, azimuth: float, *, from_pixels: bool, cache: Path | None = None,
              max_frames: int | None = None) -> tuple[Candidates, Truth]:
    """Candidates and truth of ``seq`` seen at ``azimuth``: the clean projections (every part a
    candidate, nothing spurious), or candidates detected in rendered video (noise 10) with the
    rendered truth (occluded markers not visible). Rendered results are cached in ``cache``."""
    from .corrupt import corrupt

    if not from_pixels:
        truth = _take(project_sequence(seq, [azimuth]), slice(0, max_frames))
        cands, _, _ = corrupt(truth)
        return cands, truth
    import zlib

    from dataclasses import asdict

    from .detect import BlobParams, TrackParams

    # the key holds a checksum of the motion itself, so that a cache written by a version whose
    # synthetic gaits differ (e.g. before the foot marker moved to the toe base) is not reused,
    # and one of the detector's default settings (a cache detected with other defaults is not reused either)
    digest = zlib.crc32(b"".join(np.ascontiguousarray(m.positions, np.float64).tobytes() for m in seq.motions))
    detector = zlib.crc32(repr((asdict(BlobParams()), asdict(TrackParams()))).encode())
    key = (f"{seq.name}-{zlib.crc32(seq.source.encode()):08x}-{digest:08x}-{detector:08x}-az{azimuth:+04.0f}"
           f"-n{max_frames or 0}")
    if cache is not None and (cache / f"{key}.c.csv").exists():
        from .tracks import read_candidates, read_truth

        return read_candidates(cache / f"{key}.c.csv"), read_truth(cache / f"{key}.truth.csv")
    parts_c, parts_t = [], []
    left = max_frames
    for k, motion in enumerate(seq.motions):
        if left is not None and left <= 0:
            break
        if left is not None:
            motion = motion.slice(0, left)
            left -= motion.n_frames
        c, t = _rendered(motion, azimuth, seed=k)
        parts_c.append(c)
        parts_t.append(t)
    cands = Candidates([f for c in parts_c for f in c.frames], [f for c in parts_c for f in c.tracks])
    truth = _concat(parts_t)
    if cache is not None:
        from .tracks import write_candidates, write_truth

        cache.mkdir(parents=True, exist_ok=True)
        write_candidates(cands, cache / f"{key}.c.csv")
        write_truth(truth, cache / f"{key}.truth.csv")
    return cands, truth


def _rendered(motion, azimuth: float, *, seed: int) -> tuple[Candidates, Truth]:
    from .camera import subject_camera
    from .detect import detect_video
    from .render.synth import SynthSettings, SyntheticVideo

    cam, _ = subject_camera(motion, azimuth=azimuth, px_per_m=PX_PER_M, width=480, height=360, follow=True)
    video = SyntheticVideo(motion, cam, SynthSettings(noise=10.0, seed=seed))
    cands, _ = detect_video(video.frames())
    return cands, video.truth


# ------------------------------------------------------------------ training and labelling

def fit(truth: Truth, graph: str = "a"):
    """A paper-feature model of ``graph`` on ``truth``, compiled for the DP."""
    from .label import fit_model
    from .label.compiled import compile_model

    return compile_model(fit_model([truth], get_graph(graph), features="paper", full_body=False))


def label_and_score(cm, cands: Candidates, truth: Truth, *, allow_missing: bool) -> dict:
    """Label ``cands`` with ``cm`` (known scale, every frame a person) and score against ``truth``."""
    from .label.run import label_candidates
    from .pipeline.evaluate import evaluate_labels

    labels, st = label_candidates(cm, cands, allow_missing=allow_missing, person_threshold=None)
    res = evaluate_labels(labels, truth)
    res["inexact_frames"] = st.inexact_frames
    return res


def _cut(truth: Truth, k: int, n: int) -> slice:
    edges = np.linspace(0, truth.n_frames, n + 1).round().astype(int)
    return slice(edges[k], edges[k + 1])


def _take(truth: Truth, sl) -> Truth:
    return Truth(truth.xy[sl], truth.v[sl], truth.visible[sl])


def _take_cands(c: Candidates, sl) -> Candidates:
    return Candidates(c.frames[sl], None if c.tracks is None else c.tracks[sl])


def _pooled(results: list[dict]) -> dict:
    """Frame-weighted means of the rates of several evaluations (the paper averages segments)."""
    w = np.array([r["frames"] for r in results], float)
    keys = ("label_error", "frame_error", "label_error_mod_swap", "frame_error_mod_swap", "false_accept_rate",
            "false_reject_rate", "wrong_label_rate")
    out = {k: float(np.average([r[k] for r in results], weights=w)) for k in keys}
    out["frames"] = int(w.sum())
    for kind in ("per_part_error", "per_part_false_accept", "per_part_false_reject", "per_part_wrong_label"):
        parts = results[0][kind]
        out[kind] = {p: float(np.average([r[kind][p] for r in results], weights=w)) for p in parts}
    return out


# ------------------------------------------------------------------ the experiments

def _fig5(seqs, *, from_pixels, cache, quick):
    from .label import fit_model
    from .label.features import triangle_features

    train = project_sequence(seqs["W1"], [TEST_AZIMUTH])
    cands, truth = evaluation_data(seqs["W2"], TEST_AZIMUTH, from_pixels=from_pixels, cache=cache,
                             max_frames=200 if quick else 1000)
    models = {g: fit_model([train], get_graph(g), features="paper", full_body=False) for g in ("a", "b")}
    # per triangle: its parts' indices and a square root of its precision (q = |x W|^2)
    tris = {g: [([PARTS.index(p) for p in tri.parts], tri.mean, np.linalg.cholesky(np.linalg.inv(tri.cov)))
                for tri in m.triangles] for g, m in models.items()}
    bad = {g: np.zeros((len(t), 2)) for g, t in tris.items()}
    seen = {g: np.zeros(len(t)) for g, t in tris.items()}
    for t, c in enumerate(cands.frames):
        if len(c) < 3:
            continue
        nearest = _nearest_candidates(c, truth, t)
        i, j, k = _triplets(len(c))
        for g, items in tris.items():
            for n, (idx, mean, w) in enumerate(items):
                correct = nearest[idx]
                if (correct < 0).any() or len(set(correct.tolist())) < 3:
                    continue
                seen[g][n] += 1
                x = triangle_features(c[i], c[j], c[k]) - mean
                q = ((x @ w) ** 2).sum(1)  # Mahalanobis distance: smaller is more probable
                best = int(np.argmin(q))
                bad[g][n, 0] += (i[best], j[best], k[best]) != tuple(correct)
                sel = (j == correct[1]) & (k == correct[2])
                bad[g][n, 1] += i[sel][int(np.argmin(q[sel]))] != correct[0]
    rows = {g: {"triangles": [list(t.parts) for t in models[g].triangles],
                "joint_error": (bad[g][:, 0] / np.maximum(seen[g], 1)).tolist(),
                "conditional_error": (bad[g][:, 1] / np.maximum(seen[g], 1)).tolist(),
                "frames": seen[g].astype(int).tolist()} for g in tris}
    lines = ["| graph | triangle | parts | joint error | conditional error |", "|---|---|---|---|---|"]
    for g, r in rows.items():
        for k, (parts, je, ce) in enumerate(zip(r["triangles"], r["joint_error"], r["conditional_error"])):
            lines.append(f"| ({g}) | {k + 1} | {', '.join(parts)} | {je:.2%} | {ce:.2%} |")
    return {"graphs": rows}, "\n".join(lines)


def _nearest_candidates(c: np.ndarray, truth: Truth, t: int, radius: float = 3.0) -> np.ndarray:
    """For each part, the candidate nearest its true position within ``radius`` px (−1: none,
    or the part is not visible)."""
    out = np.full(len(PARTS), -1)
    if not len(c):
        return out
    d = np.linalg.norm(c[None, :, :2] - truth.xy[t][:, None, :], axis=2)
    k = np.argmin(np.where(np.isnan(d), np.inf, d), axis=1)
    ok = truth.visible[t] & (np.take_along_axis(d, k[:, None], 1)[:, 0] <= radius)
    out[ok] = k[ok]
    return out


_TRIPLETS: dict = {}


def _triplets(m: int):
    """Every ordered triplet of distinct indices below ``m``, as three arrays."""
    if m not in _TRIPLETS:
        i, j, k = np.meshgrid(np.arange(m), np.arange(m), np.arange(m), indexing="ij")
        ok = (i != j) & (j != k) & (i != k)
        _TRIPLETS[m] = (i[ok], j[ok], k[ok])
    return _TRIPLETS[m]


def _table1(seqs, *, from_pixels, cache, quick):
    train = project_sequence(seqs["W1"], [TEST_AZIMUTH])
    cands, truth = evaluation_data(seqs["W2"], TEST_AZIMUTH, from_pixels=from_pixels, cache=cache,
                             max_frames=300 if quick else None)
    res = {g: label_and_score(fit(train, g), cands, truth, allow_missing=from_pixels) for g in ("a", "b")}
    lines = ["| graph | label-by-label | frame-by-frame | paper label | paper frame |", "|---|---|---|---|---|"]
    for g, r in res.items():
        pl, pf = PAPER["table1"][g]
        lines.append(f"| ({g}) | {r['label_error']:.2%} | {r['frame_error']:.2%} | {pl:.2f}% | {pf:.2f}% |")
    return {"results": {g: _brief(r) for g, r in res.items()}}, "\n".join(lines)


def _brief(r: dict) -> dict:
    keep = ("frames", "label_error", "frame_error", "label_error_mod_swap", "frame_error_mod_swap",
            "false_accept_rate", "false_reject_rate", "wrong_label_rate", "inexact_frames")
    return {k: r[k] for k in keep if k in r}


def _fig7(seqs, *, from_pixels, cache, quick):
    step = 30 if quick else 10
    n = 150 if quick else 400  # test frames per azimuth (57 azimuths in all)
    curves = {"train 90": ([90.0], list(range(0, 181, step))),
              "train 0": ([0.0], list(range(-90, 91, step))),
              "train 30+90+150": ([30.0, 90.0, 150.0], list(range(0, 181, step)))}
    out = {}
    for name, (train_az, test_az) in curves.items():
        cm = fit(project_sequence(seqs["W1"], train_az))
        pts = []
        for az in test_az:
            cands, truth = evaluation_data(seqs["W2"], float(az), from_pixels=from_pixels, cache=cache, max_frames=n)
            r = label_and_score(cm, cands, truth, allow_missing=from_pixels)
            pts.append({"azimuth": az, **_brief(r)})
        out[name] = pts
    lines = ["| training | test azimuth | frames correct (strict) | frames correct (mod L/R) | label error |",
             "|---|---|---|---|---|"]
    for name, pts in out.items():
        for p in pts:
            lines.append(f"| {name} | {p['azimuth']} | {1 - p['frame_error']:.1%} | {1 - p['frame_error_mod_swap']:.1%} "
                         f"| {p['label_error']:.2%} |")
    return {"curves": out}, "\n".join(lines)


def _segment_models(seqs) -> dict:
    """The leave-one-segment-out models over W3, HW and DA (4 segments each): (sequence, k) -> model."""
    names = ("W3", "HW", "DA")
    train = {s: project_sequence(seqs[s], [TEST_AZIMUTH]) for s in names}
    return {(s, k): fit(_concat([_take(train[o], _cut(train[o], j, SEGMENTS)) for o in names
                                 for j in range(SEGMENTS) if (o, j) != (s, k)]))
            for s in names for k in range(SEGMENTS)}


def _segments(seqs, *, from_pixels, cache, allow_missing, remove: int | None = None, models=None,
              stride: int = 1):
    """Leave-one-segment-out over W3, HW and DA (4 segments each); returns per-sequence results.

    ``models`` (from `_segment_models`) saves refitting; ``stride`` tests every stride-th frame."""
    names = ("W3", "HW", "DA")
    models = models or _segment_models(seqs)
    per_seq = {s: [] for s in names}
    for s in names:
        cands, truth = evaluation_data(seqs[s], TEST_AZIMUTH, from_pixels=from_pixels, cache=cache)
        for k in range(SEGMENTS):
            cut = _cut(truth, k, SEGMENTS)
            sl = slice(cut.start, cut.stop, stride)
            c, t = _take_cands(cands, sl), _take(truth, sl)
            if remove is not None:
                c, t = _remove_part(c, t, remove)
            per_seq[s].append(label_and_score(models[(s, k)], c, t, allow_missing=allow_missing))
    res = {s: _pooled(v) for s, v in per_seq.items()}
    res["ALL"] = _pooled([r for v in per_seq.values() for r in v])
    return res


def _remove_part(cands: Candidates, truth: Truth, p: int) -> tuple[Candidates, Truth]:
    """The data with part ``p`` removed: its candidate (the one within 3 px of it) dropped and
    its truth marked not visible."""
    frames, tracks = [], []
    for t, c in enumerate(cands.frames):
        keep = np.ones(len(c), bool)
        if len(c) and truth.visible[t, p]:
            d = np.linalg.norm(c[:, :2] - truth.xy[t, p], axis=1)
            keep[int(np.argmin(d))] = d.min() > 3.0
        frames.append(c[keep])
        tracks.append(None if cands.tracks is None else cands.tracks[t][keep])
    vis = truth.visible.copy()
    vis[:, p] = False
    return Candidates(frames, None if cands.tracks is None else tracks), Truth(truth.xy, truth.v, vis)


def _sequence_table(res: dict, paper: dict) -> str:
    cols = ("ALL", "W3", "HW", "DA")
    lines = ["| | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    lines.append("| frame error | " + " | ".join(f"{res[c]['frame_error']:.2%}" for c in cols) + " |")
    lines.append("| label error | " + " | ".join(f"{res[c]['label_error']:.2%}" for c in cols) + " |")
    lines.append("| paper frame error | " + " | ".join(f"{paper[c][1]:.2f}%" for c in cols) + " |")
    lines.append("| paper label error | " + " | ".join(f"{paper[c][0]:.2f}%" for c in cols) + " |")
    lines.append("| mod L/R: label error | " + " | ".join(f"{res[c]['label_error_mod_swap']:.2%}" for c in cols) + " |")
    return "\n".join(lines)


def _table2(seqs, *, from_pixels, cache, quick):
    # from pixels, occluded markers are absent, so the missing state is always allowed there
    res = _segments(seqs, from_pixels=from_pixels, cache=cache, allow_missing=from_pixels)
    return {"results": res}, _sequence_table(res, PAPER["table2"])


def _table3(seqs, *, from_pixels, cache, quick):
    res = _segments(seqs, from_pixels=from_pixels, cache=cache, allow_missing=True)
    table = _sequence_table(res, PAPER["table3"])
    a = res["ALL"]
    lines = ["", "| part | false accept | wrong label |", "|---|---|---|"]
    lines += [f"| {p} | {a['per_part_false_accept'][p]:.2%} | {a['per_part_wrong_label'][p]:.2%} |" for p in PARTS]
    return {"results": res}, table + "\n".join(lines)


def _table4(seqs, *, from_pixels, cache, quick):
    removed = [None] + list(range(len(PARTS)))
    if quick:
        removed = [None, PARTS.index("left_wrist"), PARTS.index("right_knee")]
    models = _segment_models(seqs)
    # every frame with all parts present; each of the 16 removals on every sixth frame (the runtime)
    runs = {("none" if p is None else PARTS[p]): _segments(seqs, from_pixels=from_pixels, cache=cache,
                                                           allow_missing=True, remove=p, models=models,
                                                           stride=1 if p is None else 6) for p in removed}
    cols = ("ALL", "W3", "HW", "DA")
    overall = {c: {k: float(np.mean([r[c][k] for r in runs.values()])) for k in ("label_error", "frame_error",
                                                                                  "label_error_mod_swap")}
               for c in cols}
    lines = ["| | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    lines.append("| frame error | " + " | ".join(f"{overall[c]['frame_error']:.2%}" for c in cols) + " |")
    lines.append("| label error | " + " | ".join(f"{overall[c]['label_error']:.2%}" for c in cols) + " |")
    lines.append("| paper frame error | " + " | ".join(f"{PAPER['table4'][c][1]:.2f}%" for c in cols) + " |")
    lines.append("| paper label error | " + " | ".join(f"{PAPER['table4'][c][0]:.2f}%" for c in cols) + " |")
    lines += ["", "| part removed | label error | false accept | false reject | wrong label |", "|---|---|---|---|---|"]
    for name, r in runs.items():
        a = r["ALL"]
        lines.append(f"| {name} | {a['label_error']:.2%} | {a['false_accept_rate']:.2%} | {a['false_reject_rate']:.2%} "
                     f"| {a['wrong_label_rate']:.2%} |")
    return {"overall": overall, "runs": runs}, "\n".join(lines)


_RUNNERS = {"fig5": _fig5, "table1": _table1, "fig7": _fig7, "table2": _table2, "table3": _table3, "table4": _table4}


def run_experiment(name: str, *, subject: str = "synthetic", from_pixels: bool = False, quick: bool = False,
                   out: str | Path | None = None) -> tuple[dict, str]:
    """Run one experiment; return (results, the markdown table). With ``out``, also write
    ``OUT/NAME-SUBJECT-MODE.json``, ``.md`` and the figure ``.png`` (MODE: clean or pixels)."""
    if name not in _RUNNERS:
        raise BiomotionError(f"unknown experiment {name!r}; choose one of {', '.join(EXPERIMENTS)}")
    seqs = subject_sequences(subject, quick=quick)
    mode = "pixels" if from_pixels else "clean"
    cache = None if out is None else Path(out) / "cache"
    results, table = _RUNNERS[name](seqs, from_pixels=from_pixels, cache=cache, quick=quick)
    results = {"experiment": name, "subject": subject, "mode": mode, "quick": quick,
               "sequences": {k: v.source for k, v in seqs.items()}, **results}
    if out is not None:
        from .fileio import atomic_write
        from .pipeline.plots import plot_experiment

        stem = Path(out) / f"{name}-{subject}-{mode}{'-quick' if quick else ''}"
        with atomic_write(stem.with_suffix(".json")) as fh:
            json.dump(results, fh, indent=1)
        with atomic_write(stem.with_suffix(".md")) as fh:
            fh.write(table + "\n")
        plot_experiment(results, stem.with_suffix(".png"))
    return results, table
