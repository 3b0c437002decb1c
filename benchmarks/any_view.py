"""Any viewpoint (issue "Any viewpoint..."): an unseen synthetic walker from pixels, all round.

    python benchmarks/any_view.py [--frames 200] [--step 15] [--out benchmarks/results/any_view.txt]
                                  [--model M] [--tune] [--azimuths A,B,...] [--widen F]

Renders walk (seed 41) at subject-relative azimuths 0, step, ..., 360 − step, and walk-turns
(seed 42) and dance (seed 43) at 0, 90, 180 and 270 (following camera, 200 px/m, 640×480,
noise 6, texture, 6 distractors); runs each through `biomotion run --allow-missing` with the
default 360° model (``--model`` for another) and every other setting at its default; prints the
label error per video: strict, modulo a left/right swap, modulo the mirror image (the swap with
depth reversed, `biomotion.pipeline.evaluate`), and the last also counting hidden parts
labelled where they are. None of these seeds is in the default
model's training. ``--tune`` runs the tuning seeds instead (walk 61, walk-turns 62, dance 63),
the ones to choose settings on, into ``any_view_tune.txt``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from biomotion.pipeline.cli import main as cli


def _quiet(*argv) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return cli([str(a) for a in argv])


def one(work: Path, style: str, seed: int, azimuth: float, frames: int, model: str | None = None,
        widen: float | None = None) -> dict:
    video = work / f"{style}-{seed}-{azimuth:03.0f}.mp4"
    code = _quiet("synth", "--motion", style, "--seed", seed, "--frames", frames, "--azimuth", azimuth, "--follow",
                  "--px-per-m", 200, "--noise", 6, "--texture", "--distractors", 6, "--out", video)
    assert code == 0, (style, azimuth)
    out = work / video.stem
    t0 = time.perf_counter()
    code = _quiet("run", video, "--out", out, "--allow-missing", "--no-overlay", *(("--model", model) if model else ()),
                  *(("--widen", widen) if widen is not None else ()))
    assert code == 0, (style, azimuth)
    rec = json.loads((out / "run.json").read_text())
    ev = json.loads((out / "eval.json").read_text())
    return {"style": style, "seed": seed, "azimuth": azimuth, "frames": ev["frames"],
            "label_error": ev["label_error"], "label_error_mod_swap": ev["label_error_mod_swap"],
            "label_error_mirror": ev["label_error_mirror"],
            "label_error_mirror_hidden_found": ev["label_error_mirror_hidden_found"],
            "frame_error": ev["frame_error"], "inexact": rec["label"]["inexact_frames"],
            "seconds": time.perf_counter() - t0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--step", type=float, default=15.0)
    ap.add_argument("--out", default=None, help="results file (default benchmarks/results/any_view.txt, "
                    "any_view_tune.txt with --tune)")
    ap.add_argument("--model", default=None, help="model or mixture JSON (default: the packaged model)")
    ap.add_argument("--tune", action="store_true", help="the tuning seeds (walk 61, walk-turns 62, dance 63)")
    ap.add_argument("--azimuths", default=None, help="the walk's azimuths, comma-separated (default: every --step)")
    ap.add_argument("--widen", type=float, default=None, help="run's --widen (default: run's default)")
    args = ap.parse_args(argv)
    seeds = (61, 62, 63) if args.tune else (41, 42, 43)
    out_file = args.out or f"benchmarks/results/any_view{'_tune' if args.tune else ''}.txt"
    azimuths = ([float(a) for a in args.azimuths.split(",")] if args.azimuths
                else [float(a) for a in np.arange(0.0, 360.0, args.step)])
    rows = []
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        for az in azimuths:
            rows.append(one(work, "walk", seeds[0], az, args.frames, args.model, args.widen))
            print(rows[-1], flush=True)
        for style, seed in (("walk-turns", seeds[1]), ("dance", seeds[2])):
            for az in (0.0, 90.0, 180.0, 270.0):
                rows.append(one(work, style, seed, az, args.frames, args.model, args.widen))
                print(rows[-1], flush=True)
    lines = ["| motion | azimuth | label error | mod L/R | mod mirror | mod mirror, hidden found | frame error "
             "| inexact frames |", "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['style']} {r['seed']} | {r['azimuth']:g} | {r['label_error']:.2%} | {r['label_error_mod_swap']:.2%} "
              f"| {r['label_error_mirror']:.2%} | {r['label_error_mirror_hidden_found']:.2%} "
              f"| {r['frame_error']:.2%} | {r['inexact']} |" for r in rows]
    walk = [r for r in rows if r["style"] == "walk"]
    for key, name in (("label_error_mod_swap", "mod L/R"), ("label_error_mirror", "mod mirror image"),
                      ("label_error_mirror_hidden_found", "mod mirror image, hidden found")):
        worst = max(walk, key=lambda r: r[key])
        lines.append(f"{'' if key != 'label_error_mod_swap' else chr(10)}walk: {name} at most {worst[key]:.2%} "
                     f"({worst['azimuth']:g} deg; <= 2% at every azimuth: "
                     f"{'yes' if all(r[key] <= 0.02 for r in walk) else 'no'})")
    lines.append(f"walk: strict mean {np.mean([r['label_error'] for r in walk]):.2%}")
    text = "\n".join(lines)
    print(text)
    Path(out_file).write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
