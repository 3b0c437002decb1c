"""Labeller throughput: frames per second of the exact DP at m = 16 … 64 candidates a frame.

Compares biomotion's DP (per-candidate + per-pair split of the Gaussian quadratic form, frames
batched) with a naive DP that builds every triple's feature vector (an (m, m, m, d) array) and
evaluates the Gaussian on it, frame by frame, in the same run. Both are the same exact DP (the
naive one without the global-distinctness branch and bound, which only makes it faster).
Reports the growth exponent of time in m (log-log slope between the smallest and largest m).

Then the temporal labeller's cost (`label_candidates(..., temporal=...)`, the track and motion
priors) against per-frame labelling on the same candidates (a walk, 4 spurious points a
frame: m = 20, 600 frames; every part present and every frame taken to hold a person, as in
the DP table above: this small model's person-present scores are not calibrated for the
default threshold), as a ratio of wall times measured in the same run.

Then the labeller as `label` runs it with a view mixture (`SequenceLabeller`: the view chosen per
window by likelihood, missing parts allowed, the default search budget and person-present
threshold): frames per second at m = 16, 32, 64 with K = 1 and K = 8 components of the default
360° model, on a walker the model never saw at 8 azimuths with m − 16 spurious points a frame
("person"), on clutter alone (m points a frame over the same body's box, moving like its
parts: "clutter") and on the two windows alternating ("mixed"); the slowest frame, the share
of frames not solved exactly and the share judged to hold no person beside each. Each window
is ``--mixture-frames`` long (30 by default, so the view is chosen every 30 frames: a stress
on the view choice); ``--mixture-frames 240`` gives windows of the labeller's default chunk
(`biomotion.label.run.DEFAULT_CHUNK`), each a person or clutter for its whole length. Each row
is run on 1 and on 2 threads (``--threads``: `SequenceLabeller` ``threads``, each window's frames
on that many threads; the labels do not depend on it), with the command line's covariance
widening (``--widen``, `biomotion.label.defaults.DEFAULT_WIDEN`).

Usage: python benchmarks/bench_label.py [--frames 200] [--ms 16,24,32,48,64] [--no-temporal] [--no-mixture]
       python benchmarks/bench_label.py --mixture-only [--mixture-ms 32] [--mixture-frames 240] [--threads 1,2]
                                        [--widen F]
       (the view-mixture table alone)
Run on one core: OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 (set below before numpy loads).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from biomotion.body import GRAPH_A  # noqa: E402
from biomotion.camera import OrthoCamera, project_motion  # noqa: E402
from biomotion.corrupt import corrupt  # noqa: E402
from biomotion.label import compile_model, fit_model, solve_frames  # noqa: E402
from biomotion.label.defaults import DEFAULT_WIDEN  # noqa: E402
from biomotion.label.features import FULL, PATTERNS, features_for_pattern  # noqa: E402
from biomotion.label.run import training_truths  # noqa: E402
from biomotion.motion import synthesize  # noqa: E402


def _gauss_cost(x, mu, lam, const):
    d = x - mu
    return 0.5 * np.einsum("...i,ij,...j->...", d, lam, d) + const


def naive_prepare(model):
    prep = []
    n = len(model.triangles)
    for t_i, tri in enumerate(model.triangles):
        per = {}
        for pat in PATTERNS:
            mu, cov = tri.pattern_gaussian(pat)
            lam = np.linalg.inv(cov) if len(mu) else np.zeros((0, 0))
            const = (0.5 * np.linalg.slogdet(2 * np.pi * cov)[1] if len(mu) else 0.0) + tri.extra_cost(pat)
            marg = None
            if t_i < n - 1:
                mp = (False, pat[1], pat[2])
                mmu, mcov = tri.pattern_gaussian(mp)
                mlam = np.linalg.inv(mcov) if len(mmu) else np.zeros((0, 0))
                mconst = (0.5 * np.linalg.slogdet(2 * np.pi * mcov)[1] if len(mmu) else 0.0) \
                    + tri.extra_cost(mp, roles=(1, 2))
                marg = (mp, mmu, mlam, mconst)
            per[pat] = (mu, lam, const, marg)
        prep.append((tri.parts, per))
    return prep


def naive_dp(prep, cands, allow_missing):
    """Exact DP building the (K, K, K) stage tables from explicit feature vectors."""
    m = len(cands)
    k = m + 1 if allow_missing else m
    ext = np.concatenate([cands, np.zeros((1, 4))]) if allow_missing else cands
    ci, cj, ck = ext[:, None, None, :], ext[None, :, None, :], ext[None, None, :, :]
    shape = (k, k, k)
    ci, cj, ck = (np.broadcast_to(a, shape + (4,)) for a in (ci, cj, ck))
    msgs = {}
    for s_i, (parts, per) in enumerate(prep):
        table = np.full(shape, np.inf)
        for pat in (PATTERNS if allow_missing else (FULL,)):
            sl = tuple(slice(0, m) if p else slice(m, m + 1) for p in pat)
            mu, lam, const, marg = per[pat]
            x = features_for_pattern(pat, ci[sl], cj[sl], ck[sl])  # (.., .., .., d): the naive part
            cost = _gauss_cost(x, mu, lam, const) if len(mu) else np.full(x.shape[:3], const)
            if marg is not None:
                mp, mmu, mlam, mconst = marg
                xm = features_for_pattern(mp, ci[sl], cj[sl], ck[sl])
                cost = cost - (_gauss_cost(xm, mmu, mlam, mconst) if len(mmu) else mconst)
            table[sl] = cost
        ar = np.arange(m)
        table[ar, ar, :] = table[ar, :, ar] = table[:, ar, ar] = np.inf
        i, j, kk = parts
        for (p, q), axes in (((i, j), (0, 1)), ((i, kk), (0, 2)), ((j, kk), (1, 2))):
            e = msgs.get((p, q), msgs.get((q, p), None))
            if e is None:
                continue
            if (p, q) not in msgs:
                e = e.T
            table = table + np.expand_dims(e, 3 - sum(axes))
        if s_i == len(prep) - 1:
            return float(table.min())
        v = table.min(axis=0)
        if (kk, j) in msgs:
            msgs[(kk, j)] = msgs[(kk, j)] + v.T
        else:
            msgs[(j, kk)] = msgs.get((j, kk), 0) + v


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--naive-frames", type=int, default=20)
    ap.add_argument("--ms", default="16,24,32,48,64")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-temporal", action="store_true", help="skip the temporal labeller's cost")
    ap.add_argument("--no-mixture", action="store_true", help="skip the view-mixture table")
    ap.add_argument("--mixture-frames", type=int, default=30, help="frames per azimuth in the mixture table")
    ap.add_argument("--mixture-ms", default="16,32,64", help="candidates a frame in the mixture table")
    ap.add_argument("--mixture-only", action="store_true", help="the view-mixture table alone")
    ap.add_argument("--widen", type=float, default=DEFAULT_WIDEN,
                    help=f"the mixture table's covariance widening (default {DEFAULT_WIDEN:g}, the command line's)")
    ap.add_argument("--threads", default="1,2",
                    help="threads the mixture table's labeller runs on (SequenceLabeller threads), comma-separated")
    args = ap.parse_args()
    threads = [int(v) for v in args.threads.split(",")]
    mixture_ms = [int(v) for v in args.mixture_ms.split(",")]
    if args.mixture_only:
        mixture_rate(mixture_ms, args.mixture_frames, threads, args.widen)
        return
    ms = [int(v) for v in args.ms.split(",")]
    tracks = training_truths([synthesize("walk", seed=s, n_frames=300) for s in (1, 2)], [45])
    model = fit_model(tracks, GRAPH_A)
    cm = compile_model(model)
    prep = naive_prepare(model)
    truth = project_motion(synthesize("walk", seed=9, n_frames=max(args.frames, args.naive_frames)),
                           OrthoCamera(azimuth=45, follow=True))
    print(f"{'m':>4} {'missing':>8} {'biomotion fps':>14} {'naive fps':>10} {'ratio':>7}")
    rows = []
    for am in (False, True):
        for m in ms:
            cands, _, _ = corrupt(truth, spurious=m - 16, jitter=0.3, seed=m)
            frames = cands.frames[:args.frames]
            fast = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                solve_frames(cm, frames, allow_missing=am)
                fast.append(len(frames) / (time.perf_counter() - t0))
            slow = []
            nf = frames[:args.naive_frames]
            for _ in range(max(1, args.repeats - 1)):
                t0 = time.perf_counter()
                for f in nf:
                    naive_dp(prep, f, am)
                slow.append(len(nf) / (time.perf_counter() - t0))
            f_med, s_med = float(np.median(fast)), float(np.median(slow))
            rows.append((am, m, f_med, s_med))
            print(f"{m:>4} {str(am):>8} {f_med:>14.0f} {s_med:>10.1f} {f_med / s_med:>7.0f}x", flush=True)
    for am in (False, True):
        r = [x for x in rows if x[0] == am]
        if len(r) >= 2:
            (_, m0, f0, n0), (_, m1, f1, n1) = r[0], r[-1]
            print(f"growth exponent (time ~ m^k), missing={am}: biomotion k = {np.log(f0 / f1) / np.log(m1 / m0):.2f}, "
                  f"naive k = {np.log(n0 / n1) / np.log(m1 / m0):.2f}")
    if not args.no_temporal:
        temporal_cost(cm, args.repeats)
    if not args.no_mixture:
        mixture_rate(mixture_ms, args.mixture_frames, threads, args.widen)


def mixture_rate(ms: list, n_frames: int, threads: list = (1,), widen: float = 1.0) -> None:
    """The streaming labeller with K = 1 and K = 8 view components of the default model, on each
    number of ``threads``."""
    from biomotion.camera import subject_camera
    from biomotion.label.default import default_model_path
    from biomotion.label.mixture import load_labeller
    from biomotion.label.run import SequenceLabeller
    from biomotion.motion.normalise import facing_azimuth, world_azimuth

    mix = load_labeller(default_model_path())
    comps = [compile_model(m) for m in mix.models]
    motion = synthesize("walk", seed=43, n_frames=n_frames)
    phi = facing_azimuth(motion)
    truths = []
    for az in range(0, 360, 45):
        cam, _ = subject_camera(motion, azimuth=world_azimuth(az, phi), px_per_m=200, follow=True, world=True)
        t = project_motion(motion, cam)
        t.visible = ~np.isnan(t.xy[..., 0])
        truths.append(t)
    print(f"view mixture (default model's components; {len(truths)} azimuths x {n_frames} frames; windows of "
          f"{n_frames}; missing allowed):")
    print(f"{'video':>8} {'m':>4} {'K':>3} {'threads':>7} {'frames/s':>9} {'slowest ms':>11} {'inexact':>8} "
          f"{'no person':>10}")
    for m in ms:
        person = [corrupt(t, spurious=m - 16, jitter=0.5, seed=m + i)[0].frames for i, t in enumerate(truths)]
        clutter = [corrupt(t, spurious=m, drop=1.0, jitter=0.5, seed=100 + m + i)[0].frames
                   for i, t in enumerate(truths)]
        videos = {"person": person, "clutter": clutter, "mixed": [w for pair in zip(person, clutter) for w in pair]}
        for name, windows in videos.items():
            for k in (1, 8):
                pick = [3] if k == 1 else [int(round(i * len(comps) / k)) % len(comps) for i in range(k)]
                for n_threads in threads:
                    seq = SequenceLabeller([comps[i] for i in pick], allow_missing=True, scale=None,
                                           view_azimuths=[mix.azimuths[i] for i in pick], threads=n_threads,
                                           widen=widen)
                    t0 = time.perf_counter()
                    for w in windows:
                        seq.label_window(list(w))
                    dt = time.perf_counter() - t0
                    st = seq.stats
                    print(f"{name:>8} {m:>4} {k:>3} {n_threads:>7} {st.frames / dt:>9.0f} "
                          f"{1000 * st.max_frame_seconds:>11.1f} {100 * st.inexact_frames / st.frames:>7.1f}% "
                          f"{100 * st.empty_frames / st.frames:>9.1f}%", flush=True)


def temporal_cost(cm, repeats: int) -> None:
    """Wall time of the temporal modes against per-frame labelling, median of ``repeats``."""
    from biomotion.label.run import label_candidates

    truth = project_motion(synthesize("walk", seed=19, n_frames=600), OrthoCamera(azimuth=45, follow=True))
    cands, _, _ = corrupt(truth, spurious=4, jitter=0.8, seed=3)
    times = {}
    for mode in ("off", "online", "offline"):
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            _, st = label_candidates(cm, cands, temporal=mode, person_threshold=None)
            ts.append(time.perf_counter() - t0)
        times[mode] = (float(np.median(ts)), st)
    off = times["off"][0]
    print(f"temporal labeller, {cands.n_frames} frames (m = 20):")
    for mode, (t, st) in times.items():
        extra = "" if mode == "off" else f"; {st.temporal_resolved} frames labelled again"
        print(f"  {mode:8s} {t:6.2f} s  {cands.n_frames / t:6.0f} frames/s  {t / off:5.2f}x per-frame{extra}")


if __name__ == "__main__":
    main()
