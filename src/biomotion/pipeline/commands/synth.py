"""``biomotion synth``: 3-D motion to a rendered point-light video with exact ground truth."""

from __future__ import annotations

import argparse

from .common import (add_camera_args, add_motion_args, camera_from, command_line, motion_from, say, say_leaving,
                     say_motion, view_text)

NAME = "synth"


def add_render_args(p) -> None:
    """The rendering options (shared with ``batch --synth``); defaults from `SynthSettings`."""
    from ...render.settings import SynthSettings

    d = SynthSettings()
    p.add_argument("--radius", type=float, default=d.radius_m, metavar="M",
                   help=f"marker radius in metres (default {d.radius_m:g})")
    p.add_argument("--noise", type=float, default=d.noise, metavar="SIGMA",
                   help=f"pixel noise sigma, grey levels (default {d.noise:g})")
    p.add_argument("--texture", action="store_true", help="add a smooth random background texture")
    p.add_argument("--distractors", type=int, default=d.distractors, metavar="K",
                   help=f"moving marker-like distractor blobs (default {d.distractors})")
    p.add_argument("--flicker", type=float, default=d.flicker, metavar="F",
                   help=f"brightness flicker: gain 1+N(0,F^2) a frame (default {d.flicker:g})")
    p.add_argument("--dropout", type=float, default=d.dropout, metavar="P",
                   help=f"probability a marker is hidden in a frame (default {d.dropout:g})")
    p.add_argument("--glow", type=float, default=d.glow_px, metavar="PX",
                   help=f"soft glow (Gaussian sigma, px; 0 = off; default {d.glow_px:g})")
    p.add_argument("--no-msaa", action="store_true", help="render without anti-aliasing")
    p.add_argument("--codec", default=None, choices=["mp4v", "ffv1"],
                   help="video codec (default from the extension: .mp4 -> mp4v, .mkv/.avi -> ffv1 lossless)")


class _OptionParser(argparse.ArgumentParser):
    def error(self, message):  # a bad --synth option is a user mistake, not an exit from inside a batch
        from ...errors import BiomotionError

        raise BiomotionError(f"bad --synth options: {message}")


def synth_option_parser():
    """A parser of ``synth``'s options (for ``batch --synth``), raising `BiomotionError` on a bad one."""
    p = _OptionParser(prog="biomotion batch --synth", add_help=False)
    add_motion_args(p)
    add_camera_args(p)
    add_render_args(p)
    p.add_argument("--out", required=True)
    return p


def settings_from(args):
    from ...render.synth import SynthSettings

    return SynthSettings(radius_m=args.radius, noise=args.noise, texture=args.texture,
                         distractors=args.distractors, flicker=args.flicker, dropout=args.dropout,
                         glow_px=args.glow, msaa=not args.no_msaa, seed=args.seed)


def add_parser(sub):
    p = sub.add_parser(NAME, help="render a synthetic point-light video with exact ground truth",
                       description="Render glowing marker spheres (pyrender on OSMesa) over a noisy background "
                                   "and write X.mp4 (or .mkv/.avi), X.truth.csv and X.json (all settings and "
                                   "seeds: the same command gives the same files).")
    add_motion_args(p)
    add_camera_args(p)
    add_render_args(p)
    p.add_argument("--record-command", action="store_true", help="store the command line in X.json")
    p.add_argument("--out", required=True, metavar="X.mp4", help="output video (.mp4, .mkv or .avi)")
    return p


def render(args, out, *, command: str | None = None, progress: bool | None = None):
    """Render the motion and camera of ``args`` to ``out``; return (metadata written, the
    `SyntheticVideo`, its motion, camera and view)."""
    from ...render.synth import SyntheticVideo, write_synthetic_video
    from ...video import codec_for

    codec_for(out, args.codec)  # check the codec and extension before any work
    settings = settings_from(args)
    settings.check()
    motion = motion_from(args)
    camera, view = camera_from(args, motion)
    video = SyntheticVideo(motion, camera, settings)
    meta = write_synthetic_video(video, out, codec=args.codec, view=view, command=command, progress=progress)
    return meta, video, motion, camera, view


def main(args) -> int:
    meta, video, motion, camera, view = render(args, args.out, command=command_line() if args.record_command else None)
    say_motion(motion)
    say(f"rendered {motion.n_frames} frames {camera.width}x{camera.height} at {meta['render_fps']:.0f} frames/s "
        f"({meta['codec']}; azimuth {view_text(view)}) -> {meta['video']}, {meta['truth']}; "
        f"visible {video.truth.visible.mean():.1%} "
        f"(occluded {int(video.occluded.sum())}, dropped {int(video.dropped.sum())})")
    say_leaving(video.truth, camera)
    return 0
