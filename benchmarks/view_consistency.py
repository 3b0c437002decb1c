"""Keeping the view across windows (`biomotion.label.scale`, "Keeping the view"): long videos.

    python benchmarks/view_consistency.py [--frames 960] [--step 30] [--margins 0,1] [--tune]
                                          [--out benchmarks/results/view_consistency.txt]

Renders walk (seed 41) at subject-relative azimuths 0, step, ..., 360 − step and walk-turns
(seed 42) at 0, 90, 180 and 270, ``--frames`` frames each (four 240-frame windows by default),
with the video settings of `benchmarks/any_view.py` (following camera, 200 px/m, 640×480,
noise 6, texture, 6 distractors); detects each once; labels the candidates with the default 360°
model as `biomotion run` does (missing parts allowed, scale estimated, online temporal, widening
2, the 15 ms search budget) once per ``ScaleSearch.switch_margin`` of ``--margins`` (0: the view
changes to any better component, as before the margin existed). Prints per video and margin
the component chosen for each window, how many times it changed, and the label error (strict,
modulo left/right, modulo the mirror image). A straight walk is seen from one view all along,
so every change of view there is a flip between two components that explain the same dots
(a and 360° − a), which exchanges the person's left and right labels mid-video.
``--tune`` runs the tuning seeds (walk 61, walk-turns 62) into ``view_consistency_tune.txt``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np


def _render_and_detect(job):
    """Worker: (style, seed, azimuth, frames) -> (key, candidates, truth)."""
    from biomotion.camera import subject_camera
    from biomotion.detect import detect_video
    from biomotion.motion import synthesize
    from biomotion.render.synth import SynthSettings, SyntheticVideo

    style, seed, az, frames = job
    motion = synthesize(style, seed=seed, n_frames=frames)
    cam, _ = subject_camera(motion, azimuth=az, px_per_m=200, width=640, height=480, follow=True)
    video = SyntheticVideo(motion, cam, SynthSettings(noise=6, texture=True, distractors=6, seed=seed))
    cands, _ = detect_video(video.frames(), threaded=False)
    return (style, seed, az), cands, video.truth


def main(argv=None) -> int:
    from biomotion.label import compile_model
    from biomotion.label.default import default_model_path
    from biomotion.label.mixture import load_labeller
    from biomotion.label.run import label_candidates
    from biomotion.label.scale import ScaleSearch
    from biomotion.pipeline.evaluate import evaluate_labels
    from biomotion.label.defaults import DEFAULT_WIDEN

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=960)
    ap.add_argument("--step", type=float, default=30.0)
    ap.add_argument("--margins", default="0,1", help="switch margins to compare, nats per sampled frame")
    ap.add_argument("--tune", action="store_true", help="the tuning seeds (walk 61, walk-turns 62)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    seeds = (61, 62) if args.tune else (41, 42)
    out_file = Path(args.out or f"benchmarks/results/view_consistency{'_tune' if args.tune else ''}.txt")
    margins = [float(m) for m in args.margins.split(",")]
    jobs = [("walk", seeds[0], float(a), args.frames) for a in np.arange(0.0, 360.0, args.step)]
    jobs += [("walk-turns", seeds[1], a, args.frames) for a in (0.0, 90.0, 180.0, 270.0)]
    mix = load_labeller(default_model_path())
    cms = [compile_model(m) for m in mix.models]
    t0 = time.perf_counter()
    given = " ".join(argv if argv is not None else sys.argv[1:])
    lines = [f"# python benchmarks/view_consistency.py{' ' + given if given else ''} "
             f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {args.frames} frames a video, "
             f"240-frame windows, the default model, labelled as `run` does)",
             "| motion | azimuth | margin | view per window | changes | label error | mod L/R | mod mirror |",
             "|---|---|---|---|---|---|---|---|"]
    summary = {m: {"changes": 0, "walk_changes": 0, "err": [], "mirror": []} for m in margins}
    with mp.get_context("spawn").Pool(args.workers) as pool:
        for (style, seed, az), cands, truth in pool.imap(_render_and_detect, jobs):
            for m in margins:
                labels, st = label_candidates(cms, cands, allow_missing=True, scale="auto", view_azimuths=mix.azimuths,
                                              temporal="online", widen=DEFAULT_WIDEN, search=ScaleSearch(switch_margin=m))
                ev = evaluate_labels(labels, truth)
                changes = int(sum(a != b for a, b in zip(st.views, st.views[1:])))
                summary[m]["changes"] += changes
                summary[m]["walk_changes"] += changes if style == "walk" else 0
                summary[m]["err"].append(ev["label_error_mod_swap"])
                summary[m]["mirror"].append(ev["label_error_mirror"])
                lines.append(f"| {style} {seed} | {az:g} | {m:g} | {', '.join(f'{v:g}' for v in st.views)} | {changes} "
                             f"| {ev['label_error']:.2%} | {ev['label_error_mod_swap']:.2%} "
                             f"| {ev['label_error_mirror']:.2%} |")
                print(lines[-1], flush=True)
    lines.append("")
    for m, s in summary.items():
        lines.append(f"margin {m:g}: {s['walk_changes']} changes of view on the straight walks "
                     f"({s['changes']} in all); mean label error mod L/R {np.mean(s['err']):.2%}, "
                     f"mod mirror {np.mean(s['mirror']):.2%}")
    lines.append(f"({time.perf_counter() - t0:.0f} s)")
    text = "\n".join(lines)
    print("\n".join(lines[-len(margins) - 1:]))
    out_file.parent.mkdir(parents=True, exist_ok=True)
    out_file.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
