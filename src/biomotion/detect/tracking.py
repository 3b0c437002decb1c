"""Velocities of detections by pyramidal Lucas-Kanade, and the detection pipeline over a video.

Velocity (docs/FORMATS.md, "Conventions"): v(t) = p(t) − p(t−1) in pixels per frame; frame 0 uses p(1) − p(0).

Each detection p_i of frame t is linked to a detection of frame t−1 in three steps; the first
that succeeds gives v = p_i − (its position in t−1):

1. **Constant-velocity prediction.** Each detection j of frame t−1, at P_j with velocity V_j,
   is expected at P̂_j = P_j + V_j. Detections of t and of t−1 are matched one to one so that
   the total distance Σ |p_i − P̂_j| is least (the assignment problem, scipy's
   ``linear_sum_assignment``), over pairs within ``predict_gate_px``; in a crowded frame, on
   each connected component of the within-gate pairs alone (the same optimum). Markers that cross one
   another look alike to an appearance tracker, but their velocities differ: on synthetic walks
   this cuts the share of velocities off by more than 2 px/frame about fivefold (0.8% → 0.16%
   of visible markers) and the label error about twofold (docs/MODEL.md, "Detection").
   ``predict_gate_px = 0`` turns this step off.
   Tracks that found no detection in the last ``coast_frames`` frames (a marker hidden
   behind another, or dropped) take part too, at P_j + k·V_j after k frames unseen and with
   the gate grown by √k: a marker that comes back resumes its own track, with the velocity
   (p_i − P_j)/k. Without this, two markers that merge into one blob and part again come out
   of it on one track between them and a new one, and which is which is a coin toss.
2. **Lucas-Kanade** (cv2.calcOpticalFlowPyrLK, float32 points shaped (N, 1, 2)) for the rest:
   p is tracked back into frame t−1 giving q, then q forward into t giving p′. The track is
   accepted when both passes succeed, q lies inside the image, and |p′ − p| ≤ ``fb_max`` px
   (forward-backward consistency). LK runs from the Gaussian pyramid's level 1 up (cv2.pyrDown
   of each frame, made once per frame and shared with the background estimate): markers are
   several pixels across, a ``window``-pixel window there spans twice as many full-size pixels,
   and each LK call costs about a quarter — a full-resolution pass would only refine q, which
   the snap below replaces anyway. A pyrDown sample j sits at full-size pixel centre 2j, so
   u = 2·u_half. If a detection of frame t−1 lies within ``snap_px`` of q, its sub-pixel
   centroid replaces q (more accurate than LK's own estimate).
3. **Nearest neighbour**: the nearest detection of frame t−1 within ``nn_max`` px; failing
   that the velocity is 0 and the detection is counted as untracked.

Frame 0 has no predecessor: its velocities come from steps 2–3 tracking forward into frame 1,
and frame 1 is predicted from them. Empty frames and empty neighbours are handled
before calling LK (which fails on empty input).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from tqdm import tqdm

from ..threads import prefetch
from ..tracks import Candidates
from .blobs import detect_blobs, estimate_noise
from .params import BlobParams, TrackParams

__all__ = ["TrackParams", "velocities", "iter_candidates", "detect_video", "DetectStats", "marker_scale", "lk_levels"]


@dataclass
class DetectStats:
    frames: int = 0
    detections: int = 0
    predicted: int = 0
    resumed: int = 0
    lk_tracked: int = 0
    nn_fallback: int = 0
    untracked: int = 0
    seconds_detect: float = 0.0
    seconds_track: float = 0.0
    noise_sigma: float = 0.0
    marker_px: float | None = None  # the first frame's median blob diameter (None: not measured)
    motion_scale: float = 1.0  # the factor applied to predict_gate_px and nn_max (TrackParams)
    lk_levels: int | None = None  # Lucas-Kanade's pyramid levels used (`lk_levels`; None: not yet known)


def marker_scale(area: np.ndarray, tp: TrackParams) -> tuple[float | None, float]:
    """The median blob diameter 2√(area/π) (px) of one frame's blobs, None for fewer than three,
    and the factor max(1, d / ``tp.marker_px``) by which the tracker's motion distances
    (``predict_gate_px``, ``nn_max``) grow for markers larger than those they were chosen for
    (1 when ``tp.marker_px`` is 0 or d is unknown)."""
    if len(area) < 3:
        return None, 1.0
    d = float(2 * np.sqrt(np.median(area) / np.pi))
    return d, (max(1.0, d / tp.marker_px) if tp.marker_px > 0 else 1.0)


def lk_levels(levels: int, motion_scale: float) -> int:
    """Lucas-Kanade's pyramid levels for markers ``motion_scale`` times the reference size:
    one more level for each doubling, ``levels + max(0, round(log2(motion_scale)))`` (a level
    doubles the motion LK can follow; `marker_scale`). 1.0–1.41: as given; 1.41–2.83: one more."""
    return int(levels + max(0, round(float(np.log2(motion_scale))))) if motion_scale > 0 else int(levels)


def _lk(half_a: np.ndarray, half_b: np.ndarray, pts: np.ndarray, tp: TrackParams):
    """Track full-size pixel-centre points ``pts`` (n, 2) from image a to b on their pyramid
    level-1 images; returns q (n, 2) in full-size pixel-centre coordinates and the accept mask.

    Both images are cropped to the points' bounding box grown by what LK can reach (its window
    at its coarsest level, plus ``nn_max``): the same tracks, at a fraction of the cost when the
    markers fill a small part of the frame."""
    hh, hw = half_a.shape
    p0 = pts / 2
    reach = int(np.ceil(tp.window * 2 ** tp.levels + tp.nn_max / 2)) + 2
    x0, y0 = np.maximum(0, np.floor(p0.min(0)).astype(int) - reach)
    x1, y1 = np.minimum([hw, hh], np.ceil(p0.max(0)).astype(int) + reach + 1)
    a, b = half_a[y0:y1, x0:x1], half_b[y0:y1, x0:x1]
    if a.size == 0 or not np.isfinite(pts).all():  # points off the image: nothing to track
        return np.full_like(pts, np.nan, dtype=np.float64), np.zeros(len(pts), bool)
    off = np.array([x0, y0], np.float64)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.01)
    kw = dict(winSize=(tp.window, tp.window), maxLevel=tp.levels, criteria=crit)
    start = (p0 - off).astype(np.float32).reshape(-1, 1, 2)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(a, b, start, None, **kw)
    p2, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, p1, None, **kw)
    q = 2.0 * (p1.reshape(-1, 2).astype(np.float64) + off)
    back = 2.0 * (p2.reshape(-1, 2).astype(np.float64) + off)
    h, w = 2 * hh, 2 * hw
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (np.linalg.norm(back - pts, axis=1) <= tp.fb_max)
    ok &= (q[:, 0] >= -0.5) & (q[:, 0] < w - 0.5) & (q[:, 1] >= -0.5) & (q[:, 1] < h - 0.5)
    return q, ok


def _nearest_fn(ref: np.ndarray):
    """A function giving (distance, index) of the nearest of ``ref`` (m, 2) for query points;
    None when ref is empty. Brute force for small sets (faster than building a k-d tree)."""
    if len(ref) == 0:
        return None
    if len(ref) > 200:
        return cKDTree(ref).query

    def query(p: np.ndarray):
        d2 = ((p[:, None, :] - ref[None, :, :]) ** 2).sum(-1)
        j = d2.argmin(1)
        return np.sqrt(d2[np.arange(len(p)), j]), j

    return query


#: Frames with more (point, prediction) pairs than this are matched component by component
#: (`_predicted_links`); fewer are matched on the dense distance matrix, which is faster there.
DENSE_LINK_PAIRS = 4096


def _predicted_links(pts_t: np.ndarray, predicted: np.ndarray, gate) -> np.ndarray:
    """Index of the point of the other frame each point of ``pts_t`` (n, 2) continues, −1 for
    none: the one-to-one matching with ``predicted`` (k, 2) that links as many pairs within
    ``gate`` px (a number, or one per prediction, (k,)) as possible, and among those the one of
    least total distance.

    Points and predictions that no chain of within-gate pairs joins cannot affect one another's
    links, so the matching is solved on each connected component of the within-gate pairs alone
    (found with k-d trees) once there are more than `DENSE_LINK_PAIRS` pairs: a frame of 4,000
    noise blobs (``--k-sigma 1``) took 1.1 s on the dense 4,000 × 4,000 problem, whose
    components hold a few points each."""
    link = np.full(len(pts_t), -1, dtype=np.int64)
    gate = np.broadcast_to(np.asarray(gate, float), (len(predicted),))
    if len(pts_t) == 0 or len(predicted) == 0 or not (gate > 0).any():
        return link
    if len(pts_t) * len(predicted) <= DENSE_LINK_PAIRS:
        _match_within_gate(pts_t, predicted, gate, np.arange(len(pts_t)), np.arange(len(predicted)), link)
        return link
    reach = float(gate.max()) * (1 + 1e-9) + 1e-9  # every pair within its gate, whatever the rounding
    pairs = cKDTree(pts_t).query_ball_tree(cKDTree(predicted), reach)
    rows = np.repeat(np.arange(len(pts_t)), [len(q) for q in pairs])
    if not len(rows):
        return link
    cols = np.concatenate([np.asarray(q, dtype=np.int64) for q in pairs])
    near = np.sqrt(((pts_t[rows] - predicted[cols]) ** 2).sum(-1)) <= gate[cols]  # as `_match_within_gate`
    rows, cols = rows[near], cols[near]
    if not len(rows):
        return link
    n = len(pts_t)
    graph = coo_matrix((np.ones(len(rows)), (rows, n + cols)), shape=(n + len(predicted),) * 2)
    _, comp = connected_components(graph, directed=False)
    edge_comp = comp[rows]
    lone = np.bincount(edge_comp)[edge_comp] == 1  # a component of one pair: that pair is its matching
    link[rows[lone]] = cols[lone]
    rows, cols, edge_comp = rows[~lone], cols[~lone], edge_comp[~lone]
    order = np.argsort(edge_comp, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(edge_comp[order]) != 0, True])
    for a, b in zip(starts[:-1], starts[1:]):
        sel = order[a:b]
        _match_within_gate(pts_t, predicted, gate, np.unique(rows[sel]), np.unique(cols[sel]), link)
    return link


def _match_within_gate(pts_t, predicted, gate, rows, cols, link) -> None:
    """`_predicted_links` on the points ``rows`` and predictions ``cols`` (index arrays):
    the assignment of least total distance with the pairs beyond the gate priced out, and the
    links it makes within the gate written into ``link``."""
    d = np.sqrt(((pts_t[rows][:, None, :] - predicted[cols][None, :, :]) ** 2).sum(-1))
    far = d > gate[cols][None, :]
    if far.all():
        return
    r, c = linear_sum_assignment(np.where(far, 1e9, d))
    ok = ~far[r, c]
    link[rows[r[ok]]] = cols[c[ok]]


def velocities(img_t: np.ndarray, pts_t: np.ndarray, img_o: np.ndarray, pts_o: np.ndarray,
               tp: TrackParams, *, sign: float = 1.0, predicted: np.ndarray | None = None,
               coasted: tuple | None = None) -> tuple[np.ndarray, dict]:
    """Velocity of each point of frame t relative to the other frame o (t−1, or t+1 for frame 0).

    ``img_t``, ``img_o`` are the frames' pyramid level-1 images (cv2.pyrDown of the frames).
    ``predicted`` (n_o, 2), optional, is where each point of frame o is expected in frame t
    (its position plus its velocity); points matched to it (step 1 of the module docstring)
    skip Lucas-Kanade. ``coasted`` = (predicted (k, 2), last positions (k, 2), frames since
    (k,)), optional: lost tracks matched together with ``predicted``, their gate grown by
    √(frames since).
    Returns v (n, 2) = sign · (p_t − p_o), and counts of predicted / resumed / LK /
    nearest-neighbour / untracked; ``counts["link"]`` (n,) int is the index of the point of
    frame o each point continues (the predicted match, the detection LK snapped to, or the
    nearest-neighbour match), −1 where none; ``counts["resumed_from"]`` (n,) int the index
    of the lost track it resumes, −1 where none.
    (Pixel coordinates here are centre-of-pixel based for OpenCV: the caller converts.)
    """
    n = len(pts_t)
    v = np.zeros((n, 2))
    link = np.full(n, -1, dtype=np.int64)
    resumed = np.full(n, -1, dtype=np.int64)
    counts = {"predicted": 0, "resumed": 0, "lk": 0, "nn": 0, "none": 0, "link": link, "resumed_from": resumed}
    if n == 0:
        return v, counts
    matched = np.zeros(n, bool)
    n_o = len(pts_o) if predicted is not None else 0
    pred, gates = np.zeros((0, 2)), np.zeros(0)
    if n_o:
        pred, gates = np.asarray(predicted, float).reshape(-1, 2), np.full(n_o, tp.predict_gate_px)
    if coasted is not None and len(coasted[0]) and tp.predict_gate_px > 0:
        pred = np.concatenate([pred, coasted[0]])
        gates = np.concatenate([gates, tp.predict_gate_px * np.sqrt(coasted[2])])
    if len(pred):
        pl = _predicted_links(pts_t, pred, gates)
        cont = (pl >= 0) & (pl < n_o)
        link[cont] = pl[cont]
        v[cont] = sign * (pts_t[cont] - pts_o[pl[cont]])
        back = pl >= n_o
        resumed[back] = pl[back] - n_o
        if back.any():
            j = resumed[back]
            v[back] = sign * (pts_t[back] - coasted[1][j]) / np.asarray(coasted[2], float)[j, None]
        matched = cont | back
        counts["predicted"] = int(cont.sum())
        counts["resumed"] = int(back.sum())
    nearest = _nearest_fn(pts_o)
    todo = np.flatnonzero(~matched)
    if tp.use_lk and len(todo):
        q, ok = _lk(img_t, img_o, pts_t[todo], tp)
        if nearest is not None:
            d, j = nearest(q)
            snap = ok & (d <= tp.snap_px)
            q[snap] = pts_o[j[snap]]
            link[todo[snap]] = j[snap]
        v[todo[ok]] = sign * (pts_t[todo[ok]] - q[ok])
        matched[todo[ok]] = True
        counts["lk"] = int(ok.sum())
    rest = np.flatnonzero(~matched)
    if len(rest) and nearest is not None:
        d, j = nearest(pts_t[rest])
        good = d <= tp.nn_max
        v[rest[good]] = sign * (pts_t[rest[good]] - pts_o[j[good]])
        link[rest[good]] = j[good]
        counts["nn"] = int(good.sum())
        counts["none"] = int((~good).sum())
    else:
        counts["none"] = len(rest)
    return v, counts


def iter_candidates(frames, *, blob: BlobParams | None = None, track: TrackParams | None = None,
                    stats: DetectStats | None = None, threaded: bool = True):
    """Detect and track candidates frame by frame: yield, for each frame of ``frames`` (an
    iterable of (H, W) uint8 grey images) in order, an (m_t, 4) array of (x, y, vx, vy) and an
    (m_t,) array of track ids.

    A candidate that continues one of the previous frame (`velocities`' link: the predicted
    match, else Lucas-Kanade's, else the nearest neighbour) takes its track id, and one that
    resumes a lost track takes that track's id; when two claim the same one, the nearer keeps
    it; every other candidate starts a new track (ids count up from 0).

    Frame t is yielded once frame t+1 has been seen (frame 0 needs frame 1 for its velocity),
    so memory does not grow with the video. The noise level is estimated on the first frame
    unless ``blob.noise_sigma`` is set. With ``threaded`` (the default) blob detection runs on
    a background thread, a few frames ahead of the tracking on this one (and pulls the frames,
    so a decoding iterable decodes there too); the result is the same either way. ``stats``,
    when given, is filled in as frames go by.
    """
    blob = replace(blob) if blob else BlobParams()  # a copy: noise_sigma may be filled in below
    track = track or TrackParams()
    stats = stats if stats is not None else DetectStats()
    if blob.noise_sigma is not None:
        stats.noise_sigma = blob.noise_sigma

    def detect(frame: np.ndarray):
        if blob.noise_sigma is None:
            blob.noise_sigma = estimate_noise(frame, background_px=blob.background_px)
            stats.noise_sigma = blob.noise_sigma
        t0 = time.perf_counter()
        half = cv2.pyrDown(frame)  # pyramid level 1: for LK and for the background estimate
        xy, area = detect_blobs(frame, blob, half=half)
        stats.seconds_detect += time.perf_counter() - t0
        return half, xy, area

    prev_img = prev_pts = prev_v = None
    pending = None  # frame 0 waits for frame 1
    ids = _TrackIds()
    lost = _LostTracks(track.coast_frames)
    detected = prefetch(frames, detect, depth=8) if threaded else map(detect, frames)
    sized = False  # the markers' size measured (and the motion distances scaled to it)
    for t, (img, xy, area) in enumerate(detected):
        pts = xy - 0.5  # OpenCV works in pixel-centre coordinates
        t1 = time.perf_counter()
        if not sized:
            stats.marker_px, stats.motion_scale = marker_scale(area, track)
            sized = stats.marker_px is not None
            if stats.motion_scale != 1.0:
                track = replace(track, predict_gate_px=track.predict_gate_px * stats.motion_scale,
                                nn_max=track.nn_max * stats.motion_scale,
                                levels=lk_levels(track.levels, stats.motion_scale))
            stats.lk_levels = track.levels
        ready = []
        if t == 0:
            pending = (img, pts, xy)
        else:
            if pending is not None:  # frame 0: v = p(1) − p(0), tracking forward
                img0, pts0, xy0 = pending
                v0, c0 = velocities(img0, pts0, img, pts, track, sign=-1.0)
                ready.append((np.concatenate([xy0, v0], 1).reshape(-1, 4), ids.first(len(pts0))))
                _count(stats, c0, len(pts0))
                pending = None
                prev_v = v0
            prev_ids = ids.prev
            v, c = velocities(img, pts, prev_img, prev_pts, track, predicted=prev_pts + prev_v,
                              coasted=lost.predict(t))
            now_ids = ids.next(c["link"], v, resumed=lost.take(c["resumed_from"]))
            lost.update(t, prev_ids, prev_pts, prev_v, now_ids)
            ready.append((np.concatenate([xy, v], 1).reshape(-1, 4), now_ids))
            _count(stats, c, len(pts))
        stats.seconds_track += time.perf_counter() - t1
        prev_img, prev_pts = img, pts
        if t:
            prev_v = v
        stats.frames += 1
        yield from ready
    if pending is not None:  # a single-frame video: no velocity available
        _, pts0, xy0 = pending
        stats.untracked += len(xy0)
        stats.detections += len(xy0)
        yield np.concatenate([xy0, np.zeros_like(xy0)], 1).reshape(-1, 4), ids.first(len(xy0))


def detect_video(frames, *, blob: BlobParams | None = None, track: TrackParams | None = None,
                 n_frames: int | None = None, progress: bool = False,
                 threaded: bool = True) -> tuple[Candidates, DetectStats]:
    """Detect and track candidates in a sequence of grey frames (all of them, `iter_candidates`).

    Returns the candidates (x, y, vx, vy per detection per frame) and statistics.
    """
    stats = DetectStats()
    out, tracks = [], []
    with tqdm(total=n_frames, desc="detect", unit="frame", disable=not progress, leave=False) as bar:
        for arr, ids in iter_candidates(frames, blob=blob, track=track, stats=stats, threaded=threaded):
            out.append(arr)
            tracks.append(ids)
            bar.update(1)
    return Candidates(out, tracks), stats


class _TrackIds:
    """Track ids from frame-to-frame links (the state of `iter_candidates`)."""

    def __init__(self) -> None:
        self.next_id = 0
        self.prev = np.zeros(0, dtype=np.int64)

    def _new(self, n: int) -> np.ndarray:
        out = np.arange(self.next_id, self.next_id + n, dtype=np.int64)
        self.next_id += n
        return out

    def first(self, n: int) -> np.ndarray:
        self.prev = self._new(n)
        return self.prev

    def next(self, link: np.ndarray, v: np.ndarray, resumed: np.ndarray | None = None) -> np.ndarray:
        """Ids of frame t's points: ``resumed`` (n,) ids of lost tracks they resume (−1: none),
        else the id of the point of frame t−1 they link to, else new."""
        ids = np.full(len(link), -1, dtype=np.int64) if resumed is None else resumed.astype(np.int64).copy()
        link = np.where(ids >= 0, -1, link)
        speed = np.hypot(v[:, 0], v[:, 1])
        taken: set = set()
        links, prev = link.tolist(), self.prev.tolist()
        for i in np.argsort(np.where(link >= 0, speed, np.inf), kind="stable").tolist():  # the nearer match first
            j = links[i]
            if j >= 0 and j not in taken:
                ids[i] = prev[j]
                taken.add(j)
        free = ids < 0
        ids[free] = self._new(int(free.sum()))
        self.prev = ids
        return ids


class _LostTracks:
    """Tracks that found no detection lately, predicted on for ``frames`` frames (the state of
    `iter_candidates`): id, last position and velocity (pixel-centre coordinates), last frame."""

    def __init__(self, frames: int) -> None:
        self.frames = int(frames)
        self.ids = np.zeros(0, dtype=np.int64)
        self.pos = np.zeros((0, 2))
        self.vel = np.zeros((0, 2))
        self.seen = np.zeros(0, dtype=np.int64)

    def predict(self, t: int):
        """(predicted positions at t, last positions, frames since) of the lost tracks, or None."""
        if not len(self.ids):
            return None
        gap = (t - self.seen).astype(float)
        return self.pos + self.vel * gap[:, None], self.pos, gap

    def take(self, which: np.ndarray) -> np.ndarray:
        """The ids of the lost tracks ``which`` (n,) indexes (−1: none), which are resumed."""
        hit = which >= 0
        if not len(self.ids) or not hit.any():  # nothing resumed (most frames)
            return np.full(len(which), -1, dtype=np.int64)
        out = np.where(hit, self.ids[np.maximum(which, 0)], -1)
        keep = np.ones(len(self.ids), bool)
        keep[which[hit]] = False
        self.ids, self.pos, self.vel, self.seen = self.ids[keep], self.pos[keep], self.vel[keep], self.seen[keep]
        return out

    def update(self, t: int, prev_ids: np.ndarray, prev_pts: np.ndarray, prev_v: np.ndarray,
               now_ids: np.ndarray) -> None:
        """Tracks of frame t−1 that frame t did not continue become lost; old ones are dropped."""
        if self.frames <= 0:
            return
        now = set(now_ids.tolist())  # a set: np.isin costs more than the rest for ~20 ids
        ended = np.array([i not in now for i in prev_ids.tolist()], dtype=bool)
        if ended.any():
            self.ids = np.concatenate([self.ids, prev_ids[ended]])
            self.pos = np.concatenate([self.pos, prev_pts[ended].reshape(-1, 2)])
            self.vel = np.concatenate([self.vel, prev_v[ended].reshape(-1, 2)])
            self.seen = np.concatenate([self.seen, np.full(int(ended.sum()), t - 1, dtype=np.int64)])
        keep = t + 1 - self.seen <= self.frames
        if not keep.all():
            self.ids, self.pos, self.vel, self.seen = self.ids[keep], self.pos[keep], self.vel[keep], self.seen[keep]


def _count(stats: DetectStats, c: dict, n: int) -> None:
    stats.detections += n
    stats.predicted += c["predicted"]
    stats.resumed += c["resumed"]
    stats.lk_tracked += c["lk"]
    stats.nn_fallback += c["nn"]
    stats.untracked += c["none"]
