"""Person present? The person-present score's two error rates against the threshold, and the
worst-case labelling time at m ≈ 32 candidates (issue: any viewpoint, frames without a person).

Frames with a person: synthetic walkers and happy walkers the default model never saw (seeds
41, 42), at subject-relative azimuths 0–330° in 30° steps, 200 px/m (the default model's scale),
following camera, 5% of parts dropped, 16 spurious points a frame (m ≈ 31). Frames without:
16–32 clutter points spread over the same image region, moving like body parts. Every frame is
labelled by the default 360° mixture with missing parts allowed, windows of 60 frames (each
window's view chosen by likelihood), the default search budget, and no threshold, so the score
of every frame is known; then the rates are read off at each threshold, for the labeller's
decision (the median score of the frames within ``DEFAULT_PERSON_SMOOTH`` frames, inside each
window: `biomotion.label.run.person_decisions`) and for each frame's score alone. (The labeller
itself scores a frame whose relaxed bound is already below the threshold by that bound, an
upper bound of the score used here.) The default threshold and smoothing are set on other
seeds (``--tune``: walk 201 and 202, happy walk 201), never on these.

With ``--widen F`` (F > 1) every window is labelled by the fitted model too, and the decision is
the labeller's with its second opinion (`SequenceLabeller` ``fitted_threshold``): a person when
the widened decision at the threshold, or the fitted one at `DEFAULT_PERSON_THRESHOLD`, says
so; on the side-view components, which are not widened, the fitted one alone. The table is then
against the widened threshold.

Prints the rates at the default threshold, a table against the threshold, the labelling rate and
the slowest frame, and writes the two error rates against the threshold as a PNG.

Usage: python benchmarks/person_present.py [--frames 60] [--png benchmarks/results/person_present.png] [--tune]
                                          [--model M] [--widen F] [--save-scores PKL]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from biomotion.camera import project_motion, subject_camera  # noqa: E402
from biomotion.corrupt import corrupt  # noqa: E402
from biomotion.label import compile_model  # noqa: E402
from biomotion.label.default import default_model_path  # noqa: E402
from biomotion.label.defaults import DEFAULT_PERSON_THRESHOLD, DEFAULT_WIDEN, person_threshold_for  # noqa: E402
from biomotion.label.mixture import load_labeller  # noqa: E402
from biomotion.label.run import (DEFAULT_PERSON_SMOOTH, SequenceLabeller,  # noqa: E402
                                 person_decisions)
from biomotion.motion import synthesize  # noqa: E402
from biomotion.motion.normalise import facing_azimuth, world_azimuth  # noqa: E402


def clutter_frames(truth, n_frames, rng, lo_n=16, hi_n=32):
    out = []
    for t in range(n_frames):
        ref = truth.xy[t][~np.isnan(truth.xy[t, :, 0])]
        lo, hi = ref.min(0), ref.max(0)
        pad = 0.25 * (hi - lo)
        n = int(rng.integers(lo_n, hi_n + 1))
        pos = rng.uniform(lo - pad, hi + pad, (n, 2))
        vel = truth.v[t][rng.integers(0, truth.v.shape[1], n)] + rng.normal(0, 0.7, (n, 2))
        out.append(np.concatenate([pos, vel], 1))
    return out


#: the fitted model's threshold for its second opinion on widened labelling (SequenceLabeller's "auto")
second_threshold = DEFAULT_PERSON_THRESHOLD


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=60, help="frames per view and walker (and as many of clutter)")
    ap.add_argument("--png", default="benchmarks/results/person_present.png")
    ap.add_argument("--tune", action="store_true",
                    help="the tuning walkers (walk 201, 202, happy walk 201) instead of the reported ones (41, 42)")
    ap.add_argument("--model", default=None, help="model or mixture JSON (default: the packaged model)")
    ap.add_argument("--widen", type=float, default=DEFAULT_WIDEN,
                    help=f"labelling's covariance widening factor (default {DEFAULT_WIDEN:g}, as the command line)")
    ap.add_argument("--save-scores", default=None, metavar="PKL",
                    help="also write every window's scores to this pickle: {'widened': {'person': [...], 'clutter': "
                    "[...]} (None for a window whose component is not widened), 'fitted': the same with the fitted "
                    "model's (None without widening)}")
    args = ap.parse_args()
    mix = load_labeller(args.model or default_model_path())
    cms = [compile_model(m) for m in mix.models]
    seq = SequenceLabeller(cms, allow_missing=True, view_azimuths=mix.azimuths, scale=None, person_threshold=None,
                           widen=args.widen)
    # widened, the labeller's decision is the widened one OR the fitted model's second opinion
    # (SequenceLabeller ``fitted_threshold``), and the fitted one's alone on unwidened components
    fitted = SequenceLabeller(cms, allow_missing=True, view_azimuths=mix.azimuths, scale=None,
                              person_threshold=None) if args.widen > 1 else None
    rng = np.random.default_rng(0)
    # per window: the labelling model's scores (None where, widened, the component is not: the
    # fitted model's decision alone), and the fitted model's (None without widening)
    windows = {"person": [], "clutter": []}
    second = {"person": [], "clutter": []}
    seconds, frames, slowest = 0.0, 0, 0.0
    walkers = (("walk", 201), ("walk", 202), ("happy-walk", 201)) if args.tune else (("walk", 41), ("happy-walk", 42))
    for style, seed in walkers:
        motion = synthesize(style, seed=seed, n_frames=args.frames)
        phi = facing_azimuth(motion)
        for az in range(0, 360, 30):
            cam, _ = subject_camera(motion, azimuth=world_azimuth(az, phi), px_per_m=200, follow=True, world=True)
            truth = project_motion(motion, cam)
            truth.visible = ~np.isnan(truth.xy[..., 0])
            cands, _, _ = corrupt(truth, spurious=16, drop=0.05, jitter=0.5, seed=az + seed)
            for kind, fr in (("person", cands.frames[:args.frames]), ("clutter", clutter_frames(truth, args.frames, rng))):
                t0 = time.perf_counter()
                win = seq.label_window(list(fr))
                seconds += time.perf_counter() - t0
                frames += len(fr)
                widened = seq.label_cms[win.person_component] is not seq.cms[win.person_component]
                windows[kind].append(np.asarray(win.score, float) if fitted is None or widened else None)
                second[kind].append(None if fitted is None else np.asarray(fitted.label_window(list(fr)).score, float))
    slowest = seq.stats.max_frame_seconds
    if args.save_scores:
        import pickle

        with open(args.save_scores, "wb") as fh:
            pickle.dump({"widened": windows, "fitted": second}, fh)
    th, half = person_threshold_for(args.widen), DEFAULT_PERSON_SMOOTH

    def judged(kind, t, h=half):  # the labeller's decisions at threshold t, every frame of that kind
        return np.concatenate([(False if w is None else person_decisions(w, t, h))
                               | (False if f is None else person_decisions(f, second_threshold, h))
                               for w, f in zip(windows[kind], second[kind])])

    n_person, n_clutter = (len(judged(kind, 0.0)) for kind in ("person", "clutter"))
    print(f"{n_person} frames with a person, {n_clutter} without; default threshold {th:g} nats/part, "
          f"median over {2 * half + 1} frames (each frame alone in brackets)"
          + (f"; widened {args.widen:g}: a person when the widened score passes the threshold or the fitted "
             f"model's passes {second_threshold:g} (its second opinion; alone on unwidened side-view components)"
             if fitted is not None else ""))
    print(f"  with a person judged 'person':  {100 * judged('person', th).mean():.2f}% "
          f"({100 * judged('person', th, 0).mean():.2f}%)")
    print(f"  without judged 'no person':     {100 * (~judged('clutter', th)).mean():.2f}% "
          f"({100 * (~judged('clutter', th, 0)).mean():.2f}%)")
    print(f"{'threshold':>10} {'miss (person->none)':>20} {'false alarm (none->person)':>27}   each frame alone: miss, false alarm")
    grid = np.round(np.arange(3.0, 8.01, 0.05 if args.tune else 0.1), 2)
    miss = [1 - judged("person", t).mean() for t in grid]
    fa = [judged("clutter", t).mean() for t in grid]
    for t, a, b in zip(grid, miss, fa):
        print(f"{t:>10.2f} {100 * a:>19.2f}% {100 * b:>26.2f}%   {100 * (1 - judged('person', t, 0).mean()):6.2f}% "
              f"{100 * judged('clutter', t, 0).mean():6.2f}%")
    st = seq.stats
    print(f"labelling (no threshold, so every frame searched): {frames / seconds:.0f} frames/s, "
          f"{st.mean_candidates:.1f} candidates a frame, slowest frame {1000 * slowest:.1f} ms, "
          f"{st.inexact_frames} of {st.frames} frames not solved exactly ({100 * st.inexact_frames / st.frames:.2f}%)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(grid, 100 * np.array(miss), label="person judged absent")
    ax.plot(grid, 100 * np.array(fa), label="clutter judged a person")
    ax.axvline(th, color="grey", ls="--", label=f"default {th:g}")
    ax.set_xlabel("threshold (nats per part)")
    ax.set_ylabel("error rate (%)")
    ax.set_title(f"Person-present decision, default 360° model (median of {2 * half + 1} frames)")
    ax.legend()
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.png) or ".", exist_ok=True)
    fig.savefig(args.png, dpi=100)
    print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
