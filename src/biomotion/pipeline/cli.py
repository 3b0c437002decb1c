"""The ``biomotion`` command line.

Every sub-command reads and writes the plain files of DESIGN.md §5. A user mistake (missing
file, bad format, bad option) ends with one ``biomotion: error: ...`` line on stderr and exit
status 2; outputs are written atomically, so a failed command leaves no file behind.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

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
                       help="viewing azimuth(s) in degrees, comma separated (default 0: right side)")
    else:
        p.add_argument("--azimuth", type=float, required=True, metavar="DEG",
                       help="viewing azimuth in degrees: 0 sees the right side, 90 the front")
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


def _camera_from(args: argparse.Namespace, azimuth: float | None = None):
    from ..camera import OrthoCamera, parse_size

    w, h = parse_size(args.size)
    return OrthoCamera(azimuth=float(args.azimuth if azimuth is None else azimuth), elevation=args.elevation,
                       px_per_m=args.px_per_m, width=w, height=h, follow=args.follow)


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


# ----------------------------------------------------------------------------- commands

def cmd_project(args: argparse.Namespace) -> int:
    from ..camera import project_motion
    from ..tracks import write_truth

    motion = _motion_from(args)
    camera = _camera_from(args)
    truth = project_motion(motion, camera)
    write_truth(truth, args.out)
    missing = motion.missing_parts()
    _say(f"projected {motion.n_frames} frames x {len(motion.parts)} parts at {motion.fps:g} Hz "
         f"(azimuth {camera.azimuth:g}, elevation {camera.elevation:g}, {camera.px_per_m:g} px/m) -> {args.out}; "
         f"visible {truth.visible.mean():.1%}" + (f"; parts the source lacks: {', '.join(missing)}" if missing else ""))
    return 0


def cmd_corrupt(args: argparse.Namespace) -> int:
    from ..corrupt import corrupt
    from ..tracks import read_truth, write_candidates

    truth = read_truth(args.truth)
    cands, source = corrupt(truth, spurious=args.spurious, drop=args.drop, drop_per_frame=args.drop_per_frame,
                            jitter=args.jitter, seed=args.seed)
    write_candidates(cands, args.out)
    counts = cands.counts()
    _say(f"{cands.n_frames} frames, {counts.mean():.1f} candidates per frame "
         f"({(source >= 0).sum(1).mean():.1f} real, {(source == -1).sum(1).mean():.1f} spurious) -> {args.out}")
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
    p.set_defaults(func=cmd_corrupt)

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
