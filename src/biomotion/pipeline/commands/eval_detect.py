"""``biomotion eval-detect``: candidates against the truth of a synthetic video."""

from __future__ import annotations

from .common import say, warn, write_json

NAME = "eval-detect"


def add_parser(sub):
    p = sub.add_parser(NAME, help="score candidates against the truth of a synthetic video",
                       description="Recall of visible markers, spurious candidates per frame, position and velocity "
                                   "error (median, 95th percentile), markers merged into one blob, and the lowest label "
                                   "error any labelling of these candidates can reach (the visible markers without a "
                                   "candidate of their own within the radius, which every labeller gets wrong).")
    p.add_argument("--candidates", required=True, metavar="C.csv", help="candidates CSV")
    p.add_argument("--truth", required=True, metavar="T.csv", help="truth CSV")
    p.add_argument("--radius", type=float, default=3.0, help="match radius in pixels (default 3)")
    p.add_argument("--json", default=None, metavar="OUT.json", help="also write the metrics as JSON")
    return p


def main(args) -> int:
    from ...tracks import read_candidates, read_truth
    from ..evaluate import evaluate_detections, format_detection_report

    truth = read_truth(args.truth)
    res = evaluate_detections(read_candidates(args.candidates), truth, radius=args.radius)
    if res.get("note"):
        warn(res["note"])
    say(format_detection_report(res))
    if args.json:
        write_json(args.json, res)
    return 0
