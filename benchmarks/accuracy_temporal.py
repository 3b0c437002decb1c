"""Temporal labeller accuracy: per-frame labelling against the online and offline track priors.

For each style and seed: render a 600-frame synthetic video from pixels (noise σ 10, texture,
10 distractors; relative azimuth 45°, 200 px/m, following camera), detect, and label it with a
model trained on seeds 11–22 of the same style at azimuths 40–50° (graph a, missing parts
allowed): `label_candidates(..., temporal="off" | "online" | "offline")`, default
`TemporalSettings`. The settings were chosen on seed 31; report other seeds.

Each video is detected once for each ``--gates`` value (`TrackParams.predict_gate_px`: the
constant-velocity links; 0 is Lucas-Kanade and nearest neighbour alone), so the detectors are
compared on the same pixels in one run. ``vel>2`` is the share of visible markers whose
nearest candidate (within 1.5 px) has a velocity more than 2 px/frame from the truth.
"hidden found" is the error that also accepts a hidden part labelled where it is
(`evaluate_labels`' ``*_hidden_found``).

The gate (5 px) was chosen on walks and happy walks of seeds 31 and 32.

``--recovery``: the issue's two recovery checks, from pixels, instead. Each seed's walk
(``--frames`` frames, the same model and video settings, and 5% of the markers dropped at random
by the renderer) is rendered with its left elbow and wrist not drawn in frames 100–129 (a
30-frame full occlusion of one arm); the frames until both are labelled right again, and stay
right for a second frame, are counted after the arm reappears. Then the first 30 frames of the
clean video's candidates get 30 spurious points each (as `biomotion.corrupt` makes them: uniform
over the body's bounding box enlarged by a quarter, moving with the velocities of body parts, new
points on new tracks every frame), and the label error over the rest of the video is compared
with the clean start's.

Usage: python benchmarks/accuracy_temporal.py [--seeds 41,42] [--styles walk,happy-walk,dance] [--gates 5,0]
       python benchmarks/accuracy_temporal.py --recovery [--seeds 41,42]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from biomotion.body import GRAPH_A
from biomotion.camera import subject_camera
from biomotion.detect import TrackParams, detect_video
from biomotion.label import compile_model, fit_model
from biomotion.label.run import label_candidates, training_truths
from biomotion.motion import synthesize
from biomotion.pipeline.evaluate import evaluate_labels
from biomotion.render.synth import SynthSettings, SyntheticVideo, write_synthetic_video
from biomotion.video import read_video_frames


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="41,42")
    ap.add_argument("--styles", default="walk,happy-walk")
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--gates", default="5,0", help="predict_gate_px values of the detectors compared")
    ap.add_argument("--recovery", action="store_true", help="the arm-occlusion and bad-start checks instead")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    if args.recovery:
        return recovery([int(s) for s in args.seeds.split(",")], args.frames, tmp)
    print(f"{'style':10s} {'seed':>4s} {'gate':>4s} {'vel>2':>6s} {'mode':8s} {'label':>7s} {'frame':>7s} "
          f"{'label L/R':>9s} {'frame L/R':>9s} {'label hf':>8s} {'frame hf':>8s} {'relabelled':>10s} {'seconds':>8s}")
    for style in args.styles.split(","):
        train = [synthesize(style, seed=s, n_frames=300) for s in range(11, 23)]
        cm = compile_model(fit_model(training_truths(train, [40, 45, 50], px_per_m=200, dropout=0.02), GRAPH_A))
        for seed in (int(s) for s in args.seeds.split(",")):
            motion = synthesize(style, seed=seed, n_frames=args.frames)
            cam, _ = subject_camera(motion, azimuth=45, px_per_m=200, follow=True)
            video = SyntheticVideo(motion, cam, SynthSettings(noise=10, texture=True, distractors=10, seed=seed))
            path = tmp / f"{style}-{seed}.mp4"
            write_synthetic_video(video, path, progress=False)
            for gate in (float(g) for g in args.gates.split(",")):
                cands, _ = detect_video(read_video_frames(path), track=TrackParams(predict_gate_px=gate))
                bad_v = _velocity_misses(cands, video.truth)
                for mode in ("off", "online", "offline"):
                    t0 = time.perf_counter()
                    labels, st = label_candidates(cm, cands, allow_missing=True, temporal=mode)
                    dt = time.perf_counter() - t0
                    r = evaluate_labels(labels, video.truth)
                    print(f"{style:10s} {seed:>4d} {gate:>4g} {bad_v:>6.2%} {mode:8s} {r['label_error']:>7.2%} "
                          f"{r['frame_error']:>7.2%} {r['label_error_mod_swap']:>9.2%} {r['frame_error_mod_swap']:>9.2%} "
                          f"{r['label_error_hidden_found']:>8.2%} {r['frame_error_hidden_found']:>8.2%} "
                          f"{st.temporal_resolved:>10d} {dt:>8.2f}", flush=True)


def recovery(seeds: list, frames: int, tmp: Path) -> None:
    """The arm-occlusion and bad-start checks from pixels (module docstring, ``--recovery``)."""
    from biomotion.body import PART_INDEX
    from biomotion.corrupt import corrupt
    from biomotion.tracks import Candidates, Labels, Truth

    train = [synthesize("walk", seed=s, n_frames=300) for s in range(11, 23)]
    cm = compile_model(fit_model(training_truths(train, [40, 45, 50], px_per_m=200, dropout=0.02), GRAPH_A))
    arm = [PART_INDEX[p] for p in ("left_elbow", "left_wrist")]
    hide = slice(100, 130)
    print(f"recovery checks, walks of {frames} frames from pixels (noise 10, texture, 10 distractors, 5% of the "
          "markers dropped), azimuth 45, missing parts allowed")
    for seed in seeds:
        motion = synthesize("walk", seed=seed, n_frames=frames)
        cam, _ = subject_camera(motion, azimuth=45, px_per_m=200, follow=True)
        pos = motion.positions.copy()
        pos[hide, arm] = np.nan  # the arm is not drawn: hidden in the truth too
        hidden = replace(motion, positions=pos)
        settings = SynthSettings(noise=10, texture=True, distractors=10, dropout=0.05, seed=seed)
        for name, mot in (("clean", motion), ("arm hidden 100-129", hidden)):
            video = SyntheticVideo(mot, cam, settings)
            path = tmp / f"rec-{seed}-{len(name)}.mp4"
            write_synthetic_video(video, path, progress=False)
            cands, _ = detect_video(read_video_frames(path))
            truth = video.truth
            if name == "clean":
                # clutter as `corrupt` makes it: uniform over the body's box enlarged by a quarter, with
                # the velocities of body parts, new points (and tracks) every frame
                fake, src, _ = corrupt(truth, spurious=30, jitter=0.5, seed=seed)
                extra = [fake.frames[t][src[t, :len(fake.frames[t])] == -1] for t in range(30)]
                noisy = [np.concatenate([c, extra[t]]) if t < 30 else c for t, c in enumerate(cands.frames)]
                tracks = [np.concatenate([tr, 10 ** 6 + 30 * t + np.arange(len(extra[t]))]) if t < 30 else tr
                          for t, tr in enumerate(cands.tracks)]
                bad = Candidates(noisy, tracks)
                line = []
                for mode in ("off", "online", "offline"):
                    errs = {}
                    for which, c in (("clean", cands), ("bad", bad)):
                        lab, _ = label_candidates(cm, c, allow_missing=True, temporal=mode)
                        for part in (slice(0, 30), slice(30, None)):
                            sub = Truth(truth.xy[part], truth.v[part], truth.visible[part])
                            errs[which, part.start] = evaluate_labels(
                                Labels(lab.candidate[part], lab.values[part], labelled=lab.labelled), sub)["label_error"]
                    line.append(f"{mode} {errs['clean', 30]:.2%} -> {errs['bad', 30]:.2%} (frames 0-29: "
                                f"{errs['clean', 0]:.2%} -> {errs['bad', 0]:.2%})")
                print(f"  seed {seed}, bad start (30 spurious points in each of frames 0-29), label error over "
                      f"frames 30-{frames - 1}, clean start -> bad start: " + ", ".join(line), flush=True)
            else:
                line = []
                for mode in ("off", "online", "offline"):
                    lab, _ = label_candidates(cm, cands, allow_missing=True, temporal=mode)
                    back = []
                    for n in arm:
                        d = np.hypot(*(lab.values[hide.stop:, n, :2] - truth.xy[hide.stop:, n]).T)
                        ok = (d <= 3) | (~truth.visible[hide.stop:, n] & (lab.candidate[hide.stop:, n] < 0))
                        back.append(int(np.argmax(ok & np.r_[ok[1:], True])) if ok.any() else len(ok))
                    line.append(f"{mode} {max(back)}")
                print(f"  seed {seed}, left arm hidden in frames 100-129: frames after it reappears until both "
                      "its parts are right (two frames running): " + ", ".join(line), flush=True)


def _velocity_misses(cands, truth, *, near_px: float = 1.5, off_px: float = 2.0) -> float:
    """Share of visible markers whose nearest candidate (within ``near_px``) has a velocity more
    than ``off_px`` px/frame from the truth's."""
    bad = n = 0
    for t, c in enumerate(cands.frames):
        vis = np.flatnonzero(truth.visible[t])
        if not len(c) or not len(vis):
            continue
        d = np.linalg.norm(c[:, None, :2] - truth.xy[t, vis][None], axis=-1)
        i = d.argmin(0)
        ok = d[i, np.arange(len(vis))] <= near_px
        n += int(ok.sum())
        bad += int((np.linalg.norm(c[i[ok], 2:] - truth.v[t, vis[ok]], axis=1) > off_px).sum())
    return bad / n if n else float("nan")

if __name__ == "__main__":
    main()
