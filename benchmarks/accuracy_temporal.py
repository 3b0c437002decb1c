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

Usage: python benchmarks/accuracy_temporal.py [--seeds 41,42] [--styles walk,happy-walk,dance] [--gates 5,0]
"""

from __future__ import annotations

import argparse
import tempfile
import time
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
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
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
