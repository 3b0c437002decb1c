"""Turn ground truth into candidates: the paper's own test setting, before any pixels.

Each frame's candidates are the visible parts, minus dropped ones, with Gaussian position noise,
plus spurious points, in random order:

* drop: each visible part is removed with probability ``drop``; ``drop_per_frame`` = k removes
  exactly k more random visible parts per frame (paper Table 4 removes one);
* jitter: positions get N(0, jitter²) noise per coordinate, fixed per part per frame, and the
  velocity is recomputed from the jittered positions (v(t) = p̃(t) − p̃(t−1)), as a detector would;
* spurious: ``spurious`` points per frame, uniform over the body's bounding box enlarged by a
  quarter of its size on every side, with velocities drawn from the true velocities of random
  parts and frames (so they move plausibly) plus jitter.
"""

from __future__ import annotations

import numpy as np

from .errors import BiomotionError
from .limits import check_limit
from .tracks import Candidates, Truth

__all__ = ["corrupt"]


def corrupt(truth: Truth, *, spurious: int = 0, drop: float = 0.0, drop_per_frame: int = 0,
            jitter: float = 0.0, seed: int = 0) -> tuple[Candidates, np.ndarray, Truth]:
    """Make candidates from ``truth``.

    Parameters
    ----------
    truth : Truth
    spurious : int          spurious candidates per frame (>= 0)
    drop : float            probability in [0, 1] that a visible part is dropped
    drop_per_frame : int    further parts removed at random in every frame
    jitter : float          position noise σ in pixels (>= 0)
    seed : int

    Returns
    -------
    candidates : Candidates, with tracks (a real candidate keeps its part index as track id;
        each spurious point gets a new one)
    source : ndarray (T, max m) int
        For each candidate, the part index it came from, or −1 for spurious (−2 pads).
    truth : Truth
        The input truth with dropped parts marked not visible (what the labeller should find).
    """
    if spurious < 0 or drop_per_frame < 0:
        raise BiomotionError("spurious and drop_per_frame must be >= 0", params=("spurious", "drop_per_frame"))
    if not (np.isfinite(drop) and 0.0 <= drop <= 1.0):
        raise BiomotionError(f"drop must be a probability in [0, 1], got {drop}", params=("drop",))
    if not (np.isfinite(jitter) and jitter >= 0):
        raise BiomotionError(f"jitter must be a finite number >= 0, got {jitter}", params=("jitter",))
    if seed < 0:
        raise BiomotionError(f"seed must be >= 0, got {seed}", params=("seed",))
    T, N = truth.visible.shape
    check_limit(spurious, "points", what="spurious", param="spurious")
    check_limit(spurious * T, "point_frames", what=f"{spurious} spurious points x {T} frames =", param="spurious")
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, jitter, size=(T, N, 2)) if jitter > 0 else np.zeros((T, N, 2))
    xy = truth.xy + noise
    v = truth.v.copy()
    if jitter > 0:
        v[1:] += noise[1:] - noise[:-1]
        v[0] += noise[1] - noise[0] if T > 1 else 0.0
    keep = truth.visible & (rng.random((T, N)) >= drop)
    for t in range(T):
        if drop_per_frame:
            idx = np.flatnonzero(keep[t])
            keep[t, rng.choice(idx, size=min(drop_per_frame, len(idx)), replace=False)] = False
    vis_v = truth.v[truth.visible]
    frames, sources = [], []
    for t in range(T):
        parts = np.flatnonzero(keep[t])
        real = np.concatenate([xy[t, parts], v[t, parts]], 1)
        if spurious:
            ref = truth.xy[t][~np.isnan(truth.xy[t, :, 0])]
            if len(ref) == 0:
                ref = truth.xy[~np.isnan(truth.xy[..., 0])]
            lo, hi = ref.min(0), ref.max(0)
            pad = 0.25 * np.maximum(hi - lo, 10.0)
            pos = rng.uniform(lo - pad, hi + pad, size=(spurious, 2))
            vel = (vis_v[rng.integers(0, len(vis_v), spurious)] if len(vis_v) else np.zeros((spurious, 2)))
            vel = vel + rng.normal(0.0, max(jitter, 1e-9) * np.sqrt(2), size=(spurious, 2))
            fake = np.concatenate([pos, vel], 1)
        else:
            fake = np.zeros((0, 4))
        allc = np.concatenate([real, fake], 0)
        src = np.concatenate([parts, -np.ones(len(fake), int)])
        order = rng.permutation(len(allc))
        frames.append(allc[order])
        sources.append(src[order])
    width = max((len(s) for s in sources), default=0)
    source = np.full((T, width), -2, dtype=int)
    for t, s in enumerate(sources):
        source[t, :len(s)] = s
    dropped = Truth(truth.xy, truth.v, keep, truth.parts, frame_numbers=truth.frame_numbers)
    # tracks: a real candidate continues its part's track (id = part index); a spurious point
    # lives for one frame (a new id each time)
    tracks, next_id = [], N
    for s in sources:
        ids = np.where(s >= 0, s, 0).astype(np.int64)
        fake = s < 0
        ids[fake] = np.arange(next_id, next_id + int(fake.sum()))
        next_id += int(fake.sum())
        tracks.append(ids)
    return Candidates(frames, tracks, frame_numbers=truth.frame_numbers), source, dropped
