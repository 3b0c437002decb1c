"""Labels that hold across frames: a track prior on the per-frame DP.

The paper labels each frame alone and names a temporal model as the next step. The detector
links candidates from frame to frame (Lucas-Kanade; `biomotion.detect.tracking`), so each
candidate c of frame t belongs to a track τ(c). A point does not change body part from one
frame to the next, so the labels the per-frame DP gave a track in *other* frames are evidence
for its label in this one.

**Votes.** Each frame s votes, for every track present, for the part its candidate was given
there (or for "clutter" when it was given none). Votes fade with time: the vote of frame s
counts λ^|t−s| at frame t (λ = 2^(−1/half_life)), so a wrong link or a wrong stretch of
labels has a local effect only. Online (no look-ahead) uses the votes of frames s < t;
offline those of every s ≠ t (a forward and a backward pass). The share of part p in track
τ's votes at frame t is

    w_t(τ, p) = V_t(τ, p) / (Σ_q V_t(τ, q) + κ),   q over the 16 parts and clutter,

(κ = 1: a track seen once is not trusted as much as one seen for a second).

**Motion prior** (offline only, and off by default: γ = 0): a part labelled at t−1 at x with
velocity v is expected at x + v, and one labelled at t+1 at x' with velocity v' at x' − v'; a
candidate near the expectation gets a bonus up to γ, and "missing" gets it when no candidate
is near (`motion_priors`). It follows the per-frame labels, wrong ones included: on the tuning
dances (seeds 31 and 32, from pixels) γ = 16 nats gave frame errors of 72.8% and 62.7% against
55.8% and 45.7% without it, and on the tuning walks it changed frame errors by 0.3% or less.
Since the detector links candidates by a constant-velocity prediction
(`biomotion.detect.tracking`), the tracks already carry that information.

**Prior.** Frame t is labelled again by the exact DP with the cost of giving candidate c to
part p lowered by β·w_t(τ(c), p) nats, plus the motion bonus offline
(`biomotion.label.dp.solve_frames` ``priors``). A frame
whose per-frame labelling already gives every part the candidate with the largest share for
that part cannot change (its labelling gains the most prior and was already the best), so only
the other frames are solved again. Votes are always those of the per-frame labelling, so the
second pass needs no sequential dependency: it is batched like the first, and a bad start
(a clutter burst, a wrong first labelling) fades out with the votes.

Parts that disappear simply stop voting; when they reappear the detector usually starts new
tracks, which carry no votes, so the per-frame DP labels them alone at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from ..body import PART_INDEX, PARTS
from ..errors import BiomotionError

__all__ = ["TEMPORAL_MODES", "TemporalSettings", "TrackVotes", "PartCosts", "track_shares", "priors_from_shares",
           "motion_priors", "frames_to_resolve", "prior_costs"]

TEMPORAL_MODES = ("off", "online", "offline")
_N = len(PARTS) + 1  # 16 parts and "clutter"
_CLUTTER = len(PARTS)


@dataclass(frozen=True)
class TemporalSettings:
    """The priors: track-vote ``weight`` β (nats), vote ``half_life`` (frames), ``kappa`` κ
    (votes), motion-prior weight γ (``motion_weight``, nats) and its ``sigma_px`` σ (pixels).

    The defaults were chosen on synthetic walks and happy walks of seed 31 (noise 10, texture,
    10 distractors), and γ = 0 (no motion prior) on walks, happy walks and dances of seeds 31
    and 32; none of these are among the figures reported for the temporal labeller.
    """

    weight: float = 16.0
    half_life: float = 30.0
    kappa: float = 1.0
    motion_weight: float = 0.0
    sigma_px: float = 1.5

    def __post_init__(self) -> None:
        for name in ("weight", "half_life", "kappa", "motion_weight", "sigma_px"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0) or (name in ("half_life", "sigma_px") and v <= 0):
                raise BiomotionError(f"{name} must be a {'positive' if name in ('half_life', 'sigma_px') else 'non-negative'} "
                                     f"number, got {v}", params=(name,))

    @property
    def decay(self) -> float:
        return float(2.0 ** (-1.0 / self.half_life))


class TrackVotes:
    """Faded votes per track, carried from one window of frames to the next (the state of the
    online prior; `track_shares` ``state``).

    Track ids index arrays that grow as new ids come: ``votes[τ]`` (17,) as of frame
    ``last[τ]`` (a track with no vote yet holds zeros). Ids are unique within a frame (as
    `detect` writes them).
    """

    def __init__(self, decay: float):
        self.decay = decay
        self.votes = np.zeros((0, _N))
        self.last = np.zeros(0)

    def _grow(self, top: int) -> None:
        if top >= len(self.last):
            n = max(top + 1, 2 * len(self.last))
            self.votes = np.concatenate([self.votes, np.zeros((n - len(self.votes), _N))])
            self.last = np.concatenate([self.last, np.zeros(n - len(self.last))])


@njit(cache=True, nogil=True)
def _scan(order, tracks, now, votes, decay, init_votes, init_last, out):  # pragma: no cover - compiled
    """The faded votes each candidate receives from the earlier candidates of its track.

    ``order`` sorts the candidates (with a track) by track, then by time ``now``; ``out[i]`` is
    Σ_j decay^(now_i − now_j) votes_j over the earlier j of the same track, plus the carried
    ``init_votes[τ]`` faded from ``init_last[τ]`` (tracks below ``len(init_last)``)."""
    n_known = len(init_last)
    prev = -1
    for k in range(len(order)):
        i = order[k]
        tr = tracks[i]
        if prev >= 0 and tracks[prev] == tr:
            f = decay ** (now[i] - now[prev])
            for q in range(out.shape[1]):
                out[i, q] = f * (out[prev, q] + votes[prev, q])
        elif tr < n_known:
            f = decay ** (now[i] - init_last[tr])
            for q in range(out.shape[1]):
                out[i, q] = f * init_votes[tr, q]
        prev = i


def _pass(labels: np.ndarray, frames_tracks: list, *, backward: bool, decay: float,
          state: TrackVotes | None = None, start: int = 0) -> list:
    """Votes (m_t, 17) each frame receives from the frames before it (after it, ``backward``,
    time counted backwards), with ``state`` carried in from earlier frames and updated to the
    end of these (frame t of the list is frame ``start + t`` of the sequence). All frames at
    once: the candidates sorted by track and time, then one compiled scan (`_scan`)."""
    if not len(frames_tracks):
        return []
    sizes = np.array([len(tr) for tr in frames_tracks], dtype=np.int64)
    n = int(sizes.sum())
    tracks = np.concatenate([np.asarray(tr, dtype=np.int64) for tr in frames_tracks])
    frame_of = np.repeat(np.arange(len(sizes)), sizes)
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    now = ((-1.0 if backward else 1.0) * (start + frame_of)).astype(np.float64)
    votes = np.zeros((n, _N))
    votes[:, _CLUTTER] = 1.0
    t_idx, part = np.nonzero((labels >= 0) & (labels < sizes[:, None]))
    rows = offsets[t_idx] + labels[t_idx, part]
    votes[rows, _CLUTTER] = 0.0
    votes[rows, part] = 1.0
    ok = np.flatnonzero(tracks >= 0)
    order = ok[np.lexsort((now[ok], tracks[ok]))]
    out = np.zeros((n, _N))
    if state is None:
        init_votes, init_last = np.zeros((0, _N)), np.zeros(0)
    else:
        init_votes, init_last = state.votes, state.last
    _scan(order, tracks, now, votes, float(decay), init_votes, init_last, out)
    if state is not None and len(order):
        ends = order[np.r_[tracks[order[1:]] != tracks[order[:-1]], True]]   # each track's last candidate
        state._grow(int(tracks[ends].max()))
        state.votes[tracks[ends]] = out[ends] + votes[ends]
        state.last[tracks[ends]] = now[ends]
    return np.split(out, offsets[1:])


def track_shares(labels: np.ndarray, tracks: list, *, mode: str, settings: TemporalSettings,
                 state: TrackVotes | None = None, start: int = 0) -> list:
    """w_t(τ(c), p) for every candidate of every frame: a list of (m_t, 16) arrays.

    Parameters
    ----------
    labels : ndarray (T, 16) int, the per-frame labelling (candidate per part, −1 missing)
    tracks : list of T (m_t,) int arrays, track id per candidate (−1 unknown)
    mode : "online" (votes of earlier frames) or "offline" (of all other frames)
    state : TrackVotes carried over from earlier frames (online streaming); updated in place
    start : the sequence index of the first frame (online streaming)
    """
    if mode not in ("online", "offline"):
        raise BiomotionError(f"temporal mode must be online or offline here, got {mode!r}", params=("mode",))
    fwd = _pass(labels, tracks, backward=False, decay=settings.decay, state=state, start=start)
    total = fwd
    if mode == "offline":
        bwd = _pass(labels, tracks, backward=True, decay=settings.decay)
        total = [f + b for f, b in zip(fwd, bwd)]
    return [v[:, :len(PARTS)] / (v.sum(1, keepdims=True) + settings.kappa) for v in total]


class PartCosts(dict):
    """A frame's prior, part -> (m + 1,) costs (the last for "missing"), whose rows are also held
    as one array: ``table`` (n, m + 1), the rows in the dict's order, and ``cols`` (n,), their
    parts' columns in `biomotion.body.PARTS`. It reads as the plain dict does;
    `frames_to_resolve` uses the array."""

    __slots__ = ("table", "cols")


def _part_cols(parts) -> np.ndarray:
    """The columns in `biomotion.body.PARTS` of ``parts`` (cached per tuple of names)."""
    return _cols_of(tuple(parts))


@lru_cache(maxsize=None)
def _cols_of(parts: tuple) -> np.ndarray:
    return np.array([PART_INDEX[p] for p in parts], dtype=np.int64)


def priors_from_shares(shares: np.ndarray, parts, weight: float) -> dict:
    """The track prior of one frame: part -> (m + 1,) costs, −β·w per candidate, 0 for missing
    (a `PartCosts`)."""
    cols = _part_cols(parts)
    costs = np.zeros((len(cols), len(shares) + 1))
    costs[:, :-1] = -weight * shares[:, cols].T
    out = PartCosts(zip(parts, costs))
    out.table, out.cols = costs, cols
    return out


def _closeness(cands: np.ndarray, pred: np.ndarray, sigma: float, *, own_velocity: int) -> np.ndarray:
    """exp(−d²/2σ²) of each candidate (m, 4) to each predicted position (n, 2) -> (n, m): d is
    measured from the candidate itself and, when ``own_velocity`` is ±1, also from where its
    own velocity says it was (−1: the frame before) or will be (+1); the nearer counts."""
    d2 = ((cands[None, :, :2] - pred[:, None, :]) ** 2).sum(-1)
    if own_velocity:
        moved = cands[:, :2] + own_velocity * cands[:, 2:4]
        d2 = np.minimum(d2, ((moved[None] - pred[:, None, :]) ** 2).sum(-1))
    return np.exp(-0.5 * d2 / sigma ** 2)


def motion_priors(values: np.ndarray, frames: list, parts, *, mode: str, settings: TemporalSettings,
                  before: np.ndarray | None = None) -> list:
    """The motion prior of every frame: part -> (m_t + 1,) costs (the last for "missing").

    A part labelled at frame t−1 with position x and velocity v is expected at x + v; the
    candidate of frame t whose position (or, by its own velocity, its position at t−1) is
    within a few σ of that gets a bonus up to γ (``motion_weight``), γ·exp(−d²/2σ²); when no
    candidate is near, "missing" gets the bonus instead (the part was probably hidden).
    Offline, the part's label at t+1 predicts x' − v' as well, and the two closenesses are
    averaged. A part with no labelled neighbour frame gets no prior.

    Parameters
    ----------
    values : ndarray (T, 16, 4), the per-frame labelling's chosen (x, y, vx, vy), NaN where missing
    frames : list of T (m_t, 4) candidate arrays
    before : ndarray (16, 4), optional, the labels of the frame before the first (streaming)
    """
    if mode not in ("online", "offline"):
        raise BiomotionError(f"temporal mode must be online or offline here, got {mode!r}", params=("mode",))
    T = len(frames)
    cols = np.array([PART_INDEX[p] for p in parts])
    g, sig = settings.motion_weight, settings.sigma_px
    out: list = []
    for t in range(T):
        c = np.asarray(frames[t], float).reshape(-1, 4)
        total = np.zeros((len(cols), len(c)))
        count = np.zeros(len(cols))
        prev = values[t - 1, cols] if t > 0 else (before[cols] if before is not None else None)
        nxt = values[t + 1, cols] if (mode == "offline" and t + 1 < T) else None
        for ref, sign in ((prev, -1), (nxt, +1)):
            if ref is None:
                continue
            ok = np.isfinite(ref[:, 0])
            if not ok.any():
                continue
            pred = ref[:, :2] - sign * ref[:, 2:4]  # x + v from before, x' − v' from after
            close = _closeness(c, np.where(ok[:, None], pred, 0.0), sig, own_velocity=sign)
            total[ok] += close[ok]
            count += ok
        has = count > 0
        if not has.any():
            out.append(None)
            continue
        w = total[has] / count[has, None]
        missing = 1.0 - (w.max(1) if len(c) else np.zeros(len(w)))
        costs = -g * np.concatenate([w, missing[:, None]], 1)
        out.append({parts[i]: costs[j] for j, i in enumerate(np.flatnonzero(has))})
    return out


def combine_priors(*priors: list) -> list:
    """Add per-frame priors (lists of None or dicts part -> (m + 1,) costs) term by term."""
    out = []
    for frame in zip(*priors):
        acc: dict = {}
        for pr in frame:
            for p, v in (pr or {}).items():
                acc[p] = v if p not in acc else acc[p] + v
        out.append(acc or None)
    return out


def _taken(prior: dict, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A frame's prior as one array and the option each labelling takes of it: ``costs``
    (n, m + 1), one row per part of the prior (the last column for "missing"), and ``taken``
    (k, n), each of the (k, 16) ``labels``' cost per part."""
    if isinstance(prior, PartCosts):
        costs, cols = prior.table, prior.cols
    else:
        names = list(prior)
        costs, cols = np.stack([prior[p] for p in names]), _part_cols(names)
    chosen = labels[:, cols]                                          # (k, n)
    idx = np.where(chosen >= 0, chosen, costs.shape[1] - 1)
    return costs, costs[np.arange(costs.shape[0])[None, :], idx]


def prior_costs(prior: dict | None, labels: np.ndarray) -> np.ndarray:
    """What one frame's prior adds to the cost of each of some labellings of it.

    Parameters
    ----------
    prior : dict part -> (m + 1,) costs (nats; the last for "missing"), or None (no prior)
    labels : ndarray (k, 16) int, candidate per part over `biomotion.body.PARTS` (−1 missing)

    Returns
    -------
    ndarray (k,), nats: the sum over the prior's parts of the cost of each labelling's choice.
    """
    labels = np.atleast_2d(np.asarray(labels, int))
    if not prior:
        return np.zeros(len(labels))
    return _taken(prior, labels)[1].sum(1)


def frames_to_resolve(labels: np.ndarray, priors: list, parts) -> np.ndarray:
    """Frames whose labelling does not already take, for every part, the least-cost option of
    its prior (then the prior cannot change it: it was the best without the prior too)."""
    out = []
    for t, pr in enumerate(priors):
        if not pr:
            continue
        costs, taken = _taken(pr, labels[t:t + 1])
        if (taken[0] > costs.min(1) + 1e-12).any():
            out.append(t)
    return np.array(out, dtype=int)
