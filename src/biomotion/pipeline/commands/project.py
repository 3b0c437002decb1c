"""``biomotion project``: 3-D motion to a 2-D truth CSV (orthographic camera, no pixels)."""

from __future__ import annotations

from .common import add_camera_args, add_motion_args, camera_from, motion_from, say, say_leaving, say_motion, view_text

NAME = "project"


def add_parser(sub):
    p = sub.add_parser(NAME, help="project 3-D motion to a 2-D truth CSV (no rendering)",
                       description="Project a 3-D motion with the orthographic camera and write the "
                                   "truth CSV (frame,part,x,y,vx,vy,visible).")
    add_motion_args(p)
    add_camera_args(p)
    p.add_argument("--out", required=True, metavar="X.truth.csv", help="output truth CSV")
    return p


def main(args) -> int:
    from ...camera import project_motion
    from ...tracks import write_truth

    motion = motion_from(args)
    camera, view = camera_from(args, motion)
    truth = project_motion(motion, camera)
    write_truth(truth, args.out)
    say_motion(motion)
    say(f"projected {motion.n_frames} frames x {len(motion.parts)} parts at {motion.fps:g} Hz "
        f"(azimuth {view_text(view)}, elevation {camera.elevation:g}, {camera.px_per_m:g} px/m) -> {args.out}; "
        f"visible {truth.visible.mean():.1%}")
    say_leaving(truth, camera)
    return 0
