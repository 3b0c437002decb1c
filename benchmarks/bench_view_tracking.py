"""View and scale tracking against a full search of every window (`biomotion.label.scale`).

Renders a synthetic walk (seed 7, subject-relative azimuth 60, following camera, 200 px/m,
640×480, noise 4, 4 distractors), detects its candidates once, then labels them with the
default 12-view model and ``--scale auto``, median of --repeats, in this one run:
  * full search   — every 240-frame window searched over all components and the whole scale grid;
  * tracking      — the first window in full, each later one near the previous answer (the default).
Prints the labelling time, frames per second, the speed-up, and the label error of both.

Usage: python benchmarks/bench_view_tracking.py [--frames 1200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from biomotion.camera import OrthoCamera
from biomotion.detect import detect_video
from biomotion.label import compile_model
from biomotion.label.default import default_model_path
from biomotion.label.mixture import load_labeller
from biomotion.label.run import label_candidates
from biomotion.label.scale import ScaleSearch
from biomotion.motion import synthesize
from biomotion.pipeline.evaluate import evaluate_labels
from biomotion.render.synth import SynthSettings, SyntheticVideo, write_synthetic_video
from biomotion.video import read_video_frames


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=1200)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "walk.mp4"
        synth = SyntheticVideo(synthesize("walk", seed=7, n_frames=args.frames),
                               OrthoCamera(azimuth=60, px_per_m=200, follow=True),
                               SynthSettings(noise=4, distractors=4, seed=7))
        write_synthetic_video(synth, video, progress=False)
        cands, _ = detect_video(read_video_frames(video))
    mix = load_labeller(default_model_path())
    cms = [compile_model(m) for m in mix.models]
    rows = {}
    for name, search in (("full search", ScaleSearch(track=False)), ("tracking", ScaleSearch())):
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            labels, stats = label_candidates(cms, cands, allow_missing=True, scale="auto", search=search,
                                             view_azimuths=mix.azimuths)
            times.append(time.perf_counter() - t0)
        rows[name] = (statistics.median(times), evaluate_labels(labels, synth.truth)["label_error"], stats)
    print(f"{args.frames} frames, {cands.counts().mean():.1f} candidates a frame, default 12-view model, "
          f"scale auto; median of {args.repeats}")
    print(f"{'search':14s} {'seconds':>8s} {'frames/s':>9s} {'label error':>12s}  views / scales per window")
    for name, (sec, err, st) in rows.items():
        print(f"{name:14s} {sec:8.2f} {args.frames / sec:9.0f} {err:12.2%}  {st.views} / "
              f"{[round(s, 3) for s in st.scales]}")
    print(f"speed-up of tracking: {rows['full search'][0] / rows['tracking'][0]:.2f}x")


if __name__ == "__main__":
    main()
