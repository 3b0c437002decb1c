"""``biomotion detect``: video to candidates CSV (blob centroids, velocities and tracks from frame-to-frame links)."""

from __future__ import annotations

import argparse
import sys
import time

from ...errors import BiomotionError
from .common import say

NAME = "detect"


def add_detect_args(p) -> None:
    """Detection and tracking options (shared with ``run`` and ``batch``); defaults from the dataclasses."""
    from ...detect.params import BlobParams, TrackParams

    b, t = BlobParams(), TrackParams()
    g = p.add_argument_group("detection")
    g.add_argument("--k-sigma", type=float, default=b.k_sigma,
                   help=f"threshold in noise sigmas above the local background (default {b.k_sigma:g})")
    g.add_argument("--min-contrast", type=float, default=b.min_contrast,
                   help=f"threshold at least this many grey levels (default {b.min_contrast:g})")
    g.add_argument("--noise-sigma", type=float, default=b.noise_sigma,
                   help="noise sigma, grey levels (default: estimated from the first frame)")
    g.add_argument("--min-area", type=int, default=b.min_area, help=f"smallest blob, pixels (default {b.min_area})")
    g.add_argument("--max-area", type=int, default=b.max_area, help=f"largest blob, pixels (default {b.max_area})")
    g.add_argument("--background-px", type=int, default=b.background_px,
                   help=f"size of the background opening, px (default {b.background_px})")
    g.add_argument("--elongation", type=float, default=b.elongation,
                   help="split a blob into two markers when the ratio of its major to minor second moment is at "
                        f"least this (default {b.elongation:g}; one disc gives 1.0; 0 or less: never split pairs)")
    g.add_argument("--fit-clusters", action=argparse.BooleanOptionalAction, default=b.cluster_fit,
                   help="fit one more disc, by least squares, to blobs that one or two discs do not explain "
                        "(clusters of three markers, as the neck and shoulders of a side view); "
                        f"--no-fit-clusters turns it off (default {'on' if b.cluster_fit else 'off'})")
    g.add_argument("--predict-gate", type=float, default=t.predict_gate_px,
                   help="link each candidate first to the previous frame's candidate whose constant-velocity "
                        "prediction lies nearest (one to one, least total distance), within this many px "
                        f"(default {t.predict_gate_px:g}; 0: off, Lucas-Kanade for every candidate)")
    g.add_argument("--coast-frames", type=int, default=t.coast_frames,
                   help="keep predicting a track that found no candidate for this many frames, so that a marker "
                        "hidden for a while (behind another, or dropped) resumes its own track "
                        f"(default {t.coast_frames}; 0: never)")
    g.add_argument("--no-lk", action="store_true", help="velocities by nearest neighbour only (no Lucas-Kanade)")
    g.add_argument("--fb-max", type=float, default=t.fb_max,
                   help=f"forward-backward LK error allowed, px (default {t.fb_max:g})")
    g.add_argument("--nn-max", type=float, default=t.nn_max,
                   help=f"nearest-neighbour fallback gate, px (default {t.nn_max:g})")
    g.add_argument("--marker-px", type=float, default=t.marker_px,
                   help="--predict-gate and --nn-max are for markers up to this many px across; for larger ones "
                        "(the median blob of the first frame) both grow in proportion, as a person's motion in "
                        f"pixels grows with their size (default {t.marker_px:g}; the markers of a person at "
                        "200 px/m; 0: never)")


def params_from(args):
    """(BlobParams, TrackParams) from the options of `add_detect_args`, checked."""
    import math

    from ...detect import BlobParams, TrackParams

    for name in ("k_sigma", "min_contrast", "noise_sigma", "elongation", "fb_max", "nn_max", "predict_gate",
                 "marker_px"):
        v = getattr(args, name)
        if v is not None and not math.isfinite(v):
            raise BiomotionError(f"--{name.replace('_', '-')} must be a finite number, got {v}")
    for name in ("k_sigma", "noise_sigma", "fb_max", "nn_max", "predict_gate", "marker_px"):
        v = getattr(args, name)
        if v is not None and v < 0:
            raise BiomotionError(f"--{name.replace('_', '-')} must be >= 0, got {v}")

    blob = BlobParams(k_sigma=args.k_sigma, min_contrast=args.min_contrast, noise_sigma=args.noise_sigma,
                      min_area=args.min_area, max_area=args.max_area, background_px=args.background_px,
                      elongation=args.elongation if args.elongation > 0 else float("inf"),
                      cluster_fit=args.fit_clusters)
    if blob.min_area < 1 or blob.max_area < blob.min_area or blob.background_px < 3:
        raise BiomotionError("need 1 <= --min-area <= --max-area and --background-px >= 3")
    if args.coast_frames < 0:
        raise BiomotionError(f"--coast-frames must be >= 0, got {args.coast_frames}")
    track = TrackParams(use_lk=not args.no_lk, fb_max=args.fb_max, nn_max=args.nn_max,
                        predict_gate_px=args.predict_gate, coast_frames=args.coast_frames, marker_px=args.marker_px)
    return blob, track


def add_parser(sub):
    p = sub.add_parser(NAME, help="find bright markers in a video and give them velocities",
                       description="Detect bright blobs (background-subtracted threshold, connected components, "
                                   "intensity-weighted sub-pixel centroids; two markers merged in one blob are "
                                   "separated by a two-disc moment model) and link each one to a blob of the previous "
                                   "frame, for its velocity and track: first by a constant-velocity prediction "
                                   "(one to one, least total distance), then by pyramidal Lucas-Kanade with a "
                                   "forward-backward check, then by nearest neighbour; writes a candidates CSV.")
    p.add_argument("video", metavar="VIDEO")
    p.add_argument("--out", required=True, metavar="candidates.csv", help="output candidates CSV")
    add_detect_args(p)
    return p


def main(args) -> int:
    from tqdm import tqdm

    from ...detect import DetectStats, iter_candidates
    from ...fileio import atomic_write
    from ...tracks import CANDIDATE_COLUMNS, candidate_lines
    from ...video import read_video_frames, video_info

    info = video_info(args.video)
    blob, track = params_from(args)
    t0 = time.perf_counter()
    st = DetectStats()
    # rows are written as frames are detected (memory does not grow with the video's length);
    # the file is published only when the video is done, and never when no frame decoded
    with atomic_write(args.out) as fh, tqdm(total=info["frames"] or None, desc="detect", unit="frame",
                                            disable=not sys.stderr.isatty(), leave=False) as bar:
        fh.write(",".join(CANDIDATE_COLUMNS) + "\n")
        for t, (arr, ids) in enumerate(iter_candidates(read_video_frames(args.video, threaded=True), blob=blob,
                                                      track=track, stats=st)):
            fh.write(candidate_lines(t, arr, ids))
            bar.update(1)
        if st.frames == 0:
            raise BiomotionError(f"{args.video}: no frames could be decoded")
    wall = time.perf_counter() - t0
    n = max(st.frames, 1)
    if st.motion_scale != 1.0:
        say(f"markers {st.marker_px:.1f} px across (first frame's median blob): the prediction gate and the "
            f"nearest-neighbour gate x{st.motion_scale:.2f} ({track.predict_gate_px * st.motion_scale:.1f} and "
            f"{track.nn_max * st.motion_scale:.1f} px), Lucas-Kanade on {st.lk_levels} pyramid levels "
            f"(--marker-px 0 keeps them as given)")
    say(f"detected {st.detections} candidates in {st.frames} frames ({st.detections / n:.1f} per frame; noise "
        f"sigma {st.noise_sigma:.2f}{'' if args.noise_sigma is None else ', as given'}); velocities: {st.predicted} predicted, {st.resumed} resumed, {st.lk_tracked} Lucas-Kanade, {st.nn_fallback} nearest "
        f"neighbour, {st.untracked} untracked (v=0); {st.frames / wall if wall > 0 else 0:.0f} frames/s with "
        f"decoding, detection and tracking on three threads (busy {st.seconds_detect / n * 1e3:.2f} ms "
        f"detecting, {st.seconds_track / n * 1e3:.2f} ms tracking a frame) -> {args.out}")
    return 0
