"""Which leg (and hip) is which: a full-body Gaussian checks each frame's labelling against its swaps.

The triangulated graph scores a labelling as a product of triangle densities, so it sees the
legs only through the triangles that hold them: the knees' and ankles' positions and velocities
against the hips. In an oblique view (30–60° off the front or the back) the two legs differ
there only by where they sit across the body, a few centimetres that vary from person to
person, and the DP's best labelling often has the legs exchanged (knee, ankle and foot of one
side given the other side's candidates) while every other part is right. Measured on held-out
people (second clips of CMU 02, 16 and 03 with leave-one-subject-out models, every visible
marker given as a candidate, frames labelled alone): the legs were exchanged in 20–40% of the
frames at 150°, and nothing else was wrong.

What does tell the legs apart is the rest of the body: a walker's left arm swings forward with
the right leg, the trunk turns with the pelvis. No triangle holds both an arm and the far leg,
but one Gaussian over every part can. So each model also carries a **full-body Gaussian**:
the joint density of all n parts' (x, y, vx, vy) relative to the first part of the model
(``parts[0]``), fit on the training frames in which every part is projected (hidden or dropped
markers included: the geometry is what is learned), with its eigenvalues raised to at least
1 px² and 1 (px/frame)² (`biomotion.label.gaussian.floor_covariance`; the triangles use 0.25;
1 was the value of the first trial and was not tuned).

**The check.** A frame's labelling L and its leg swap L' (the candidates of left and right
knee, ankle and foot exchanged) are scored by the full-body density of the parts they label,
marginalised over the missing ones (exact for a Gaussian): the values of the present parts S
relative to the first of them, r, are y = M z with z the stored vector and M the differences
s − r for s ∈ S \\ {r}, so y ~ N(M μ, M Σ Mᵀ). The swap is made when the full-body log density
gains more than the swap costs the triangles (their cost of L' less that of L, by the fitted
triangles of the component that labelled the frame: `SequenceLabeller` passes it as
``triangle_cost_increase``): the two models' log likelihoods are summed, as two experts' are.
The same candidates are used either way, so the clutter's share of the cost is unchanged, and
the two labellings explain the same number of coordinates; nothing is tuned. It runs on each
frame's own labelling, before the temporal labeller's votes (`biomotion.label.temporal`), so
that the votes carry the corrected legs.

Until 2026-12-24 the full-body density decided alone. For a person unlike the training data it
can prefer the wrong legs where the triangles are sure of the right ones: at 30° on the
leave-one-subject-out benchmark two subjects (CMU 01 and 17, found by looking at that
benchmark's worst settings; their clips at 250 px/m, static camera, labelled by the one
component trained on every other subject) had their legs exchanged in 16 and 34 of 60 frames,
18.8% and 39.7% label error against 5.4% and 6.9% without the check; with the sum, 5.4% and
18.5%. The sum was kept on the development and tuning data alone: on the development clips of
`benchmarks/widen_dev.py` at 0, 30, 60, 90 and 150° it gave 10.47% modulo left/right against
10.51% (11.43% without the check; 0° 23.5% → 24.1%, 60° 5.8% → 5.2%), and on the tuning seeds
of `benchmarks/any_view.py --tune` walk 61 and walk-turns 62 were unchanged (2.38%, 11.27%)
and dance 63 went from 28.52% to 26.07%.

Measured on the development clips (from rendered pixels, 100 and 250 px/m, static camera,
online temporal labeller, modulo left/right): 2.3% → 0.8% at 30°, 1.9% → 0.7% at 150°,
25% → 21% at 180°, and no change at 0°, 90° and 120° (docs/GENERALISATION.md).

**The hips** (2026-12-24, later). After the legs, the same check is made of the hips alone
(`SWAP_CHECKS`): the two hips' candidates exchanged, the rest kept. A side-view component is
trained at its view ± 10°, and there the hips' order across the image changes sign with the
view, so its triangles hardly tell which hip is which; the rest of the body does (the
shoulders' order, the legs), through the full-body Gaussian's correlations. Seen 15° from a
side view (walker 41 of `benchmarks/any_view.py` at 165°, labelled by the 180° component;
found there), the hips 7–11 px apart, the DP gave them in the wrong order in 54% of the
frames, and the check takes its label error from 7.31% to 0.56%. The shoulders alone were
tried too and did nothing more (tuning walker 61 and walk-turns 62: the same or up to
0.4 points worse).

The hip check asks one thing more: that the better of the two labellings be a body the
full-body Gaussian could have drawn, its squared Mahalanobis distance d² (over the k
coordinates it scores) within the χ²_k quantile of `SWAP_PLAUSIBILITY` (0.999). Beyond it
neither labelling looks like the bodies the model was fit on (a dance labelled by walkers'
components: d²/k of 3–26 against 0.2–0.6 for an unseen walker), and the density's preference
between two implausible bodies says nothing; the labels are kept. On the tuning dance of
`benchmarks/any_view.py --tune` (seed 63) at 0° the ungated hip check had cost 4 points; gated,
53.6% against 52.8% without any hip check. The leg check is not gated: gated the same way, it
cost the development clips of real people 0.3 points (`benchmarks/widen_dev.py` at 0, 30, 150,
180°: 15.94% → 16.27%; 0° 23.7% → 24.8%), whose bodies often lie beyond the quantile while
their legs' swap is right.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import special
from scipy.linalg import solve_triangular

from ..body import LEFT_RIGHT_PAIRS, PART_INDEX
from ..errors import BiomotionError
from .gaussian import floor_covariance

__all__ = ["FULL_BODY_VAR_FLOOR", "LEG_PAIRS", "HIP_PAIRS", "SWAP_PLAUSIBILITY", "SWAP_CHECKS", "FORE_AFT_PAIRS",
           "FullBodyGaussian", "fit_full_body", "pair_swap", "check_pair_swaps", "nearer_pairs",
           "give_merged_blobs_to_nearer"]

#: Eigenvalue floor of the full-body covariance, px² and (px/frame)² (σ 1 px).
FULL_BODY_VAR_FLOOR = 1.0
#: The left/right pairs a leg swap exchanges.
LEG_PAIRS = (("left_knee", "right_knee"), ("left_ankle", "right_ankle"), ("left_foot", "right_foot"))
#: The pair a hip swap exchanges.
HIP_PAIRS = (("left_hip", "right_hip"),)
#: Probability of the χ² region within which the better of a labelling and its swap must lie for
#: the hip check to judge them (module docstring, "The hips").
SWAP_PLAUSIBILITY = 0.999
#: The swaps checked, in order, each on the labels the one before left: (name, pairs, plausibility).
SWAP_CHECKS = (("legs", LEG_PAIRS, None), ("hips", HIP_PAIRS, SWAP_PLAUSIBILITY))

#: Pairs (aft, fore) of parts that one behind the other along the subject's facing can project onto
#: one spot: the toe base is ahead of the ankle (`give_merged_blobs_to_nearer`).
FORE_AFT_PAIRS = (("left_ankle", "left_foot"), ("right_ankle", "right_foot"))


@dataclass
class FullBodyGaussian:
    """N(μ, Σ) over the (x, y, vx, vy) of ``parts[1:]`` minus those of ``parts[0]``.

    Attributes
    ----------
    parts : tuple of n part names (the model's)
    mean : ndarray (4(n−1),), pixels and pixels/frame, part by part (x, y, vx, vy)
    cov : ndarray (4(n−1), 4(n−1))
    n_samples : int, training frames
    """

    parts: tuple[str, ...]
    mean: np.ndarray
    cov: np.ndarray
    n_samples: int
    _marginals: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.parts = tuple(self.parts)
        self.mean = np.asarray(self.mean, float)
        self.cov = np.asarray(self.cov, float)
        d = 4 * (len(self.parts) - 1)
        if len(self.parts) < 2 or self.mean.shape != (d,) or self.cov.shape != (d, d):
            raise BiomotionError(f"full-body Gaussian: bad shapes for {len(self.parts)} parts "
                                 f"(mean {self.mean.shape}, cov {self.cov.shape})")
        if not (np.isfinite(self.mean).all() and np.isfinite(self.cov).all()):
            raise BiomotionError("full-body Gaussian: non-finite mean or covariance")
        if np.linalg.eigvalsh((self.cov + self.cov.T) / 2).min() <= 0:
            raise BiomotionError("full-body Gaussian: covariance is not positive definite")

    def _differences(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(embed, M): ``embed`` (n, 4, d) each part's (x, y, vx, vy) as a linear map of the stored
        vector z (zero for ``parts[0]``, a slice of z for the rest), and M (4·(len(idx) − 1), d)
        the map to the differences of parts ``idx[1:]`` to ``idx[0]``."""
        d = len(self.mean)
        embed = np.concatenate([np.zeros((4, d)), np.eye(d)]).reshape(len(self.parts), 4, d)
        return embed, (embed[idx[1:]] - embed[idx[:1]]).reshape(-1, d)

    def _marginal(self, present: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(M μ, L⁻¹, log normaliser) of the present parts' differences, ``present`` (n,) bool,
        with L the Cholesky factor of M Σ Mᵀ; cached per presence pattern."""
        key = present.tobytes()
        got = self._marginals.get(key)
        if got is None:
            _, rows = self._differences(np.flatnonzero(present))  # M: differences to the first present
            sig = rows @ self.cov @ rows.T
            chol = np.linalg.cholesky((sig + sig.T) / 2)
            inv = solve_triangular(chol, np.eye(len(chol)), lower=True)
            const = -np.log(np.diag(chol)).sum() - 0.5 * len(chol) * np.log(2 * np.pi)
            got = (rows @ self.mean, inv, float(const))
            if len(self._marginals) > 4096:  # presence patterns seen; bounded
                self._marginals.clear()
            self._marginals[key] = got
        return got

    def log_density(self, values: np.ndarray, present: np.ndarray) -> float:
        """log density of the present parts' values relative to the first present one.

        Parameters
        ----------
        values : ndarray (n, 4), (x, y, vx, vy) of each of ``parts`` (ignored where not present)
        present : ndarray (n,) bool

        Returns
        -------
        float (nats); 0.0 when fewer than two parts are present.
        """
        return float(self.log_densities(np.asarray(values, float)[None], np.asarray(present, bool)[None])[0])

    def log_densities(self, values: np.ndarray, present: np.ndarray) -> np.ndarray:
        """`log_density` of many frames at once: ``values`` (T, n, 4), ``present`` (T, n) bool -> (T,).
        Frames are grouped by presence pattern, so each pattern's factor is applied as one product."""
        return self.scores(values, present)[0]

    def scores(self, values: np.ndarray, present: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Log densities (T,), squared Mahalanobis distances d² (T,) and the number of coordinates
        scored k (T,) of many frames (``values`` (T, n, 4), ``present`` (T, n) bool); 0, 0, 0 for
        a frame with fewer than two parts present. For values drawn from the Gaussian, d² ~ χ²_k."""
        logp, d2, dims = np.zeros(len(values)), np.zeros(len(values)), np.zeros(len(values), int)
        present = np.asarray(present, bool)
        patterns, which = np.unique(present, axis=0, return_inverse=True)
        for k, pat in enumerate(patterns):
            idx = np.flatnonzero(pat)
            if len(idx) < 2:
                continue
            rows = np.flatnonzero(which.reshape(-1) == k)
            mu, inv, const = self._marginal(pat)
            y = (values[rows][:, idx[1:]] - values[rows][:, idx[:1]]).reshape(len(rows), -1)
            w = (y - mu) @ inv.T
            d2[rows] = np.einsum("ij,ij->i", w, w)
            logp[rows] = const - 0.5 * d2[rows]
            dims[rows] = len(mu)
        return logp, d2, dims

    def conditional_position(self, values: np.ndarray, present: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
        """The Gaussian conditional of part ``target``'s (x, y) given the present parts' values.

        With r the first present part, y = M z the present parts' differences to r and
        w = (x, y)_target − (x, y)_r = T z: E[w | y] = T μ + K (y − M μ) and
        Cov[w | y] = T Σ Tᵀ − K M Σ Tᵀ, K = T Σ Mᵀ (M Σ Mᵀ)⁻¹; the position's mean is
        (x, y)_r + E[w | y].

        Parameters
        ----------
        values : ndarray (n, 4), (x, y, vx, vy) of each of ``parts`` (ignored where not present)
        present : ndarray (n,) bool; ``target`` must not be present
        target : int, index into ``parts``

        Returns
        -------
        (mean (2,), cov (2, 2)), pixels and pixels²; NaN when fewer than two parts are present
        or the target is.
        """
        idx = np.flatnonzero(present)
        if len(idx) < 2 or present[target]:
            return np.full(2, np.nan), np.full((2, 2), np.nan)
        embed, rows = self._differences(idx)
        tgt = (embed[target] - embed[idx[0]])[:2]
        y = (values[idx[1:]] - values[idx[:1]]).reshape(-1)
        sig = rows @ self.cov @ rows.T
        cross = tgt @ self.cov @ rows.T                                           # T Σ Mᵀ
        gain = np.linalg.solve((sig + sig.T) / 2, cross.T).T                      # K
        mean = values[idx[0], :2] + tgt @ self.mean + gain @ (y - rows @ self.mean)
        cov = tgt @ self.cov @ tgt.T - gain @ cross.T
        return mean, (cov + cov.T) / 2

    def to_dict(self) -> dict:
        return {"parts": list(self.parts), "reference": self.parts[0], "mean": self.mean.tolist(),
                "cov": self.cov.tolist(), "n_samples": self.n_samples}

    @classmethod
    def from_dict(cls, doc: dict) -> "FullBodyGaussian":
        return cls(tuple(doc["parts"]), np.array(doc["mean"], float), np.array(doc["cov"], float),
                   int(doc["n_samples"]))


def fit_full_body(truths: list, parts: tuple[str, ...], *,
                  var_floor: float = FULL_BODY_VAR_FLOOR) -> FullBodyGaussian | None:
    """Fit the full-body Gaussian of ``parts`` on training tracks.

    Parameters
    ----------
    truths : list of Truth, the model's training tracks
    parts : the model's parts (the first is the reference)
    var_floor : eigenvalue floor, px² and (px/frame)²

    Returns
    -------
    FullBodyGaussian, or None when fewer than 10·4(n−1) frames have every part projected.
    """
    if len(parts) < 2:
        return None
    cols = [PART_INDEX[p] for p in parts]
    rows = []
    for t in truths:
        f = np.concatenate([t.xy, t.v], -1)[:, cols]            # (T, n, 4), hidden parts included
        ok = np.isfinite(f).all(axis=(1, 2))
        rows.append((f[ok, 1:] - f[ok, :1]).reshape(int(ok.sum()), -1))
    z = np.concatenate(rows) if rows else np.zeros((0, 4 * (len(parts) - 1)))
    if len(z) < 10 * z.shape[1]:
        return None
    cov = floor_covariance(np.cov(z, rowvar=False), var_floor)
    return FullBodyGaussian(tuple(parts), z.mean(0), cov, len(z))


def pair_swap(parts: tuple[str, ...], pairs=LEG_PAIRS) -> np.ndarray | None:
    """The permutation (n,) of ``parts`` that exchanges each (left, right) pair of ``pairs`` (the
    legs by default), or None if they are not all there."""
    perm = np.arange(len(parts))
    pos = {p: i for i, p in enumerate(parts)}
    for a, b in pairs:
        if a not in pos or b not in pos:
            return None
        perm[pos[a]], perm[pos[b]] = pos[b], pos[a]
    return perm


def _chi2_quantile(mass: float, dims: np.ndarray) -> np.ndarray:
    """The χ²_k quantile of ``mass`` for each k of ``dims`` (2 · P⁻¹(k/2, mass), P the regularised
    lower incomplete gamma function, as ``scipy.stats.chi2.ppf`` computes it)."""
    return 2.0 * special.gammaincinv(np.asarray(dims, float) / 2, mass)


def check_pair_swaps(body: FullBodyGaussian, candidate: np.ndarray, values: np.ndarray, *,
                     pairs=LEG_PAIRS, scale: float = 1.0, triangle_cost_increase=None,
                     plausibility: float | None = None) -> int:
    """Exchange the ``pairs`` (the legs by default) of the frames whose swap the full-body density
    prefers (in place).

    Parameters
    ----------
    body : FullBodyGaussian of the model that labelled the frames
    candidate : ndarray (T, 16) int, candidate per part (−1 missing), over `biomotion.body.PARTS`
    values : ndarray (T, 16, 4), the chosen candidates' (x, y, vx, vy), image pixels
    pairs : (left, right) part names exchanged together (`LEG_PAIRS`, `HIP_PAIRS`)
    scale : the frames' scale (values are divided by it, as the DP's candidates were)
    triangle_cost_increase : callable, optional
        ``f(frames, swapped)`` → (k,) nats: for the frames ``frames`` ((k,) indices) whose swap
        the full-body density prefers, the triangles' cost of the swapped labelling ``swapped``
        ((k, 16) candidates) less that of the frame's own. With it, a swap is made only where
        the full-body log density gains more than that (both experts' log likelihoods summed:
        module docstring, "The check"); without it, wherever the full-body density prefers it.
    plausibility : float in (0, 1), optional
        With it, a frame is judged only where the better of its labelling and the swap has a
        squared Mahalanobis distance within the χ²_k quantile of this probability (module
        docstring, "The hips"); the others are left as they are.

    Returns
    -------
    int, the number of frames changed.
    """
    perm = pair_swap(body.parts, pairs)
    if perm is None:
        return 0
    cols = np.array([PART_INDEX[p] for p in body.parts])
    swapped_cols = cols[perm]
    moved = perm != np.arange(len(perm))
    present = candidate[:, cols] >= 0                                   # (T, n)
    todo = np.flatnonzero((present.sum(1) >= 2) & present[:, moved].any(1))  # else nothing to exchange
    if not len(todo):
        return 0
    x = np.nan_to_num(values[todo][:, cols]) / scale
    p = present[todo]
    own, d2_own, dims = body.scores(x, p)
    other, d2_other, _ = body.scores(x[:, perm], p[:, perm])   # as many parts present: the same k
    gain = other - own
    preferred = gain > 0
    if plausibility is not None:
        preferred &= np.minimum(d2_own, d2_other) <= _chi2_quantile(plausibility, dims)
    swap = todo[preferred]
    if len(swap) and triangle_cost_increase is not None:
        swapped = candidate[swap].copy()
        swapped[:, cols] = candidate[swap][:, swapped_cols]
        swap = swap[gain[preferred] > np.asarray(triangle_cost_increase(swap, swapped), float)]
    if len(swap):
        candidate[swap[:, None], cols] = candidate[swap][:, swapped_cols]
        values[swap[:, None], cols] = values[swap][:, swapped_cols]
    return int(len(swap))


def nearer_pairs(parts: tuple[str, ...], azimuth: float | None, *, square: float = 30.0) -> list[tuple[int, int]]:
    """(near, far) index pairs into ``parts`` of the twins one of which hides the other when they
    coincide, seen from subject-relative ``azimuth`` (degrees; 0 the subject's right side, 90 its
    front): the fore-aft pairs (`FORE_AFT_PAIRS`) where |sin a| > sin ``square`` (½ by default),
    the toe base nearer where sin a > 0; the left/right pairs (`biomotion.body.LEFT_RIGHT_PAIRS`)
    where |cos a| > sin ``square``, the right part nearer where cos a > 0: the pairs whose axis
    the view is more than ``square`` degrees from square to. Empty for an unknown view."""
    if azimuth is None:
        return []
    index = {p: i for i, p in enumerate(parts)}
    out = []
    least = np.sin(np.deg2rad(square))
    for pairs, toward in ((FORE_AFT_PAIRS, np.sin(np.deg2rad(azimuth))),
                          (LEFT_RIGHT_PAIRS, np.cos(np.deg2rad(azimuth)))):
        if abs(toward) > least + 1e-9:  # more than ``square`` from square to the axis (exactly: not)
            out += [(index[b], index[a]) if toward > 0 else (index[a], index[b])
                    for a, b in pairs if a in index and b in index]
    return out


def give_merged_blobs_to_nearer(body: FullBodyGaussian, candidate: np.ndarray, values: np.ndarray, *,
                                scale: float = 1.0, azimuth: float | None, mass: float = 0.99) -> int:
    """Give a blob that two coinciding parts share to the one nearer the camera (in place).

    Two markers one behind the other project within a marker's radius of each other, as one
    blob, and the nearer is the one seen (the renderer, like a camera, hides a marker more than
    half covered by a nearer one): the ankle and the toe base seen from the front or the back,
    and a left part and its right twin seen from the side or obliquely, as the knees are where
    they cross in every stride. The triangles do not know depth, so they may give such a blob
    to the farther part and leave the nearer missing (graph (a) holds the ankle in three
    triangles and the foot in one, and gives the blob to the ankle whichever is in front). The
    component's view says which is nearer (`nearer_pairs`: at subject-relative azimuth a the
    subject's forward axis points towards the camera by sin a and its right axis by cos a;
    within 30° of square to an axis, its pairs are left alone). For a frame
    that labels the farther part on a candidate c and leaves the nearer missing, the full-body
    Gaussian's conditional of the nearer part's position given every other labelled part (the
    farther one left out; `FullBodyGaussian.conditional_position`) says where the nearer part
    would be: when c lies inside its ellipse of probability ``mass`` (the 99% of the triangles'
    missing parts, `biomotion.label.model`), c is given to the nearer part and the farther is
    labelled missing. The fore-aft pairs are done first.

    Parameters
    ----------
    body : FullBodyGaussian of the model that labelled the frames
    candidate : ndarray (T, 16) int, candidate per part (−1 missing), over `biomotion.body.PARTS`
    values : ndarray (T, 16, 4), the chosen candidates' (x, y, vx, vy), image pixels (NaN where missing)
    scale : the frames' scale (values are divided by it, as the DP's candidates were)
    azimuth : the component's subject-relative view azimuth, degrees (None: unknown, nothing done)
    mass : probability of the ellipse

    Returns
    -------
    int, the number of blobs given to the other part.
    """
    pairs = nearer_pairs(body.parts, azimuth)
    if not pairs:
        return 0
    limit = -2.0 * np.log1p(-mass)                                  # χ²₂ quantile: 9.21 for 0.99
    cols = np.array([PART_INDEX[p] for p in body.parts])
    changed = 0
    for near, far in pairs:
        todo = np.flatnonzero((candidate[:, cols[far]] >= 0) & (candidate[:, cols[near]] < 0))
        for t in todo:
            others = candidate[t, cols] >= 0
            others[far] = False
            x = np.nan_to_num(values[t, cols]) / scale
            mean, cov = body.conditional_position(x, others, near)
            if not np.isfinite(mean).all():
                continue
            r = x[far, :2] - mean
            if r @ np.linalg.solve(cov, r) < limit:
                candidate[t, cols[near]], candidate[t, cols[far]] = candidate[t, cols[far]], -1
                values[t, cols[near]], values[t, cols[far]] = values[t, cols[far]], np.nan
                changed += 1
    return changed
