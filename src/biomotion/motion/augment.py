"""Varied training data: new people made from recorded ones (bone lengths, marker placement, speed).

A model fit on a few subjects learns their exact proportions; a new person's differ by several
per cent per segment, and skin markers sit centimetres off the joint centres. `augment_motion`
makes seeded variants of a `Motion`:

* **bone lengths**: the 16 parts form a tree rooted at the pelvis (the hips' midpoint); every
  bone vector b = child − parent is scaled by its own factor (1 + u), u ~ U(−``bones``,
  ``bones``), shared by the left and right bone of a pair, and the tree is rebuilt from the
  root, so joint angles are kept and only lengths change;
* **marker placement**: each marker moves by a constant offset (normal, σ = ``markers`` metres
  per axis, clipped at 2.5σ) in the subject's own frame (forward, up, right, from the facing
  of `biomotion.motion.normalise.facing_directions`), as a skin marker sits off the joint;
* **speed**: the motion plays g times faster, g log-uniform in [1/(1+``speed``), 1+``speed``],
  by resampling in time and keeping the frame rate (velocities in a frame scale by g, as a
  faster walker's or a lower frame rate's do).
"""

from __future__ import annotations

import numpy as np

from .core import Motion, resample
from .normalise import facing_directions

__all__ = ["BONES", "augment_motion", "augment_motions"]

#: (parent, child) bones of the 16 parts; ``pelvis`` is the hips' midpoint.
BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "left_hip"), ("pelvis", "right_hip"), ("left_hip", "left_knee"), ("right_hip", "right_knee"),
    ("left_knee", "left_ankle"), ("right_knee", "right_ankle"), ("left_ankle", "left_foot"),
    ("right_ankle", "right_foot"), ("pelvis", "neck"), ("neck", "head"), ("neck", "left_shoulder"),
    ("neck", "right_shoulder"), ("left_shoulder", "left_elbow"), ("right_shoulder", "right_elbow"),
    ("left_elbow", "left_wrist"), ("right_elbow", "right_wrist"))


def _side_free(name: str) -> str:
    return name.replace("left_", "").replace("right_", "")


def augment_motion(motion: Motion, *, seed: int, bones: float = 0.1, markers: float = 0.02,
                   speed: float = 0.2) -> Motion:
    """One seeded variant of ``motion`` (see the module docstring); positions (T', N, 3) metres."""
    rng = np.random.default_rng(seed)
    parts = list(motion.parts)
    pos = motion.positions
    idx = {p: parts.index(p) for p in parts}
    pelvis = np.nanmean(pos[:, [idx["left_hip"], idx["right_hip"]]], axis=1)
    old = {p: pos[:, idx[p]] for p in parts}
    old["pelvis"] = pelvis
    factors: dict[str, float] = {}
    new = {"pelvis": pelvis}
    for parent, child in BONES:
        key = _side_free(parent) + ">" + _side_free(child)
        if key not in factors:
            factors[key] = 1.0 + rng.uniform(-bones, bones) if bones > 0 else 1.0
        new[child] = new[parent] + factors[key] * (old[child] - old[parent])
    out = np.stack([new[p] for p in parts], axis=1)
    if markers > 0:
        fwd = facing_directions(motion)                        # (T, 3)
        up = np.broadcast_to([0.0, 1.0, 0.0], fwd.shape)
        right = np.cross(fwd, up)
        off = np.clip(rng.normal(0.0, markers, size=(len(parts), 3)), -2.5 * markers, 2.5 * markers)
        out = out + (off[None, :, 0:1] * fwd[:, None] + off[None, :, 1:2] * up[:, None]
                     + off[None, :, 2:3] * right[:, None])
    meta = dict(motion.meta, augmented={"seed": int(seed), "bone_factors": factors})
    varied = Motion(out, motion.fps, motion.parts, motion.source + f"+aug{seed}", meta)
    if speed > 0:
        g = float(np.exp(rng.uniform(-np.log1p(speed), np.log1p(speed))))
        varied = resample(varied, motion.fps / g)
        varied = Motion(varied.positions, motion.fps, motion.parts, varied.source, dict(varied.meta, speed_factor=g))
    return varied


def augment_motions(motions: list[Motion], *, copies: int, seed: int = 0, bones: float = 0.1,
                    markers: float = 0.02, speed: float = 0.2) -> list[Motion]:
    """The motions followed by ``copies`` seeded variants of each."""
    out = list(motions)
    for m_i, m in enumerate(motions):
        for c in range(copies):
            out.append(augment_motion(m, seed=seed * 100_003 + m_i * 101 + c, bones=bones, markers=markers,
                                      speed=speed))
    return out
