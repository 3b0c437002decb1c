"""Making any motion source comparable: units from stature, derived joints, the subject's facing.

* **Units.** A file's length unit is inferred from the subject's stature (head marker above the
  lowest foot marker, `Motion.stature`): a person is about 1.0–2.1 m tall. When the format's
  default unit gives an implausible stature, the common units (m, cm, mm, inch, foot, CMU units)
  are tried and the one giving the stature nearest 1.6 m within that range is used; when none
  does, the motion is refused.
* **Derived joints.** A skeleton without a neck joint gets one at the midpoint of the shoulders.
  Any other part the 16-part body needs and the source lacks cannot be derived: refused.
* **Facing.** The subject's facing is the horizontal normal of its left–right lines (hips and
  shoulders): with L = mean(left − right) projected on the ground plane, facing f = L × Y
  (Y up), so that the subject's right side is f × Y. Its world azimuth φ = atan2(f_x, f_z) in
  the camera's convention (azimuth a puts the camera at (sin a, ·, cos a)); a camera at
  subject-relative azimuth α therefore has world azimuth a = α + φ − 90°, so α = 0 sees the
  right side and α = 90 the front (paper §4) whichever way the subject walks in the file.
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager

import numpy as np

from ..body import PARTS
from ..errors import BiomotionError
from .core import Motion

__all__ = ["STATURE_RANGE_M", "UNIT_CANDIDATES", "infer_unit", "check_stature", "derive_parts", "facing_directions",
           "facing_azimuth", "world_azimuth"]

#: Plausible stature (head marker above the lowest foot marker), metres.
STATURE_RANGE_M = (1.0, 2.1)
#: Units tried when the format's default gives an implausible stature: name -> metres per unit.
UNIT_CANDIDATES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "foot": 0.3048,
                   "CMU unit": 0.0254 / 0.45}
_TYPICAL_STATURE_M = 1.6


def infer_unit(motion: Motion, *, default: float = 1.0) -> tuple[float, str]:
    """Metres per file unit for ``motion`` (already scaled by ``default``), from its stature.

    Returns
    -------
    factor : float
        Multiply the positions by this (1.0 when the default unit is plausible).
    how : str
        A phrase for the user: the unit chosen and the stature it gives.

    Raises
    ------
    BiomotionError
        When no candidate unit gives a stature in `STATURE_RANGE_M`, or the stature cannot be
        measured (no head or feet).
    """
    lo, hi = STATURE_RANGE_M
    with _quiet():
        stature = motion.stature()
    if not np.isfinite(stature) or stature <= 0:
        raise BiomotionError(f"{motion.source or 'motion'}: cannot measure the subject's stature (no head or feet "
                             "markers above one another); pass --scale")
    if lo <= stature <= hi:
        return 1.0, f"stature {stature:.2f} m"
    raw = stature / default
    best = None
    for name, unit in UNIT_CANDIDATES.items():
        s = raw * unit
        if lo <= s <= hi and (best is None or abs(s - _TYPICAL_STATURE_M) < abs(best[2] - _TYPICAL_STATURE_M)):
            best = (name, unit, s)
    if best is None:
        raise BiomotionError(f"{motion.source or 'motion'}: implausible stature {stature:.3g} m in the default unit "
                             f"and no common unit (m, cm, mm, inch, foot, CMU) gives {lo:g}-{hi:g} m; pass scale",
                             params=("scale",))
    name, unit, s = best
    return unit / default, f"unit inferred as {name} ({unit:g} m), stature {s:.2f} m"


@contextmanager
def _quiet():
    """Silence numpy's all-NaN RuntimeWarnings inside a block."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


def check_stature(motion: Motion) -> str:
    """Refuse a motion whose stature lies outside `STATURE_RANGE_M`; return a phrase stating it."""
    lo, hi = STATURE_RANGE_M
    with _quiet():
        stature = motion.stature()
    if not (np.isfinite(stature) and lo <= stature <= hi):
        raise BiomotionError(f"{motion.source or 'motion'}: implausible stature {stature:.3g} m with this scale "
                             f"(a person is about {lo:g}-{hi:g} m from head to foot markers)", params=("scale",))
    return f"stature {stature:.2f} m"


def derive_parts(motion: Motion) -> list[str]:
    """Fill parts the source lacks where they can be derived (in place); return their names.

    The neck is derived as the shoulders' midpoint. Raises `BiomotionError` naming any other
    part absent in every frame.
    """
    derived = []
    missing = set(motion.missing_parts())
    if "neck" in missing and not {"left_shoulder", "right_shoulder"} & missing:
        with _quiet():
            motion.positions[:, motion.parts.index("neck")] = (motion.part("left_shoulder")
                                                               + motion.part("right_shoulder")) / 2
        derived.append("neck")
        missing.discard("neck")
    needed = [p for p in PARTS if p in missing or p not in motion.parts]
    if needed:
        raise BiomotionError(f"{motion.source or 'motion'}: lacks parts that cannot be derived: {', '.join(needed)}")
    return derived


def facing_directions(motion: Motion, *, smooth_s: float = 0.5) -> np.ndarray:
    """Unit horizontal facing vector of each frame, shape (T, 3) (y = 0), smoothed over time.

    From the left-minus-right vectors of the hips and shoulders (those present), averaged over
    a centred window of ``smooth_s`` seconds; frames with neither keep the nearest estimate.
    """
    pos = motion.positions
    lat = []
    for left, right in (("left_hip", "right_hip"), ("left_shoulder", "right_shoulder")):
        if left in motion.parts and right in motion.parts:
            lat.append(pos[:, motion.parts.index(left)] - pos[:, motion.parts.index(right)])
    if not lat:
        raise BiomotionError(f"{motion.source or 'motion'}: no hips or shoulders to tell which way the subject faces")
    with _quiet():
        lv = np.nanmean(np.stack(lat), axis=0)  # (T, 3)
    lv[:, 1] = 0.0
    norm = np.linalg.norm(lv, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        lv = lv / norm
    ok = np.isfinite(lv).all(1)
    if not ok.any():
        raise BiomotionError(f"{motion.source or 'motion'}: hips and shoulders never seen; cannot tell its facing")
    lv[~ok] = 0.0
    w = max(int(round(smooth_s * motion.fps)), 1)
    kernel = np.ones(w)
    sm = np.stack([np.convolve(lv[:, c], kernel, mode="same") for c in range(3)], 1)
    cnt = np.convolve(ok.astype(float), kernel, mode="same")[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        sm = sm / cnt
    # frames whose window holds no estimate: nearest frame that has one
    bad = ~np.isfinite(sm).all(1) | (np.linalg.norm(np.nan_to_num(sm), axis=1) < 1e-9)
    if bad.any():
        good = np.flatnonzero(~bad)
        near = good[np.clip(np.searchsorted(good, np.flatnonzero(bad)), 0, len(good) - 1)]
        sm[bad] = sm[near]
    sm /= np.linalg.norm(sm, axis=1, keepdims=True)
    # facing f = L × Y = (-L_z, 0, L_x)
    return np.stack([-sm[:, 2], np.zeros(len(sm)), sm[:, 0]], 1)


def facing_azimuth(motion: Motion, *, frame: int = 0) -> float:
    """World azimuth φ (degrees, in [0, 360)) of the subject's facing at ``frame``."""
    f = facing_directions(motion)[frame]
    return float(np.degrees(np.arctan2(f[0], f[2])) % 360.0)


def world_azimuth(relative: float, facing: float) -> float:
    """World camera azimuth (degrees) for a subject-relative one: a = α + φ − 90."""
    return float((relative + facing - 90.0) % 360.0)

