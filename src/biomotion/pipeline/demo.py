"""``make demo``: the main job on the embedded default, end to end, with the default model.

1. ``biomotion synth``: render a seeded synthetic walk (noise, background texture, 6 moving
   distractor blobs; azimuth 60°, between the walker's right side and front, with a following
   camera) to ``walk.mp4``, with its truth (``walk.truth.csv``) and settings (``walk.json``);
2. ``biomotion run``: detect, track and label it with the default model shipped in the package
   (a 360° view mixture; the walker is not one it was trained on), missing parts allowed; the
   truth beside the video makes it print the error table and write ``eval.json``,
   ``eval.txt``, ``errors.png`` (per-part errors) and ``overlay.mp4`` (dots, part names,
   skeleton lines) into ``run/``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .cli import main as cli_main

__all__ = ["run_demo"]


def run_demo(out: Path, *, frames: int = 240) -> int:
    """Render the demo video into ``out`` and run it; return the exit status."""
    out.mkdir(parents=True, exist_ok=True)
    steps = [
        ["synth", "--motion", "walk", "--seed", "1", "--frames", str(frames), "--azimuth", "60", "--px-per-m", "200",
         "--size", "640x480", "--follow", "--noise", "6", "--texture", "--distractors", "6",
         "--out", str(out / "walk.mp4")],
        ["run", str(out / "walk.mp4"), "--out", str(out / "run"), "--allow-missing"],
    ]
    for argv in steps:
        print("\n$ biomotion " + " ".join(argv), flush=True)
        code = cli_main(argv)
        if code:
            return code
    res = json.loads((out / "run" / "eval.json").read_text())
    print(f"\nLabel error {res['label_error']:.2%} label-by-label, {res['frame_error']:.2%} frame-by-frame. "
          f"Overlay: {out / 'run' / 'overlay.mp4'}; per-part errors: {out / 'run' / 'errors.png'}; "
          f"all files in {out}/")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Run the biomotion demo on the embedded synthetic walk.")
    p.add_argument("--out", default="demo-out", help="output folder (default demo-out)")
    p.add_argument("--frames", type=int, default=240, help="frames to render (default 240)")
    args = p.parse_args(argv)
    return run_demo(Path(args.out), frames=args.frames)


if __name__ == "__main__":
    sys.exit(main())
