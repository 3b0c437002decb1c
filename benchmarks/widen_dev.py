"""Development clips for choosing the covariance widening (`--widen`): never the reported subjects' clips.

    python benchmarks/widen_dev.py [--azimuths 0,30,90,150] [--widen 1,1.5,2,3] [--person-threshold auto|S|none]
                                   [--components one|five] [--default-model]

The second clips of CMU 02, 03, 16, 131 and 60 (02_02, 03_02, 16_15, 131_02, 60_02; the
leave-one-subject-out benchmark, `generalize.py`, reports the first ones) and synthetic walker
61, 60 frames from the middle of each, rendered at each azimuth (noise 10, texture, 10
distractors) with a static camera at 100 px/m and a following one at 250 px/m, and detected.
Each is labelled by a one-component leave-one-subject-out model trained as `generalize.py`'s
(every other subject's files, two augmented copies each, plus synthetic walkers 101–108, at the
azimuth ± 10°, 200 px/m, graph (c) within 15° of a side view) at each widening factor, missing
parts allowed, scale estimated, online temporal labeller, the search bounded by 200 DP runs
(no time budget, so the numbers do not depend on the machine's load). Prints the label error
modulo left/right and the false accept / reject rates per factor and azimuth, per subject too.
Needs ``$BIOMOTION_MOCAP``. The rendered clips are cached in ``benchmarks/results/widen-dev-videos.pkl``.

With ``--components five`` each leave-one-out model has the five components of `generalize.py`'s
(every other subject, the ASF/AMC and synthetic subjects alone, and three arm-posture components;
`generalize.component_groups`), chosen per window by likelihood, so that a change can be tried
on the development clips as the benchmark labels.

With ``--default-model`` the clips are labelled by the packaged 360° mixture instead (which has
seen these subjects' other clips, not these), the view chosen per window as `run` does; the
error is then printed modulo left/right and modulo the mirror image (a 360° model can only be
held to those), with each clip's first window's view.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import pickle
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import generalize as G  # noqa: E402

DEV_CLIPS = {"cmu02": "02_02.amc", "cmu03": "03_02.amc", "cmu16": "16_15.amc", "cmu131": "131_02.bvh",
             "cmu60": "60_02_scaled.bvh"}
CAMERAS = [("static", False, 100, (640, 480)), ("follow", True, 250, (640, 560))]
_STATE: dict = {}


def _init(train, factors, threshold):
    _STATE.update(train=train, factors=factors, threshold=threshold)


def _label(task):
    """Worker: train the held-out subject's model at one azimuth, label its clips at each factor."""
    from biomotion.label.run import label_candidates
    from biomotion.tracks import Candidates, Truth

    name, az, videos = task
    cm = [G.loso_model(train, az) for train in _STATE["train"][name]]  # one model per component
    rows = []
    for f in _STATE["factors"]:
        for key, (fr, tr) in videos.items():
            windows = []
            lab, _ = label_candidates(cm, Candidates(*fr), view_azimuths=[az] * len(cm), allow_missing=True,
                                      scale="auto", max_nodes=200, time_budget=None, temporal="online", widen=f,
                                      person_threshold=_STATE["threshold"], windows=windows)
            r = G.evaluate(lab, Truth(*tr))
            rows.append({"subject": name, "azimuth": az, "camera": key[2], "widen": f,
                         "scores": [list(map(float, w.score)) for w in windows],
                         **{k: r[k] for k in ("label_error_mod_swap", "label_error_mirror", "false_accept_rate",
                                              "false_reject_rate")}})
    return rows


def _label_default(item):
    """Worker: one cached clip labelled by the packaged mixture at each factor."""
    from biomotion.label import compile_model
    from biomotion.label.default import default_model_path
    from biomotion.label.mixture import load_labeller
    from biomotion.label.run import label_candidates
    from biomotion.tracks import Candidates, Truth

    key, (fr, tr) = item
    if "default" not in _STATE:
        mix = load_labeller(default_model_path())
        _STATE["default"] = (mix.azimuths, [compile_model(m) for m in mix.models])
    azimuths, cms = _STATE["default"]
    rows = []
    for f in _STATE["factors"]:
        lab, st = label_candidates(cms, Candidates(*fr), view_azimuths=azimuths, allow_missing=True, scale="auto",
                                   max_nodes=200, time_budget=None, temporal="online", widen=f,
                                   person_threshold=_STATE["threshold"])
        r = G.evaluate(lab, Truth(*tr))
        rows.append({"subject": key[0], "azimuth": key[1], "camera": key[2], "widen": f, "view": st.views[0],
                     **{k: r[k] for k in ("label_error_mod_swap", "label_error_mirror", "false_accept_rate",
                                          "false_reject_rate")}})
    return rows


def _error_table(rows, azimuths, factors, key) -> None:
    """A markdown table of the mean of ``key`` per widening factor and azimuth, and over all."""
    print("| widen | " + " | ".join(f"{a:g}°" for a in azimuths) + " | mean |")
    print("|---|" + "---|" * (len(azimuths) + 1))
    for f in factors:
        sel = [r for r in rows if r["widen"] == f]
        cells = [f"{np.mean([r[key] for r in sel if r['azimuth'] == a]):.2%}" for a in azimuths]
        print(f"| {f:g} | " + " | ".join(cells) + f" | {np.mean([r[key] for r in sel]):.2%} |")


def _default_table(rows, azimuths, factors, subjects) -> None:
    """The packaged mixture's errors on the development clips, per factor and azimuth."""
    for what, key in (("left/right", "label_error_mod_swap"), ("the mirror image", "label_error_mirror")):
        print(f"default model: label error modulo {what}, mean over {len(subjects)} subjects and the two cameras")
        _error_table(rows, azimuths, factors, key)
    for r in sorted(rows, key=lambda r: (r["widen"], r["subject"], r["azimuth"], r["camera"])):
        print(f"  widen {r['widen']:g}, {r['subject']} at {r['azimuth']:g}° ({r['camera']}): modulo left/right "
              f"{r['label_error_mod_swap']:.1%}, first window's view {r['view']}")


def main() -> int:
    from biomotion.label.default import find_mocap
    from biomotion.motion import synthesize
    from biomotion.motion.augment import augment_motions

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--azimuths", default="0,30,90,150")
    ap.add_argument("--widen", default="1,1.5,2,3", help="factors to compare, comma-separated")
    ap.add_argument("--person-threshold", default="auto",
                    help="'auto' (the one for each factor), a number, or 'none': no decision, and the share of "
                    "these frames (each holds a person) that each threshold would judge empty is printed")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--default-model", action="store_true",
                    help="label with the packaged 360-degree mixture instead of leave-one-out models")
    ap.add_argument("--components", default="one", choices=["one", "five"],
                    help="the leave-one-out models: 'one' component trained on every other subject (default), or "
                    "'five' as benchmarks/generalize.py builds them (every other subject, the ASF/AMC and synthetic "
                    "ones alone, and three arm-posture components), chosen per window by likelihood")
    ap.add_argument("--save-rows", default=None, metavar="PKL",
                    help="also write every clip's results (errors, and each window's scores) to this pickle")
    args = ap.parse_args()
    azimuths = [int(a) for a in args.azimuths.split(",")]
    factors = [float(f) for f in args.widen.split(",")]
    threshold = {"auto": "auto", "none": None}.get(args.person_threshold) if args.person_threshold in ("auto", "none") \
        else float(args.person_threshold)
    mocap = find_mocap()
    if mocap is None:
        sys.exit("no motion-capture folder: set BIOMOTION_MOCAP=DIR")
    subs = G.subjects(mocap)
    motions = {n: [G.load(f) for f in fs] for n, fs in subs.items()}
    motions["synthetic"] = [synthesize("walk", seed=1, n_frames=300)]
    aug = {n: augment_motions(ms, copies=2, seed=i) for i, (n, ms) in enumerate(motions.items())}
    synth_train = [synthesize("walk", seed=s, n_frames=300) for s in range(101, 109)]
    synth = augment_motions(synth_train, copies=2, seed=99)
    tests = {n: G.load(mocap / "cmu" / f) for n, f in DEV_CLIPS.items()}
    tests["synthetic61"] = synthesize("walk", seed=61, n_frames=300)
    if args.components == "five":
        groups, _ = G.component_groups(motions, subs, aug, synth_train, synth)
    else:
        groups = [(aug, synth)]
    train = {n: [G.held_out_training(g, s, "synthetic" if n == "synthetic61" else n) for g, s in groups] for n in tests}
    cache = Path("benchmarks/results/widen-dev-videos.pkl")
    videos = pickle.loads(cache.read_bytes()) if cache.exists() else {}
    jobs = [((n, az, cam, ppm), G.clip(m, 60), az, follow, ppm, size) for n, m in tests.items() for az in azimuths
            for cam, follow, ppm, size in CAMERAS if (n, az, cam, ppm) not in videos]
    t0 = time.perf_counter()
    if jobs:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            for key, fr, tr in pool.imap_unordered(G.render_and_detect, jobs):
                videos[key] = (fr, tr)
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_bytes(pickle.dumps(videos))
    print(f"{len(jobs)} clips rendered and detected in {time.perf_counter() - t0:.0f} s", flush=True)
    if args.default_model:
        items = sorted((k, v) for k, v in videos.items() if k[0] in tests and k[1] in azimuths)
        rows = []
        with mp.get_context("spawn").Pool(args.workers, initializer=_init, initargs=(None, factors, threshold)) as pool:
            for got in pool.imap_unordered(_label_default, items):
                rows += got
        _default_table(rows, azimuths, factors, tests)
        return 0
    tasks = [(n, az, {k: v for k, v in videos.items() if k[0] == n and k[1] == az}) for n in tests for az in azimuths]
    rows = []
    with mp.get_context("spawn").Pool(args.workers, initializer=_init, initargs=(train, factors, threshold)) as pool:
        for got in pool.imap_unordered(_label, tasks):
            rows += got
    if args.save_rows:
        Path(args.save_rows).write_bytes(pickle.dumps(rows))
    print(f"label error modulo left/right (false accepts / false rejects), mean over {len(tests)} subjects "
          f"and the two cameras; person threshold {args.person_threshold}")
    print("| widen | " + " | ".join(f"{a:g}°" for a in azimuths) + " | mean (FA / FR) |")
    print("|---|" + "---|" * (len(azimuths) + 1))
    for f in factors:
        sel = [r for r in rows if r["widen"] == f]
        cells = [f"{np.mean([r['label_error_mod_swap'] for r in sel if r['azimuth'] == a]):.2%}" for a in azimuths]
        print(f"| {f:g} | " + " | ".join(cells) + f" | {np.mean([r['label_error_mod_swap'] for r in sel]):.2%} "
              f"({np.mean([r['false_accept_rate'] for r in sel]):.2%} / "
              f"{np.mean([r['false_reject_rate'] for r in sel]):.2%}) |")
    print("label error modulo the mirror image (docs/MODEL.md, \"Metrics\"), the same clips")
    _error_table(rows, azimuths, factors, "label_error_mirror")
    if threshold is None:
        from biomotion.label.defaults import DEFAULT_PERSON_SMOOTH
        from biomotion.label.search import person_decisions

        print("frames judged to hold no person (median of 5) against the threshold, per factor:")
        for f in factors:
            wins = [np.asarray(w) for r in rows if r["widen"] == f for w in r["scores"]]
            cells = [f"{t:.2f}: {1 - np.concatenate([person_decisions(w, t, DEFAULT_PERSON_SMOOTH) for w in wins]).mean():.2%}"
                     for t in np.arange(4.0, 6.51, 0.1)]
            print(f"  widen {f:g}: " + ", ".join(cells))
        if 1.0 in factors:  # the labeller's decision with the fitted model's second opinion
            from biomotion.label.defaults import DEFAULT_PERSON_THRESHOLD
            from biomotion.label.mixture import is_side_view

            fitted = {(r["subject"], r["azimuth"], r["camera"]): r["scores"] for r in rows if r["widen"] == 1.0}
            for f in (f for f in factors if f > 1):
                pairs = [(np.asarray(w), np.asarray(o), is_side_view(r["azimuth"])) for r in rows if r["widen"] == f
                         for w, o in zip(r["scores"], fitted[r["subject"], r["azimuth"], r["camera"]])]

                def empty(t):
                    return 1 - np.concatenate([
                        (False if side else person_decisions(w, t, DEFAULT_PERSON_SMOOTH))
                        | person_decisions(o, DEFAULT_PERSON_THRESHOLD, DEFAULT_PERSON_SMOOTH)
                        for w, o, side in pairs]).mean()

                print(f"  widen {f:g} with the fitted model's second opinion at {DEFAULT_PERSON_THRESHOLD:g} (alone at "
                      f"the side views): " + ", ".join(f"{t:.2f}: {empty(t):.2%}" for t in np.arange(4.0, 6.51, 0.1)))
    for f in factors:
        for a in azimuths:
            sel = [r for r in rows if r["widen"] == f and r["azimuth"] == a]
            print(f"  widen {f:g}, {a:g}°: " + ", ".join(
                f"{n} {np.mean([r['label_error_mod_swap'] for r in sel if r['subject'] == n]):.1%}" for n in tests))
    return 0


if __name__ == "__main__":
    sys.exit(main())
