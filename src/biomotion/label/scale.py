"""How large the person is in the image: a likelihood search over scale factors.

A model is fit at one image scale (pixels per metre of its training projections); a user's video
shows the person at another. If all candidates are divided by a factor s (positions and
velocities alike: both are proportional to pixels per metre), a person shown s times larger
looks like the training data again. The density of the candidates under the model scaled by s
is, by the change of variables c → c / s,

    −log p_s(c) = cost(c / s) + D_L · log s,

with cost the labelling cost of `biomotion.label.dp` and D_L the number of image coordinates
the labelling L explains (its density's dimension: `LabelModel.dims` when every part is
present, fewer when some are missing, whose candidates are left to the clutter, the same at
every scale). D_L is summed stage by stage: each stage's Gaussian for each presence pattern
knows its dimension (`KernelLayout.dims`), so the DP adds it to the stage's constant
(`kernels.dp_single` ``log_scale``) and the correction is exact for every labelling and
presence pattern. The scale of a window of frames is the s minimising Σ_frames
min(cost_f(s) − min_s cost_f(s), clip) over a log-spaced grid, using the DP's relaxed optimum
(a lower bound, cheap and sharp enough to rank scales); clipping keeps one odd frame from
dominating. The coarse grid uses the DP with every part present; the fine grid, within one
coarse step of the best, allows missing parts, and a parabola through its best point and their
neighbours (in log s) gives the estimate.

Earlier versions charged every labelling the full dims · log s. A missing part explains no
coordinate, so that rewarded missing parts at s < 1, and a person the model explains poorly
(many parts labelled missing) was made small: on a tuning dance seen from the side (seed 63,
default model, from pixels) the fine grid ran to its lower edge, 0.79, and 89% of the labels
were wrong; with D_L, 1.00 and 43% (the model knows few dances). With D_L the coarse grid
could allow missing parts too, and on synthetic walkers it then found the scale with 30% of
the parts dropped (1.01× against 1.6× with every part present: a part that is not seen takes
a clutter point, cheaper at a larger s); but on tuning videos from pixels (synthetic walkers
61 and 62 seen from the side at 250 px/m, leave-one-out models) it still ran to small scales,
0.31–0.32 instead of 1.22–1.25, with 89% of the labels wrong (second clips of CMU 02, 16, 03
and 131 were about the same either way), and on the leave-one-subject-out benchmark
(`benchmarks/generalize.py --frames 60 --step 30`) the mean error modulo left/right was
23.8% against 19.9%. So the coarse grid keeps every part present.

The fine grid's fallback. Allowing missing parts still favours small scales for a person the
model explains poorly: a shrunk model fits a tight group of candidates (the neck and both
shoulders of a side view, split by the detector's cluster fit) and leaves the rest missing.
On a leave-one-out side view at 250 px/m (CMU 02's first clip, the benchmark's) one window's
fine grid ran to its lower edge, 0.63 for a true 1.25, although the all-present costs had their
minimum near 1, and tracking then carried the small scale on. So when the fine grid's best
point lies at its edge, the same fine grid is scored again with every part present and that
answer is kept (its edge flag too, so tracking falls back to the full search as before). On
the development clips (second clips of CMU 02, 16, 03 and 131, synthetic walkers 61 and 62;
0, 30, 150 and 180°; four camera settings; two windows each) it changed 3 of 96 windows: CMU 03
at 0° from 0.85 to 1.05 of the rendered scale, and CMU 131 (a smaller skeleton, whose other
windows lie at 0.76–0.91) from 0.79 to 0.89 and 0.94.

Frames with fewer candidates than parts are not used, nor frames with more than
``ScaleSearch.max_candidates`` (64): the search runs the O(m³) DP on each sampled frame at every
grid scale and for every view component (12 × 22 × 12 runs at most per window), which at m = 500
would take hours; such a frame is still labelled, with the view and scale of its window. A
window with no usable frame keeps the previous window's view and scale.

Sparse windows. A person partly hidden in every frame (a clean point-light display seen from
the side, whose far hip and shoulder are behind the near ones, or a detector that merges two
markers) can leave every frame of a window with fewer candidates than parts. When the labelling
allows missing parts (``allow_missing``), such a window is judged from its frames with at least
half as many candidates as parts (`sparse_least`), every choice and grid scored with missing
parts allowed. Before, the window kept the previous window's view, or the first component when
there was none: a walker seen at 60° with two markers of every frame missing (14 candidates for
16 parts, no clutter) was labelled by the default model's 0° side view at 22.6% error modulo
left/right, and is now labelled by its 60° component at 3.3% (`tests/test_invariance.py`).

Tracking. A person's view and size change slowly from one window to the next, so once a window
has been searched in full, the next one is searched near its answer: every component at the
previous scale, then the fine grid round the previous scale for the
best component (K·S + F·S DP runs for K components and S sampled frames instead of K·C·S + F·S
for a coarse grid of C: 252 instead of 1,980 with the defaults). The view may jump to any
component; the scale may move one coarse step a window. When the fine grid's best point is at
its edge (the person's size moved further than that) the window is searched in full.

Screening. Choosing among components and coarse scales (K·C choices for the full search, K for
the component at a known or tracked scale) scores each on every sampled frame. Most choices are
far off on any frame, so each is first scored on ``ScaleSearch.screen`` (4) evenly spaced
frames of the sample, and only the ``keep`` (4) best of them on the other frames too; the
answer is the best of those by the same clipped total (its per-frame minimum then taken over
them). This is a heuristic: the choice the full scoring makes can be missed if it looks poor on
the screening frames. On the development clips (second clips of CMU 02, 16 and 03 and
synthetic walkers 61–66; 0–180° in 30° steps; static and following camera at 100 and 250 px/m;
120 frames from pixels; the default 12-view model) it chose the same component and scale as
the full scoring in all 252 full searches and all 252 tracked ones, in 42% and 75% of the time;
so did screening on 3 frames, but on the person-present benchmark's tuning walkers
(`benchmarks/person_present.py --tune`) 3 frames changed the per-frame decisions and 4 did not.
With the defaults (K = 12, C = 13, S = 12, F = 9) a full search runs K·C·4 + 4·8 + F·S = 764 DP
runs instead of K·C·S + F·S = 1,980, a tracked one K·4 + 4·8 + F·S = 188 instead of 252.

Keeping the view. An orthographic view from azimuth a shows exactly the dots of the mirrored
body seen from 360° − a (docs/GENERALISATION.md, "Mirror views"), so a mixture's a and 360° − a
components explain a window almost equally well, and which one wins is down to noise: on a
960-frame straight walk (tuning walker 61, the default model, from pixels) the choice flipped
between 30° and 330°, or between 90° and 270°, from one 240-frame window to the next, and every
flip exchanged all the person's left and right labels in the middle of the video. So once a
window has shown a person from some view, the next window does not change to the mirror view
of it (`mirror_views`; the labeller passes them only after a window that held a person,
`SequenceLabeller`) unless that explains its sampled frames better by more than
``ScaleSearch.switch_margin`` nats per sampled frame (1 by default; 0 changes to it whenever it
is better, as before). Any other change of view is made as before. (Tried first: keeping the
previous view against every other component too, after every window. A clutter window then
kept the last person's view, which happened to score it higher: on the person-present
benchmark, `benchmarks/person_present.py --widen 2`, whose windows alternate a person and
clutter, clutter was judged empty in 99.31% of frames instead of 100.00%. Against the mirror
view only, but after every window, it was 99.93%, and `bench_label.py`'s clutter video 99.6%
instead of 99.8%; with both limits, 100.00% and 99.8%.) On the tuning videos (walker 61,
walk-turns 62, dance 63, in windows of 60 and of 240 frames) a mirror view explained a window
better than the previous view by 0.01–0.41 nats per sampled frame; real changes of view (a
turning walker, a dancer) differed by 2.6–16.8.

Shared candidates. The relaxed optimum may give one candidate to several parts (distinctness is
enforced inside triangles only), and a component that does so explains the window with fewer
of its candidates than a component that does not, while the relaxed cost does not count the
blob left over: a full likelihood would give that blob to the clutter (the paper's −log of the
clutter density per point, which the labelling's costs leave out because every distinct
labelling explains as many blobs). So a side view's component, whose twins nearly coincide,
explained people seen from 30° by putting both shoulders on one blob and both elbows on
another, and won the view choice there. The labelling's view choice (``charged``; `choose_views`
makes it beside the person decision's from one set of DP runs) adds ``ScaleSearch.share_cost``
(6 nats) for each part beyond the first on one candidate of each sampled frame's relaxed
optimum: in the full search each component keeps the grid point its costs alone choose and
the components are ranked by the charged totals there; tracked, the components are ranked by
the charged costs at the previous scale; the scale is then refined as before, from the costs
alone. The person decision keeps the uncharged choice: `SequenceLabeller` judges each frame
with the uncharged component and labels the frames judged to hold a person again with the
charged one where the two differ (not where the charged one is the other's mirror view, which
shows the same dots). Charging every choice instead, the scale's too, made clutter look like a
person: it chose the component whose distinct labelling fits the clutter best, and on the
person-present tuning walkers (`benchmarks/person_present.py --tune --widen 2`) clutter was
judged empty in 91.4% of frames instead of 99.9% (charging only the component choice, 91.5%;
only the shares between left/right twins, persons were judged present in 97.9% of frames
instead of 100%). With the two choices apart, 99.95% and 100%. Chosen on the development clips of
`benchmarks/widen_dev.py --default-model --azimuths 0,30,60,90,150,180 --widen 2` (the default
mixture on the second clips of CMU 02, 03, 16, 131, 60 and synthetic walker 61): the error modulo
left/right went from 14.39% to 11.87% (30°: 13.80% → 6.98%, 60°: 7.15% → 4.95%, 90°: 13.59% →
7.25%; 0° 19.82% → 19.05%, 180° 23.22% → 24.24%, 150° the same). With every choice charged, 3,
6, 10, 15 and 25 nats gave 12.39%, 11.60%, 12.39%, 12.79% and 14.01%. The leave-one-subject-out
benchmark is in docs/GENERALISATION.md ("Shared candidates charged in the view choice").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .compiled import CompiledModel
from .kernels import dp_single, frame_tables

__all__ = ["ScaleSearch", "relaxed_costs", "estimate_scale", "choose_view_and_scale", "choose_views", "sparse_least",
           "mirror_views"]



@dataclass(frozen=True)
class ScaleSearch:
    """Settings of the scale search: the factor range [lo, hi], grid sizes, frames sampled per
    window, the per-frame clip of the cost excess (nats), the most candidates a sampled
    frame may have, and whether a window is searched near the previous window's answer
    (``track``, module docstring) or always in full. ``screen`` and ``keep``: the choices among
    components and coarse scales are first ranked on ``screen`` of the sampled frames, and the
    ``keep`` best are scored on all of them (module docstring, "Screening"); ``screen = 0``
    scores every choice on every sampled frame. ``switch_margin``: nats per sampled frame by
    which the mirror view of the previous window's component must explain a window better before
    the view changes to it (module docstring, "Keeping the view"). ``share_cost``: nats the
    labelling's view choice adds for each part beyond the first on one candidate of a relaxed
    optimum (module docstring, "Shared candidates"; 0: the labelling's choice is the person
    decision's)."""

    lo: float = 0.25
    hi: float = 4.0
    coarse: int = 13
    fine: int = 9
    sample: int = 12
    clip: float = 40.0
    max_candidates: int = 64
    track: bool = True
    screen: int = 4
    keep: int = 4
    switch_margin: float = 1.0
    share_cost: float = 6.0

    def __post_init__(self) -> None:
        if not (0 < self.lo < self.hi and np.isfinite(self.hi)):
            raise ValueError(f"scale search range must satisfy 0 < lo < hi, got {self.lo}, {self.hi}")
        if self.coarse < 2 or self.fine < 1 or self.sample < 1:
            raise ValueError("scale search needs coarse >= 2, fine >= 1, sample >= 1")
        if self.screen < 0 or self.keep < 1:
            raise ValueError("scale search needs screen >= 0 and keep >= 1")
        if not (np.isfinite(self.switch_margin) and self.switch_margin >= 0):
            raise ValueError(f"scale search needs switch_margin >= 0, got {self.switch_margin}")
        if not (np.isfinite(self.share_cost) and self.share_cost >= 0):
            raise ValueError(f"scale search needs share_cost >= 0, got {self.share_cost}")


def relaxed_costs(cm: CompiledModel, frames: list, *, allow_missing: bool = False,
                  log_scale: np.ndarray | None = None, shares: bool = False):
    """Cost (nats) of the DP's relaxed optimum for each frame (m_f, 4) -> (F,) (inf: infeasible).

    ``log_scale`` (F,): log s of each frame, already divided by s; each labelling's cost then
    includes D_L · log s (module docstring). With ``shares``, also (F,) the number of parts
    beyond the first on each candidate of each frame's relaxed optimum (its present parts less
    the distinct candidates they take: module docstring, "Shared candidates")."""
    stack = cm.stacks[allow_missing]
    n = len(cm.parts)
    out = np.empty(len(frames))
    shared = np.zeros(len(frames))
    for b, f in enumerate(frames):
        u, p = frame_tables(stack, f)
        pen = np.zeros((n, u.shape[1] + 1 if allow_missing else u.shape[1]))
        ls = 0.0 if log_scale is None else float(log_scale[b])
        out[b], state = dp_single(stack, u, p, pen, allow_missing=allow_missing, log_scale=ls)
        if shares and np.isfinite(out[b]):
            used = state[state < u.shape[1]]
            shared[b] = len(used) - len(np.unique(used))
    return (out, shared) if shares else out


class _Runs:
    """The relaxed DP runs of one window's view and scale choice, each (component, scale,
    presence, frame) run once: the person's choice and the labelling's (module docstring,
    "Shared candidates") read the same runs where they meet."""

    def __init__(self, cms: list):
        self.cms, self._memo = cms, {}

    def costs(self, k: int, frames: list, grid: np.ndarray, *, allow_missing: bool) -> tuple[np.ndarray, np.ndarray]:
        """−log p_s of each frame (the sample's own arrays) by component ``k`` at each scale of
        ``grid``, NaN where infeasible, and the shared counts of `relaxed_costs`: two
        (len(grid), len(frames))."""
        keys = [[(k, allow_missing, float(s), id(f)) for f in frames] for s in grid]
        todo = [(g, i) for g, row in enumerate(keys) for i, key in enumerate(row) if key not in self._memo]
        if todo:
            scales = np.array([grid[g] for g, _ in todo], float)
            c, n = relaxed_costs(self.cms[k], [frames[i] / s for (_, i), s in zip(todo, scales)],
                                 allow_missing=allow_missing, log_scale=np.log(scales), shares=True)
            for (g, i), ci, ni in zip(todo, c, n):
                self._memo[keys[g][i]] = (ci if np.isfinite(ci) else np.nan, ni)
        got = np.array([[self._memo[key] for key in row] for row in keys], float).reshape(len(grid), len(frames), 2)
        return got[..., 0], got[..., 1]


def _totals(costs: np.ndarray, clip: float) -> np.ndarray:
    """Σ_frames min(cost − per-frame minimum, clip) for each row of (rows, frames)."""
    with np.errstate(invalid="ignore"):
        excess = np.minimum(costs - np.nanmin(costs, axis=0, keepdims=True), clip)
    return np.nansum(np.where(np.isnan(excess), clip, excess), axis=1)


def _sample(frames: list, n_parts: int, k: int, most: int, *, least: int | None = None) -> list:
    """Up to ``k`` evenly spaced frames with ``least`` (default ``n_parts``) to ``most``
    candidates, as float arrays."""
    least = n_parts if least is None else least
    usable = [i for i, f in enumerate(frames) if least <= len(f) <= most]
    if not usable:
        return []
    pick = np.unique(np.linspace(0, len(usable) - 1, min(k, len(usable))).round().astype(int))
    return [np.asarray(frames[usable[i]], float) for i in pick]


def _refine(runs: _Runs, k: int, sample: list, centre: float, step: float,
            search: "ScaleSearch", *, sparse: bool = False) -> tuple[float, bool]:
    """The best scale for component ``k`` within ``step`` (log units) of ``centre``, and whether
    it lies inside the fine grid (False: at its edge, so the best may lie beyond).

    The fine grid allows missing parts; when its best point lies at its edge, the grid is
    scored again with every part present (as the coarse grid is), and that answer is kept
    (module docstring, "The fine grid's fallback")."""
    log_fine = np.log(centre) + np.linspace(-step, step, search.fine)
    fine = np.exp(log_fine)
    got = _parabola(log_fine, _totals(runs.costs(k, sample, fine, allow_missing=True)[0], search.clip))
    if got[1] or sparse:  # (frames with fewer candidates than parts have no all-present labelling)
        return got
    return _parabola(log_fine, _totals(runs.costs(k, sample, fine, allow_missing=False)[0], search.clip))


def _parabola(log_grid: np.ndarray, total: np.ndarray) -> tuple[float, bool]:
    """The minimum of ``total`` over ``log_grid``, refined by a parabola through its best point
    and their neighbours, and whether it lies inside the grid."""
    k = int(np.argmin(total))
    if 0 < k < len(log_grid) - 1:
        y0, y1, y2 = total[k - 1:k + 2]
        h = log_grid[1] - log_grid[0]
        curv = y0 - 2 * y1 + y2
        if curv > 0:
            return float(np.exp(log_grid[k] + 0.5 * h * (y0 - y2) / curv)), True
    return float(np.exp(log_grid[k])), 0 < k < len(log_grid) - 1 or len(log_grid) == 1


def _screen_frames(n_frames: int, n_rows: int, search: "ScaleSearch") -> np.ndarray | None:
    """The indices of the sampled frames every row is screened on (`_best_row`), or None where
    every row is scored on every frame (no screening, too few frames or rows)."""
    if not search.screen or search.screen >= n_frames or n_rows <= search.keep:
        return None
    return np.unique(np.linspace(0, n_frames - 1, search.screen).round().astype(int))


def _best_row(costs, n_rows: int, sample: list, search: "ScaleSearch") -> int:
    """The row r of least `_totals` over ``sample``, where ``costs(rows, frames)`` gives the
    (len(rows), len(frames)) costs of some rows on some frames; with ``search.screen``, every
    row is scored on that many evenly spaced frames of the sample first and only the
    ``search.keep`` best of them on the rest (module docstring, "Screening")."""
    every = list(range(n_rows))
    first = _screen_frames(len(sample), n_rows, search)
    if first is None:
        return int(np.argmin(_totals(costs(every, sample), search.clip)))
    rest = np.setdiff1d(np.arange(len(sample)), first)
    screened = costs(every, [sample[i] for i in first])
    kept = np.argsort(_totals(screened, search.clip), kind="stable")[:search.keep]
    full = np.empty((len(kept), len(sample)))
    full[:, first] = screened[kept]
    full[:, rest] = costs([int(r) for r in kept], [sample[i] for i in rest])
    return int(kept[int(np.argmin(_totals(full, search.clip)))])


def _component_costs(runs: _Runs, grid: np.ndarray, *, allow_missing: bool, share_cost: float = 0.0):
    """``costs(rows, frames)`` for `_best_row` over the rows (component k, grid point g),
    numbered k · len(grid) + g: each relaxed optimum's cost plus ``share_cost`` for each part
    beyond the first on one candidate."""
    def costs(rows: list, frames: list) -> np.ndarray:
        out, shared = np.empty((len(rows), len(frames))), np.empty((len(rows), len(frames)))
        by_k: dict = {}
        for i, r in enumerate(rows):
            by_k.setdefault(r // len(grid), []).append((i, r % len(grid)))
        for k, got in by_k.items():
            at = [i for i, _ in got]
            out[at], shared[at] = runs.costs(k, frames, grid[[g for _, g in got]], allow_missing=allow_missing)
        return out + share_cost * shared
    return costs


def _best_charged_row(runs: _Runs, grid: np.ndarray, sample: list, search: "ScaleSearch", *,
                      allow_missing: bool) -> int:
    """The row (component k, grid point g), numbered k · len(grid) + g, of the labelling's full
    search (module docstring, "Shared candidates"): each component's grid point by its costs
    alone (on the frames `_best_row` screens on, where it screens), then the component by
    `_best_row` over those rows, their costs plus ``search.share_cost`` for each part beyond
    the first on one candidate."""
    n_g, n_k = len(grid), len(runs.cms)
    first = _screen_frames(len(sample), n_k, search)
    frames = sample if first is None else [sample[i] for i in first]
    plain = _component_costs(runs, grid, allow_missing=allow_missing)
    rows = [k * n_g + int(np.argmin(_totals(plain(list(range(k * n_g, (k + 1) * n_g)), frames), search.clip)))
            for k in range(n_k)]
    charged = _component_costs(runs, grid, allow_missing=allow_missing, share_cost=search.share_cost)
    return rows[_best_row(lambda ks, fs: charged([rows[k] for k in ks], fs), n_k, sample, search)]


def _best_component(runs: _Runs, sample: list, scale: float, search: "ScaleSearch", share_cost: float) -> int:
    """The component whose costs at ``scale`` (missing parts allowed, plus ``share_cost`` for
    each part beyond the first on one candidate) explain ``sample`` best."""
    if len(runs.cms) == 1:
        return 0
    return _best_row(_component_costs(runs, np.array([scale]), allow_missing=True, share_cost=share_cost),
                     len(runs.cms), sample, search)


def mirror_views(azimuths: list) -> list[set[int]]:
    """For each component of a mixture, the other components whose azimuth is its mirror view's.

    Parameters
    ----------
    azimuths : list of float or None, each component's subject-relative azimuth, degrees

    Returns
    -------
    list of sets of int: entry k holds every component j whose azimuth is 360° − a_k (modulo
    360°, within 10⁻⁶°) but not a_k itself, whose dots are the same as k's (module docstring,
    "Keeping the view"); empty for a component of unknown azimuth and for the pure side views
    (0° and 180° are their own mirror), while 90° and 270° are each other's.
    """
    def same(a: float, b: float) -> bool:
        d = (a - b) % 360.0
        return min(d, 360.0 - d) < 1e-6

    return [{j for j, b in enumerate(azimuths) if a is not None and b is not None
             and same(b, 360.0 - a) and not same(b, a)} for a in azimuths]


def _kept_view(runs: _Runs, sample: list, k: int, scale: float, previous: tuple[int, float] | None,
               search: "ScaleSearch", mirrors: list | None, share_cost: float) -> int:
    """``k``, or the previous window's component when ``k`` is one of its mirror views and
    explains ``sample`` at ``scale`` by no more than ``search.switch_margin`` nats per frame
    better (module docstring, "Keeping the view"; ``share_cost`` as `_best_component`'s)."""
    if mirrors is None or previous is None or search.switch_margin <= 0 \
            or not 0 <= previous[0] < len(runs.cms) or k not in mirrors[previous[0]]:
        return k
    costs = _component_costs(runs, np.array([scale]), allow_missing=True,
                             share_cost=share_cost)([int(previous[0]), k], sample)
    before, best = _totals(costs, search.clip)
    return int(previous[0]) if before - best <= search.switch_margin * len(sample) else k


def _choose(runs: _Runs, sample: list, *, sparse: bool, scale: float | None, search: "ScaleSearch",
            previous: tuple[int, float] | None, mirrors: list | None, charged: bool) -> tuple[int, float]:
    """`choose_view_and_scale` on a window's sampled frames; ``charged``: the labelling's choice,
    shared candidates charged (module docstring, "Shared candidates")."""
    share = search.share_cost if charged else 0.0
    if scale is not None:
        k = _best_component(runs, sample, scale, search, share)
        return _kept_view(runs, sample, k, scale, previous, search, mirrors, share), float(scale)
    grid = np.geomspace(search.lo, search.hi, search.coarse)
    step = float(np.log(grid[1] / grid[0]))
    if previous is not None and search.track:
        s0 = float(np.clip(previous[1], search.lo, search.hi))
        k = _kept_view(runs, sample, _best_component(runs, sample, s0, search, share), s0, previous, search,
                       mirrors, share)
        s, inside = _refine(runs, k, sample, s0, step, search, sparse=sparse)
        if inside:
            return k, s
    if share and len(runs.cms) > 1:
        best = _best_charged_row(runs, grid, sample, search, allow_missing=sparse)
    else:
        best = _best_row(_component_costs(runs, grid, allow_missing=sparse), len(runs.cms) * len(grid), sample, search)
    k, g = divmod(best, len(grid))
    k = _kept_view(runs, sample, k, float(grid[g]), previous, search, mirrors, share)
    return k, _refine(runs, k, sample, float(grid[g]), step, search, sparse=sparse)[0]


def _window_sample(cms: list, frames: list, search: "ScaleSearch", allow_missing: bool) -> tuple[list, bool]:
    """The frames a window's choice is made on, and whether they are the sparse ones (`sparse_least`)."""
    n_parts = len(cms[0].parts)
    sample = _sample(frames, n_parts, search.sample, search.max_candidates)
    if not sample and allow_missing:
        return _sample(frames, n_parts, search.sample, search.max_candidates, least=sparse_least(n_parts)), True
    return sample, False


def choose_view_and_scale(cms: list, frames: list, *, scale: float | None = None,
                          search: "ScaleSearch | None" = None,
                          previous: tuple[int, float] | None = None,
                          allow_missing: bool = False,
                          mirrors: list | None = None, charged: bool = False) -> tuple[int, float] | None:
    """The component (view) and scale factor that best explain ``frames``.

    Parameters
    ----------
    cms : list of CompiledModel
        The components of a view mixture (one for a single model).
    frames : list of ndarray (m_f, 4)
    scale : float, optional
        A known scale factor; None searches for it.
    search : ScaleSearch, optional
    previous : (component index, scale), optional
        The previous window's answer: with it, the scale is searched near the previous one
        (tracking, see the module docstring) and in full only when it has moved too far.
    mirrors : list of sets of int, optional
        For each component, the components of its mirror view (azimuth 360° − a, the same
        dots: `mirror_views`). With them and ``previous``, the previous component is kept when
        the best is one of its mirror views and explains the window by no more than
        ``search.switch_margin`` nats per sampled frame better ("Keeping the view").
    allow_missing : bool
        The labelling will allow missing parts: when no frame has as many candidates as parts,
        the frames with at least half as many (`sparse_least`) are used instead, every choice
        scored with missing parts allowed (a person partly hidden in every frame of the window
        is still seen from some side and at some size).
    charged : bool
        Choose the component with ``search.share_cost`` charged for each part beyond the first
        on one candidate of each relaxed optimum (the labelling's choice: module docstring,
        "Shared candidates"); False, the relaxed optima's costs alone (the person decision's).

    Returns
    -------
    (component index, scale) or None when no frame has as many candidates as parts (with
    ``allow_missing``, half as many) and at most ``search.max_candidates``.
    """
    search = search or ScaleSearch()
    sample, sparse = _window_sample(cms, frames, search, allow_missing)
    if not sample:
        return None
    return _choose(_Runs(cms), sample, sparse=sparse, scale=scale, search=search, previous=previous,
                   mirrors=mirrors, charged=charged)


def choose_views(cms: list, frames: list, *, scale: float | None = None, search: "ScaleSearch | None" = None,
                 previous: tuple[int, float] | None = None, previous_labelling: tuple[int, float] | None = None,
                 allow_missing: bool = False, mirrors: list | None = None):
    """The person decision's choice and the labelling's (`choose_view_and_scale` without and with
    ``charged``) from one set of relaxed DP runs; each tracks from its own previous answer
    (``previous``, ``previous_labelling``).

    Returns
    -------
    ((component, scale), (component, scale)) or None as `choose_view_and_scale`. With one
    component or ``search.share_cost`` 0, the labelling's is the person's.
    """
    search = search or ScaleSearch()
    sample, sparse = _window_sample(cms, frames, search, allow_missing)
    if not sample:
        return None
    runs = _Runs(cms)
    kw = dict(sparse=sparse, scale=scale, search=search, mirrors=mirrors)
    person = _choose(runs, sample, previous=previous, charged=False, **kw)
    if len(cms) == 1 or not search.share_cost:
        return person, person
    return person, _choose(runs, sample, previous=previous_labelling, charged=True, **kw)


def sparse_least(n_parts: int) -> int:
    """The fewest candidates a frame needs to take part in the view and scale choice when no
    frame of the window has as many as the model has parts (`choose_view_and_scale`
    ``allow_missing``): half the parts, at least 3."""
    return max(3, n_parts // 2)


def estimate_scale(cm: CompiledModel, frames: list, *, search: ScaleSearch | None = None) -> float | None:
    """The scale factor s (image size / model's training size) that best explains ``frames``.

    Parameters
    ----------
    cm : CompiledModel
    frames : list of ndarray (m_f, 4), candidates (x, y, vx, vy) in pixels, pixels/frame
    search : ScaleSearch, optional

    Returns
    -------
    float or None
        None when no frame has at least as many candidates as the model has parts.
    """
    got = choose_view_and_scale([cm], frames, search=search)
    return None if got is None else got[1]
