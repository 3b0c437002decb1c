"""``biomotion run``: one video end to end (detect, track, label, overlay; evaluate when truth exists)."""

from __future__ import annotations

import sys

from .common import parse_label_scale, say
from .detect import add_detect_args, params_from
from .label import add_label_args, search_settings, warn_about

NAME = "run"


def add_parser(sub):
    p = sub.add_parser(NAME, help="process a video end to end: detect, track, label, overlay",
                       description="Decode, detect, track and label a video in one streaming pass (the stages "
                                   "overlap on threads; memory does not grow with the video's length) and write "
                                   "DIR/candidates.csv, DIR/labels.csv, DIR/frames.csv (per-frame person score, view, exactness), DIR/overlay.mp4 (labelled dots named and "
                                   "joined by skeleton lines, missing parts listed) and DIR/run.json (versions, "
                                   "settings, timings, per-frame costs), each under a temporary name until "
                                   "complete. Where X.truth.csv sits beside X.mp4 the labels are also evaluated: "
                                   "DIR/eval.json, DIR/eval.txt (the table) and DIR/errors.png.")
    p.add_argument("video", metavar="VIDEO", help="input video (.mp4, .mkv, .avi, ...)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--no-overlay", action="store_true", help="do not write overlay.mp4 (faster)")
    p.add_argument("--truth", default=None, metavar="T.csv",
                   help="truth CSV to evaluate against (default: X.truth.csv beside X.mp4 when it exists)")
    add_label_args(p)
    add_detect_args(p)
    return p


def settings_from(args) -> dict:
    """Keyword arguments of `run_video` from the options of this command (shared with ``batch``)."""
    blob, track = params_from(args)
    return dict(model=args.model, allow_missing=args.allow_missing, scale=parse_label_scale(args.scale),
                max_nodes=args.max_nodes, blob=blob, track=track, overlay=not args.no_overlay,
                temporal=args.temporal, **search_settings(args))


def describe(rec: dict) -> str:
    """A one-paragraph summary of a run record."""
    t, lab = rec["timings"], rec["label"]
    views = sorted({w["view"] for w in rec["windows"] if w["view"] is not None})
    text = (f"{rec['video']}: {rec['frames']} frames in {t['seconds']:.1f} s ({t['fps']:.0f} frames/s); "
            f"{rec['detect']['detections'] / max(rec['frames'], 1):.1f} candidates per frame; labelled with "
            f"{'the default model' if rec['settings']['model'] == 'default' else rec['settings']['model']}, "
            f"scale x{lab['scale_median']:.3g}, {lab['empty_frames']} frame(s) without a person"
            + (f", views {', '.join(f'{v:g}' for v in views)} deg" if views else "") + f" -> {rec['out_dir']}/")
    return text


def main(args) -> int:
    from ..run import run_video

    kw = settings_from(args)
    rec = run_video(args.video, args.out, truth=args.truth, progress=sys.stderr.isatty(), **kw)
    say(describe(rec))
    if "eval" in rec:
        from pathlib import Path

        say((Path(args.out) / "eval.txt").read_text(encoding="utf-8").rstrip())
    warn_about(rec["label"])
    return 0
