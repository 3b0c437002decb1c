"""``biomotion train``: fit a labelling model (triplet Gaussians), or a view mixture, on truth or 3-D motion."""

from __future__ import annotations

import sys

import numpy as np

from ...body import GRAPHS
from ...errors import BiomotionError
from .common import command_line, parse_azimuths, parse_seeds, say, say_motion

NAME = "train"


def add_parser(sub):
    p = sub.add_parser(NAME, help="fit a labelling model (triplet Gaussians) on truth tracks or 3-D motion",
                       description="Fit one Gaussian per triangle of a graph on 2-D tracks: truth CSVs, or "
                                   "3-D motions projected at one or more azimuths relative to each subject (--camera), "
                                   "or round the whole circle as a mixture of view models (--views K).")
    src = p.add_argument_group("training data (one of)")
    src.add_argument("--truth", nargs="+", metavar="T.csv", help="truth CSVs")
    src.add_argument("--motion", nargs="+", metavar="SRC", help="synthetic styles and/or motion files")
    p.add_argument("--seeds", default="0", metavar="S[,S...]", help="seeds for synthetic styles (default 0)")
    p.add_argument("--frames", type=int, default=None, help="frames per motion (synthetic default 300)")
    p.add_argument("--fps", type=float, default=None, help="resample motions to this rate (Hz)")
    p.add_argument("--scale", type=float, default=None, help="metres per motion-file unit")
    p.add_argument("--asf", default=None, help="ASF skeleton for .amc motions")
    p.add_argument("--mapping", default=None, help="marker mapping JSON for .c3d motions")
    p.add_argument("--azimuth", default="0", metavar="A[,B,...]",
                   help="azimuths in degrees relative to each subject's facing (0 right side, 90 front; "
                        "default 0); with --views, offsets around each view's centre")
    p.add_argument("--world-azimuth", action="store_true", help="take --azimuth as world angles")
    p.add_argument("--views", type=int, default=0, metavar="K",
                   help="fit a mixture of K view models spread round the circle (360 deg), each on the views "
                        "at its centre plus the --azimuth offsets (default 0: one model at --azimuth)")
    p.add_argument("--camera", default="follow", choices=["follow", "static", "both"],
                   help="projection camera for --motion: pelvis-following, static, or both (default follow; "
                        "with relative features the two give the same features)")
    p.add_argument("--features", default="relative", choices=["relative", "paper"],
                   help="relative: velocities relative to a reference part of each triangle, invariant to camera "
                        "motion (default); paper: the paper's absolute velocities (eq. 2)")
    p.add_argument("--augment", type=int, default=0, metavar="N",
                   help="add N varied copies of each motion (bone lengths, marker placement, speed; default 0)")
    p.add_argument("--augment-bones", type=float, default=0.1, metavar="F",
                   help="bone lengths vary by up to +-F (default 0.1)")
    p.add_argument("--augment-markers", type=float, default=0.02, metavar="M",
                   help="markers sit off the joint by N(0, M^2) metres per axis (default 0.02)")
    p.add_argument("--augment-speed", type=float, default=0.2, metavar="F",
                   help="motions play up to 1+F times faster or slower (default 0.2)")
    p.add_argument("--augment-seed", type=int, default=0, help="seed of the augmentation (default 0)")
    p.add_argument("--arm-posture", default=None, choices=["left", "right", "both"],  # motion.augment.ARMS
                   help="train on the motions (and their copies) with the left, the right or both arms held in a "
                        "seeded posture (forearm raised 45-150 deg, elbow out 0-40 deg; each motion its own "
                        "angles, seeded by --augment-seed): a posture component to `combine` beside a plain model")
    p.add_argument("--elevation", type=float, default=0.0, metavar="DEG", help="camera elevation, degrees (default 0)")
    p.add_argument("--px-per-m", type=float, default=100.0, metavar="S", help="pixels per metre (default 100)")
    p.add_argument("--dropout", type=float, default=0.0, metavar="P",
                   help="hide each part with probability P in the training tracks (learns presence priors)")
    p.add_argument("--dropout-seed", type=int, default=0, help="seed of the dropout (default 0)")
    p.add_argument("--occlusion-radius", type=float, default=None, metavar="M",
                   help="hide, in the training tracks, each marker that a nearer marker sphere of radius M "
                        "metres covers by more than half, as synth's truth does (learns which markers each "
                        "view hides; default: none hidden)")
    p.add_argument("--graph", default="a", choices=sorted(GRAPHS),
                   help="triangulated graph (default a; c is made for side views, docs/MODEL.md)")
    p.add_argument("--side-graph", default=None, choices=sorted(GRAPHS),
                   help="with --views: the graph of the components within 15 deg of a side view (0 or 180; "
                        "default: --graph)")
    p.add_argument("--side-occlusion-radius", type=float, default=None, metavar="M",
                   help="with --views: --occlusion-radius for the side components only (default: "
                        "--occlusion-radius)")
    p.add_argument("--var-floor", type=float, default=0.25,
                   help="eigenvalue floor of the covariances, px^2 (default 0.25)")
    p.add_argument("--presence-floor", type=float, default=0.01,
                   help="presence priors are clipped to [P, 1-P] (default 0.01)")
    p.add_argument("--out", required=True, metavar="model.json", help="output model (or mixture) JSON")
    return p


def main(args) -> int:
    from ...body import get_graph
    from ...label import fit_model, save_model
    from ...label.mixture import fit_view_mixture, save_mixture
    from ...label.run import training_truths
    from ...motion import STYLES, load_motion
    from ...motion.augment import arm_posture, augment_motions
    from ...tracks import read_truth

    graph = get_graph(args.graph)
    if bool(args.truth) == bool(args.motion):
        raise BiomotionError("give either --truth T.csv ... or --motion SRC ... (not both)")
    for name in ("augment_bones", "augment_markers", "augment_speed"):
        v = getattr(args, name)
        if not (np.isfinite(v) and 0 <= v < 1):
            raise BiomotionError(f"--{name.replace('_', '-')} must be in [0, 1), got {v}")
    if args.augment < 0:
        raise BiomotionError(f"--augment must be 0 or more copies, got {args.augment}")
    if not (np.isfinite(args.dropout) and 0 <= args.dropout < 1):
        raise BiomotionError(f"--dropout must be a probability in [0, 1), got {args.dropout}")
    side_r = args.side_occlusion_radius
    for flag, v in (("--occlusion-radius", args.occlusion_radius), ("--side-occlusion-radius", side_r)):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise BiomotionError(f"{flag} must be a positive number of metres, got {v}")
    if args.arm_posture and args.truth:
        raise BiomotionError("--arm-posture needs --motion (it turns the arms of 3-D motion)")
    if args.occlusion_radius is not None and args.truth:
        raise BiomotionError("--occlusion-radius needs --motion (truth files already say what is visible)")
    if (args.side_graph is not None or side_r is not None) and not args.views:
        raise BiomotionError("--side-graph and --side-occlusion-radius need --views (they set the side components)")
    for flag, v in (("--augment-seed", args.augment_seed), ("--dropout-seed", args.dropout_seed)):
        if v < 0:
            raise BiomotionError(f"{flag} must be 0 or more, got {v}")
    if args.views and args.truth:
        raise BiomotionError("--views needs --motion (it projects the motion round the circle)")
    cameras = {"follow": (True,), "static": (False,), "both": (True, False)}[args.camera]
    motions, sources = [], []
    if args.truth:
        truths = [read_truth(t) for t in args.truth]
        sources = [str(t) for t in args.truth]
    else:
        azimuths = parse_azimuths(args.azimuth)
        for src in args.motion:
            for seed in (parse_seeds(args.seeds) if src in STYLES else [0]):
                m = load_motion(src, seed=seed, n_frames=args.frames, fps=args.fps, scale=args.scale,
                                asf=args.asf, mapping=args.mapping)
                if src not in STYLES:
                    say_motion(m)
                motions.append(m)
                sources.append(f"{src}:seed={seed}" if src in STYLES else src)
        motions = augment_motions(motions, copies=args.augment, seed=args.augment_seed, bones=args.augment_bones,
                                  markers=args.augment_markers, speed=args.augment_speed)
        if args.arm_posture:
            motions = [arm_posture(m, seed=args.augment_seed * 100_003 + i, arms=args.arm_posture)
                       for i, m in enumerate(motions)]

        def project(azs, occlusion_radius=args.occlusion_radius):
            return [t for follow in cameras
                    for t in training_truths(motions, azs, elevation=args.elevation, px_per_m=args.px_per_m,
                                             dropout=args.dropout, seed=args.dropout_seed, follow=follow,
                                             world=args.world_azimuth, occlusion_radius_m=occlusion_radius)]
        truths = None if args.views else project(azimuths)
    prov = {"command": command_line() if sys.argv[0].endswith("biomotion") else None,
            "sources": sources}
    if args.motion:
        prov.update(azimuths=parse_azimuths(args.azimuth), relative_azimuths=not args.world_azimuth,
                    elevation=args.elevation, px_per_m=args.px_per_m, fps=args.fps, dropout=args.dropout,
                    occlusion_radius_m=args.occlusion_radius, side_graph=args.side_graph,
                    side_occlusion_radius_m=side_r, camera=args.camera,
                    augment={"copies": args.augment, "bones": args.augment_bones, "markers": args.augment_markers,
                             "speed": args.augment_speed, "seed": args.augment_seed},
                    arm_posture=args.arm_posture)
    fit = dict(var_floor=args.var_floor, presence_floor=args.presence_floor, features=args.features)
    if args.views:
        mix = fit_view_mixture(project, graph, views=args.views, spread=parse_azimuths(args.azimuth),
                               side_graph=get_graph(args.side_graph) if args.side_graph else None,
                               side_project=(lambda azs: project(azs, side_r)) if side_r is not None else None,
                               provenance={k: v for k, v in prov.items() if v is not None}, **fit)
        save_mixture(mix, args.out)
        n = sum(c.provenance.get("frames", 0) for c in mix.models)
        say(f"trained a {len(mix.models)}-view mixture of graph {graph.name!r} ({args.features} features) on "
             f"{len(sources)} source(s), {len(motions)} motions with augmentation; views at "
             f"{', '.join(f'{a:g}' for a in mix.azimuths)} deg ({n} frames in all) -> {args.out}")
        return 0
    model = fit_model(truths, graph, provenance={k: v for k, v in prov.items() if v is not None}, **fit)
    save_model(model, args.out)
    n = sum(t.n_frames for t in truths)
    say(f"trained graph {graph.name!r} ({args.features} features) on {n} frames from {len(sources)} source(s) "
         f"({len(truths)} tracks); {len(model.triangles)} triangles -> {args.out}")
    return 0
