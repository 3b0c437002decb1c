"""Labelling whole sequences: candidates in, `Labels` out (and training tracks from motion)."""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from ..body import PART_INDEX, PARTS
from ..tracks import Candidates, Labels, Truth
from ..errors import BiomotionError
from .dp import CompiledModel, solve_frames
from .scale import ScaleSearch, choose_view_and_scale

__all__ = ["label_candidates", "training_truths"]


def label_candidates(cm: CompiledModel | list, cands: Candidates, *, allow_missing: bool = False,
                     progress: bool = False, chunk: int = 240, scale: float | str | None = None,
                     search: ScaleSearch | None = None, view_azimuths: list | None = None,
                     max_nodes: int = 200) -> tuple[Labels, dict]:
    """Label every frame of ``cands``.

    Parameters
    ----------
    cm : CompiledModel, or a list of them (the components of a view mixture)
        With several components, each chunk is labelled by the one (and at the scale) that
        best explains it (`biomotion.label.scale.choose_view_and_scale`).
    cands : Candidates
    allow_missing : bool
        Let parts be labelled missing.
    chunk : int
        Frames labelled together (and, with ``scale="auto"``, sharing one scale estimate).
    scale : float, "auto" or None
        How much larger the person appears than in the model's training data: candidates are
        divided by it before labelling. ``"auto"`` estimates it for each chunk by likelihood
        (`biomotion.label.scale`); None means 1.
    search : ScaleSearch, optional
        Settings of the automatic search.
    view_azimuths : list, optional
        The components' azimuths, reported in ``stats["views"]``.
    max_nodes : int
        Branch-and-bound budget per frame (DP runs), as `solve_frames`.

    Returns
    -------
    labels : Labels over the 16 parts (those outside the model's graph are not labelled)
    stats : dict with frames, seconds, frames per second, infeasible frames (fewer candidates
        than parts without ``allow_missing``: every part labelled missing), inexact frames
        (branch and bound stopped at its node limit), mean DP runs per frame, the scale
        factors used (``scales``, one per chunk; ``scale_median``) and the components chosen
        (``views``: their azimuths, one per chunk).
    """
    cms = list(cm) if isinstance(cm, (list, tuple)) else [cm]
    view_azimuths = list(view_azimuths) if view_azimuths is not None else [None] * len(cms)
    if scale not in (None, "auto") and (isinstance(scale, str) or not (np.isfinite(scale) and scale > 0)):
        raise BiomotionError(f"scale must be a positive number or 'auto', got {scale!r}")
    T = cands.n_frames
    cand = np.full((T, len(PARTS)), -1, dtype=int)
    vals = np.full((T, len(PARTS), 4), np.nan)
    labelled = np.zeros(len(PARTS), bool)
    cols = [PART_INDEX[p] for p in cms[0].parts]
    labelled[cols] = True
    infeasible, inexact, nodes = 0, 0, 0
    t0 = time.perf_counter()
    bar = tqdm(total=T, desc="label", unit="frame", disable=not progress, leave=False)
    scales, views = [], []
    s = 1.0 if scale in (None, "auto") else float(scale)
    k = 0
    for start in range(0, T, chunk):
        frames = cands.frames[start:start + chunk]
        if scale == "auto" or len(cms) > 1:
            got = choose_view_and_scale(cms, frames, scale=None if scale == "auto" else s, search=search)
            if got is not None:
                k, s = got
        scales.append(s)
        views.append(view_azimuths[k])
        shown = frames if s == 1.0 else [f / s for f in frames]
        for off, res in enumerate(solve_frames(cms[k], shown, allow_missing=allow_missing, max_nodes=max_nodes)):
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
             "mean_candidates": float(cands.counts().mean()) if T else 0.0,
             "scales": scales, "scale_median": float(np.median(scales)) if scales else 1.0, "views": views}
    return Labels(cand, vals, labelled=labelled), stats


def training_truths(motions: list, azimuths: list[float], *, elevation: float = 0.0,
                    px_per_m: float = 100.0, dropout: float = 0.0, seed: int = 0, follow: bool = True,
                    world: bool = False) -> list[Truth]:
    """Project each motion at each azimuth into training tracks.

    Azimuths are relative to each subject's facing at its first frame (`subject_camera`),
    unless ``world``. The camera follows the pelvis unless ``follow`` is False (static).
    Every present part counts as visible (training uses the geometry, not the image bounds),
    except a random fraction ``dropout`` per part per frame, so presence priors can be learned.
    """
    from ..camera import project_motion, subject_camera
    from ..motion.normalise import facing_azimuth, world_azimuth

    rng = np.random.default_rng(seed)
    out = []
    for motion in motions:
        phi = None if world else facing_azimuth(motion)  # once per motion, not per azimuth
        for az in azimuths:
            cam, _ = subject_camera(motion, azimuth=az if world else world_azimuth(az, phi), elevation=elevation,
                                    px_per_m=px_per_m, follow=follow, world=True)
            truth = project_motion(motion, cam)
            truth.visible = ~np.isnan(truth.xy[..., 0])
            if dropout > 0:
                truth.visible &= rng.random(truth.visible.shape) >= dropout
            out.append(truth)
    return out
