"""Labelling whole sequences: candidates in, `Labels` out (and training tracks from motion).

`SequenceLabeller` is the streaming form: it takes frames a window at a time (``chunk``
frames, 240 by default), picks the view component and scale that explain each window best
(`biomotion.label.scale.choose_views`; in full for the first window, then near the
previous window's answer, a person's view kept against its mirror view), solves every frame exactly
(`biomotion.label.dp.solve_frames`), judges which frames hold a person from the running median
of their person scores (`person_decisions`), labels those frames again where the labelling's view
choice, which charges candidates given to several parts, is another component (`scale`,
"Shared candidates"), checks each frame's legs and hips with the model's full-body
Gaussian (`biomotion.label.fullbody`; again, with the temporal prior's cost, on the frames the
prior labelled otherwise), labels missing the farther of two twins whose candidates lie too close
together for both to be visible (`biomotion.label.occlusion`) and keeps running `LabelStats`.
`label_candidates` is the one call for a whole `Candidates` sequence; `biomotion run` feeds the
streaming form as frames come out of detection, so memory stays bounded by one window.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
from tqdm import tqdm

from ..body import PART_INDEX, PARTS
from ..tracks import Candidates, Labels, Truth
from ..errors import BiomotionError
from ..limits import limit
from .defaults import (DEFAULT_CHUNK, DEFAULT_MAX_NODES, DEFAULT_PERSON_SMOOTH, DEFAULT_PERSON_THRESHOLD,
                       DEFAULT_TEMPORAL_FILE, DEFAULT_TEMPORAL_STREAM, DEFAULT_TIME_BUDGET, person_threshold_for)
from .dp import CompiledModel, solve_frames
from .search import check_whole, labelling_costs, person_decisions
from .fullbody import SWAP_CHECKS, check_pair_swaps, give_merged_blobs_to_nearer
from .occlusion import DEFAULT_MARKER_RADIUS_PX, hide_covered_twins
from .scale import ScaleSearch, choose_views, mirror_views
from .temporal import (TEMPORAL_MODES, TemporalSettings, TrackVotes, combine_priors, frames_to_resolve, motion_priors,
                       prior_costs, priors_from_shares, track_shares)

__all__ = ["DEFAULT_CHUNK", "DEFAULT_MAX_NODES", "DEFAULT_TIME_BUDGET", "DEFAULT_PERSON_THRESHOLD", "DEFAULT_PERSON_SMOOTH",
           "person_decisions",
           "DEFAULT_TEMPORAL_FILE", "DEFAULT_TEMPORAL_STREAM", "LabelStats", "LabelledWindow", "SequenceLabeller", "label_candidates", "training_truths",
           "widened_components"]


def widened_components(cms: list, view_azimuths: list, widen: float) -> list:
    """The compiled components that label, given those that choose the view and scale.

    Each component whose view is unknown (None) or more than 15° from a side view is compiled
    again from its model with the covariances multiplied by ``widen``
    (`biomotion.label.model.widen_model`); side views' components, and all of them when
    ``widen`` is 1, are returned as they are.

    Parameters
    ----------
    cms : list of CompiledModel
    view_azimuths : list of float or None
        Each component's azimuth, degrees.
    widen : float
        Covariance factor, ≥ 1 (`widen_model` refuses others).
    """
    from .dp import compile_model
    from .mixture import is_side_view
    from .model import widen_model

    if widen == 1:
        return list(cms)
    return [cm if az is not None and is_side_view(az) else compile_model(widen_model(cm.model, widen))
            for cm, az in zip(cms, view_azimuths)]


def _threshold(value, name: str, *, auto: float | None) -> float | None:
    """A threshold option (nats per part) as a float or None: ``"auto"`` gives ``auto``; raises
    `BiomotionError` (parameter ``name``) for another string or a number that is not finite."""
    if isinstance(value, str):
        if value != "auto":
            raise BiomotionError(f"{name} must be a number, 'auto' or None, got {value!r}", params=(name,))
        value = auto
    if value is not None and not np.isfinite(value):
        raise BiomotionError(f"{name} must be a finite number, got {value!r}", params=(name,))
    return None if value is None else float(value)


#: Nats per part added to the widened scores before they bound the fitted model's (rounding:
#: the bound holds with a margin of (1 − 1/f)·(Mahalanobis terms)/N, which is 0 only for a
#: labelling exactly at every triangle's mean)
_SCORE_SLACK = 1e-9


def _with_context(flags: np.ndarray, half: int) -> list[tuple[int, int]]:
    """The ranges [lo, hi) that cover each run of True in ``flags`` ((T,) bool) with ``half``
    frames either side (clipped to the window; overlapping ranges merged): what a smoothed
    decision (`person_decisions`) of those frames reads."""
    ranges: list[list[int]] = []
    for t in np.flatnonzero(flags):
        lo, hi = max(0, int(t) - half), min(len(flags), int(t) + half + 1)
        if ranges and lo <= ranges[-1][1]:
            ranges[-1][1] = hi
        else:
            ranges.append([lo, hi])
    return [(lo, hi) for lo, hi in ranges]


@dataclass
class LabelStats:
    """What a labelling run did (filled in window by window).

    Attributes
    ----------
    frames : int
    seconds : float            wall time spent labelling
    candidates : int           candidates seen, all frames
    infeasible_frames : int    fewer candidates than parts without ``allow_missing`` (all missing)
    inexact_frames : int       the search stopped at its budget (DP runs or time)
    empty_frames : int         judged to hold no person (labelled all missing)
    crowded_frames : int       over the limit of candidates a frame (`biomotion.limits`,
                               ``candidates``; default 256): not searched, labelled all missing
    max_frame_seconds : float  the slowest frame's labelling time (its tables, relaxed DP and
                               search; the per-window view and scale search not included)
    dp_runs : int              DP solutions computed (1 per frame when no candidate is contested)
    scales : list of float     scale factor of each window
    views : list               azimuth (deg) of the component chosen for each window (None: unknown)
    components : list          index of the component chosen for each window (in the model's order)
    temporal : str             the temporal mode used (off, online, offline)
    temporal_resolved : int    frames labelled again with the track prior
    temporal_changed : int     frames whose labels the track prior changed
    legs_exchanged : int       frames whose legs the full-body check exchanged
                               (`biomotion.label.fullbody`; a frame the temporal prior labels
                               otherwise is checked again, and counted again)
    hips_exchanged : int       frames whose hips it exchanged (after the legs)
    blobs_to_nearer : int      blobs of two coinciding markers (ankle and toe base, left and right twins)
                               given to the part nearer the camera
                               (`biomotion.label.fullbody.give_merged_blobs_to_nearer`)
    covered_hidden : int       parts labelled missing as covered by a nearer twin on a candidate
                               too close to theirs (`biomotion.label.occlusion.hide_covered_twins`;
                               a frame the temporal prior labels again is judged, and counted, again)
    second_opinion_frames : int  judged empty by the widened labelling but a person by the
                               fitted model's second opinion (``fitted_threshold``)
    relabelled_frames : int    frames judged to hold a person by one component and labelled by
                               another: the labelling's view choice, which charges shared
                               candidates, where it differs from the person decision's
                               (`biomotion.label.scale.choose_views`)
    chosen_windows : int       windows whose view and scale were chosen from their own frames
                               (`choose_view_and_scale`); the others (no frame with enough
                               candidates, or one component at a known scale) keep the previous
                               window's
    """

    frames: int = 0
    seconds: float = 0.0
    candidates: int = 0
    infeasible_frames: int = 0
    inexact_frames: int = 0
    empty_frames: int = 0
    crowded_frames: int = 0
    max_frame_seconds: float = 0.0
    dp_runs: int = 0
    scales: list = field(default_factory=list)
    views: list = field(default_factory=list)
    components: list = field(default_factory=list)
    temporal: str = "off"
    temporal_resolved: int = 0
    temporal_changed: int = 0
    legs_exchanged: int = 0
    hips_exchanged: int = 0
    blobs_to_nearer: int = 0
    covered_hidden: int = 0
    second_opinion_frames: int = 0
    relabelled_frames: int = 0
    chosen_windows: int = 0

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else float("inf")

    @property
    def mean_candidates(self) -> float:
        return self.candidates / self.frames if self.frames else 0.0

    @property
    def scale_median(self) -> float:
        return float(np.median(self.scales)) if self.scales else 1.0

    @property
    def dp_runs_per_frame(self) -> float:
        return self.dp_runs / max(self.frames, 1)

    def to_dict(self) -> dict:
        """Plain-data form (for run.json), with the derived rates."""
        return {**asdict(self), "fps": self.fps, "mean_candidates": self.mean_candidates,
                "scale_median": self.scale_median, "dp_runs_per_frame": self.dp_runs_per_frame}


@dataclass
class LabelledWindow:
    """The labels of consecutive frames.

    Attributes
    ----------
    candidate : ndarray (n, 16) int      chosen candidate per part, −1 = missing or not in the graph
    values : ndarray (n, 16, 4)          the chosen (x, y, vx, vy), NaN where missing
    cost : ndarray (n,)                  the labelling's cost, nats (−log likelihood; inf: infeasible)
    exact : ndarray (n,) bool            solved exactly (within the search budget)
    score : ndarray (n,)                 person-present score, nats per part (`biomotion.label.search`)
    person : ndarray (n,) bool           judged to hold a person (else labelled all missing)
    view : float or None                 azimuth of the component used, degrees
    scale : float                        scale factor used
    component : int                      index of the component used
    person_component : int               index of the component whose scores made the person
                                         decisions (the person's view choice; ``component`` by default)
    """

    candidate: np.ndarray
    values: np.ndarray
    cost: np.ndarray
    exact: np.ndarray
    view: float | None
    scale: float
    component: int = 0
    score: np.ndarray = None  # type: ignore[assignment]
    person: np.ndarray = None  # type: ignore[assignment]
    person_component: int = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.cost)
        if self.person_component is None:
            self.person_component = self.component
        if self.score is None:
            self.score = np.full(n, np.nan)
        if self.person is None:
            self.person = np.ones(n, bool)


class SequenceLabeller:
    """Label a sequence window by window (the state: compiled components and running stats).

    Parameters
    ----------
    cm : CompiledModel, or a list of them (the components of a view mixture)
    allow_missing : bool
        Let parts be labelled missing.
    scale : float, "auto" or None
        How much larger the person appears than in the model's training data: candidates are
        divided by it before labelling. ``"auto"`` estimates it for each window by likelihood;
        None means 1.
    search : ScaleSearch, optional
        Settings of the automatic scale search.
    view_azimuths : list, optional
        The components' azimuths (degrees), reported per window.
    max_nodes : int
        Search budget per frame (DP runs), as `solve_frames`.
    time_budget : float or None
        Search budget per frame (seconds of wall time); None: DP runs only.
    person_threshold : float, "auto" or None
        Person-present threshold (nats per part): frames below it are labelled all missing and
        marked ``person=False``; None judges every frame to hold a person; "auto" (the default)
        is the threshold tuned for ``widen`` (`biomotion.label.defaults.person_threshold_for`:
        4.7 for the fitted model, 5.35 for the widened score with the covariances doubled, where
        ``fitted_threshold`` gives a second opinion).
    person_smooth : int
        The decision compares with the threshold the median of the scores of the frames within
        this many frames of each (inside its window; `person_decisions`); 0: each frame's own.
    temporal : "off" or "online"
        With "online", frames are labelled again with a prior from the labels of earlier
        frames along the candidates' tracks (`biomotion.label.temporal`); `label_window` then
        needs the tracks. (Offline smoothing needs the whole sequence: `label_candidates`.)
    temporal_settings : TemporalSettings, optional
    body_check : bool
        Check each frame's legs with the model's full-body Gaussian, when it has one
        (`biomotion.label.fullbody`), before the temporal prior; False labels with the
        triangles alone (the paper's model).
    threads : int
        Threads each window's frames are labelled on (`solve_frames` ``threads``; the labels
        do not depend on it, but on threads frames near the wall-time budget cross it more
        often). 1 by default; ``run`` and ``batch`` keep the cores busy with their stages and
        workers already.
    widen : float
        Label with every component's triangle covariances multiplied by this factor (≥ 1;
        `biomotion.label.model.widen_model`), except components within 15° of a side view
        (0 or 180°), whose labels it made worse; the view and scale are chosen with the fitted
        covariances, since widened ones draw the likelihood's scale towards a smaller person.
        1 (the default, the paper's model) labels with the fitted ones.
    fitted_threshold : float, "auto" or None
        With ``widen`` above 1 and a ``person_threshold``, the frames the widened labelling
        judges empty get a second opinion: the fitted model's decision against this threshold
        (with the same smoothing, read over the same frames), and those it judges a person are
        labelled by the widened model like every other person: a frame is a person when either
        model says so. A component left unwidened (a side view's) is judged against this
        threshold alone. "auto" (the default) is the fitted model's own threshold,
        `DEFAULT_PERSON_THRESHOLD`, with the "auto" ``person_threshold``, and none with a
        ``person_threshold`` given (the decision is then that threshold's alone, on every
        component); None: the widened decision alone. A frame's labellings (the
        widened one, the second opinion, the widened one again) share its ``time_budget``.
        No frame scores higher under the fitted model than under the widened one
        (`biomotion.label.model.widen_model`), so the fitted model judges again only the
        frames whose widened scores, with the same smoothing, pass its threshold.
    marker_radius : float or None
        The markers' radius in the model's pixels (at scale 1; `biomotion.label.occlusion.marker_radius_px`
        reads it from a model's provenance): with the full-body check on (``body_check``) and
        a known view, of two twins labelled on candidates closer than 0.808 of it (times the
        window's scale) the one the view puts farther is labelled missing, as a marker more than
        half covered is not visible (`biomotion.label.occlusion.hide_covered_twins`). Default
        `DEFAULT_MARKER_RADIUS_PX` (6: the default model's 0.03 m markers at 200 px/m); None: never.
    """

    def __init__(self, cm: CompiledModel | list, *, allow_missing: bool = False, scale: float | str | None = None,
                 search: ScaleSearch | None = None, view_azimuths: list | None = None, max_nodes: int = DEFAULT_MAX_NODES,
                 time_budget: float | None = DEFAULT_TIME_BUDGET, person_threshold: float | str | None = "auto",
                 temporal: str = "off", temporal_settings: TemporalSettings | None = None,
                 person_smooth: int = DEFAULT_PERSON_SMOOTH, body_check: bool = True, threads: int = 1,
                 widen: float = 1.0, fitted_threshold: float | str | None = "auto",
                 marker_radius: float | None = DEFAULT_MARKER_RADIUS_PX):
        self.cms = list(cm) if isinstance(cm, (list, tuple)) else [cm]
        if not self.cms:
            raise BiomotionError("no model components to label with")
        self.view_azimuths = list(view_azimuths) if view_azimuths is not None else [None] * len(self.cms)
        if len(self.view_azimuths) != len(self.cms):
            raise BiomotionError(f"view_azimuths has {len(self.view_azimuths)} entries for {len(self.cms)} components")
        if scale not in (None, "auto") and (isinstance(scale, str) or not (np.isfinite(scale) and scale > 0)):
            raise BiomotionError(f"scale must be a positive number or 'auto', got {scale!r}")
        if int(max_nodes) < 1:
            raise BiomotionError(f"max_nodes must be at least 1, got {max_nodes!r}", params=("max_nodes",))
        if time_budget is not None and not (np.isfinite(time_budget) and time_budget > 0):
            raise BiomotionError(f"time_budget must be a positive number of seconds, got {time_budget!r}",
                                 params=("time_budget",))
        if not (np.isfinite(widen) and widen >= 1):
            raise BiomotionError(f"widen must be a number >= 1, got {widen!r}", params=("widen",))
        # a person threshold given is the decision's alone; the tuned one comes with its second opinion
        fitted_threshold = _threshold(fitted_threshold, "fitted_threshold",
                                      auto=DEFAULT_PERSON_THRESHOLD if person_threshold == "auto" else None)
        person_threshold = _threshold(person_threshold, "person_threshold", auto=person_threshold_for(widen))
        self.time_budget = None if time_budget is None else float(time_budget)
        self.person_threshold = person_threshold
        #: the fitted model's threshold for its second opinion (None: no second opinion, as always
        #: without widening or without a person threshold)
        self.fitted_threshold = None if widen == 1 or person_threshold is None else fitted_threshold
        check_whole(person_smooth, "person_smooth", least=0, unit=" of frames")
        self.person_smooth = int(person_smooth)
        check_whole(threads, "threads", least=1)
        self.threads = int(threads)
        if temporal not in ("off", "online"):
            raise BiomotionError(f"a streaming labeller's temporal mode is off or online, got {temporal!r}",
                                 params=("temporal",))
        self.temporal = temporal
        self.body_check = bool(body_check)
        if marker_radius is not None and not (np.isfinite(marker_radius) and marker_radius > 0):
            raise BiomotionError(f"marker_radius must be a positive number of pixels, got {marker_radius!r}",
                                 params=("marker_radius",))
        self.marker_radius = None if marker_radius is None else float(marker_radius)
        self.temporal_settings = temporal_settings or TemporalSettings()
        self._votes = TrackVotes(self.temporal_settings.decay)
        self._t0 = 0  # index of the next frame in the sequence
        self.allow_missing = bool(allow_missing)
        self.scale = scale
        self.search = search
        self.max_nodes = int(max_nodes)
        self.cols = [PART_INDEX[p] for p in self.cms[0].parts]
        self.widen = float(widen)
        #: the components that label (the view and scale are chosen with ``cms``)
        self.label_cms = widened_components(self.cms, self.view_azimuths, self.widen)
        self.labelled = np.zeros(len(PARTS), bool)
        self.labelled[self.cols] = True
        self.stats = LabelStats(temporal=temporal)
        self._k = 0
        self._s = 1.0 if scale in (None, "auto") else float(scale)
        self._kl, self._sl = self._k, self._s  # the labelling's view and scale (shared candidates charged)
        self._tracking = False  # (_k, _s) come from a search: the next window's search starts there
        self._mirrors = mirror_views(self.view_azimuths)  # a person's view is kept against its mirror's
        self._person_seen = False  # the last window held a person (`_held_person`)

    def label_window(self, frames: list, tracks: list | None = None) -> LabelledWindow:
        """Label consecutive frames (a list of (m_t, 4) candidate arrays) sharing one view and scale.

        ``tracks`` (one (m_t,) int array per frame) is needed with ``temporal="online"``.
        """
        if self.temporal == "online" and tracks is None:
            raise BiomotionError("the online temporal labeller needs candidate tracks (the track column of "
                                 "a candidates file written by detect)", params=("temporal",))
        t0 = time.perf_counter()
        cap = limit("candidates")  # one frame's DP costs O(m^3): about 0.3 s at m = 256, 3 s at 500
        crowded = [len(f) > cap for f in frames]
        if any(crowded):  # such a frame is labelled as if it had no candidates
            frames = [f[:0] if c else f for f, c in zip(frames, crowded)]
            if tracks is not None:
                tracks = [tr[:0] if c else tr for tr, c in zip(tracks, crowded)]
            self.stats.crowded_frames += sum(crowded)
        if frames and (self.scale == "auto" or len(self.cms) > 1):
            got = choose_views(self.cms, frames, scale=None if self.scale == "auto" else self._s,
                               search=self.search,
                               previous=(self._k, self._s) if self._tracking else None,
                               previous_labelling=(self._kl, self._s) if self._tracking else None,
                               mirrors=self._mirrors if self._person_seen else None,
                               allow_missing=self.allow_missing)
            if got is not None:  # else keep the previous window's view and scale
                (self._k, self._s), (self._kl, self._sl) = got
                self._tracking = True
                self.stats.chosen_windows += 1
        k, s = self._k, self._s  # the person decision's view and scale
        # the labelling's; not a mirror view of the person's, whose dots are the same (the charge
        # would only pick one of two equal explanations: `choose_views`)
        kl, sl = (self._kl, self._sl) if self._kl != k and self._kl not in self._mirrors[k] else (k, s)
        n = len(frames)
        # a mixture whose view no window has shown yet (no frame with enough candidates) labels
        # with its first component, and reports the view as unknown
        view = self.view_azimuths[kl] if self._tracking or len(self.cms) == 1 else None
        win = LabelledWindow(np.full((n, len(PARTS)), -1, dtype=int), np.full((n, len(PARTS), 4), np.nan),
                             np.full(n, np.inf), np.ones(n, bool), view, sl, kl,
                             person_component=k)
        shown = frames if s == 1.0 else [f / s for f in frames]
        results = self._solve(k, shown)
        if kl != k:
            shown = frames if sl == 1.0 else [f / sl for f in frames]
            results = self._relabel(results, kl, shown)
        st = self.stats
        for t, res in enumerate(results):
            st.infeasible_frames += not res.feasible
            st.inexact_frames += not res.exact
            st.empty_frames += not res.person
            st.max_frame_seconds = max(st.max_frame_seconds, res.seconds)
            st.dp_runs += res.nodes
            self._store(win, t, res, frames[t])
        self._check_swaps(win, np.arange(n), shown)
        self._merged_to_nearer(win)
        if self.temporal == "online" and n:
            self.apply_prior(win, frames, self.priors(win.candidate, win.values, frames, tracks, mode="online",
                                                      component=k))
        self._hide_covered(win)
        if n:
            st.scales.append(sl)
            st.views.append(view)
            st.components.append(kl)
            self._person_seen = self._held_person(win)
        st.frames += n
        st.candidates += int(sum(len(f) for f in frames))
        st.seconds += time.perf_counter() - t0
        self._t0 += n
        return win

    def _held_person(self, win: LabelledWindow) -> bool:
        """Whether at least half of a window's frames hold a person, whose view the next window
        then keeps against its mirror view (`choose_view_and_scale` ``mirrors``): by the window's
        decisions, or, labelled without a threshold (every frame a person), by its median score
        against the default threshold for this widening."""
        if self.person_threshold is not None:
            return bool(win.person.mean() >= 0.5)
        score = win.score[np.isfinite(win.score)]
        return bool(len(score)) and bool(np.median(score) >= person_threshold_for(self.widen))

    def _solve(self, k: int, shown: list) -> list:
        """`solve_frames` of ``shown`` (candidates in the model's scale) by component ``k``'s
        labelling model, with the second opinion of its fitted model (``fitted_threshold``) on
        the frames the widened one judges empty; a component left unwidened is judged against
        the fitted model's threshold alone (both opinions are then its own)."""
        half = self.person_smooth if self._smoothed else 0
        kw = dict(allow_missing=self.allow_missing, max_nodes=self.max_nodes, time_budget=self.time_budget,
                  threads=self.threads)
        if self._second_opinion and self.label_cms[k] is self.cms[k]:
            return solve_frames(self.cms[k], shown, person_threshold=self.fitted_threshold, person_smooth=half, **kw)
        results = solve_frames(self.label_cms[k], shown, person_threshold=self.person_threshold, person_smooth=half,
                               **kw)
        if not self._second_opinion:
            return results
        # No labelling scores higher by the fitted model than by the widened one (`widen_model`),
        # and each frame's widened score bounds its own from above, so the widened scores, judged
        # against the fitted threshold with the same smoothing, bound the second opinion: only the
        # frames it may judge a person are judged again (on clutter, most are not).
        upper = np.array([r.score for r in results], float) + _SCORE_SLACK
        empty = np.array([r.feasible and not r.person for r in results], bool)
        doubtful = empty & person_decisions(upper, self.fitted_threshold, half)
        taken = []
        for lo, hi in _with_context(doubtful, half):  # each frame's decision reads half frames either side
            again = solve_frames(self.cms[k], shown[lo:hi], person_threshold=self.fitted_threshold,
                                 person_smooth=half, spent=[r.seconds for r in results[lo:hi]], **kw)
            for t, res in zip(range(lo, hi), again):  # one frame's work shares one time budget
                results[t].nodes += res.nodes
                results[t].seconds = res.seconds
                if doubtful[t] and res.person:  # (the others' decisions here may read past lo, hi)
                    taken.append(t)
        # a person by the fitted model's word: labelled by the widened one, as every other person
        for t, res in zip(taken, solve_frames(self.label_cms[k], [shown[t] for t in taken], person_threshold=None,
                                              spent=[results[t].seconds for t in taken], **kw)):
            res.nodes += results[t].nodes
            results[t] = res
        self.stats.second_opinion_frames += len(taken)
        return results

    def _relabel(self, results: list, k: int, shown: list) -> list:
        """The frames of ``results`` judged to hold a person, labelled again by component ``k``
        (the labelling's view choice, where it is not the person decision's: `choose_views`) on
        ``shown`` (the frames in its scale); the decisions and their scores are kept."""
        taken = [t for t, r in enumerate(results) if r.person and r.feasible]
        kw = dict(allow_missing=self.allow_missing, max_nodes=self.max_nodes, time_budget=self.time_budget,
                  threads=self.threads)
        for t, res in zip(taken, solve_frames(self.label_cms[k], [shown[t] for t in taken], person_threshold=None,
                                              spent=[results[t].seconds for t in taken], **kw)):
            res.nodes += results[t].nodes
            res.score = results[t].score
            results[t] = res
        self.stats.relabelled_frames += len(taken)
        return results

    def _check_swaps(self, win: LabelledWindow, frames: np.ndarray, shown: list, priors: list | None = None) -> None:
        """The full-body swap checks (`SWAP_CHECKS`: the legs, then the hips of the labels that
        leaves) of the window's ``frames`` (indices), in place; ``shown`` holds those frames'
        candidates in the model's scale, one per index. With ``priors`` (one per index too: the
        temporal prior those frames were labelled again with, `apply_prior`), a swap must also
        pay what it costs under the prior, as those labels minimise the triangles' cost and the
        prior's together."""
        k, s = win.component, win.scale
        body = self.cms[k].model.full_body
        if not (self.body_check and body is not None and len(frames)):
            return
        cand, vals = win.candidate[frames], win.values[frames]

        def cost_increase(ts, swapped):
            inc = self._cost_increase(k, [shown[t] for t in ts], cand[ts], swapped)
            if priors is not None:
                inc = inc + np.array([np.diff(prior_costs(priors[t], np.stack([cand[t], new])))[0]
                                      for t, new in zip(ts, swapped)])
            return inc

        for what, pairs, plausibility in SWAP_CHECKS:
            changed = check_pair_swaps(body, cand, vals, pairs=pairs, scale=s, plausibility=plausibility,
                                       triangle_cost_increase=cost_increase)
            setattr(self.stats, f"{what}_exchanged", getattr(self.stats, f"{what}_exchanged") + changed)
        win.candidate[frames], win.values[frames] = cand, vals

    def _cost_increase(self, k: int, shown: list, original: np.ndarray, swapped: np.ndarray) -> np.ndarray:
        """The fitted triangles' cost (component ``k``, `labelling_costs`) of each ``swapped``
        labelling ((n, 16) candidates) less that of its ``original``, on frames ``shown`` (in the
        model's scale): what a leg or hip swap must gain by the full-body density (`check_pair_swaps`;
        the fitted triangles, as the full-body Gaussian is the fitted model's)."""
        cm = self.cms[k]
        cols = [PART_INDEX[p] for p in cm.parts]
        costs = [labelling_costs(cm, f, np.stack([a[cols], b[cols]]), allow_missing=self.allow_missing)
                 for f, a, b in zip(shown, original, swapped)]
        return np.array([c[1] - c[0] for c in costs])

    def priors(self, candidate: np.ndarray, values: np.ndarray, frames: list, tracks: list, *, mode: str,
               component: int) -> list:
        """The temporal priors of consecutive frames (`biomotion.label.temporal`) from their
        per-frame labels: online, the track votes of earlier frames (carried over from earlier
        windows); offline, the votes of all other frames, plus the motion prior when its
        weight is above 0 (it is 0 by default). (Online, the motion prior from the previous
        frame alone made labels worse on the tuning videos: walk and happy walk of seed 31,
        label error 1.24% → 1.33–4.3%.)"""
        parts = self.cms[component].parts
        ts = self.temporal_settings
        online = mode == "online"
        shares = track_shares(candidate, tracks, mode=mode, settings=ts, state=self._votes if online else None,
                              start=self._t0 if online else 0)
        votes = [priors_from_shares(w, parts, ts.weight) for w in shares]
        if online or ts.motion_weight <= 0:  # online: one-sided predictions from possibly wrong labels
            return votes                     # mislead more than they help
        return combine_priors(votes, motion_priors(values, frames, parts, mode=mode, settings=ts))

    @staticmethod
    def _store(win: LabelledWindow, t: int, res, cands: np.ndarray, prior: dict | None = None) -> None:
        win.candidate[t] = -1
        win.values[t] = np.nan
        bonus = 0.0
        for part, c in res.assignment.items():
            if c >= 0:
                win.candidate[t, PART_INDEX[part]] = c
                win.values[t, PART_INDEX[part]] = cands[c]
            if prior is not None and part in prior and res.person:
                bonus += prior[part][c] if c >= 0 else prior[part][-1]
        win.cost[t], win.exact[t], win.person[t] = res.cost - bonus, res.exact, res.person
        # the score without the prior's bonus: the frame's own evidence
        win.score[t] = res.score + bonus / max(len(res.assignment), 1) if np.isfinite(res.score) else res.score

    @property
    def _smoothed(self) -> bool:
        """Whether the person decision reads a running median (`person_decisions`)."""
        return self.person_threshold is not None and self.person_smooth > 0

    @property
    def _second_opinion(self) -> bool:
        """Whether frames the widened labelling judges empty are judged again by the fitted model."""
        return self.fitted_threshold is not None

    @property
    def _decisions_kept(self) -> bool:
        """Whether labelling again with the temporal prior keeps every frame's person decision."""
        return self._smoothed or self._second_opinion

    def apply_prior(self, win: LabelledWindow, frames: list, priors: list) -> None:
        """Label again, with ``priors`` (one per frame, `priors`), the frames of ``win`` whose
        labels do not already take the best of them; ``win`` is updated in place. With the
        smoothed person decision (``person_smooth``) or the fitted model's second opinion
        (``fitted_threshold``), frames judged empty stay so, and the others keep their person."""
        parts = self.cms[win.component].parts
        redo = frames_to_resolve(win.candidate, priors, parts)
        relabelled = win.person_component != win.component  # its decisions and scores are another's
        kept = self._decisions_kept or relabelled
        if kept:
            redo = redo[win.person[redo]]
        if not len(redo):
            return
        priors = [priors[t] for t in redo]
        shown = [frames[t] if win.scale == 1.0 else frames[t] / win.scale for t in redo]
        before = win.candidate[redo].copy()
        scores = win.score[redo].copy()
        st = self.stats
        for t, pr, res in zip(redo, priors, solve_frames(self.label_cms[win.component], shown,
                                                         allow_missing=self.allow_missing, max_nodes=self.max_nodes,
                                                         time_budget=self.time_budget, priors=priors,
                                                         person_threshold=None if kept else self.person_threshold,
                                                         threads=self.threads)):
            st.dp_runs += res.nodes
            st.inexact_frames += int(not res.exact) - int(not win.exact[t])  # the frame's new outcome counts
            st.empty_frames += int(not res.person) - int(not win.person[t])
            st.max_frame_seconds = max(st.max_frame_seconds, res.seconds)
            self._store(win, t, res, frames[t], pr)
        if relabelled:
            win.score[redo] = scores
        # the frames whose labels the prior changed are the DP's again: checked again, with the
        # prior in the objective (the others keep the labels the check already judged)
        moved = np.flatnonzero((win.candidate[redo] != before).any(1))
        self._check_swaps(win, redo[moved], [shown[i] for i in moved], [priors[i] for i in moved])
        st.temporal_resolved += len(redo)
        st.temporal_changed += len(moved)
        self._merged_to_nearer(win)

    def _merged_to_nearer(self, win: LabelledWindow) -> None:
        """Give each blob of two coinciding markers in ``win`` to the part nearer the camera, by the
        view of its component (`give_merged_blobs_to_nearer`; with the full-body check only)."""
        body = self.cms[win.component].model.full_body
        if self.body_check and body is not None and len(win.candidate):
            self.stats.blobs_to_nearer += give_merged_blobs_to_nearer(
                body, win.candidate, win.values, scale=win.scale, azimuth=win.view)

    def _hide_covered(self, win: LabelledWindow) -> None:
        """Label missing, in ``win``, the farther of two twins on candidates too close to be both
        visible, by the view of its component (`hide_covered_twins`; with the full-body check on,
        last: after the temporal prior, whose votes carry both twins' tracks, online in
        `label_window` and offline in `label_candidates`)."""
        if self.body_check and self.marker_radius is not None and len(win.candidate):
            self.stats.covered_hidden += hide_covered_twins(
                win.candidate, win.values, azimuth=win.view, radius_px=self.marker_radius * win.scale,
                parts=self.cms[win.component].parts)


def label_candidates(cm: CompiledModel | list, cands: Candidates, *, allow_missing: bool = False,
                     progress: bool = False, chunk: int = DEFAULT_CHUNK, scale: float | str | None = None,
                     search: ScaleSearch | None = None, view_azimuths: list | None = None,
                     max_nodes: int = DEFAULT_MAX_NODES, time_budget: float | None = DEFAULT_TIME_BUDGET,
                     person_threshold: float | str | None = "auto", temporal: str = "off",
                     temporal_settings: TemporalSettings | None = None,
                     windows: list | None = None, person_smooth: int = DEFAULT_PERSON_SMOOTH,
                     body_check: bool = True, threads: int = 1, widen: float = 1.0,
                     fitted_threshold: float | str | None = "auto",
                     marker_radius: float | None = DEFAULT_MARKER_RADIUS_PX) -> tuple[Labels, LabelStats]:
    """Label every frame of ``cands`` (the labeller's one call for a whole sequence).

    Parameters
    ----------
    cm : CompiledModel, or a list of them (the components of a view mixture)
        With several components, each window is labelled by the one (and at the scale) that
        best explains it (`biomotion.label.scale.choose_view_and_scale`).
    cands : Candidates
    allow_missing, scale, search, view_azimuths, max_nodes, time_budget, person_threshold, person_smooth, body_check, threads, widen, fitted_threshold, marker_radius
        As `SequenceLabeller`.
    chunk : int
        Frames labelled together (sharing one view and, with ``scale="auto"``, one scale).
    temporal : "off", "online" or "offline"
        The track prior (`biomotion.label.temporal`): online uses the labels of earlier frames,
        offline those of all other frames; both need ``cands.tracks``.
    progress : bool
        Show a progress bar on stderr.
    windows : list, optional
        When given, the `LabelledWindow` of each window is appended to it (per-frame scores,
        decisions, views).

    Returns
    -------
    labels : Labels over the 16 parts (those outside the model's graph are not labelled)
    stats : LabelStats
    """
    if int(chunk) < 1:
        raise BiomotionError(f"chunk must be at least 1 frame, got {chunk!r}", params=("chunk",))
    if temporal not in TEMPORAL_MODES:
        raise BiomotionError(f"temporal must be one of {', '.join(TEMPORAL_MODES)}, got {temporal!r}",
                             params=("temporal",))
    if temporal != "off" and cands.tracks is None:
        raise BiomotionError("the temporal labeller needs candidate tracks: these candidates have no track "
                             "column (write them with this version's detect, or use temporal off)",
                             params=("temporal",))
    seq = SequenceLabeller(cm, allow_missing=allow_missing, scale=scale, search=search,
                           view_azimuths=view_azimuths, max_nodes=max_nodes, time_budget=time_budget,
                           person_threshold=person_threshold, temporal="online" if temporal == "online" else "off",
                           temporal_settings=temporal_settings, person_smooth=person_smooth, body_check=body_check,
                           threads=threads, widen=widen, fitted_threshold=fitted_threshold,
                           marker_radius=marker_radius)
    T = cands.n_frames
    chunk = int(chunk)
    wins = []
    with tqdm(total=T, desc="label", unit="frame", disable=not progress, leave=False) as bar:
        for start in range(0, T, chunk):
            tracks = None if cands.tracks is None else cands.tracks[start:start + chunk]
            wins.append(seq.label_window(cands.frames[start:start + chunk], tracks))
            bar.update(len(wins[-1].cost))
    cand = np.concatenate([w.candidate for w in wins]) if wins else np.full((0, len(PARTS)), -1, dtype=int)
    vals = np.concatenate([w.values for w in wins]) if wins else np.full((0, len(PARTS), 4), np.nan)
    if temporal == "offline" and T:
        t0 = time.perf_counter()
        seq.stats.temporal = "offline"
        pr = seq.priors(cand, vals, cands.frames, cands.tracks, mode="offline", component=0)  # all computed now
        for i, w in enumerate(wins):
            start, stop = i * chunk, i * chunk + len(w.cost)
            seq.apply_prior(w, cands.frames[start:stop], pr[start:stop])
            seq._hide_covered(w)  # the frames the prior labelled again have both twins back
            cand[start:stop] = w.candidate
            vals[start:stop] = w.values
        seq.stats.seconds += time.perf_counter() - t0
    if windows is not None:
        windows.extend(wins)
    return Labels(cand, vals, labelled=seq.labelled.copy(), frame_numbers=cands.frame_numbers), seq.stats


def training_truths(motions: list, azimuths: list[float], *, elevation: float = 0.0,
                    px_per_m: float = 100.0, dropout: float = 0.0, seed: int = 0, follow: bool = True,
                    world: bool = False, occlusion_radius_m: float | None = None,
                    each_frame: bool = False) -> list[Truth]:
    """Project each motion at each azimuth into training tracks.

    Azimuths are relative to each subject's facing at its first frame (`subject_camera`),
    unless ``world``; with ``each_frame`` they are relative to the facing of every frame: each
    frame's body is turned back about its pelvis by the change of facing since the first frame
    (`biomotion.camera.project_turned`, velocities turned with it), so a subject who turns, spins
    or walks a curve still trains the view it was asked for in every frame. The camera follows
    the pelvis unless ``follow`` is False (static).
    Every present part counts as visible (training uses the geometry, not the image bounds),
    except a random fraction ``dropout`` per part per frame, so presence priors can be learned,
    and, with ``occlusion_radius_m``, the markers that marker spheres of that radius (metres)
    nearer the camera hide by more than half, as the renderer's truth has them
    (`biomotion.camera.hidden_markers`): the presence priors of each view then learn which
    side's markers the other side hides, which tells a view from its mirror image.
    """
    from ..camera import hidden_markers, project_motion, project_turned, subject_camera
    from ..motion.normalise import facing_azimuth, facing_directions, world_azimuth

    if not (np.isfinite(dropout) and 0 <= dropout < 1):
        raise BiomotionError(f"dropout must be a probability in [0, 1), got {dropout}", params=("dropout",))
    if occlusion_radius_m is not None and not (np.isfinite(occlusion_radius_m) and occlusion_radius_m > 0):
        raise BiomotionError(f"occlusion radius must be a positive number of metres, got {occlusion_radius_m}",
                             params=("occlusion_radius_m",))
    if seed < 0:
        raise BiomotionError(f"seed must be >= 0, got {seed}", params=("seed",))
    rng = np.random.default_rng(seed)
    out = []
    for motion in motions:
        phi = None if world else facing_azimuth(motion)  # once per motion, not per azimuth
        turn = None
        if each_frame:
            f = facing_directions(motion)
            facing = np.degrees(np.unwrap(np.arctan2(f[:, 0], f[:, 2])))
            turn = facing[0] - facing  # turned back to the first frame's facing
        for az in azimuths:
            cam, _ = subject_camera(motion, azimuth=az if world else world_azimuth(az, phi), elevation=elevation,
                                    px_per_m=px_per_m, follow=follow, world=True)
            if turn is None:
                truth = project_motion(motion, cam)
            else:
                truth, depth = project_turned(motion, cam, turn)
            truth.visible = ~np.isnan(truth.xy[..., 0])
            if occlusion_radius_m is not None:
                if turn is None:
                    _, depth = cam.project(motion)
                truth.visible &= ~hidden_markers(truth.xy, depth, occlusion_radius_m * cam.px_per_m)
            if dropout > 0:
                truth.visible &= rng.random(truth.visible.shape) >= dropout
            out.append(truth)
    return out
