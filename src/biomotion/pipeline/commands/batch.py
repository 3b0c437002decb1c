"""``biomotion batch``: many videos (or motions to render first) through ``run``, in parallel, resumable."""

from __future__ import annotations

import sys

from ...errors import BiomotionError
from .common import parse_azimuths, say
from .detect import add_detect_args
from .label import add_label_args
from .run import settings_from

NAME = "batch"


def add_parser(sub):
    p = sub.add_parser(NAME, help="run many videos (files, folders, globs, list files) on a pool or a Dask cluster",
                       description="Process every input video as `biomotion run` does, each into its own folder "
                                   "OUTDIR/<video name without extension>/. Inputs are video files, folders "
                                   "(their videos), glob patterns, or list files (.txt/.list, one path per "
                                   "line). Files whose folder already holds a finished run are skipped; a "
                                   "failing file never stops the others. OUTDIR/summary.csv and summary.json "
                                   "list every file with its status (done, skipped, failed), frames, seconds, "
                                   "label error where truth exists and the error message of failures; "
                                   "OUTDIR/errors.png plots the label errors. Exit status 1 when any file "
                                   "failed. With --synth the inputs are motion sources, rendered first.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="videos, folders, glob patterns or list files (with --synth: motion sources)")
    p.add_argument("--out", required=True, metavar="OUTDIR", help="output folder (created)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="parallel processes (default: the number of CPU cores, at most the number of files)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS|local",
                   help="run on Dask distributed: 'local' starts a LocalCluster with --workers workers, an "
                        "address (tcp://host:8786) uses a running scheduler (needs biomotion[distributed])")
    p.add_argument("--no-resume", action="store_true", help="process every file, even those already finished")
    p.add_argument("--no-overlay", action="store_true", help="do not write overlay videos (faster)")
    g = p.add_argument_group("rendering test videos")
    g.add_argument("--synth", default=None, metavar="OPTIONS",
                   help="treat the inputs as motion sources (synthetic styles or motion files) and render each "
                        "to OUTDIR/NAME/NAME.mp4 with its truth first, with these `biomotion synth` options "
                        "(one quoted string, e.g. \"--px-per-m 150 --noise 4 --distractors 6\"), then run and "
                        "evaluate it")
    g.add_argument("--azimuths", default=None, metavar="A[,B,...]",
                   help="with --synth, render each motion at each of these azimuths (folders NAME-azDDD)")
    g.add_argument("--render-only", action="store_true", help="with --synth, only render the videos")
    add_label_args(p)
    add_detect_args(p)
    return p


def main(args) -> int:
    import os

    from ..batch import plan_jobs, plan_synth_jobs, run_batch, write_summary

    if (args.azimuths or args.render_only) and args.synth is None:
        raise BiomotionError("--azimuths and --render-only need --synth")
    if args.workers is not None and args.workers < 1:
        raise BiomotionError(f"--workers must be at least 1, got {args.workers}")
    settings = settings_from(args)
    if args.synth is not None:
        jobs = plan_synth_jobs(args.inputs, args.out, settings, synth_options=args.synth,
                               azimuths=parse_azimuths(args.azimuths) if args.azimuths else None)
    else:
        jobs = plan_jobs(args.inputs, args.out, settings)
    workers = args.workers or max(1, min(os.cpu_count() or 1, len(jobs)))
    where = (f"a Dask LocalCluster of {workers} workers" if args.scheduler == "local" else
             f"the Dask scheduler at {args.scheduler}" if args.scheduler else f"{workers} local process(es)")
    say(f"{len(jobs)} file(s) on {where} -> {args.out}/")
    rows = run_batch(jobs, workers=workers, scheduler=args.scheduler, progress=sys.stderr.isatty(),
                     render_only=args.render_only, resume=not args.no_resume)
    counts = write_summary(rows, args.out)
    for r in rows:
        if r["status"] == "failed":
            print(f"biomotion: {r['name']}: failed: {r['error']}", file=sys.stderr)
    errs = [r["label_error"] for r in rows if r.get("label_error") is not None]
    say(f"{counts['done']} done, {counts['skipped']} skipped, {counts['failed']} failed"
        + (f"; label error median {sorted(errs)[len(errs) // 2]:.2%} over {len(errs)} evaluated file(s)"
           if errs else "") + f" -> {args.out}/summary.csv")
    return 1 if counts["failed"] else 0
