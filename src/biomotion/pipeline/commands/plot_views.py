"""``biomotion plot-views``: label error against viewpoint over several runs (the paper's Fig. 7)."""

from __future__ import annotations

import json
from pathlib import Path

from ...errors import BiomotionError
from .common import say

NAME = "plot-views"


def add_parser(sub):
    p = sub.add_parser(NAME, help="plot label error against viewing azimuth over several runs",
                       description="Collect the runs in the given folders (run.json of `biomotion run`, or a "
                                   "`batch` OUTDIR holding one folder per file) that were evaluated against truth "
                                   "and whose video records its viewpoint (the X.json that `synth` writes), and "
                                   "plot their label error, strict and modulo left/right, against the azimuth "
                                   "relative to the subject. Also writes the points as CSV beside the plot.")
    p.add_argument("runs", nargs="+", metavar="DIR", help="run folders or batch output folders")
    p.add_argument("--out", required=True, metavar="OUT.png", help="the plot (PNG); OUT.csv holds the points")
    p.add_argument("--title", default=None, help="plot title")
    return p


def _records(paths: list[str]):
    for item in paths:
        p = Path(item)
        if p.is_file() and p.name == "run.json":
            files = [p]
        elif (p / "run.json").is_file():
            files = [p / "run.json"]
        elif p.is_dir():
            files = sorted(p.glob("*/run.json"))
        else:
            raise BiomotionError(f"{item}: no such run folder")
        for f in files:
            try:
                yield f, json.loads(f.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise BiomotionError(f"{f}: not a readable run.json ({exc})") from None


def main(args) -> int:
    from ...fileio import atomic_write
    from ..plots import plot_view_errors

    rows, skipped = [], 0
    for f, rec in _records(args.runs):
        view, ev = rec.get("view"), rec.get("eval")
        if not view or not ev:
            skipped += 1
            continue
        rows.append({"azimuth": float(view["azimuth"]) % 360, "label_error": ev["label_error"],
                     "label_error_mod_swap": ev["label_error_mod_swap"], "frame_error": ev["frame_error"],
                     "run": str(f.parent)})
    if not rows:
        raise BiomotionError("none of the runs has both an evaluation (truth beside the video) and a recorded "
                             "viewpoint (the synth JSON beside the video)")
    plot_view_errors(rows, args.out, title=args.title)
    csv_path = Path(args.out).with_suffix(".csv")
    with atomic_write(csv_path) as fh:
        fh.write("azimuth,label_error,label_error_mod_swap,frame_error,run\n")
        for r in sorted(rows, key=lambda r: r["azimuth"]):
            fh.write(f"{r['azimuth']:g},{r['label_error']:.6f},{r['label_error_mod_swap']:.6f},"
                     f"{r['frame_error']:.6f},{r['run']}\n")
    say(f"plotted {len(rows)} run(s)" + (f" ({skipped} without truth or viewpoint left out)" if skipped else "")
        + f" -> {args.out}, {csv_path}")
    return 0
