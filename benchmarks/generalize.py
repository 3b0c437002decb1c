"""Generalisation to people the model has never seen: leave one subject out, from rendered pixels.

Subjects: the fourteen CMU subjects and the Bandai-Namco actor in the motion-capture folder
(``$BIOMOTION_MOCAP``), plus one synthetic walker. For each subject
held out in turn, a model of two components is trained, one on every other subject's motion
and one on the other subjects among the default model's sources, the CMU ASF/AMC subjects and
the synthetic walker, without the BVH conversions and the Bandai actor, whose skeletons put the
hips 0.34–0.40 m below the shoulders instead of 0.49–0.54 (docs/GENERALISATION.md, "Which
subjects train the models"); labelling chooses between them per window by likelihood, as it
chooses a view mixture's components (``--train-sources all`` or ``asf``: one of the two alone).
Three more components (``--postures``, on by default; ``--no-postures`` leaves them out) are
trained on every other subject's motion with the left, the right or both arms held in seeded
postures (`biomotion.motion.augment.arm_posture`: forearm raised 45–150°, elbow out 0–40°; two
bone-varied copies of each file and of each synthetic training walker), so that a person who
carries an arm differently from the walkers is explained by a component rather than read with
the elbow and wrist exchanged (chosen on development clips; docs/GENERALISATION.md).
Each is trained on all the subjects' files, two augmented copies each, plus synthetic walkers
seeds 101–108, at 200 px/m, relative features,
graph (a) — graph (c), trained with the markers each view hides, within 15° of a side view, as
the default mixture has it — at subject-relative azimuths A−10, A, A+10. It labels a clip of the
held-out subject (``--frames`` frames from the middle of its first file, 60 Hz) rendered at
azimuth A (noise 10, texture, 10 distractors) and detected from the pixels, with a static and a following camera, at
100 and 250 px/m, missing parts allowed, scale estimated. The same clips are labelled by the
default model (which has seen the CMU subjects, not the Bandai actor nor the synthetic one).

Labelling is as `biomotion run` does it: the online temporal labeller (``--temporal``), the
default search budget (200 DP runs and 15 ms a frame). The time budget makes the side views'
errors depend on the machine's load by about half a point from one sitting to the next; to
compare two versions of the code, run both with ``--time-budget 0`` (the search bounded by
DP runs alone, so the same code gives the same labels). The held-out subjects are shared out
over ``--workers`` processes, as the rendering is.

Error reported per setting: strict label error from 30° to 150°, modulo a left/right swap at 0,
15, 165 and 180° (the issue's measure; an orthographic side view cannot tell left from right);
then the same tables modulo left/right at every azimuth. That second table is the one a 360°
model (the default) can be held to: an orthographic image of a person seen from azimuth a is
also the image of a person seen from −a with left and right swapped (the depth reflection), so
only a model that knows the view in advance (the leave-one-out models here, each trained at
A ± 10) can label left and right from pixels. Both errors are written to the JSON. The four
tables are printed again with "modulo left/right" read as modulo the mirror image (docs/MODEL.md,
"Metrics": the body that really projects onto the same dots, whose hidden and visible markers
exchange where they overlap; the plain swap keeps the same side in front). Also: the
paper's setting (same person, same view, clean projections: the Bandai actor's walks of one
trial train and those of the other test, and, as the paper's Table 2 did, each of the 30 walks
cut into four segments with segment k of every walk labelled by a model trained on the other
three of every walk), camera motion (each subject's
clip at 45° with a static and a following camera, rendered with one seed and image size, so
that the background, noise and distractors are the same in the image, and labelled by its
leave-one-out model with the search bounded by DP runs only: the difference between the two is
the camera's; in the leave-one-subject-out tables the two cameras' clips have their own seeds
and sizes) and a scale sweep (a model at 200 px/m labelling 80, 200 and 500 px/m videos of five
synthetic walkers it never saw, ``--scale-walkers``, beside models trained at 80 and 500 px/m
on the same videos with the scale known, which separates what the scale invariance costs from
what the larger person's video does: at 500 px/m in a 1280×960 image the person meets more of
the distractors). These
three sections bound the search by DP runs only (no time budget), so their numbers do not
depend on how busy the machine is; the same-person one prints each test walk's error too.

``--oracle`` trains each subject's model on that subject's own motion instead of everyone
else's (its files, the test clip's among them, and two augmented copies of each; one
component, the same graph, views and labelling), and labels the same clips: what this model
family does for a person it has seen in full, an upper bound on what a leave-one-out model of
the same kind can reach. Its rows are the "oracle" model's; the default model is not run.
``--each-frame-views`` trains the leave-one-out (or oracle) models with each azimuth relative to
every frame's facing instead of the first frame's (`training_truths` ``each_frame``), so that
a subject who turns trains the view asked for in every frame (not the default: neutral on the
development clips, docs/GENERALISATION.md, "How far this model can go").

Usage: python benchmarks/generalize.py [--quick] [--frames 120] [--workers 2] [--out DIR] [--extras-only]
                                      [--oracle] [--floor] [--each-frame-views]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
import zlib
from collections import defaultdict
from pathlib import Path

import numpy as np

from biomotion.label.defaults import DEFAULT_TIME_BUDGET, DEFAULT_WIDEN

SWAP_AZIMUTHS = (0, 15, 165, 180)


def subjects(mocap: Path) -> dict:
    """name -> list of motion files (first one is the test clip's source)."""
    out = defaultdict(list)
    for f in sorted((mocap / "cmu").glob("*.bvh")) + sorted((mocap / "cmu").glob("*.amc")):
        out["cmu" + f.name.split("_")[0]].append(f)
    bandai = sorted((mocap / "bandai-namco-1").glob("*.bvh"))
    if bandai:
        first = [b for b in bandai if "walk_normal_001" in b.name]
        out["bandai"] = first + [b for b in bandai if b not in first]
    return dict(out)


def load(src, *, seed=0, frames=None):
    from biomotion.motion import load_motion

    return load_motion(str(src), seed=seed, fps=60.0, n_frames=frames)


def clip(motion, n):
    start = max(0, (motion.n_frames - n) // 2)
    return motion.slice(start, start + n)


def segment(motion, i: int, n: int):
    """The ``i``-th of ``n`` consecutive, equal segments of ``motion`` (the paper's Table 2 protocol)."""
    return motion.slice(i * motion.n_frames // n, (i + 1) * motion.n_frames // n)


def render_and_detect(job):
    """Worker: render one test video in memory, detect it; returns (key, (candidate frames, tracks), truth)."""
    from biomotion.camera import subject_camera
    from biomotion.detect import detect_video
    from biomotion.render.synth import SynthSettings, SyntheticVideo

    key, motion, az, follow, ppm, size = job[:6]
    cam, _ = subject_camera(motion, azimuth=az, px_per_m=ppm, width=size[0], height=size[1], follow=follow)
    # a seed from the clip's key that is the same in every process (str hashes are randomised),
    # unless the job gives one
    seed = job[6] if len(job) > 6 else zlib.crc32(repr(key).encode()) % 1000
    video = SyntheticVideo(motion, cam, SynthSettings(noise=10, texture=True, distractors=10, seed=seed))
    cands, _ = detect_video(video.frames(), threaded=False)
    t = video.truth
    return key, (cands.frames, cands.tracks), (t.xy, t.v, t.visible)


def evaluate(labels, truth):
    from biomotion.pipeline.evaluate import evaluate_labels

    return evaluate_labels(labels, truth)


def score(r, az, *, mod_all=False, mirror=False):
    """The issue's measure (strict, modulo left/right at the side views), or modulo left/right
    at every azimuth with ``mod_all``; "modulo left/right" is the plain swap, or with ``mirror``
    the mirror image (docs/MODEL.md, "Metrics": the body that really projects onto the same
    dots, its hidden and visible markers exchanged where they overlap)."""
    mod = r["label_error_mirror"] if mirror else r["label_error_mod_swap"]
    return mod if mod_all or az in SWAP_AZIMUTHS else r["label_error"]


def table(results, model_name, azimuths, settings, max_nodes, *, mod_all=False, mirror=False):
    """Print the error table of one model over the rows of ``results`` (``mod_all``: modulo
    left/right at every azimuth, the measure a 360° model can be held to; see the module
    docstring; ``mirror``: modulo the mirror image rather than the plain swap, skipped for rows
    of runs that did not record it)."""

    def err(r, az):
        return score(r, az, mod_all=mod_all, mirror=mirror)

    rows = [r for r in results if r["model"] == model_name]
    if not rows or (mirror and not all("label_error_mirror" in r for r in rows)):
        return
    mod = "the mirror image" if mirror else "L/R"
    what = f"modulo {mod} at every azimuth" if mod_all else f"strict 30-150 deg, mod {mod} at 0/15/165/180"
    print(f"\n## {model_name} model: label error ({what}), mean over "
          f"{len({r['subject'] for r in rows})} subjects; FA / FR = false accept / reject rates")
    cols = [(c, p) for c, _, p, _ in settings]
    print("| azimuth | " + " | ".join(f"{c} {p} px/m" for c, p in cols) + " | worst subject |")
    print("|---|" + "---|" * (len(cols) + 1))
    for az in azimuths:
        cells, worst = [], (0.0, "")
        for c, p in cols:
            sel = [r for r in rows if r["azimuth"] == az and r["camera"] == c and r["px_per_m"] == p]
            e = np.mean([err(r, az) for r in sel])
            fa = np.mean([r["false_accept_rate"] for r in sel])
            fr = np.mean([r["false_reject_rate"] for r in sel])
            cells.append(f"{e:.2%} (FA {fa:.2%}, FR {fr:.2%})")
            for r in sel:
                if err(r, az) > worst[0]:
                    worst = (err(r, az), f"{r['subject']} {c} {p}: {err(r, az):.1%}")
        print(f"| {az} | " + " | ".join(cells) + f" | {worst[1]} |")
    allv = [err(r, r["azimuth"]) for r in rows]
    by_setting = defaultdict(list)
    for r in rows:
        by_setting[(r["azimuth"], r["camera"], r["px_per_m"])].append(err(r, r["azimuth"]))
    print(f"frames where the search stopped at its budget (--max-nodes {max_nodes}): "
          f"{np.mean([r['inexact'] for r in rows]):.2%}" + (
              f"; frames judged to hold no person (all parts missing): {np.mean([r['no_person'] for r in rows]):.2%}"
              if all("no_person" in r for r in rows) else ""))
    print(f"mean {np.mean(allv):.2%}; worst setting (mean over subjects) "
          f"{max(np.mean(v) for v in by_setting.values()):.2%}; frame error mean "
          f"{np.mean([r['frame_error'] for r in rows]):.2%}")
    print("per subject (mean over settings): " + ", ".join(
        f"{s} {np.mean([err(r, r['azimuth']) for r in rows if r['subject'] == s]):.2%}"
        for s in dict.fromkeys(r["subject"] for r in rows)))
    diffs = []
    for s in {r["subject"] for r in rows}:
        for az in azimuths:
            for p in (100, 250):
                a = [err(r, az) for r in rows if (r["subject"], r["azimuth"], r["px_per_m"], r["camera"])
                     == (s, az, p, "static")]
                b = [err(r, az) for r in rows if (r["subject"], r["azimuth"], r["px_per_m"], r["camera"])
                     == (s, az, p, "follow")]
                diffs.append(abs(a[0] - b[0]))
    print(f"static vs following camera, same clip: |difference| median {np.median(diffs):.2%}, "
          f"mean {np.mean(diffs):.2%}, max {np.max(diffs):.2%}")



_LOSO: dict = {}


def loso_graph(az):
    """The graph and training occlusion radius of the model for azimuth ``az``: as the default
    mixture's components, graph (c) with the markers each view hides (0.03 m spheres) within 15°
    of a side view, graph (a) with every marker seen elsewhere (DEFAULT_SETTINGS)."""
    from biomotion.body import get_graph
    from biomotion.label.default import DEFAULT_SETTINGS as D
    from biomotion.label.mixture import is_side_view

    if is_side_view(az):
        return get_graph(D["side_graph"]), D["side_occlusion_radius_m"]
    return get_graph(D["graph"]), None


def loso_model(train: list, az: float, *, each_frame: bool = False):
    """The compiled leave-one-out model for azimuth ``az`` trained on the motions ``train``: at
    A − 10, A, A + 10, 200 px/m, 2% drop-outs, relative features, the graph of `loso_graph`;
    ``each_frame``: the azimuths relative to every frame's facing (`training_truths`)."""
    from biomotion.label import compile_model, fit_model
    from biomotion.label.run import training_truths

    graph, occlusion = loso_graph(az)
    return compile_model(fit_model(training_truths(train, [az - 10, az, az + 10], px_per_m=200, dropout=0.02,
                                                   occlusion_radius_m=occlusion, each_frame=each_frame), graph,
                                   features="relative"))


def posture_copy(motion, seed: int, arms: str):
    """A bone-varied copy of ``motion`` with ``arms`` held in a seeded posture (`arm_posture`)."""
    from biomotion.motion.augment import arm_posture, augment_motion

    return arm_posture(augment_motion(motion, seed=seed), seed=seed + 1, arms=arms)


def component_groups(motions: dict, subs: dict, aug: dict, synth_train: list, synth_aug: list, *,
                     train_sources: str = "both", postures: bool = True) -> tuple[list, dict]:
    """The training sets of a leave-one-out model's components, each less the held-out subject
    when `held_out_training` takes it: a list of (name -> motions, synthetic training walkers),
    and the ASF/AMC (and synthetic) subjects' augmented motions.

    ``train_sources`` "both": one component on every subject's augmented motions ``aug`` and one
    on the ASF/AMC and synthetic subjects' alone (the default model's sources); "all" or "asf":
    one of the two. With ``postures``, three more: every subject's motions ``motions`` (and the
    synthetic training walkers ``synth_train``) with the left, the right or both arms held in
    seeded postures (`posture_copy`), two bone-varied copies of each."""
    from biomotion.motion.augment import ARMS

    asf = {name for name, files in subs.items() if files and all(f.suffix == ".amc" for f in files)} | {"synthetic"}
    asf_aug = {name: ms for name, ms in aug.items() if name in asf}
    groups = [(g, synth_aug) for g in {"all": [aug], "asf": [asf_aug], "both": [aug, asf_aug]}[train_sources]]
    if postures:
        for k, arms in enumerate(ARMS):
            pose = {name: [posture_copy(m, 7_000_000 + 100_000 * k + 1000 * i + 10 * j + c, arms)
                           for j, m in enumerate(ms) for c in range(2)] for i, (name, ms) in enumerate(motions.items())}
            groups.append((pose, [posture_copy(m, 8_000_000 + 100_000 * k + 10 * j + c, arms)
                                  for j, m in enumerate(synth_train) for c in range(2)]))
    return groups, asf_aug


def held_out_training(group: dict, synth: list, name: str) -> list:
    """The training motions of a model for held-out subject ``name``: every other subject's in
    ``group`` (name -> motions), then the synthetic training walkers ``synth``."""
    return [m for other, ms in group.items() if other != name for m in ms] + synth


def _time_budget(text: str) -> float | None:
    """``--time-budget``: milliseconds as seconds, as `biomotion label` reads it (0: no time
    limit, None)."""
    try:
        ms = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of milliseconds, got {text!r}") from None
    if not (ms >= 0 and np.isfinite(ms)):
        raise argparse.ArgumentTypeError(f"the time budget must be a number of milliseconds >= 0, got {text!r}")
    return ms / 1000.0 if ms > 0 else None


def _loso_init(groups, azimuths, max_nodes, temporal, widen, time_budget, oracle=False, each_frame=False):
    """Worker set-up: the training motions (per model component, a name -> motions dict and the
    synthetic training walkers it adds) and settings, sent once per process."""
    _LOSO.update(groups=groups, azimuths=azimuths, max_nodes=max_nodes, temporal=temporal, widen=widen,
                 time_budget=time_budget, oracle=oracle, each_frame=each_frame)


_ROW_KEYS = ("label_error", "frame_error", "label_error_mod_swap", "frame_error_mod_swap", "label_error_mirror",
             "frame_error_mirror", "false_accept_rate",
             "false_reject_rate", "wrong_label_rate")


def _loso_subject(task):
    """Worker: hold ``name`` out, train at each azimuth on everyone else, label its clips (and
    label them with the default model); returns (name, result rows). With the ``oracle``
    setting the one component is trained on ``name``'s own augmented motion (the first group's),
    the rows are the "oracle" model's and the default model is not run."""
    from biomotion.label import compile_model
    from biomotion.label.default import default_model_path
    from biomotion.label.mixture import load_labeller
    from biomotion.label.run import label_candidates

    name, videos = task
    groups, azimuths = _LOSO["groups"], _LOSO["azimuths"]
    kw = dict(allow_missing=True, scale="auto", max_nodes=_LOSO["max_nodes"], temporal=_LOSO["temporal"],
              widen=_LOSO["widen"], time_budget=_LOSO["time_budget"])
    oracle = _LOSO["oracle"]
    default = load_labeller(default_model_path()) if default_model_path().exists() and not oracle else None
    default_cms = [compile_model(m) for m in default.models] if default else None
    trains = [groups[0][0][name]] if oracle else [held_out_training(group, synth, name) for group, synth in groups]
    rows = []
    for az in azimuths:
        cms = [loso_model(train, az, each_frame=_LOSO["each_frame"]) for train in trains]
        for cam_name, _, ppm, _ in SETTINGS:
            cands, truth = videos[(name, az, cam_name, ppm)]
            # with two components, the one chosen per window by likelihood, as a view mixture's
            lab, st = label_candidates(cms, cands, view_azimuths=[az] * len(cms), **kw)
            r = evaluate(lab, truth)
            row = {"subject": name, "azimuth": az, "camera": cam_name, "px_per_m": ppm,
                   "model": "oracle" if oracle else "loso",
                   "temporal": _LOSO["temporal"], "scale": st.scale_median, "inexact": st.inexact_frames / st.frames,
                   "no_person": st.empty_frames / st.frames, "components": st.components,
                   **{k: r[k] for k in _ROW_KEYS}}
            rows.append(row)
            if default_cms:
                lab, st = label_candidates(default_cms, cands, view_azimuths=default.azimuths, **kw)
                r = evaluate(lab, truth)
                rows.append(dict(row, model="default", scale=st.scale_median, view=st.views[0],
                                 inexact=st.inexact_frames / st.frames, no_person=st.empty_frames / st.frames,
                                 components=st.components, **{k: r[k] for k in _ROW_KEYS}))
    return name, rows


def label_clean(cm, motion, *, seed: int, max_nodes: int, widen: float) -> dict:
    """The paper's setting for one motion: projected at 45° by a following camera, every part
    present, `corrupt`'s seeded candidates, labelled as always holding a person with the search
    bounded by DP runs only (no time budget: the same labels on any machine and under any load);
    returns `evaluate`'s metrics."""
    from biomotion.camera import project_motion, subject_camera
    from biomotion.corrupt import corrupt
    from biomotion.label.run import label_candidates

    cam, _ = subject_camera(motion, azimuth=45, follow=True)
    t = project_motion(motion, cam)
    t.visible = ~np.isnan(t.xy[..., 0])
    cands, _, kept = corrupt(t, seed=seed)
    lab, _ = label_candidates(cm, cands, person_threshold=None, max_nodes=max_nodes, time_budget=None, widen=widen)
    return evaluate(lab, kept)


def floor_tables(videos: dict, names: list, azimuths: list, settings: list) -> None:
    """Print each clip's floor: the lowest label error any labelling of its candidates can reach
    (`evaluate_detections`' ``label_error_floor``), by azimuth and camera setting, and by subject."""
    from biomotion.pipeline.evaluate import evaluate_detections

    floor = {k: evaluate_detections(c, t)["label_error_floor"] for k, (c, t) in videos.items() if k[0] in names}
    print("\n## the floor: the lowest label error any labelling of the candidates can reach (visible markers "
          "without a candidate of their own within 3 px), mean over subjects")
    print("| azimuth | " + " | ".join(f"{c} {p} px/m" for c, _, p, _ in settings) + " | mean | worst subject |")
    print("|---|" + "---|" * (len(settings) + 2))
    for az in azimuths:
        cells = [np.mean([floor[(n, az, c, p)] for n in names]) for c, _, p, _ in settings]
        worst = max(((floor[(n, az, c, p)], f"{n} {c} {p}") for n in names for c, _, p, _ in settings))
        print(f"| {az} | " + " | ".join(f"{x:.2%}" for x in cells) + f" | {np.mean(cells):.2%} | "
              f"{worst[1]}: {worst[0]:.1%} |")
    print(f"mean {np.mean(list(floor.values())):.2%}")
    print("per subject and azimuth (mean over the camera settings):")
    print("| subject | " + " | ".join(f"{a}" for a in azimuths) + " |")
    print("|---|" + "---|" * len(azimuths))
    for n in names:
        print(f"| {n} | " + " | ".join(f"{np.mean([floor[(n, a, c, p)] for c, _, p, _ in settings]):.1%}"
                                       for a in azimuths) + " |")


def camera_motion(motions, aug, synth_aug, frames, args, results, *, az=45):
    """Static against following camera on the same clip, render seed and image size (the
    issue's "within 0.5% of each other"); rows of model "camera" appended to ``results``."""
    from biomotion.label.run import label_candidates
    from biomotion.tracks import Candidates, Truth

    sizes = {100: (640, 480), 250: (1280, 720)}
    jobs = []
    for name, ms in motions.items():
        c = clip(ms[0], frames)
        for ppm, size in sizes.items():
            seed = zlib.crc32(repr((name, az, ppm)).encode()) % 1000
            for cam_name, follow in (("static", False), ("follow", True)):
                jobs.append(((name, az, cam_name, ppm), c, az, follow, ppm, size, seed))
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(args.workers) as pool:
        videos = {key: (Candidates(*fr), Truth(*tr)) for key, fr, tr in pool.imap_unordered(render_and_detect, jobs)}
    print(f"\ncamera motion: {len(jobs)} clips rendered and detected in {time.perf_counter() - t0:.0f} s "
          f"(static and following camera of each clip with one seed and image size; azimuth {az}; "
          f"leave-one-out models; search bounded by {args.max_nodes} DP runs, no time budget)")
    diffs = []
    for name in motions:
        cm = loso_model(held_out_training(aug, synth_aug, name), az)
        cells = []
        for ppm in sizes:
            err = {}
            for cam_name in ("static", "follow"):
                cands, truth = videos[(name, az, cam_name, ppm)]
                lab, _ = label_candidates(cm, cands, allow_missing=True, scale="auto", max_nodes=args.max_nodes,
                                          time_budget=None, temporal=args.temporal, widen=args.widen)
                err[cam_name] = evaluate(lab, truth)["label_error"]
                results.append({"model": "camera", "subject": name, "azimuth": az, "camera": cam_name,
                                "px_per_m": ppm, "label_error": err[cam_name]})
            diffs.append(abs(err["static"] - err["follow"]))
            cells.append(f"{ppm} px/m {err['static']:.2%} / {err['follow']:.2%}")
        print(f"  {name}: static / following: " + "; ".join(cells), flush=True)
    print(f"static vs following camera, same clip and seed: |difference| median {np.median(diffs):.2%}, "
          f"mean {np.mean(diffs):.2%}, max {np.max(diffs):.2%} ({len(diffs)} pairs)")


SETTINGS = [("static", False, 100, (640, 480)), ("static", False, 250, (1280, 720)),
            ("follow", True, 100, (640, 480)), ("follow", True, 250, (640, 560))]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="azimuths 0, 45, 90, 135, 180; 5 subjects; 60 frames")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--subjects", default=None, help="comma-separated subset of subject names")
    ap.add_argument("--out", default="benchmarks/results", help="folder for generalize.json")
    ap.add_argument("--max-nodes", type=int, default=200, help="branch-and-bound budget per frame, DP runs "
                    "(default 200, as `run`; the time budget applies too)")
    ap.add_argument("--time-budget", type=_time_budget, default=DEFAULT_TIME_BUDGET, metavar="MS",
                    help="search budget per frame in milliseconds of the leave-one-out labelling (default "
                         f"{1000 * DEFAULT_TIME_BUDGET:g}, as `run`); 0, as for `label`, bounds it by --max-nodes "
                         "alone, so that two runs of the same code give the same labels whatever the machine's "
                         "load (for comparing two versions)")
    ap.add_argument("--temporal", default="online", choices=["off", "online", "offline"],
                    help="temporal labelling (default online, as `run`)")
    ap.add_argument("--step", type=int, default=15, help="azimuth step, degrees (default 15)")
    ap.add_argument("--widen", type=float, default=DEFAULT_WIDEN,
                    help=f"labelling's covariance widening factor (default {DEFAULT_WIDEN:g}, run's; 1: the "
                    "fitted models)")
    ap.add_argument("--no-extras", action="store_true", help="skip the same-person and scale sections")
    ap.add_argument("--extras-only", action="store_true", help="only the same-person and scale sections")
    ap.add_argument("--scale-walkers", default="1,2,3,4,5",
                    help="seeds of the synthetic walkers the scale section renders (default 1,2,3,4,5; 1 is the "
                    "walker of the leave-one-out tables)")
    ap.add_argument("--report", nargs="+", default=None, metavar="JSON",
                    help="only print the tables of earlier runs' JSON files, merged")
    ap.add_argument("--name", default=None, help="JSON file name (default generalize.json)")
    ap.add_argument("--each-frame-views", action="store_true",
                    help="train the leave-one-out (or --oracle) models with each azimuth relative to every frame's "
                    "facing rather than the first frame's (biomotion.camera.project_turned), so that a subject who "
                    "turns trains the asked-for view in every frame")
    ap.add_argument("--floor", action="store_true",
                    help="only print the lowest label error any labelling of each clip's candidates can reach "
                    "(module docstring); implies --no-extras")
    ap.add_argument("--oracle", action="store_true",
                    help="train each subject's model on its own motion (the test clip's file included) instead of "
                    "everyone else's: the bound of this model family (module docstring); implies --no-extras")
    ap.add_argument("--postures", action=argparse.BooleanOptionalAction, default=True,
                    help="add the three arm-posture components to each leave-one-out model (default: on)")
    ap.add_argument("--train-sources", default="both", choices=["both", "all", "asf"],
                    help="whose motion trains the leave-one-out models: 'both' (default), a mixture of two "
                    "components chosen per window by likelihood as view components are, one trained on 'all' "
                    "other subjects and one on 'asf', the default model's sources (the CMU ASF/AMC subjects and "
                    "the synthetic walkers); or one of the two alone. The camera-motion and scale sections "
                    "train on 'all' unless 'asf' is given")
    args = ap.parse_args()
    if args.oracle and args.extras_only:
        ap.error("--oracle labels the leave-one-out clips; it cannot go with --extras-only")
    if args.oracle and args.train_sources == "asf":
        ap.error("--oracle trains each subject on its own motion; --train-sources asf would leave some out")
    if args.floor and args.extras_only:
        ap.error("--floor reads the leave-one-out clips; it cannot go with --extras-only")
    args.no_extras = args.no_extras or args.oracle or args.floor
    if args.report:
        rows = [r for f in args.report for r in json.loads(Path(f).read_text())]
        azs = sorted({r["azimuth"] for r in rows if "azimuth" in r and r.get("model") in ("loso", "default", "oracle")})
        for mirror in (False, True):
            for mod_all in (False, True):
                for model_name in ("loso", "default", "oracle"):
                    table(rows, model_name, azs, SETTINGS, args.max_nodes, mod_all=mod_all, mirror=mirror)
        for r in rows:
            if r.get("model") in ("same-person", "same-person-segments", "scale"):
                print(r)
        return

    from biomotion.body import get_graph
    from biomotion.label import compile_model, fit_model
    from biomotion.label.default import find_mocap
    from biomotion.label.run import label_candidates, training_truths
    from biomotion.motion import synthesize
    from biomotion.motion.augment import augment_motions
    from biomotion.tracks import Candidates, Truth

    mocap = find_mocap()
    if mocap is None:
        sys.exit("no motion-capture folder: set BIOMOTION_MOCAP=DIR (a folder holding cmu/ and bandai-namco-1/)")
    subs = subjects(mocap)
    azimuths = list(range(0, 181, args.step))
    frames = args.frames or 120
    if args.quick:
        azimuths, frames = [0, 45, 90, 135, 180], args.frames or 60
        subs = {k: subs[k] for k in ("cmu35", "cmu16", "cmu131", "bandai", "cmu02") if k in subs}
    chosen = args.subjects.split(",") if args.subjects else None  # held out in turn (all others train)
    t0 = time.perf_counter()
    motions = {name: [load(f) for f in files] for name, files in subs.items()}
    motions["synthetic"] = [synthesize("walk", seed=1, n_frames=max(frames, 300))]
    synth_train = [synthesize("walk", seed=s, n_frames=300) for s in range(101, 109)]
    aug = {name: augment_motions(ms, copies=2, seed=i) for i, (name, ms) in enumerate(motions.items())}
    synth_aug = augment_motions(synth_train, copies=2, seed=99)
    groups, asf_aug = component_groups(motions, subs, aug, synth_train, synth_aug, train_sources=args.train_sources,
                                       postures=args.postures)
    train_aug = groups[0][0]  # the camera-motion and scale sections train one model
    what = {"all": "every other subject", "asf": f"the other ASF/AMC and synthetic subjects ({', '.join(asf_aug)})",
            "both": f"a mixture of two: every other subject, and the other ASF/AMC and synthetic subjects "
                    f"({', '.join(asf_aug)})"}[args.train_sources]
    if args.postures:
        what += "; plus three arm-posture components (every other subject with the left, the right or both arms held in seeded postures)"
    print(f"{len(motions)} subjects ({', '.join(motions)}); loaded and augmented in {time.perf_counter() - t0:.0f} s; "
          f"clips of {frames} frames at 60 Hz; azimuths {azimuths}; leave-one-out models trained on {what}",
          flush=True)

    def save(rows):
        out_dir = Path(args.out)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / (args.name or ("generalize-quick.json" if args.quick else "generalize.json"))).write_text(
            json.dumps(rows, indent=1, default=float))

    results = []
    if not args.extras_only:
        # ---- test videos, rendered and detected in worker processes
        settings = SETTINGS
        jobs = []
        held_out = [n for n in motions if chosen is None or n in chosen]
        for name in held_out:
            c = clip(motions[name][0], frames)
            for az in azimuths:
                for cam_name, follow, ppm, size in settings:
                    jobs.append(((name, az, cam_name, ppm), c, az, follow, ppm, size))
        videos = {}
        # v2: seeds from crc32 of the clip key; v3: with tracks; v4: cluster fit; v5: the tracker's
        # gates grown with the markers' size; v6: split blobs refitted with a radius per disc; v7: the
        # synthetic walker's foot marker on the toe base
        cache = Path(args.out) / f"videos-{frames}-v7.pkl"
        if cache.exists():  # rendered and detected videos of an earlier run with the same clips
            import pickle

            with open(cache, "rb") as fh:
                videos = {k: (Candidates(*fr), Truth(*tr)) for k, (fr, tr) in pickle.load(fh).items()}
        todo = [j for j in jobs if j[0] not in videos]
        t0 = time.perf_counter()
        with mp.get_context("spawn").Pool(args.workers) as pool:
            for i, (key, fr, tr) in enumerate(pool.imap_unordered(render_and_detect, todo, chunksize=2)):
                videos[key] = (Candidates(*fr), Truth(*tr))
                if (i + 1) % 50 == 0:
                    print(f"  rendered and detected {i + 1}/{len(jobs)} videos ({time.perf_counter() - t0:.0f} s)",
                          flush=True)
        print(f"rendered and detected {len(todo)} videos in {time.perf_counter() - t0:.0f} s "
              f"({len(jobs) - len(todo)} from {cache})", flush=True)
        if todo:
            import pickle

            Path(args.out).mkdir(parents=True, exist_ok=True)
            with open(cache, "wb") as fh:
                pickle.dump({k: ((c.frames, c.tracks), (t.xy, t.v, t.visible)) for k, (c, t) in videos.items()}, fh)

        if args.floor:
            floor_tables(videos, held_out, azimuths, settings)
            return

        # ---- leave one subject out: one held-out subject per task, in worker processes
        t0 = time.perf_counter()
        tasks = [(name, {k: v for k, v in videos.items() if k[0] == name}) for name in held_out]
        init = (groups, azimuths, args.max_nodes, args.temporal, args.widen, args.time_budget, args.oracle,
                args.each_frame_views)
        with mp.get_context("spawn").Pool(args.workers, initializer=_loso_init, initargs=init) as pool:
            for name, rows in pool.imap_unordered(_loso_subject, tasks):
                results += rows
                mine = [r for r in rows if r["model"] in ("loso", "oracle")]
                print(f"  {name}: done ({time.perf_counter() - t0:.0f} s); mean error "
                      f"{np.mean([score(r, r['azimuth']) for r in mine]):.2%}", flush=True)
        order = {n: i for i, n in enumerate(held_out)}
        results.sort(key=lambda r: (order[r["subject"]], r["azimuth"], r["camera"], r["px_per_m"], r["model"]))

        for mirror in (False, True):
            for mod_all in (False, True):
                for model_name in ("loso", "default", "oracle"):
                    table(results, model_name, azimuths, settings, args.max_nodes, mod_all=mod_all, mirror=mirror)
        save(results)

    # ---- the paper's setting: same person (Bandai actor), same view, clean projections
    graph = get_graph("a")
    if "bandai" in subs and not args.no_extras:
        files = subs["bandai"]
        tr_files = [f for f in files if "_walk_" in f.name and f.name.endswith("_001.bvh")]
        te_files = [f for f in files if "_walk_" in f.name and f.name.endswith("_002.bvh")]
        loaded = dict(zip(files, motions["bandai"]))  # loaded above, file by file
        for kind in ("paper", "relative"):
            model = fit_model(training_truths([loaded[f] for f in tr_files], [40, 45, 50]), graph, features=kind)
            cm = compile_model(model)
            errs, n = [], []
            for i, f in enumerate(te_files):
                r = label_clean(cm, loaded[f], seed=i, max_nodes=args.max_nodes, widen=args.widen)
                errs.append(r["label_error"])
                n.append(r["frames"])
            print(f"\nsame person, same view (Bandai: {len(tr_files)} walks train, {len(te_files)} others test, "
                  f"azimuth 45, clean projections), {kind} features: label error "
                  f"{np.average(errs, weights=n):.3%}")
            # per walk: where the error is (a test walk whose arms move unlike its training walk's)
            print("  per test walk: " + ", ".join(f"{f.stem.split('_')[2]} {e:.2%} ({k} frames)"
                                                    for f, e, k in zip(te_files, errs, n)))
            results.append({"model": "same-person", "features": kind, "label_error": float(np.average(errs, weights=n)),
                            "per_walk": {f.name: float(e) for f, e in zip(te_files, errs)}})

        # the paper's own protocol (its Table 2: each sequence cut into segments, a segment labelled by
        # a model trained on the others): every one of the actor's walks cut into four segments, and
        # segment k of every walk labelled by a model trained on the other three segments of every
        # walk, so the same person and the same motions, on frames no model was trained on
        walks = [loaded[f] for f in tr_files + te_files]
        n_seg = 4
        for kind in ("paper", "relative"):
            errs, ferrs, n = [], [], []
            for k in range(n_seg):
                train_segs = [segment(w, i, n_seg) for w in walks for i in range(n_seg) if i != k]
                cm = compile_model(fit_model(training_truths(train_segs, [40, 45, 50]), graph, features=kind))
                for j, w in enumerate(walks):
                    r = label_clean(cm, segment(w, k, n_seg), seed=1000 * k + j, max_nodes=args.max_nodes,
                                    widen=args.widen)
                    errs.append(r["label_error"])
                    ferrs.append(r["frame_error"])
                    n.append(r["frames"])
            print(f"same person, same motions (the paper's protocol: each of the {len(walks)} walks cut into "
                  f"{n_seg} segments, segment k of every walk labelled by a model trained on the other "
                  f"segments of every walk; azimuth 45, clean projections), {kind} features: label error "
                  f"{np.average(errs, weights=n):.3%}, frame error {np.average(ferrs, weights=n):.2%} "
                  f"({sum(n)} frames; worst segment {max(errs):.2%})")
            results.append({"model": "same-person-segments", "features": kind,
                            "label_error": float(np.average(errs, weights=n)),
                            "frame_error": float(np.average(ferrs, weights=n))})

    # ---- camera motion: each subject's clip with a static and a following camera, rendered with
    # the same seed and image size (the same background, noise and distractors in the image:
    # only the person's path across it differs), labelled by its leave-one-out model at 45
    # degrees with the search bounded by DP runs only (no time budget: the same labels on any
    # machine), so that the difference is the camera's alone
    if not args.no_extras:
        camera_motion(motions, train_aug, synth_aug, frames, args, results)

    # ---- scale: a model at 200 px/m, videos at 80 / 200 / 500 px/m (synthetic walkers, from pixels)
    if args.no_extras:
        out = []
    from biomotion.pipeline.evaluate import evaluate_labels

    train = synth_aug + [m for name, ms in train_aug.items() if name != "synthetic" for m in ms]
    cm = compile_model(fit_model(training_truths(train, [35, 45, 55], px_per_m=200, dropout=0.02), graph,
                                 features="relative"))
    walkers = [int(w) for w in args.scale_walkers.split(",")]
    tests = {w: clip(motions["synthetic"][0] if w == 1 else synthesize("walk", seed=w, n_frames=max(frames, 300)),
                     max(frames, 120)) for w in walkers}
    # walker 1 keeps the render seed of the section's first version (from the key); the others 1000 + seed
    jobs = [((ppm, follow, w), tests[w], 45, follow, ppm, size,
             zlib.crc32(repr((ppm, follow)).encode()) % 1000 if w == 1 else 1000 + w)
            for w in walkers for ppm, size in ((80, (640, 480)), (200, (640, 480)), (500, (1280, 960)))
            for follow in (True, False)]
    if not args.no_extras:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            out = list(pool.imap_unordered(render_and_detect, jobs))
    # the same videos labelled by a model trained at their own px/m (the scale known): what of the
    # error is the scale invariance's, and what the video's (a larger person in the same image
    # meets more of the distractors)
    native = {ppm: compile_model(fit_model(training_truths(train, [35, 45, 55], px_per_m=ppm, dropout=0.02), graph,
                                           features="relative")) for ppm in (80, 500)} if out else {}
    if out:
        beside = "; beside it a model trained at the video's own px/m, the scale known" if native else ""
        print(f"\nscale: model at 200 px/m, synthetic walkers {walkers} (never trained on), azimuth 45, from pixels"
              f"{beside}")
    rows = []
    for key, fr, tr in sorted(out, key=lambda x: (x[0][2], x[0][0], x[0][1])):
        ppm, follow, w = key
        lab, st = label_candidates(cm, Candidates(*fr), allow_missing=True, scale="auto", max_nodes=args.max_nodes,
                                   time_budget=None, temporal=args.temporal, widen=args.widen)  # DP runs only
        r = evaluate(lab, Truth(*tr))
        # the radius of a correct label as large, relative to the person, as 3 px at 200 px/m
        rs = evaluate_labels(lab, Truth(*tr), radius=3.0 * ppm / 200)
        own = ""
        row = {"model": "scale", "walker": w, "px_per_m": ppm, "camera": "follow" if follow else "static",
               "label_error": r["label_error"], "label_error_scaled_radius": rs["label_error"],
               "label_error_hidden_found": r["label_error_hidden_found"], "scale": st.scale_median}
        if ppm in native:
            lab_n, _ = label_candidates(native[ppm], Candidates(*fr), allow_missing=True, scale=1.0,
                                        max_nodes=args.max_nodes, time_budget=None, temporal=args.temporal,
                                        widen=args.widen)
            row["label_error_native"] = evaluate(lab_n, Truth(*tr))["label_error"]
            own = f"; model at {ppm} px/m: {row['label_error_native']:.2%}"
        print(f"  walker {w}, {ppm} px/m, {'following' if follow else 'static'} camera: label error "
              f"{r['label_error']:.2%}, frame error {r['frame_error']:.2%}; within {3.0 * ppm / 200:g} px: "
              f"{rs['label_error']:.2%}, {rs['frame_error']:.2%}; hidden parts labelled where they are "
              f"counted right: {r['label_error_hidden_found']:.2%}; scale estimated x{st.scale_median:.3f} "
              f"(true x{ppm / 200:.3f}){own}", flush=True)
        rows.append(row)
    results.extend(rows)
    if len(walkers) > 1 and rows:
        print(f"  mean over the {len(walkers)} walkers:")
        for ppm in (80, 200, 500):
            for cam in ("static", "follow"):
                sel = [r for r in rows if r["px_per_m"] == ppm and r["camera"] == cam]
                own = (f"; model at {ppm} px/m: {np.mean([r['label_error_native'] for r in sel]):.2%}"
                       if sel and "label_error_native" in sel[0] else "")
                print(f"    {ppm} px/m, {cam}: label error {np.mean([r['label_error'] for r in sel]):.2%} "
                      f"(worst {max(r['label_error'] for r in sel):.2%}), within {3.0 * ppm / 200:g} px "
                      f"{np.mean([r['label_error_scaled_radius'] for r in sel]):.2%}, hidden found counted right "
                      f"{np.mean([r['label_error_hidden_found'] for r in sel]):.2%}{own}")

    save(results)


if __name__ == "__main__":
    main()
