"""``make demo``: the main job on the embedded default, end to end, with a printed summary.

Steps (each one a plain file in the output folder):
1. synthesize a walk (seeded) and project it: ``walk.truth.csv``;
2. turn the truth into candidates with clutter and noise: ``candidates.csv``;
3. print a summary of what was made.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .cli import main as cli_main

__all__ = ["run_demo"]


def run_demo(out: Path) -> int:
    out.mkdir(parents=True, exist_ok=True)
    steps = [
        ["project", "--motion", "walk", "--seed", "1", "--frames", "300", "--azimuth", "0",
         "--px-per-m", "150", "--follow", "--out", str(out / "walk.truth.csv")],
        ["corrupt", str(out / "walk.truth.csv"), "--spurious", "5", "--jitter", "0.3", "--seed", "1",
         "--out", str(out / "candidates.csv")],
    ]
    for argv in steps:
        print("$ biomotion " + " ".join(argv), flush=True)
        code = cli_main(argv)
        if code:
            return code
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Run the biomotion demo on the embedded synthetic walk.")
    p.add_argument("--out", default="demo-out", help="output folder (default demo-out)")
    args = p.parse_args(argv)
    return run_demo(Path(args.out))


if __name__ == "__main__":
    sys.exit(main())
