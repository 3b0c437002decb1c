"""``make demo``: the main job on the embedded default, end to end.

1. ``synth``: render a seeded synthetic walk (noise, texture, 6 distractors) to walk.mp4 with its
   truth (walk.truth.csv) and settings (walk.json);
2. ``detect``: find the markers and their velocities -> candidates.csv;
3. ``train``: fit the triplet model on 12 other synthetic people walking, seen from about the
   same side (azimuth 40–50°) -> model.json;
4. ``label``: exact DP labelling, missing parts allowed -> labels.csv;
5. ``eval``: print the error table; 6. write overlay.mp4 (dots, part names, skeleton lines).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .cli import main as cli_main

__all__ = ["run_demo"]


def run_demo(out: Path, *, frames: int = 240) -> int:
    out.mkdir(parents=True, exist_ok=True)
    cam = ["--azimuth", "45", "--px-per-m", "200", "--size", "640x480"]
    steps = [
        ["synth", "--motion", "walk", "--seed", "1", "--frames", str(frames), *cam, "--follow", "--noise", "6",
         "--texture", "--distractors", "6", "--out", str(out / "walk.mp4")],
        ["detect", str(out / "walk.mp4"), "--out", str(out / "candidates.csv")],
        ["eval-detect", "--candidates", str(out / "candidates.csv"), "--truth", str(out / "walk.truth.csv")],
        ["train", "--motion", "walk", "--seeds", "11,12,13,14,15,16,17,18,19,20,21,22", "--frames", "300",
         "--azimuth", "40,45,50",
         "--px-per-m", "200", "--dropout", "0.02", "--out", str(out / "model.json")],
        ["label", "--candidates", str(out / "candidates.csv"), "--model", str(out / "model.json"), "--allow-missing",
         "--out", str(out / "labels.csv")],
        ["eval", "--labels", str(out / "labels.csv"), "--truth", str(out / "walk.truth.csv"),
         "--json", str(out / "eval.json")],
    ]
    for argv in steps:
        print("\n$ biomotion " + " ".join(argv), flush=True)
        code = cli_main(argv)
        if code:
            return code
    from ..tracks import read_candidates, read_labels
    from .overlay import write_overlay

    n = write_overlay(out / "walk.mp4", read_labels(out / "labels.csv"), out / "overlay.mp4",
                      candidates=read_candidates(out / "candidates.csv"))
    res = json.loads((out / "eval.json").read_text())
    print(f"\nwrote {out / 'overlay.mp4'} ({n} frames). Label error {res['label_error']:.2%}, "
          f"frame error {res['frame_error']:.2%}. Files in {out}/")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Run the biomotion demo on the embedded synthetic walk.")
    p.add_argument("--out", default="demo-out", help="output folder (default demo-out)")
    p.add_argument("--frames", type=int, default=240)
    args = p.parse_args(argv)
    return run_demo(Path(args.out), frames=args.frames)


if __name__ == "__main__":
    sys.exit(main())
