"""Triplet features (paper eq. 2) and their lower-dimensional versions when parts are missing.

A candidate is a 4-vector c = (px, py, vx, vy) (pixels, pixels/frame). For a triangle
(i | j, k) — roles 0, 1, 2 — the 10-D feature is

    X = (vx_i, vx_j, vx_k, vy_i, vy_j, vy_k, px_i−px_j, px_k−px_j, py_i−py_j, py_k−py_j),

linear in the candidates: X = A_0 c_i + A_1 c_j + A_2 c_k with fixed 10×4 matrices A_r. Only
relative positions enter, so the density is invariant to translating the whole image.

When some roles are missing (paper §5), the feature of a *presence pattern* S (the roles
present) keeps the velocities of the present roles and their positions relative to a reference
present role (j if present, else the first present one), in the same order. It is a linear map
of X, F_S = B_S X, so its Gaussian follows from the 10-D one: N(B_S μ, B_S Σ B_Sᵀ).

Two feature kinds (``kind``):

* ``"paper"`` — the above: absolute velocities, relative positions (d_S = 2n + 2(n−1) for n
  present roles; 10 for the full triangle).
* ``"relative"`` — velocities *also* relative to the reference role: (v_i − v_j, v_k − v_j,
  p_i − p_j, p_k − p_j), d_S = 4(n − 1), 8 for the full triangle. Adding one velocity u(t) to
  every point of a frame (a panning or pelvis-following camera, a subject walking past a static
  one) leaves it unchanged, so labels do not depend on how the camera moves. It is still a
  linear map of X, so the same 10-D Gaussian serves both kinds.
"""

from __future__ import annotations

from functools import lru_cache
from itertools import product

import numpy as np

__all__ = ["PATTERNS", "FULL", "FEATURE_KINDS", "check_kind", "pattern_matrices", "pattern_projection", "role_vectors",
           "triangle_features", "features_for_pattern"]

#: The 8 presence patterns over roles (i, j, k), as tuples of booleans; FULL = all present.
PATTERNS: tuple[tuple[bool, bool, bool], ...] = tuple(
    tuple(bool(b) for b in p) for p in product((True, False), repeat=3))  # type: ignore[misc]
FULL = (True, True, True)

#: Feature kinds: the paper's (absolute velocities) and camera-motion invariant (relative velocities).
FEATURE_KINDS = ("paper", "relative")

_PX, _PY, _VX, _VY = range(4)


def check_kind(kind: str) -> str:
    """Return ``kind`` if it is a known feature kind, else raise `ValueError` naming the choices."""
    if kind not in FEATURE_KINDS:
        raise ValueError(f"unknown feature kind {kind!r}; expected one of {', '.join(FEATURE_KINDS)}")
    return kind


@lru_cache(maxsize=None)
def pattern_matrices(pattern: tuple[bool, bool, bool], kind: str = "paper"
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Matrices (A_0, A_1, A_2), each (d_S, 4), with F_S = Σ_r A_r c_r (absent roles: zeros).

    d_S = 2·n + 2·(n − 1) for n present roles with ``kind="paper"``, 4·(n − 1) with
    ``kind="relative"`` (0 when none is present).
    """
    check_kind(kind)
    present = [r for r in range(3) if pattern[r]]
    n = len(present)
    ref = (1 if pattern[1] else present[0]) if n else 1
    others = [r for r in present if r != ref]
    d = (2 * n if kind == "paper" else 2 * len(others)) + 2 * len(others)
    mats = [np.zeros((d, 4)) for _ in range(3)]
    if n == 0:
        return tuple(mats)  # type: ignore[return-value]
    row = 0
    if kind == "paper":  # absolute velocities
        for comp in (_VX, _VY):
            for r in present:
                mats[r][row, comp] = 1.0
                row += 1
    for comp in ((_PX, _PY) if kind == "paper" else (_VX, _VY, _PX, _PY)):  # relative to the reference
        for r in others:
            mats[r][row, comp] += 1.0
            mats[ref][row, comp] -= 1.0
            row += 1
    for m in mats:
        m.setflags(write=False)
    return tuple(mats)  # type: ignore[return-value]


@lru_cache(maxsize=None)
def pattern_projection(pattern: tuple[bool, bool, bool], kind: str = "paper") -> np.ndarray:
    """B_S (d_S, 10) with F_S = B_S X, X the full 10-D (paper) feature."""
    full = np.concatenate(pattern_matrices(FULL), axis=1)  # (10, 12)
    sub = np.concatenate(pattern_matrices(pattern, kind), axis=1)  # (d, 12)
    if sub.shape[0] == 0:
        return np.zeros((0, 10))
    b, *_ = np.linalg.lstsq(full.T, sub.T, rcond=None)
    b = b.T
    assert np.allclose(b @ full, sub, atol=1e-12), "pattern feature is not a function of X"
    b.setflags(write=False)
    return b


@lru_cache(maxsize=None)
def role_vectors(role: int, *, velocity_only: bool = False, kind: str = "paper") -> np.ndarray:
    """B (4 or 2, 10): a role's own (vx, vy, px − mean of the others' px, py − ...) from X.

    With ``kind="relative"`` the velocity is also taken relative to the mean of the others'.
    Used for the missing-part density: uniform over the 99% ellipsoid of this sub-vector.
    """
    check_kind(kind)
    full = np.concatenate(pattern_matrices(FULL), axis=1)  # (10, 12)
    rows = np.zeros((4, 12))
    for r in range(3):
        w = 1.0 if r == role else -0.5
        rows[2, 4 * r + _PX] = w
        rows[3, 4 * r + _PY] = w
        if kind == "relative" or r == role:
            rows[0, 4 * r + _VX] = rows[1, 4 * r + _VY] = w
    if velocity_only:
        rows = rows[:2]
    b, *_ = np.linalg.lstsq(full.T, rows.T, rcond=None)
    b = b.T
    assert np.allclose(b @ full, rows, atol=1e-12)
    b.setflags(write=False)
    return b


def triangle_features(ci: np.ndarray, cj: np.ndarray, ck: np.ndarray) -> np.ndarray:
    """The paper's 10-D features, built directly, for arrays of candidates (..., 4) -> (..., 10)."""
    return np.stack([
        ci[..., _VX], cj[..., _VX], ck[..., _VX], ci[..., _VY], cj[..., _VY], ck[..., _VY],
        ci[..., _PX] - cj[..., _PX], ck[..., _PX] - cj[..., _PX],
        ci[..., _PY] - cj[..., _PY], ck[..., _PY] - cj[..., _PY]], axis=-1)


def features_for_pattern(pattern: tuple[bool, bool, bool], ci: np.ndarray, cj: np.ndarray,
                         ck: np.ndarray, kind: str = "paper") -> np.ndarray:
    """F_S for candidates (..., 4) (values of absent roles are ignored) -> (..., d_S)."""
    mats = pattern_matrices(pattern, kind)
    out = 0.0
    for a, c in zip(mats, (ci, cj, ck)):
        out = out + np.nan_to_num(c) @ a.T
    return np.asarray(out)
