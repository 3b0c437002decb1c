"""``biomotion corrupt``: truth CSV to candidates CSV (spurious points, dropped parts, jitter)."""

from __future__ import annotations

from .common import say

NAME = "corrupt"


def add_parser(sub):
    p = sub.add_parser(NAME, help="turn a truth CSV into candidates (spurious, dropped, jittered)",
                       description="Make a candidates CSV from a truth CSV: visible parts with position "
                                   "noise, some dropped, plus spurious points with plausible velocities.")
    p.add_argument("truth", metavar="X.truth.csv")
    p.add_argument("--spurious", type=int, default=0, metavar="K", help="spurious points per frame (default 0)")
    p.add_argument("--drop", type=float, default=0.0, metavar="P",
                   help="probability that a visible part is dropped (default 0)")
    p.add_argument("--drop-per-frame", type=int, default=0, metavar="K",
                   help="remove exactly K more random parts in every frame (default 0)")
    p.add_argument("--jitter", type=float, default=0.0, metavar="PX", help="position noise sigma in pixels (default 0)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", required=True, metavar="cands.csv", help="output candidates CSV")
    p.add_argument("--truth-out", default=None, metavar="T.csv",
                   help="also write the truth with dropped parts marked visible=0 (for eval)")
    return p


def main(args) -> int:
    from ...corrupt import corrupt
    from ...fileio import atomic_paths
    from ...tracks import read_truth, write_candidates, write_truth

    truth = read_truth(args.truth)
    cands, source, kept = corrupt(truth, spurious=args.spurious, drop=args.drop, drop_per_frame=args.drop_per_frame,
                                  jitter=args.jitter, seed=args.seed)
    with atomic_paths(*[p for p in (args.out, args.truth_out) if p]) as tmps:  # both or neither
        write_candidates(cands, tmps[0])
        if args.truth_out:
            write_truth(kept, tmps[1])
    counts = cands.counts()
    say(f"{cands.n_frames} frames, {counts.mean():.1f} candidates per frame "
        f"({(source >= 0).sum(1).mean():.1f} real, {(source == -1).sum(1).mean():.1f} spurious) -> {args.out}")
    return 0
