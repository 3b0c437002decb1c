"""Detection throughput and accuracy: decode + detect + track beside bare decode, same run.

Renders a 640×480 synthetic video once per codec (lossless FFV1 .mkv and lossy mp4v .mp4;
noise σ 10, texture, 10 distractors), then times, median of --repeats:
  * bare decode          — reading every frame (cv2.VideoCapture + grey conversion);
  * detect + track alone — on frames already decoded in memory;
  * whole                — decode (on a reader thread) + detect + track, as `biomotion detect`;
and reports recall / position / velocity error for both codecs (the mp4v − FFV1 difference).
detect_video runs blob detection on a background thread ahead of the tracking (--single-thread
turns that off, to see the one-core cost).

Usage: python benchmarks/bench_detect.py [--frames 300] [--repeats 3] [--clean]
                                         [--style walk] [--seed 3] [--single-thread] [--no-fit-clusters]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from biomotion.camera import OrthoCamera
from biomotion.detect import BlobParams, detect_video
from biomotion.motion import synthesize
from biomotion.pipeline.evaluate import evaluate_detections
from biomotion.render.synth import SynthSettings, SyntheticVideo, write_synthetic_video
from biomotion.video import read_video_frames


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--clean", action="store_true", help="no noise, texture or distractors")
    ap.add_argument("--style", default="walk")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--single-thread", action="store_true")
    ap.add_argument("--fit-clusters", action=argparse.BooleanOptionalAction, default=BlobParams().cluster_fit,
                    help="as `biomotion detect --fit-clusters` (default on; --no-fit-clusters to compare)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    motion = synthesize(args.style, seed=args.seed, n_frames=args.frames)
    cam = OrthoCamera(azimuth=45, px_per_m=200, follow=True)
    settings = SynthSettings(seed=args.seed) if args.clean else \
        SynthSettings(noise=10, texture=True, distractors=10, seed=args.seed)
    threaded = not args.single_thread
    blob = BlobParams(cluster_fit=args.fit_clusters)
    print(f"{args.frames} frames 640x480, {args.style} seed {args.seed}, "
          f"{'clean' if args.clean else 'noise 10, texture, 10 distractors'}, "
          f"{'threaded' if threaded else 'single thread'}{', cluster fit' if args.fit_clusters else ', no cluster fit'}")
    print(f"{'codec':6s} {'decode fps':>10s} {'detect+track fps':>17s} {'whole fps':>10s} {'whole/decode':>13s} "
          f"{'recall':>8s} {'pos med':>8s} {'pos p95':>8s} {'vel med':>8s} {'spur/fr':>8s} {'merged':>7s}")
    for ext in (".mkv", ".mp4"):
        video = SyntheticVideo(motion, cam, settings)
        path = tmp / f"v{ext}"
        write_synthetic_video(video, path, progress=False)
        dec, det, whole = [], [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            frames = list(read_video_frames(path))
            dec.append(len(frames) / (time.perf_counter() - t0))
            t0 = time.perf_counter()
            cands, _ = detect_video(frames, blob=blob, threaded=threaded)
            det.append(len(frames) / (time.perf_counter() - t0))
            t0 = time.perf_counter()
            cands, _ = detect_video(read_video_frames(path, threaded=threaded), blob=blob, threaded=threaded)
            whole.append(len(frames) / (time.perf_counter() - t0))
        r = evaluate_detections(cands, video.truth)
        d, k, w = (float(np.median(x)) for x in (dec, det, whole))
        print(f"{ext[1:]:6s} {d:>10.0f} {k:>17.0f} {w:>10.0f} {d / w:>12.2f}x {r['recall']:>8.3%} "
              f"{r['position_error_median_px']:>8.3f} {r['position_error_p95_px']:>8.3f} "
              f"{r['velocity_error_median_px_per_frame']:>8.3f} {r['spurious_per_frame']:>8.2f} {r['merged_markers']:>7d}",
              flush=True)


if __name__ == "__main__":
    main()
