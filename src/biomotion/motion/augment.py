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

`arm_posture` makes another kind of variant: the same motion with one or both arms held in a
different posture throughout (a forearm raised, an elbow out), as people carry things, gesture,
or walk with a hand on the hip. Each chosen arm is turned, for the whole clip, by two constant
angles in the subject's own frame (forward f, up u, right r = f × u, from the facing of
`biomotion.motion.normalise.facing_directions`): the upper arm and forearm about the shoulder by
an abduction φ ~ U(``abduct``) about f (the elbow moves out to its side), then the forearm about
the elbow by a flexion θ ~ U(``flex``) about r (the wrist moves forward and up). Rotations are
applied to the bone vectors (Rodrigues' formula), so every bone keeps its length and the arm's
own swing is kept on top of the new posture. A Gaussian over triangles is unimodal: trained on
walkers whose wrists hang below the elbows it reads a raised forearm as the elbow and wrist
exchanged (CMU 131's "Michael Jackson" walk, right wrist 0.11 m above its elbow: 97% of frames
at 90°); models trained on posture variants are offered beside the plain ones as mixture
components (`biomotion combine`), and the likelihood picks the one that fits.
"""

from __future__ import annotations

import numpy as np

from ..errors import BiomotionError
from .core import Motion, resample
from .normalise import facing_directions

__all__ = ["BONES", "ARMS", "augment_motion", "augment_motions", "arm_posture"]

#: (parent, child) bones of the 16 parts; ``pelvis`` is the hips' midpoint.
BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "left_hip"), ("pelvis", "right_hip"), ("left_hip", "left_knee"), ("right_hip", "right_knee"),
    ("left_knee", "left_ankle"), ("right_knee", "right_ankle"), ("left_ankle", "left_foot"),
    ("right_ankle", "right_foot"), ("pelvis", "neck"), ("neck", "head"), ("neck", "left_shoulder"),
    ("neck", "right_shoulder"), ("left_shoulder", "left_elbow"), ("right_shoulder", "right_elbow"),
    ("left_elbow", "left_wrist"), ("right_elbow", "right_wrist"))


#: Arm choices of `arm_posture`.
ARMS = ("left", "right", "both")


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


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Vectors v (T, 3) turned by ``angle`` radians about unit axes (T, 3) (Rodrigues' formula)."""
    c, s = np.cos(angle), np.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * np.sum(axis * v, axis=-1, keepdims=True) * (1.0 - c)


def arm_posture(motion: Motion, *, seed: int, arms: str = "both", flex: tuple[float, float] = (45.0, 150.0),
                abduct: tuple[float, float] = (0.0, 40.0)) -> Motion:
    """``motion`` with ``arms`` ("left", "right" or "both") held in a seeded posture (module docstring).

    Parameters
    ----------
    motion : Motion with both shoulders, elbows and wrists
    seed : int, the angles' random seed (each arm its own angles)
    arms : which arm(s) to turn
    flex : (low, high) degrees, the forearm's flexion about the subject's right axis
    abduct : (low, high) degrees, the upper arm's abduction about the forward axis

    Returns
    -------
    Motion, positions (T, N, 3) metres; ``meta["arm_posture"]`` holds the angles used.
    """
    if arms not in ARMS:
        raise BiomotionError(f"arms must be one of {', '.join(ARMS)}, got {arms!r}", params=("arms",))
    for name, (lo, hi) in (("flex", flex), ("abduct", abduct)):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise BiomotionError(f"{name} must be a (low, high) range of degrees, got {(lo, hi)}", params=(name,))
    parts = list(motion.parts)
    sides = ("left", "right") if arms == "both" else (arms,)
    need = [f"{s}_{j}" for s in sides for j in ("shoulder", "elbow", "wrist")]
    lacking = [p for p in need if p not in parts]
    if lacking:
        raise BiomotionError(f"{motion.source or 'motion'}: an arm posture needs {', '.join(lacking)}")
    rng = np.random.default_rng(seed)
    pos = motion.positions.copy()
    fwd = facing_directions(motion)                                       # (T, 3)
    right = np.cross(fwd, np.broadcast_to([0.0, 1.0, 0.0], fwd.shape))
    used = {}
    for side in sides:
        sh, el, wr = (parts.index(f"{side}_{j}") for j in ("shoulder", "elbow", "wrist"))
        phi, theta = rng.uniform(*abduct), rng.uniform(*flex)
        out = 1.0 if side == "left" else -1.0   # +φ about f turns a hanging arm toward −r: the left side
        for j in (el, wr):
            pos[:, j] = pos[:, sh] + _rotate(pos[:, j] - pos[:, sh], fwd, np.radians(phi) * out)
        pos[:, wr] = pos[:, el] + _rotate(pos[:, wr] - pos[:, el], right, np.radians(theta))
        used[side] = {"abduct_deg": float(phi), "flex_deg": float(theta)}
    meta = dict(motion.meta, arm_posture={"seed": int(seed), **used})
    return Motion(pos, motion.fps, motion.parts, motion.source + f"+arms{seed}", meta)
