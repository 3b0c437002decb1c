"""``biomotion label``: candidates and a model (or view mixture) to a labels CSV, by exact DP."""

from __future__ import annotations

import sys

from ...errors import BiomotionError
from .common import parse_label_scale, say, warn

NAME = "label"


def add_label_args(p, *, offline: bool = False) -> None:
    """Model and labelling options (shared with ``run`` and ``batch``, which stream and so
    offer no offline temporal mode)."""
    from ...label.run import DEFAULT_CHUNK, DEFAULT_MAX_NODES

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
                   help="branch-and-bound budget per frame, in DP runs; a frame that needs more is reported "
                        f"as inexact (default {DEFAULT_MAX_NODES})")
    g.add_argument("--temporal", default="off", choices=["off", "online", "offline"] if offline else ["off", "online"],
                   help="label each frame alone (off, the default) or again with a prior from the labels other "
                        "frames gave the same candidate tracks and predicted positions: online uses earlier "
                        "frames only" + (", offline all of them" if offline else "") +
                        "; needs the track column that detect writes")


def labeller_from(args, *, graph: str | None = None):
    """(compiled components, their azimuths, the model's description, scale) for `add_label_args` options."""
    from ...body import get_graph
    from ...label import compile_model
    from ...label.default import default_model_path
    from ...label.mixture import load_labeller

    scale = parse_label_scale(args.scale)
    path = args.model or default_model_path()
    labeller = load_labeller(path)
    if graph:
        for m in labeller.models:
            m.check_graph(get_graph(graph))
    cms = [compile_model(m) for m in labeller.models]
    name = "the default model" if not args.model else str(path)
    return cms, labeller.azimuths, name, scale


def report(st, *, n_parts: int, model_name: str, scale, out: str) -> None:
    """The one-line summary and the warnings of a labelling run (`LabelStats`)."""
    views = sorted({v for v in st.views if v is not None})
    say(f"labelled {st.frames} frames ({st.mean_candidates:.1f} candidates per frame) in "
        f"{st.seconds:.2f} s ({st.fps:.0f} frames/s) with {model_name}"
        f"; scale x{st.scale_median:.3g} of the model's" + (" (estimated)" if scale == "auto" else "")
        + (f"; views used: {', '.join(f'{v:g}' for v in views)} deg" if views else "")
        + (f"; temporal {st.temporal}: {st.temporal_resolved} frames labelled again, {st.temporal_changed} changed"
           if st.temporal != "off" else "") + f" -> {out}")
    if st.infeasible_frames:
        warn(f"{st.infeasible_frames} frame(s) had fewer candidates than the {n_parts} parts and were "
             "labelled all missing (use --allow-missing)")
    if st.inexact_frames:
        warn(f"{st.inexact_frames} frame(s) hit the branch-and-bound limit (--max-nodes); their labels may "
             "not be the best distinct labelling")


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
    p.add_argument("--out", required=True, metavar="labels.csv", help="output labels CSV")
    return p


def main(args) -> int:
    from ...label.run import label_candidates
    from ...tracks import read_candidates, write_labels

    cms, azimuths, name, scale = labeller_from(args, graph=args.graph)
    cands = read_candidates(args.candidates)
    if cands.n_frames == 0:
        raise BiomotionError(f"{args.candidates}: no frames")
    labels, st = label_candidates(cms, cands, allow_missing=args.allow_missing, progress=sys.stderr.isatty(),
                                  scale=scale, view_azimuths=azimuths, max_nodes=args.max_nodes,
                                  temporal=args.temporal)
    write_labels(labels, args.out)
    report(st, n_parts=len(cms[0].parts), model_name=name, scale=scale, out=args.out)
    return 0
