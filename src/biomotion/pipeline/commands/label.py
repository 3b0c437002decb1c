"""``biomotion label``: candidates and a model (or view mixture) to a labels CSV, by exact DP."""

from __future__ import annotations

import sys

from ...errors import BiomotionError
from ...limits import limit
from .common import parse_label_scale, say, warn

NAME = "label"


def add_label_args(p, *, offline: bool = False) -> None:
    """Model and labelling options (shared with ``run`` and ``batch``, which stream and so
    offer no offline temporal mode)."""
    from ...label.defaults import (DEFAULT_CHUNK, DEFAULT_MAX_NODES, DEFAULT_PERSON_THRESHOLD, DEFAULT_TEMPORAL_FILE,
                                   DEFAULT_TEMPORAL_STREAM, DEFAULT_TIME_BUDGET, DEFAULT_WIDEN,
                                   WIDENED_PERSON_THRESHOLD)

    g = p.add_argument_group("labelling")
    g.add_argument("--model", default=None, metavar="model.json",
                   help="model or view mixture written by `biomotion train` (default: the model shipped with "
                        "biomotion, a 360-degree view mixture from synthetic gaits and CMU motion capture)")
    g.add_argument("--scale", default="auto", metavar="auto|none|F",
                   help=f"how much larger the person appears than in the model's training data: auto estimates "
                        f"it by likelihood every {DEFAULT_CHUNK} frames (default), none means 1, or a factor")
    g.add_argument("--allow-missing", action="store_true",
                   help="let any number of parts be labelled missing (paper section 5)")
    g.add_argument("--max-nodes", type=int, default=DEFAULT_MAX_NODES, metavar="K",
                   help="search budget per frame, in DP runs; a frame that needs more is reported "
                        f"as inexact (default {DEFAULT_MAX_NODES})")
    g.add_argument("--time-budget", type=float, default=DEFAULT_TIME_BUDGET * 1000, metavar="MS",
                   help="search budget per frame, in milliseconds of wall time; a frame that needs more is "
                        "given a distinct labelling that is not proven best and reported as inexact; 0: no "
                        f"time limit, only --max-nodes (default {DEFAULT_TIME_BUDGET * 1000:g})")
    g.add_argument("--person-threshold", type=float, default=None, metavar="S",
                   help="a frame whose person-present score (nats per part: how much better its best "
                        "labelling explains the candidates than clutter alone) is below S is judged to hold "
                        f"no person and labelled all missing (default: the threshold tuned for --widen, "
                        f"{WIDENED_PERSON_THRESHOLD:g} at 2 and {DEFAULT_PERSON_THRESHOLD:g} at 1; between and "
                        f"beyond, linear in log F; with F > 1 it is the widened score's, and a frame below it "
                        f"is still a person when the fitted model's score passes {DEFAULT_PERSON_THRESHOLD:g}, "
                        f"the side views' one threshold; an S given is the one threshold of every frame)")
    g.add_argument("--always-person", action="store_true",
                   help="judge every frame to hold a person (the paper's setting): never label a frame all "
                        "missing for want of one")
    g.add_argument("--widen", type=float, default=DEFAULT_WIDEN, metavar="F",
                   help="label with the model's covariances multiplied by F (>= 1), so that a person whose "
                        "proportions or gait differ from the training people's is labelled rather than left "
                        "missing; not the side-view components (within 15 degrees of 0 or 180), and the view "
                        "and scale are chosen with the fitted ones. Clutter then scores higher too: the default "
                        "--person-threshold follows F, and a frame the widened labelling judges empty is a "
                        f"person when the fitted model's score passes {DEFAULT_PERSON_THRESHOLD:g} (its second "
                        "opinion, unless --person-threshold is given); clutter-only frames cost about twice as "
                        "much (docs/MODEL.md, \"Widening\"). "
                        f"Default {DEFAULT_WIDEN:g}; 1 labels with the fitted model (the paper's)")
    if offline:
        temporal_help = (f"off: label each frame alone (the paper); online: label again with a prior from the "
                         f"labels earlier frames gave the same candidate tracks; offline: from all other frames "
                         f"(default {DEFAULT_TEMPORAL_FILE} when the candidates have the track column that detect "
                         f"writes, else off)")
    else:
        temporal_help = (f"off: label each frame alone (the paper); online: label again with a prior from the "
                         f"labels earlier frames gave the same candidate tracks (default {DEFAULT_TEMPORAL_STREAM}; "
                         f"a stream has no later frames, so no offline mode)")
    g.add_argument("--temporal", default=None if offline else DEFAULT_TEMPORAL_STREAM,
                   choices=["off", "online", "offline"] if offline else ["off", "online"], help=temporal_help)


def search_settings(args) -> dict:
    """The keyword settings of the search, the person-present decision and the widening from the options."""
    budget = args.time_budget
    if not (budget >= 0 and budget < float("inf")):
        raise BiomotionError(f"--time-budget must be a number of milliseconds >= 0, got {budget}",
                             params=("time_budget",))
    if not (args.widen >= 1 and args.widen < float("inf")):
        raise BiomotionError(f"--widen must be a number >= 1, got {args.widen}", params=("widen",))
    return {"time_budget": budget / 1000 if budget > 0 else None,
            "person_threshold": None if args.always_person else (
                "auto" if args.person_threshold is None else args.person_threshold), "widen": args.widen}


def labeller_from(args, *, graph: str | None = None):
    """(compiled components, their azimuths, the model's description, scale, the training markers'
    radius in its pixels) for `add_label_args` options."""
    from ...body import get_graph
    from ...label import compile_model
    from ...label.default import default_model_path
    from ...label.mixture import load_labeller
    from ...label.occlusion import marker_radius_px

    scale = parse_label_scale(args.scale)
    path = args.model or default_model_path()
    labeller = load_labeller(path)
    if graph:
        for m in labeller.models:
            m.check_graph(get_graph(graph))
    cms = [compile_model(m) for m in labeller.models]
    name = "the default model" if not args.model else str(path)
    return cms, labeller.azimuths, name, scale, marker_radius_px(labeller.provenance)


def report(st, *, n_parts: int, model_name: str, scale, out: str, threads: int = 1) -> None:
    """The one-line summary and the warnings of a labelling run (`LabelStats`)."""
    views = sorted({v for v in st.views if v is not None})
    say(f"labelled {st.frames} frames ({st.mean_candidates:.1f} candidates per frame) in "
        f"{st.seconds:.2f} s ({st.fps:.0f} frames/s" + (f" on {threads} threads" if threads > 1 else "")
        + f") with {model_name}"
        f"; scale x{st.scale_median:.3g} of the model's"
        + ((" (estimated)" if st.chosen_windows else " (not estimated: no frame had enough candidates)")
           if scale == "auto" else "")
        + (f"; views used: {', '.join(f'{v:g}' for v in views)} deg" if views else "")
        + f"; {st.empty_frames} frame(s) judged to hold no person"
        + (f"; legs exchanged by the full-body check in {st.legs_exchanged} frame(s)" if st.legs_exchanged else "")
        + (f"; hips exchanged by it in {st.hips_exchanged} frame(s)" if st.hips_exchanged else "")
        + (f"; {st.blobs_to_nearer} blob(s) of two coinciding markers given to the one nearer the camera" if st.blobs_to_nearer else "")
        + (f"; {st.covered_hidden} part(s) labelled missing as more than half covered by a nearer twin"
           if st.covered_hidden else "")
        + (f"; temporal {st.temporal}: {st.temporal_resolved} frames labelled again, {st.temporal_changed} changed"
           if st.temporal != "off" else "") + f" -> {out}")
    warn_about(st.to_dict(), n_parts=n_parts)


def warn_about(stats: dict, *, n_parts: int | None = None) -> None:
    """The warnings of a labelling run, from its `LabelStats` as a dict (``label`` and ``run``)."""
    if stats["frames"] and not stats["candidates"]:  # --allow-missing would not help
        warn(f"no candidates in any of the {stats['frames']} frame(s): nothing was labelled (no bright markers "
             "were detected; --k-sigma, --min-contrast and --min-area of detect and run set what counts as one)")
    elif stats["infeasible_frames"]:
        parts = f"the {n_parts} parts" if n_parts else "the parts"
        warn(f"{stats['infeasible_frames']} frame(s) had fewer candidates than {parts} and were labelled all "
             "missing (use --allow-missing)")
    if stats["crowded_frames"]:
        warn(f"{stats['crowded_frames']} frame(s) had more than {limit('candidates')} candidates and were labelled "
             "all missing without a search (set BIOMOTION_MAX_CANDIDATES to raise the limit)")
    if stats["inexact_frames"]:
        n, frames = stats["inexact_frames"], stats["frames"]
        warn(f"{n} of {frames} frame(s) ({100 * n / max(frames, 1):.2g}%) hit the search budget (--max-nodes, "
             "--time-budget); their labels are distinct but may not be the best labelling")


def add_parser(sub):
    p = sub.add_parser(NAME, help="label candidates with a model (exact dynamic programming)",
                       description="Label every frame of a candidates CSV: the globally best assignment of "
                                   "candidates to parts under the model (each candidate used at most once); "
                                   "unchosen candidates are clutter. Without --allow-missing a frame with fewer "
                                   "candidates than parts cannot be labelled: all its parts are written as "
                                   "missing and a warning counts such frames. With a view mixture (the default "
                                   "model), each 240-frame window is labelled by the view and scale that explain "
                                   "it best; the labels are then right modulo a left/right swap (an orthographic "
                                   "view from azimuth a shows the same dots as one from 360-a, mirrored).")
    p.add_argument("--candidates", required=True, metavar="C.csv",
                   help="candidates CSV (frame,candidate,x,y,vx,vy[,track])")
    add_label_args(p, offline=True)
    p.add_argument("--graph", default=None, choices=["a", "b"], help="check that the model is for this graph")
    p.add_argument("--threads", type=int, default=1, metavar="N",
                   help="label each window's frames on N threads: faster on long videos with several cores; "
                        "the labels are the same, except that frames near --time-budget cross it more often "
                        "(with --time-budget 0 they are the same) (default 1)")
    p.add_argument("--out", required=True, metavar="labels.csv", help="output labels CSV")
    p.add_argument("--frames-out", default=None, metavar="F.csv",
                   help="also write one row per frame: frame, score (person-present, nats per part), person "
                        "(0/1), view (azimuth of the view component used, degrees), exact (0/1: solved within "
                        "the search budget), cost (nats), candidates, scale")
    return p


def main(args) -> int:
    from ...label.run import label_candidates
    from ...tracks import read_candidates, write_frame_records, write_labels

    if args.threads < 1:
        raise BiomotionError(f"--threads must be at least 1, got {args.threads}", params=("threads",))
    cms, azimuths, name, scale, marker_radius = labeller_from(args, graph=args.graph)
    cands = read_candidates(args.candidates)
    if cands.n_frames == 0:
        raise BiomotionError(f"{args.candidates}: no frames")
    temporal = args.temporal
    if temporal is None and cands.tracks is None:
        say(f"{args.candidates} has no track column: each frame is labelled alone (temporal off)")
        temporal = "off"
    elif temporal is None:
        from ...label.run import DEFAULT_TEMPORAL_FILE

        temporal = DEFAULT_TEMPORAL_FILE
    windows: list = []
    threads = args.threads
    labels, st = label_candidates(cms, cands, allow_missing=args.allow_missing, progress=sys.stderr.isatty(),
                                  scale=scale, view_azimuths=azimuths, max_nodes=args.max_nodes,
                                  temporal=temporal, windows=windows, threads=threads, marker_radius=marker_radius,
                                  **search_settings(args))
    if args.frames_out:
        write_frame_records(windows, [len(f) for f in cands.frames], args.frames_out,
                            frame_numbers=cands.frame_numbers)
    write_labels(labels, args.out)
    report(st, n_parts=len(cms[0].parts), model_name=name, scale=scale, out=args.out, threads=threads)
    return 0
