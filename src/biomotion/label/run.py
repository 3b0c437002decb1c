"""Labelling whole sequences: candidates in, `Labels` out (and training tracks from motion)."""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from ..body import PART_INDEX, PARTS
from ..tracks import Candidates, Labels, Truth
from .dp import CompiledModel, solve_frames

__all__ = ["label_candidates", "training_truths"]


def label_candidates(cm: CompiledModel, cands: Candidates, *, allow_missing: bool = False,
                     progress: bool = False, chunk: int = 512) -> tuple[Labels, dict]:
    """Label every frame of ``cands``.

    Returns
    -------
    labels : Labels over the 16 parts (those outside the model's graph are not labelled)
    stats : dict with frames, seconds, frames per second, infeasible frames (fewer candidates
        than parts without ``allow_missing``: every part labelled missing), inexact frames
        (branch and bound stopped at its node limit) and mean DP runs per frame.
    """
    T = cands.n_frames
    cand = np.full((T, len(PARTS)), -1, dtype=int)
    vals = np.full((T, len(PARTS), 4), np.nan)
    labelled = np.zeros(len(PARTS), bool)
    cols = [PART_INDEX[p] for p in cm.parts]
    labelled[cols] = True
    infeasible, inexact, nodes = 0, 0, 0
    t0 = time.perf_counter()
    bar = tqdm(total=T, desc="label", unit="frame", disable=not progress, leave=False)
    for start in range(0, T, chunk):
        frames = cands.frames[start:start + chunk]
        for off, res in enumerate(solve_frames(cm, frames, allow_missing=allow_missing)):
            t = start + off
            infeasible += not res.feasible
            inexact += not res.exact
            nodes += res.nodes
            for part, c in res.assignment.items():
                if c >= 0:
                    cand[t, PART_INDEX[part]] = c
                    vals[t, PART_INDEX[part]] = cands.frames[t][c]
        bar.update(len(frames))
    bar.close()
    dt = time.perf_counter() - t0
    stats = {"frames": T, "seconds": dt, "fps": T / dt if dt > 0 else float("inf"),
             "infeasible_frames": infeasible, "inexact_frames": inexact,
             "dp_runs_per_frame": nodes / max(T, 1),
             "mean_candidates": float(cands.counts().mean()) if T else 0.0}
    return Labels(cand, vals, labelled=labelled), stats


def training_truths(motions: list, azimuths: list[float], *, elevation: float = 0.0,
                    px_per_m: float = 100.0, dropout: float = 0.0, seed: int = 0) -> list[Truth]:
    """Project each motion at each azimuth (pelvis-following camera) into training tracks.

    Every present part counts as visible (training uses the geometry, not the image bounds),
    except a random fraction ``dropout`` per part per frame, so presence priors can be learned.
    """
    from ..camera import OrthoCamera, project_motion

    rng = np.random.default_rng(seed)
    out = []
    for motion in motions:
        for az in azimuths:
            truth = project_motion(motion, OrthoCamera(azimuth=az, elevation=elevation, px_per_m=px_per_m,
                                                       follow=True))
            truth.visible = ~np.isnan(truth.xy[..., 0])
            if dropout > 0:
                truth.visible &= rng.random(truth.visible.shape) >= dropout
            out.append(truth)
    return out
