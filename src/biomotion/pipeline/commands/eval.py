"""``biomotion eval``: labels against the truth (the paper's error rates, per part, modulo L/R)."""

from __future__ import annotations

from .common import say, warn, write_json

NAME = "eval"


def add_parser(sub):
    p = sub.add_parser(NAME, help="score labels against the truth",
                       description="Label-by-label and frame-by-frame error, false accept / false reject / "
                                   "wrong label, per-part error, and the same modulo a left/right swap and modulo "
                                   "the mirror image (the swap with depth reversed: docs/MODEL.md, \"Metrics\").")
    p.add_argument("--labels", required=True, metavar="L.csv", help="labels CSV")
    p.add_argument("--truth", required=True, metavar="T.csv", help="truth CSV")
    p.add_argument("--radius", type=float, default=3.0,
                   help="a chosen candidate within this many pixels of the truth is correct (default 3)")
    p.add_argument("--json", default=None, metavar="OUT.json", help="also write the metrics as JSON")
    p.add_argument("--plot", default=None, metavar="OUT.png",
                   help="also plot the per-part errors, strict and modulo left/right (PNG)")
    return p


def main(args) -> int:
    from ...tracks import read_labels, read_truth
    from ..evaluate import evaluate_labels, format_report

    res = evaluate_labels(read_labels(args.labels), read_truth(args.truth), radius=args.radius)
    if res.get("note"):
        warn(res["note"])
    say(format_report(res))
    if args.json:
        write_json(args.json, res)
    if args.plot:
        from ..plots import plot_part_errors

        plot_part_errors(res, args.plot)
    return 0
