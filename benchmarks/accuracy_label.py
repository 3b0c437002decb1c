"""Labelling accuracy on clean projections (the paper's setting), synthetic and real motion.

Prints label-by-label / frame-by-frame error (and modulo a left/right swap) for:
  * synthetic walk -> walk (different seeds), graphs (a) and (b), all parts present;
  * the same with 10 spurious candidates a frame; with one random part removed a frame and
    missing parts allowed (false accept / false reject / wrong label reported);
  * real data from $BIOMOTION_MOCAP (train on some Bandai and CMU walks, test on others),
    when the folder is there.

Usage: python benchmarks/accuracy_label.py [--azimuth 45] [--jitter 0.0] [--quick]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from biomotion.body import get_graph
from biomotion.camera import project_motion, subject_camera
from biomotion.corrupt import corrupt
from biomotion.label import compile_model, fit_model
from biomotion.label.default import find_mocap
from biomotion.label.run import label_candidates, training_truths
from biomotion.motion import load_motion, synthesize
from biomotion.pipeline.evaluate import evaluate_labels

MOCAP = find_mocap() or Path("/nonexistent")  # $BIOMOTION_MOCAP or the shared folder beside the repository


def run_case(model, truth, *, allow_missing=False, seed=0, **corruption):
    cands, _, kept = corrupt(truth, seed=seed, **corruption)
    labels, st = label_candidates(compile_model(model), cands, allow_missing=allow_missing)
    return evaluate_labels(labels, kept), st


def row(name, r, st):
    extra = ""
    if r.get("false_accept") or r.get("false_reject") or "drop" in name:
        extra = (f"  FA {r['false_accept_rate']:.2%} FR {r['false_reject_rate']:.2%} "
                 f"WL {r['wrong_label_rate']:.2%}")
    print(f"{name:44s} {r['label_error']:8.2%} {r['frame_error']:8.2%}   "
          f"{r['label_error_mod_swap']:8.2%} {r['frame_error_mod_swap']:8.2%}  {st.fps:7.0f}{extra}", flush=True)


def test_truth(motion, az, jitter_seed=0):
    cam, _ = subject_camera(motion, azimuth=az, follow=True)  # relative to the subject, as training
    t = project_motion(motion, cam)
    t.visible = ~np.isnan(t.xy[..., 0])
    return t


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--azimuth", type=float, default=45.0)
    ap.add_argument("--jitter", type=float, default=0.0, help="position noise of the test candidates, px")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    az = args.azimuth
    n_train, n_test, frames = (3, 2, 300) if args.quick else (6, 4, 600)
    print(f"azimuth {az:g}, test jitter {args.jitter:g} px; columns: label err, frame err, "
          f"(mod L/R swap), frames/s")
    train = training_truths([synthesize("walk", seed=100 + s, n_frames=frames) for s in range(n_train)], [az])
    tests = [test_truth(synthesize("walk", seed=s, n_frames=frames), az) for s in range(n_test)]

    def pooled(model, **kw):
        rs, sts = zip(*(run_case(model, t, seed=i, jitter=args.jitter, **kw) for i, t in enumerate(tests)))
        keys = ["label_error", "frame_error", "label_error_mod_swap", "frame_error_mod_swap",
                "false_accept_rate", "false_reject_rate", "wrong_label_rate", "false_accept", "false_reject"]
        r = {k: float(np.mean([x[k] for x in rs])) for k in keys}
        return r, {"fps": float(np.mean([s["fps"] for s in sts]))}

    for g in ("a", "b"):
        model = fit_model(train, get_graph(g))
        row(f"synthetic walk->walk, graph {g}", *pooled(model))
        row(f"  + 10 spurious a frame, graph {g}", *pooled(model, spurious=10))
        row(f"  one part drop a frame, missing allowed, {g}", *pooled(model, drop_per_frame=1, allow_missing=True))
        row(f"  all present, missing allowed, graph {g}", *pooled(model, allow_missing=True))

    if MOCAP.is_dir():
        bandai = sorted((MOCAP / "bandai-namco-1").glob("dataset-1_walk_*_00[12].bvh"))
        train_files = [p for p in bandai if p.name.endswith("_001.bvh")] + [MOCAP / "cmu" / "35_01.amc"]
        test_files = [p for p in bandai if p.name.endswith("_002.bvh")]
        if args.quick:
            train_files, test_files = train_files[:6] + train_files[-1:], test_files[:4]
        t0 = time.perf_counter()
        tr = training_truths([load_motion(str(p), fps=60.0) for p in train_files], [az])
        te = [test_truth(load_motion(str(p), fps=60.0), az) for p in test_files]
        print(f"real: train {len(train_files)} files (Bandai *_001 walks + CMU 35_01), test {len(test_files)} "
              f"Bandai *_002 walks, resampled to 60 Hz ({time.perf_counter() - t0:.1f} s to load)")
        for g in ("a", "b"):
            model = fit_model(tr, get_graph(g))
            rs, sts = zip(*(run_case(model, t, seed=i, jitter=args.jitter) for i, t in enumerate(te)))
            n = [x["frames"] for x in rs]
            r = {k: float(np.average([x[k] for x in rs], weights=n)) for k in
                 ["label_error", "frame_error", "label_error_mod_swap", "frame_error_mod_swap"]}
            row(f"real walks (Bandai+CMU), graph {g}", r, {"fps": float(np.mean([s["fps"] for s in sts]))})


if __name__ == "__main__":
    main()
