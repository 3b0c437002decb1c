"""Temporal labeller accuracy: per-frame labelling against the online and offline track priors.

For each style and seed: render a 600-frame synthetic video from pixels (noise σ 10, texture,
10 distractors; relative azimuth 45°, 200 px/m, following camera), detect, and label it with a
model trained on seeds 11–22 of the same style at azimuths 40–50° (graph a, missing parts
allowed): `label_candidates(..., temporal="off" | "online" | "offline")`, default
`TemporalSettings`. The settings were chosen on seed 31; report other seeds.

Usage: python benchmarks/accuracy_temporal.py [--seeds 41,42] [--styles walk,happy-walk,dance]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from biomotion.body import GRAPH_A
from biomotion.camera import subject_camera
from biomotion.detect import detect_video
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
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    print(f"{'style':10s} {'seed':>4s} {'mode':8s} {'label':>7s} {'frame':>7s} {'label L/R':>9s} {'frame L/R':>9s} "
          f"{'relabelled':>10s} {'seconds':>8s}")
    for style in args.styles.split(","):
        train = [synthesize(style, seed=s, n_frames=300) for s in range(11, 23)]
        cm = compile_model(fit_model(training_truths(train, [40, 45, 50], px_per_m=200, dropout=0.02), GRAPH_A))
        for seed in (int(s) for s in args.seeds.split(",")):
            motion = synthesize(style, seed=seed, n_frames=args.frames)
            cam, _ = subject_camera(motion, azimuth=45, px_per_m=200, follow=True)
            video = SyntheticVideo(motion, cam, SynthSettings(noise=10, texture=True, distractors=10, seed=seed))
            path = tmp / f"{style}-{seed}.mp4"
            write_synthetic_video(video, path, progress=False)
            cands, _ = detect_video(read_video_frames(path))
            for mode in ("off", "online", "offline"):
                t0 = time.perf_counter()
                labels, st = label_candidates(cm, cands, allow_missing=True, temporal=mode)
                dt = time.perf_counter() - t0
                r = evaluate_labels(labels, video.truth)
                print(f"{style:10s} {seed:>4d} {mode:8s} {r['label_error']:>7.2%} {r['frame_error']:>7.2%} "
                      f"{r['label_error_mod_swap']:>9.2%} {r['frame_error_mod_swap']:>9.2%} "
                      f"{st.temporal_resolved:>10d} {dt:>8.2f}", flush=True)


if __name__ == "__main__":
    main()
