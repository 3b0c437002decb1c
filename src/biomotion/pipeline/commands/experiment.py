"""``biomotion experiment``: re-run one of the paper's experiments and print its table."""

from __future__ import annotations

from .common import say

NAME = "experiment"


def add_parser(sub):
    from ...experiments import EXPERIMENTS, SUBJECTS

    p = sub.add_parser(NAME, help="re-run one of the paper's experiments (tables 1-4, figures 5, 7-9)",
                       description="Train on clean projections of 3-D motion and test on clean projections (the "
                                   "paper's setting) or, with --from-pixels, on candidates detected in rendered "
                                   "video; print the table beside the paper's numbers. docs/RESULTS.md describes "
                                   "the data and each protocol.")
    p.add_argument("name", choices=EXPERIMENTS, metavar="NAME",
                   help=f"the experiment: {', '.join(EXPERIMENTS)} (table2 includes Fig. 8, table3 Fig. 9)")
    p.add_argument("--subject", default="synthetic", choices=SUBJECTS,
                   help="synthetic: the project's own walker (default); bandai: the Bandai-Namco actor "
                        "(needs BIOMOTION_MOCAP=DIR, a folder holding bandai-namco-1/)")
    p.add_argument("--from-pixels", action="store_true",
                   help="test on candidates detected in rendered video (noise 10) instead of clean projections")
    p.add_argument("--quick", action="store_true", help="short sequences and coarse sweeps (under a minute)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also write DIR/NAME-SUBJECT-MODE.json, .md and .png (rendered test data cached in DIR/cache)")
    return p


def main(args) -> int:
    import time

    from ...experiments import run_experiment

    t0 = time.perf_counter()
    results, table = run_experiment(args.name, subject=args.subject, from_pixels=args.from_pixels, quick=args.quick,
                                    out=args.out)
    say(f"{args.name} ({args.subject} subject, {results['mode']}{', quick' if args.quick else ''}; "
        f"{time.perf_counter() - t0:.1f} s)" + (f" -> {args.out}" if args.out else ""))
    say(table)
    return 0
