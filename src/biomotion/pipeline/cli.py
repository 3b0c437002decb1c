"""The ``biomotion`` command line.

Every sub-command reads and writes the plain files of DESIGN.md §5. A user mistake (missing
file, bad format, bad option) ends with one ``biomotion: error: ...`` line on stderr and exit
status 2; outputs are written atomically, so a failed command leaves no file behind.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


from .. import __version__
from ..errors import BiomotionError

__all__ = ["main", "build_parser"]


# ----------------------------------------------------------------------------- helpers

def _add_motion_args(p: argparse.ArgumentParser, *, required: bool = True) -> None:
    p.add_argument("--motion", required=required, metavar="SRC",
                   help="a synthetic style (walk, walk-turns, happy-walk, dance) or a motion file "
                        "(.bvh, .amc, .c3d, .csv)")
    p.add_argument("--seed", type=int, default=0, help="seed of a synthetic motion (default 0)")
    p.add_argument("--frames", type=int, default=None,
                   help="number of frames (synthetic default 300; files: all)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate in Hz (default: the source's own; synthetic 60)")
    p.add_argument("--scale", type=float, default=None,
                   help="metres per file unit, overriding the format's default")
    p.add_argument("--asf", default=None, help="ASF skeleton for an .amc motion (default: found beside it)")
    p.add_argument("--mapping", default=None, help="marker-to-part mapping JSON for a .c3d motion")


def _add_camera_args(p: argparse.ArgumentParser, *, azimuth_list: bool = False) -> None:
    if azimuth_list:
        p.add_argument("--azimuth", default="0", metavar="A[,B,...]",
                       help="viewing azimuth(s) in degrees relative to the subject's facing at the first frame, "
                            "comma separated (default 0: right side; 90: front)")
    else:
        p.add_argument("--azimuth", type=float, required=True, metavar="DEG",
                       help="viewing azimuth in degrees relative to the subject's facing at the first frame: "
                            "0 sees the right side, 90 the front (any source file)")
    p.add_argument("--world-azimuth", action="store_true",
                   help="take --azimuth as a world angle (0 = camera on the +Z axis) instead of relative to the subject")
    p.add_argument("--elevation", type=float, default=0.0, metavar="DEG",
                   help="camera elevation in degrees (default 0)")
    p.add_argument("--px-per-m", type=float, default=100.0, metavar="S",
                   help="image scale in pixels per metre (default 100)")
    p.add_argument("--size", default="640x480", metavar="WxH", help="image size in pixels (default 640x480)")
    p.add_argument("--follow", action="store_true", help="keep the pelvis centred (moving camera)")


def _motion_from(args: argparse.Namespace):
    from ..motion import load_motion

    return load_motion(args.motion, seed=args.seed, n_frames=args.frames, fps=args.fps,
                       scale=args.scale, asf=args.asf, mapping=args.mapping)


def _camera_from(args: argparse.Namespace, motion):
    """(camera, view) for the motion: ``--azimuth`` relative to its facing unless --world-azimuth."""
    from ..camera import parse_size, subject_camera

    w, h = parse_size(args.size)
    return subject_camera(motion, azimuth=float(args.azimuth), elevation=args.elevation, px_per_m=args.px_per_m,
                          width=w, height=h, follow=args.follow, world=args.world_azimuth)


def _say_motion(motion) -> None:
    """Tell the user what was inferred about a motion file (unit, derived joints)."""
    notes = [motion.meta["unit_note"]] if motion.meta.get("unit_note") else []
    if motion.meta.get("derived_parts"):
        notes.append("derived " + ", ".join(motion.meta["derived_parts"]) + " (midpoint of the shoulders)")
    if notes:
        _say(f"{motion.source}: " + "; ".join(notes))


def _say_leaving(truth, camera) -> None:
    from ..camera import frames_leaving

    n = frames_leaving(truth, camera)
    if n:
        _say(f"note: the subject leaves the frame in {n} of {truth.n_frames} frames "
             f"(use --follow, a larger --size or a smaller --px-per-m to keep it in view)")


def _parse_azimuths(text: str) -> list[float]:
    try:
        out = [float(a) for a in str(text).split(",") if a.strip()]
    except ValueError:
        raise BiomotionError(f"bad --azimuth {text!r}: expected degrees, e.g. 0 or 0,45,90") from None
    if not out:
        raise BiomotionError("--azimuth needs at least one angle")
    return out


def _say(msg: str) -> None:
    print(msg, flush=True)


def _write_json(path: str, obj: dict) -> None:
    """Write metrics as indented JSON, atomically."""
    from ..fileio import atomic_write

    with atomic_write(path) as fh:
        json.dump(obj, fh, indent=1)


# ----------------------------------------------------------------------------- commands

def cmd_project(args: argparse.Namespace) -> int:
    from ..camera import project_motion
    from ..tracks import write_truth

    motion = _motion_from(args)
    camera, view = _camera_from(args, motion)
    truth = project_motion(motion, camera)
    write_truth(truth, args.out)
    _say_motion(motion)
    _say(f"projected {motion.n_frames} frames x {len(motion.parts)} parts at {motion.fps:g} Hz "
         f"(azimuth {_view_text(view)}, elevation {camera.elevation:g}, {camera.px_per_m:g} px/m) -> {args.out}; "
         f"visible {truth.visible.mean():.1%}")
    _say_leaving(truth, camera)
    return 0


def _view_text(view: dict) -> str:
    if view["relative"]:
        return (f"{view['azimuth']:g} relative to the subject facing {view['facing_deg']:.1f} deg; "
                f"world {view['world_azimuth_deg']:.1f}")
    return f"{view['azimuth']:g} (world)"


def cmd_corrupt(args: argparse.Namespace) -> int:
    from ..corrupt import corrupt
    from ..tracks import read_truth, write_candidates, write_truth

    truth = read_truth(args.truth)
    cands, source, kept = corrupt(truth, spurious=args.spurious, drop=args.drop, drop_per_frame=args.drop_per_frame,
                                  jitter=args.jitter, seed=args.seed)
    write_candidates(cands, args.out)
    if args.truth_out:
        write_truth(kept, args.truth_out)
    counts = cands.counts()
    _say(f"{cands.n_frames} frames, {counts.mean():.1f} candidates per frame "
         f"({(source >= 0).sum(1).mean():.1f} real, {(source == -1).sum(1).mean():.1f} spurious) -> {args.out}")
    return 0


def _parse_seeds(text: str) -> list[int]:
    try:
        out = [int(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise BiomotionError(f"bad --seeds {text!r}: expected integers, e.g. 1,2,3") from None
    if not out:
        raise BiomotionError("--seeds needs at least one seed")
    return out


def cmd_train(args: argparse.Namespace) -> int:
    from ..body import get_graph
    from ..label import fit_model, save_model
    from ..label.mixture import fit_view_mixture, save_mixture
    from ..label.run import training_truths
    from ..motion import STYLES, load_motion
    from ..motion.augment import augment_motions
    from ..tracks import read_truth

    graph = get_graph(args.graph)
    if bool(args.truth) == bool(args.motion):
        raise BiomotionError("give either --truth T.csv ... or --motion SRC ... (not both)")
    for name in ("augment_bones", "augment_markers", "augment_speed"):
        v = getattr(args, name)
        if not (np.isfinite(v) and 0 <= v < 1):
            raise BiomotionError(f"--{name.replace('_', '-')} must be in [0, 1), got {v}")
    if args.augment < 0:
        raise BiomotionError(f"--augment must be 0 or more copies, got {args.augment}")
    if args.views and args.truth:
        raise BiomotionError("--views needs --motion (it projects the motion round the circle)")
    cameras = {"follow": (True,), "static": (False,), "both": (True, False)}[args.camera]
    motions, sources = [], []
    if args.truth:
        truths = [read_truth(t) for t in args.truth]
        sources = [str(t) for t in args.truth]
    else:
        azimuths = _parse_azimuths(args.azimuth)
        for src in args.motion:
            for seed in (_parse_seeds(args.seeds) if src in STYLES else [0]):
                m = load_motion(src, seed=seed, n_frames=args.frames, fps=args.fps, scale=args.scale,
                                asf=args.asf, mapping=args.mapping)
                if src not in STYLES:
                    _say_motion(m)
                motions.append(m)
                sources.append(f"{src}:seed={seed}" if src in STYLES else src)
        motions = augment_motions(motions, copies=args.augment, seed=args.augment_seed, bones=args.augment_bones,
                                  markers=args.augment_markers, speed=args.augment_speed)

        def project(azs):
            return [t for follow in cameras
                    for t in training_truths(motions, azs, elevation=args.elevation, px_per_m=args.px_per_m,
                                             dropout=args.dropout, seed=args.dropout_seed, follow=follow,
                                             world=args.world_azimuth)]
        truths = None if args.views else project(azimuths)
    prov = {"command": "biomotion " + " ".join(sys.argv[1:]) if sys.argv[0].endswith("biomotion") else None,
            "sources": sources}
    if args.motion:
        prov.update(azimuths=_parse_azimuths(args.azimuth), relative_azimuths=not args.world_azimuth,
                    elevation=args.elevation, px_per_m=args.px_per_m, fps=args.fps, dropout=args.dropout,
                    camera=args.camera, augment={"copies": args.augment, "bones": args.augment_bones,
                                                 "markers": args.augment_markers, "speed": args.augment_speed,
                                                 "seed": args.augment_seed})
    fit = dict(var_floor=args.var_floor, presence_floor=args.presence_floor, features=args.features)
    if args.views:
        mix = fit_view_mixture(project, graph, views=args.views, spread=_parse_azimuths(args.azimuth),
                               provenance={k: v for k, v in prov.items() if v is not None}, **fit)
        save_mixture(mix, args.out)
        n = sum(c.provenance.get("frames", 0) for c in mix.models)
        _say(f"trained a {len(mix.models)}-view mixture of graph {graph.name!r} ({args.features} features) on "
             f"{len(sources)} source(s), {len(motions)} motions with augmentation; views at "
             f"{', '.join(f'{a:g}' for a in mix.azimuths)} deg ({n} frames in all) -> {args.out}")
        return 0
    model = fit_model(truths, graph, provenance={k: v for k, v in prov.items() if v is not None}, **fit)
    save_model(model, args.out)
    n = sum(t.n_frames for t in truths)
    _say(f"trained graph {graph.name!r} ({args.features} features) on {n} frames from {len(sources)} source(s) "
         f"({len(truths)} tracks); {len(model.triangles)} triangles -> {args.out}")
    return 0


def _parse_label_scale(text: str):
    t = str(text).strip().lower()
    if t == "auto":
        return "auto"
    if t in ("none", "1"):
        return None
    try:
        v = float(t)
    except ValueError:
        v = float("nan")
    if not (np.isfinite(v) and v > 0):
        raise BiomotionError(f"bad --scale {text!r}: expected auto, none or a positive factor")
    return v


def cmd_label(args: argparse.Namespace) -> int:
    from ..body import get_graph
    from ..label import compile_model
    from ..label.default import default_model_path
    from ..label.mixture import load_labeller
    from ..label.run import label_candidates
    from ..tracks import read_candidates, write_labels

    scale = _parse_label_scale(args.scale)
    path = args.model or default_model_path()
    labeller = load_labeller(path)
    if args.graph:
        for m in labeller.models:
            m.check_graph(get_graph(args.graph))
    cands = read_candidates(args.candidates)
    if cands.n_frames == 0:
        raise BiomotionError(f"{args.candidates}: no candidates in any frame")
    cms = [compile_model(m) for m in labeller.models]
    labels, st = label_candidates(cms, cands, allow_missing=args.allow_missing, progress=sys.stderr.isatty(),
                                  scale=scale, view_azimuths=labeller.azimuths)
    write_labels(labels, args.out)
    views = sorted({v for v in st["views"] if v is not None})
    _say(f"labelled {st['frames']} frames ({st['mean_candidates']:.1f} candidates per frame) in "
         f"{st['seconds']:.2f} s ({st['fps']:.0f} frames/s) with {'the default model' if not args.model else path}"
         f"; scale x{st['scale_median']:.3g} of the model's" + (" (estimated)" if scale == "auto" else "")
         + (f"; views used: {', '.join(f'{v:g}' for v in views)} deg" if views else "") + f" -> {args.out}")
    if st["infeasible_frames"]:
        print(f"biomotion: warning: {st['infeasible_frames']} frame(s) had fewer candidates than the "
              f"{len(labeller.parts)} parts and were labelled all missing (use --allow-missing)", file=sys.stderr)
    if st["inexact_frames"]:
        print(f"biomotion: warning: {st['inexact_frames']} frame(s) hit the branch-and-bound limit; "
              "their labels may give a candidate to two parts", file=sys.stderr)
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from ..tracks import read_labels, read_truth
    from .evaluate import evaluate_labels, format_report

    res = evaluate_labels(read_labels(args.labels), read_truth(args.truth), radius=args.radius)
    _say(format_report(res))
    if args.json:
        _write_json(args.json, res)
    return 0


def cmd_synth(args: argparse.Namespace) -> int:
    from ..render.synth import SynthSettings, SyntheticVideo, write_synthetic_video
    from ..render.video import codec_for

    codec_for(args.out, args.codec)  # check the codec and extension before any work
    motion = _motion_from(args)
    camera, view = _camera_from(args, motion)
    _say_motion(motion)
    settings = SynthSettings(radius_m=args.radius, noise=args.noise, texture=args.texture,
                             distractors=args.distractors, flicker=args.flicker, dropout=args.dropout,
                             glow_px=args.glow, msaa=not args.no_msaa, seed=args.seed)
    video = SyntheticVideo(motion, camera, settings)
    meta = write_synthetic_video(video, args.out, codec=args.codec, view=view,
                                 command="biomotion " + " ".join(sys.argv[1:]) if args.record_command else None)
    _say(f"rendered {motion.n_frames} frames {camera.width}x{camera.height} at {meta['render_fps']:.0f} frames/s "
         f"({meta['codec']}; azimuth {_view_text(view)}) -> {meta['video']}, {meta['truth']}; "
         f"visible {video.truth.visible.mean():.1%} "
         f"(occluded {int(video.occluded.sum())}, dropped {int(video.dropped.sum())})")
    _say_leaving(video.truth, camera)
    return 0


def cmd_detect(args: argparse.Namespace) -> int:
    from ..detect import BlobParams, TrackParams, detect_video
    from ..render.video import read_video_frames, video_info
    from ..tracks import write_candidates

    info = video_info(args.video)
    blob = BlobParams(k_sigma=args.k_sigma, min_contrast=args.min_contrast, noise_sigma=args.noise_sigma,
                      min_area=args.min_area, max_area=args.max_area, background_px=args.background_px,
                      elongation=args.elongation if args.elongation > 0 else float("inf"),
                      cluster_fit=args.fit_clusters)
    if blob.min_area < 1 or blob.max_area < blob.min_area or blob.background_px < 3:
        raise BiomotionError("need 1 <= --min-area <= --max-area and --background-px >= 3")
    track = TrackParams(use_lk=not args.no_lk, fb_max=args.fb_max, nn_max=args.nn_max)
    t0 = time.perf_counter()
    cands, st = detect_video(read_video_frames(args.video, threaded=True), blob=blob, track=track, n_frames=info["frames"] or None,
                             progress=sys.stderr.isatty())
    wall = time.perf_counter() - t0
    write_candidates(cands, args.out)
    n = max(st.frames, 1)
    _say(f"detected {st.detections} candidates in {st.frames} frames ({st.detections / n:.1f} per frame; noise "
         f"sigma {st.noise_sigma:.2f}); velocities: {st.lk_tracked} Lucas-Kanade, {st.nn_fallback} nearest "
         f"neighbour, {st.untracked} untracked (v=0); {st.frames / wall if wall > 0 else 0:.0f} frames/s with "
         f"decoding, detection and tracking on three threads (busy {st.seconds_detect / n * 1e3:.2f} ms "
         f"detecting, {st.seconds_track / n * 1e3:.2f} ms tracking a frame) -> {args.out}")
    if st.frames == 0:
        raise BiomotionError(f"{args.video}: no frames could be decoded")
    return 0


def cmd_eval_detect(args: argparse.Namespace) -> int:
    from ..tracks import read_candidates, read_truth
    from .evaluate import evaluate_detections, format_detection_report

    truth = read_truth(args.truth)
    res = evaluate_detections(read_candidates(args.candidates, n_frames=truth.n_frames), truth, radius=args.radius)
    _say(format_detection_report(res))
    if args.json:
        _write_json(args.json, res)
    return 0


# ----------------------------------------------------------------------------- parser

def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="biomotion",
        description="Detect and label the body parts of a point-light walker "
                    "(Song, Goncalves, Di Bernardo & Perona, ICCV 1999).")
    parser.add_argument("--version", action="version", version=f"biomotion {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("project", help="project 3-D motion to a 2-D truth CSV (no rendering)",
                       description="Project a 3-D motion with the orthographic camera and write the "
                                   "truth CSV (frame,part,x,y,vx,vy,visible).")
    _add_motion_args(p)
    _add_camera_args(p)
    p.add_argument("--out", required=True, metavar="X.truth.csv", help="output truth CSV")
    p.set_defaults(func=cmd_project)

    p = sub.add_parser("corrupt", help="turn a truth CSV into candidates (spurious, dropped, jittered)",
                       description="Make a candidates CSV from a truth CSV: visible parts with position "
                                   "noise, some dropped, plus spurious points with plausible velocities.")
    p.add_argument("truth", metavar="X.truth.csv")
    p.add_argument("--spurious", type=int, default=0, metavar="K", help="spurious points per frame (default 0)")
    p.add_argument("--drop", type=float, default=0.0, metavar="P",
                   help="probability that a visible part is dropped (default 0)")
    p.add_argument("--drop-per-frame", type=int, default=0, metavar="K",
                   help="remove exactly K more random parts in every frame (default 0)")
    p.add_argument("--jitter", type=float, default=0.0, metavar="PX", help="position noise sigma in pixels")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, metavar="cands.csv")
    p.add_argument("--truth-out", default=None, metavar="T.csv",
                   help="also write the truth with dropped parts marked visible=0 (for eval)")
    p.set_defaults(func=cmd_corrupt)

    p = sub.add_parser("synth", help="render a synthetic point-light video with exact ground truth",
                       description="Render glowing marker spheres (pyrender on OSMesa) over a noisy background "
                                   "and write X.mp4 (or .mkv/.avi), X.truth.csv and X.json (all settings and "
                                   "seeds: the same command gives the same files).")
    _add_motion_args(p)
    _add_camera_args(p)
    p.add_argument("--radius", type=float, default=0.03, metavar="M", help="marker radius in metres (default 0.03)")
    p.add_argument("--noise", type=float, default=2.0, metavar="SIGMA", help="pixel noise sigma, grey levels (default 2)")
    p.add_argument("--texture", action="store_true", help="add a smooth random background texture")
    p.add_argument("--distractors", type=int, default=0, metavar="K", help="moving marker-like distractor blobs")
    p.add_argument("--flicker", type=float, default=0.0, metavar="F", help="brightness flicker: gain 1+N(0,F^2) a frame")
    p.add_argument("--dropout", type=float, default=0.0, metavar="P", help="probability a marker is hidden in a frame")
    p.add_argument("--glow", type=float, default=0.6, metavar="PX", help="soft glow (Gaussian sigma, px; 0 = off)")
    p.add_argument("--no-msaa", action="store_true", help="render without anti-aliasing")
    p.add_argument("--codec", default=None, choices=["mp4v", "ffv1"],
                   help="video codec (default from the extension: .mp4 -> mp4v, .mkv/.avi -> ffv1 lossless)")
    p.add_argument("--record-command", action="store_true", help="store the command line in X.json")
    p.add_argument("--out", required=True, metavar="X.mp4")
    p.set_defaults(func=cmd_synth)

    p = sub.add_parser("detect", help="find bright markers in a video and give them velocities",
                       description="Detect bright blobs (background-subtracted threshold, connected components, "
                                   "intensity-weighted sub-pixel centroids; two markers merged in one blob are "
                                   "separated by a two-disc moment model) and measure each one's velocity by "
                                   "pyramidal Lucas-Kanade back to the previous frame, with a forward-backward "
                                   "check and a nearest-neighbour fallback; writes a candidates CSV.")
    p.add_argument("video", metavar="VIDEO")
    p.add_argument("--out", required=True, metavar="candidates.csv")
    p.add_argument("--k-sigma", type=float, default=5.0, help="threshold in noise sigmas above the local background (default 5)")
    p.add_argument("--min-contrast", type=float, default=12.0, help="threshold at least this many grey levels (default 12)")
    p.add_argument("--noise-sigma", type=float, default=None, help="noise sigma (default: estimated from the first frame)")
    p.add_argument("--min-area", type=int, default=3, help="smallest blob, pixels (default 3)")
    p.add_argument("--max-area", type=int, default=2000, help="largest blob, pixels (default 2000)")
    p.add_argument("--background-px", type=int, default=31, help="size of the background opening, px (default 31)")
    p.add_argument("--elongation", type=float, default=1.5,
                   help="split a blob into two markers when the ratio of its major to minor second moment is at "
                        "least this (default 1.5; one disc gives 1.0; 0 or less: never split pairs)")
    p.add_argument("--fit-clusters", action="store_true",
                   help="fit one more disc, by least squares, to blobs that one or two discs do not explain "
                        "(clusters of three markers); better recall on tight clusters, slower on cluttered video")
    p.add_argument("--no-lk", action="store_true", help="velocities by nearest neighbour only (no Lucas-Kanade)")
    p.add_argument("--fb-max", type=float, default=0.5, help="forward-backward LK error allowed, px (default 0.5)")
    p.add_argument("--nn-max", type=float, default=12.0, help="nearest-neighbour fallback gate, px (default 12)")
    p.set_defaults(func=cmd_detect)

    p = sub.add_parser("eval-detect", help="score candidates against the truth of a synthetic video",
                       description="Recall of visible markers, spurious candidates per frame, position and velocity "
                                   "error (median, 95th percentile), and markers merged into one blob.")
    p.add_argument("--candidates", required=True, metavar="C.csv")
    p.add_argument("--truth", required=True, metavar="T.csv")
    p.add_argument("--radius", type=float, default=3.0, help="match radius in pixels (default 3)")
    p.add_argument("--json", default=None, metavar="OUT.json")
    p.set_defaults(func=cmd_eval_detect)

    p = sub.add_parser("train", help="fit a labelling model (triplet Gaussians) on truth tracks or 3-D motion",
                       description="Fit one Gaussian per triangle of a graph on 2-D tracks: truth CSVs, or "
                                   "3-D motions projected at one or more azimuths (pelvis-following camera).")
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
    p.add_argument("--augment-seed", type=int, default=0)
    p.add_argument("--elevation", type=float, default=0.0, metavar="DEG")
    p.add_argument("--px-per-m", type=float, default=100.0, metavar="S", help="pixels per metre (default 100)")
    p.add_argument("--dropout", type=float, default=0.0, metavar="P",
                   help="hide each part with probability P in the training tracks (learns presence priors)")
    p.add_argument("--dropout-seed", type=int, default=0)
    p.add_argument("--graph", default="a", choices=["a", "b"], help="triangulated graph (default a)")
    p.add_argument("--var-floor", type=float, default=0.25,
                   help="eigenvalue floor of the covariances, px^2 (default 0.25)")
    p.add_argument("--presence-floor", type=float, default=0.01,
                   help="presence priors are clipped to [P, 1-P] (default 0.01)")
    p.add_argument("--out", required=True, metavar="model.json")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("label", help="label candidates with a model (exact dynamic programming)",
                       description="Label every frame of a candidates CSV: the globally best assignment of "
                                   "candidates to parts under the model (each candidate used at most once); "
                                   "unchosen candidates are clutter. Without --allow-missing a frame with fewer "
                                   "candidates than parts cannot be labelled: all its parts are written as "
                                   "missing and a warning counts such frames. With a view mixture (the default "
                                   "model), each 240-frame window is labelled by the view and scale that explain "
                                   "it best; the labels are then right modulo a left/right swap (an orthographic "
                                   "view from azimuth a shows the same dots as one from 360-a, mirrored).")
    p.add_argument("--candidates", required=True, metavar="C.csv", help="candidates CSV (frame,candidate,x,y,vx,vy)")
    p.add_argument("--model", default=None, metavar="model.json",
                   help="model or view mixture written by `biomotion train` (default: the model shipped with "
                        "biomotion, a 360-degree view mixture from synthetic gaits and CMU motion capture)")
    p.add_argument("--scale", default="auto", metavar="auto|none|F",
                   help="how much larger the person appears than in the model's training data: auto estimates it "
                        "by likelihood every 240 frames (default), none means 1, or a factor")
    p.add_argument("--graph", default=None, choices=["a", "b"], help="check that the model is for this graph")
    p.add_argument("--allow-missing", action="store_true",
                   help="let any number of parts be labelled missing (paper section 5)")
    p.add_argument("--out", required=True, metavar="labels.csv")
    p.set_defaults(func=cmd_label)

    p = sub.add_parser("eval", help="score labels against the truth",
                       description="Label-by-label and frame-by-frame error, false accept / false reject / "
                                   "wrong label, per-part error, and the same modulo a left/right swap.")
    p.add_argument("--labels", required=True, metavar="L.csv")
    p.add_argument("--truth", required=True, metavar="T.csv")
    p.add_argument("--radius", type=float, default=3.0,
                   help="a chosen candidate within this many pixels of the truth is correct (default 3)")
    p.add_argument("--json", default=None, metavar="OUT.json", help="also write the metrics as JSON")
    p.set_defaults(func=cmd_eval)

    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BiomotionError as exc:
        print(f"biomotion: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("biomotion: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1


if __name__ == "__main__":
    sys.exit(main())
