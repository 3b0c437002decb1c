"""End-to-end throughput: `biomotion run` beside bare decoding of the same video, and `batch` scaling.

Renders a 640×480 synthetic walk (mp4v, noise σ 4, 4 distractors; about 20 candidates a
frame) once, then times, median of --repeats, in this one run:
  * bare decode      — every frame read and turned grey (`biomotion.video.read_video_frames`);
  * run, no overlay  — `run_video(..., overlay=False)`: decode, detect, track, label (default
                       model: the 12-view mixture, scale search), write the CSVs and run.json;
  * run, overlay     — the same, also drawing and encoding overlay.mp4;
  * two variants of the run without overlay, for what they cost: the temporal labeller off
    (``temporal="off"``; `run`'s default is online), and Lucas-Kanade for every candidate
    (``TrackParams(predict_gate_px=0)``: no constant-velocity links);
and then `batch` over --files copies of a shorter video with 1 and with 2 local worker
processes (wall time of a `biomotion batch` command, each in a fresh process as a user runs
it: interpreter and worker start-up included; 1 and 2 workers alternated, median of
--repeats), reporting the speed-up.

Targets (issue "End to end"): run without overlay ≥ 300 frames/s and within 2× of bare decode;
batch with 2 workers ≥ 1.8× faster than with 1.

Usage: python benchmarks/bench_pipeline.py [--frames 600] [--repeats 3] [--files 4] [--batch-frames 300]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from biomotion.camera import OrthoCamera
from biomotion.detect import TrackParams
from biomotion.motion import synthesize
from biomotion.pipeline.run import run_video
from biomotion.render.synth import SynthSettings, SyntheticVideo, write_synthetic_video
from biomotion.video import read_video_frames


def _render(path: Path, frames: int, seed: int) -> None:
    motion = synthesize("walk", seed=seed, n_frames=frames)
    video = SyntheticVideo(motion, OrthoCamera(azimuth=60, px_per_m=200, follow=True),
                           SynthSettings(noise=4, distractors=4, seed=seed))
    write_synthetic_video(video, path, progress=False)


def _timed(fn, repeats: int) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--files", type=int, default=4)
    ap.add_argument("--batch-frames", type=int, default=300)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    try:
        video = tmp / "walk.mp4"
        _render(video, args.frames, seed=7)
        n = args.frames
        dec = _timed(lambda: sum(1 for _ in read_video_frames(video)), args.repeats)
        plain = _timed(lambda: run_video(video, tmp / "plain", overlay=False, allow_missing=True), args.repeats)
        over = _timed(lambda: run_video(video, tmp / "overlay", overlay=True, allow_missing=True), args.repeats)
        no_temporal = _timed(lambda: run_video(video, tmp / "off", overlay=False, allow_missing=True, temporal="off"),
                             args.repeats)
        lk_only = _timed(lambda: run_video(video, tmp / "lk", overlay=False, allow_missing=True,
                                           track=TrackParams(predict_gate_px=0)), args.repeats)
        rec = run_video(video, tmp / "plain", overlay=False, allow_missing=True)
        print(f"{n} frames 640x480 mp4v, {rec['label']['mean_candidates']:.1f} candidates a frame, "
              f"label error {rec['eval']['label_error']:.2%}; median of {args.repeats}")
        print(f"{'stage':22s} {'seconds':>8s} {'frames/s':>9s} {'x decode time':>14s}")
        for name, s in (("bare decode", dec), ("run, no overlay", plain), ("run, overlay", over),
                        ("  temporal off", no_temporal), ("  Lucas-Kanade only", lk_only)):
            print(f"{name:22s} {s:8.2f} {n / s:9.0f} {s / dec:14.2f}")
        busy = rec["timings"]
        print(f"busy time in the run without overlay: detect {busy['detect_busy_s']:.2f} s, track "
              f"{busy['track_busy_s']:.2f} s, label {busy['label_busy_s']:.2f} s (of {busy['seconds']:.2f} s wall)")

        vids = tmp / "batch-in"
        vids.mkdir()
        for i in range(args.files):
            _render(vids / f"w{i}.mp4", args.batch_frames, seed=20 + i)
        walls: dict = {1: [], 2: []}
        for _ in range(args.repeats):  # alternating, each a fresh `biomotion batch` process, as a user runs it
            for workers in (1, 2):
                out = tmp / f"batch{workers}"
                shutil.rmtree(out, ignore_errors=True)
                cmd = [sys.executable, "-c", "from biomotion.pipeline.cli import console_main; console_main()",
                       "batch", str(vids), "--out", str(out), "--workers", str(workers), "--no-overlay",
                       "--allow-missing"]
                t0 = time.perf_counter()
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
                walls[workers].append(time.perf_counter() - t0)
                rows = json.loads((out / "summary.json").read_text())["files"]
                assert all(r["status"] == "done" for r in rows), rows
        walls = {w: statistics.median(v) for w, v in walls.items()}
        total = args.files * args.batch_frames
        print(f"batch of {args.files} files x {args.batch_frames} frames, no overlay: 1 worker {walls[1]:.2f} s "
              f"({total / walls[1]:.0f} frames/s), 2 workers {walls[2]:.2f} s ({total / walls[2]:.0f} frames/s); "
              f"speed-up {walls[1] / walls[2]:.2f}x")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
