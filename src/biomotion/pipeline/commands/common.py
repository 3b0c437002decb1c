"""Helpers shared by the command modules: motion and camera options, messages, small parsers."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from ...errors import BiomotionError

__all__ = ["add_motion_args", "add_camera_args", "motion_from", "camera_from", "say", "warn", "say_motion",
           "say_leaving", "view_text", "parse_azimuths", "parse_seeds", "parse_label_scale", "write_json",
           "command_line"]


def add_motion_args(p: argparse.ArgumentParser, *, required: bool = True) -> None:
    p.add_argument("--motion", required=required, metavar="SRC",
                   help="a synthetic style (walk, walk-turns, happy-walk, dance) or a motion file "
                        "(.bvh, .amc, .c3d, .csv)")
    p.add_argument("--seed", type=int, default=0, help="seed of a synthetic motion and of the rendering (default 0)")
    p.add_argument("--frames", type=int, default=None,
                   help="number of frames (synthetic default 300; files: all)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate in Hz (default: the source's own; synthetic 60)")
    p.add_argument("--scale", type=float, default=None,
                   help="metres per file unit, overriding the unit inferred from the stature")
    p.add_argument("--asf", default=None, help="ASF skeleton for an .amc motion (default: found beside it)")
    p.add_argument("--mapping", default=None, help="marker-to-part mapping JSON for a .c3d motion")


def add_camera_args(p: argparse.ArgumentParser) -> None:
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


def motion_from(args: argparse.Namespace):
    from ...motion import load_motion

    return load_motion(args.motion, seed=args.seed, n_frames=args.frames, fps=args.fps,
                       scale=args.scale, asf=args.asf, mapping=args.mapping)


def camera_from(args: argparse.Namespace, motion):
    """(camera, view) for the motion: ``--azimuth`` relative to its facing unless --world-azimuth."""
    from ...camera import parse_size, subject_camera

    w, h = parse_size(args.size)
    return subject_camera(motion, azimuth=float(args.azimuth), elevation=args.elevation, px_per_m=args.px_per_m,
                          width=w, height=h, follow=args.follow, world=args.world_azimuth)


def say(msg: str) -> None:
    print(msg, flush=True)


def warn(msg: str) -> None:
    print(f"biomotion: warning: {msg}", file=sys.stderr, flush=True)


def say_motion(motion) -> None:
    """Tell the user what was inferred about a motion file (unit, derived joints)."""
    notes = [motion.meta["unit_note"]] if motion.meta.get("unit_note") else []
    if motion.meta.get("derived_parts"):
        notes.append("derived " + ", ".join(motion.meta["derived_parts"]) + " (midpoint of the shoulders)")
    if notes:
        say(f"{motion.source}: " + "; ".join(notes))


def say_leaving(truth, camera) -> None:
    from ...camera import frames_leaving

    n = frames_leaving(truth, camera)
    if n:
        say(f"note: the subject leaves the frame in {n} of {truth.n_frames} frames "
            f"(use --follow, a larger --size or a smaller --px-per-m to keep it in view)")


def view_text(view: dict) -> str:
    if view["relative"]:
        return (f"{view['azimuth']:g} relative to the subject facing {view['facing_deg']:.1f} deg; "
                f"world {view['world_azimuth_deg']:.1f}")
    return f"{view['azimuth']:g} (world)"


def parse_azimuths(text: str) -> list[float]:
    try:
        out = [float(a) for a in str(text).split(",") if a.strip()]
    except ValueError:
        raise BiomotionError(f"bad --azimuth {text!r}: expected degrees, e.g. 0 or 0,45,90") from None
    if not out or not all(np.isfinite(out)):
        raise BiomotionError(f"bad --azimuth {text!r}: expected finite degrees, e.g. 0 or 0,45,90")
    return out


def parse_seeds(text: str) -> list[int]:
    try:
        out = [int(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise BiomotionError(f"bad --seeds {text!r}: expected integers, e.g. 1,2,3") from None
    if not out:
        raise BiomotionError("--seeds needs at least one seed")
    if min(out) < 0:
        raise BiomotionError(f"bad --seeds {text!r}: seeds must be 0 or more")
    return out


def parse_label_scale(text: str):
    """``--scale`` of label/run: "auto", None (for none or 1) or a positive factor."""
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


def write_json(path, obj: dict) -> None:
    """Write metrics as indented JSON, atomically."""
    from ...fileio import atomic_write

    with atomic_write(path) as fh:
        json.dump(obj, fh, indent=1)


def command_line() -> str:
    """The command as typed (for provenance records)."""
    return "biomotion " + " ".join(sys.argv[1:])
