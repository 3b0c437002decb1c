"""2-D data between stages and their CSV files (docs/FORMATS.md): truth, candidates, labels.

* truth CSV ``frame,part,x,y,vx,vy,visible`` — `Truth`: positions (T, N, 2) px, velocities
  (T, N, 2) px/frame, ``visible`` (T, N) bool; a part with no row in a frame is NaN, not visible.
* candidates CSV ``frame,candidate,x,y,vx,vy,track`` — `Candidates`: one (m_t, 4) array per
  frame of (x, y, vx, vy); ``candidate`` numbers run 0..m_t−1 within a frame; ``track`` is
  an integer shared by the candidates that continue one another from frame to frame (the
  detector's Lucas-Kanade or nearest-neighbour link; a candidate that continues none starts a
  new track), empty where unknown. A frame with no candidates is written as one row with only
  its frame number (``t,,,,,,``), so that empty frames, trailing ones included, survive a
  round trip. Files without the ``track`` column (biomotion 0.1 before tracks) still read.
* labels CSV ``frame,part,candidate,x,y,vx,vy`` — `Labels`: (T, N) candidate index (−1 =
  missing) and the chosen (x, y, vx, vy), NaN when missing.

Frame numbers are kept as the file gives them: each object holds ``frame_numbers`` (T,), the
strictly increasing numbers of its T frames (0..T−1 when made in memory). A reader keeps the
frames from the file's first to its last frame number, those without rows included, unless
the numbers are sparse (`SPARSE_SLACK`): then only the numbers that have rows, so that a file
with one row at frame 100,000,000 holds a few frames, not a hundred million. Stages that
combine two files (``eval``, ``eval-detect``) match their frames by number. A (frame, part) or
(frame, candidate) pair given twice is an error.

Numbers are written with 6 decimals; every writer is atomic (`biomotion.fileio`). The formats
are documented for users in docs/FORMATS.md.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .body import PART_INDEX, PARTS
from .errors import BiomotionError
from .fileio import atomic_write, read_csv_rows

__all__ = ["Truth", "Candidates", "Labels", "match_frames", "SPARSE_SLACK", "read_truth", "write_truth", "read_candidates",
           "write_candidates", "read_labels", "write_labels", "TRUTH_COLUMNS", "CANDIDATE_COLUMNS",
           "LABEL_COLUMNS", "candidate_lines", "label_lines", "FRAME_COLUMNS", "frame_record_rows",
           "write_frame_records"]

TRUTH_COLUMNS = ("frame", "part", "x", "y", "vx", "vy", "visible")
CANDIDATE_COLUMNS = ("frame", "candidate", "x", "y", "vx", "vy", "track")
_CANDIDATE_COLUMNS_V1 = CANDIDATE_COLUMNS[:6]
LABEL_COLUMNS = ("frame", "part", "candidate", "x", "y", "vx", "vy")


def _fmt(v: float) -> str:
    return f"{v:.6f}"


@dataclass
class Truth:
    """Ground-truth image tracks of the parts.

    Attributes
    ----------
    xy : ndarray (T, N, 2)   positions, pixels (NaN: the part has no row in that frame)
    v : ndarray (T, N, 2)    velocities p(t) − p(t−1), pixels per frame
    visible : ndarray (T, N) bool: seen in the image (not occluded, dropped or outside)
    parts : tuple of str
    frame_numbers : ndarray (T,) int, strictly increasing (default 0..T−1)
    """

    xy: np.ndarray
    v: np.ndarray
    visible: np.ndarray
    parts: tuple[str, ...] = PARTS
    frame_numbers: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.frame_numbers = _numbers(self.frame_numbers, self.xy.shape[0])

    @property
    def n_frames(self) -> int:
        return self.xy.shape[0]

    def features(self) -> np.ndarray:
        """(T, N, 4) array of (x, y, vx, vy); NaN where the part is not visible."""
        f = np.concatenate([self.xy, self.v], -1)
        f[~self.visible] = np.nan
        return f


@dataclass
class Candidates:
    """Candidate points per frame: ``frames[t]`` is an (m_t, 4) float array of (x, y, vx, vy).

    ``tracks``, when known, holds one (m_t,) int array per frame: candidates of different frames
    with the same number are one point followed through time (−1: unknown).
    """

    frames: list[np.ndarray]
    tracks: list[np.ndarray] | None = None
    frame_numbers: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.frame_numbers = _numbers(self.frame_numbers, len(self.frames))
        if self.tracks is not None and (len(self.tracks) != len(self.frames) or any(
                len(t) != len(f) for t, f in zip(self.tracks, self.frames))):
            raise ValueError("tracks must hold one id per candidate of every frame")

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    def counts(self) -> np.ndarray:
        return np.array([len(f) for f in self.frames], dtype=int)


@dataclass
class Labels:
    """A labelling: ``candidate`` (T, N) int (−1 = missing) and ``values`` (T, N, 4) (x, y, vx, vy).

    ``labelled`` (N,) bool says which parts the labeller covered (a graph may cover fewer than 16);
    ``frame_numbers`` (T,) the frames' numbers (default 0..T−1).
    """

    candidate: np.ndarray
    values: np.ndarray
    parts: tuple[str, ...] = PARTS
    labelled: np.ndarray | None = None
    frame_numbers: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.frame_numbers = _numbers(self.frame_numbers, self.candidate.shape[0])
        if self.labelled is None:
            self.labelled = np.ones(len(self.parts), bool)

    @property
    def n_frames(self) -> int:
        return self.candidate.shape[0]


def _numbers(numbers, n: int) -> np.ndarray:
    if numbers is None:
        return np.arange(n, dtype=np.int64)
    numbers = np.asarray(numbers, dtype=np.int64)
    if numbers.shape != (n,) or (n > 1 and not (np.diff(numbers) > 0).all()):
        raise ValueError(f"frame_numbers must be {n} strictly increasing integers")
    return numbers


def match_frames(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Match two frame-number arrays (each strictly increasing).

    Returns (ia, ib, only_a, only_b): indices into ``a`` and ``b`` of the frame numbers both
    hold, in order, and how many numbers only ``a`` / only ``b`` holds.
    """
    common, ia, ib = np.intersect1d(a, b, assume_unique=True, return_indices=True)
    return ia, ib, len(a) - len(common), len(b) - len(common)


#: A file's frames are stored densely (first..last, gaps as frames without rows) unless that
#: span exceeds twice the number of distinct frame numbers plus this many.
SPARSE_SLACK = 1000


def _index_frames(frames: list[int]) -> tuple[np.ndarray, dict]:
    """The frame numbers a file's rows make (see `SPARSE_SLACK`), and number -> index.

    Frames first..last of the file, those without rows included (an empty frame, a part with
    no position), when that span is not much longer than the frames that have rows; else
    only the numbers that have rows (one far-off frame costs one frame, not a gap's worth).
    """
    distinct = sorted(set(frames))
    if not distinct:
        return np.zeros(0, dtype=np.int64), {}
    lo, hi = distinct[0], distinct[-1]
    if hi - lo + 1 <= 2 * len(distinct) + SPARSE_SLACK:
        numbers = np.arange(lo, hi + 1, dtype=np.int64)
    else:
        numbers = np.array(distinct, dtype=np.int64)
    return numbers, {int(f): i for i, f in enumerate(numbers)}


def _open_rows(path: str | Path, columns: tuple[str, ...], kind: str, *, also: tuple = ()):
    path = Path(path)
    rows = read_csv_rows(path, kind)
    if not rows:
        raise BiomotionError(f"{path}: empty file (expected a {kind} CSV with columns {','.join(columns)})")
    header = tuple(h.strip() for h in rows[0])
    if header in also:
        return path, [r for r in rows[1:] if r], header
    if header != columns:
        raise BiomotionError(f"{path}: not a {kind} CSV: columns are {','.join(header)!r}, "
                             f"expected {','.join(columns)}")
    return (path, [r for r in rows[1:] if r]) if not also else (path, [r for r in rows[1:] if r], header)


def _float(path: Path, line: int, value: str, *, allow_empty: bool = False) -> float:
    if allow_empty and value == "":
        return np.nan
    try:
        out = float(value)
    except ValueError:
        raise BiomotionError(f"{path}:{line}: not a number: {value!r}") from None
    if not np.isfinite(out):
        raise BiomotionError(f"{path}:{line}: NaN or infinite value")
    return out


def _frame(path: Path, line: int, value: str) -> int:
    try:
        f = int(value)
    except ValueError:
        raise BiomotionError(f"{path}:{line}: bad frame number {value!r}") from None
    if f < 0:
        raise BiomotionError(f"{path}:{line}: negative frame number")
    if f >= 2**53:
        raise BiomotionError(f"{path}:{line}: frame number {f} is too large")
    return f


def _part(path: Path, line: int, value: str) -> int:
    if value not in PART_INDEX:
        raise BiomotionError(f"{path}:{line}: unknown part {value!r}")
    return PART_INDEX[value]


def write_truth(truth: Truth, path: str | Path) -> None:
    """Write a truth CSV (rows for parts with a position; ``visible`` 0/1)."""
    with atomic_write(path) as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(TRUTH_COLUMNS)
        for t, f in enumerate(truth.frame_numbers.tolist()):
            for n, part in enumerate(truth.parts):
                x, y = truth.xy[t, n]
                if np.isnan(x):
                    continue
                vx, vy = truth.v[t, n]
                w.writerow((f, part, _fmt(x), _fmt(y), _fmt(vx), _fmt(vy), int(bool(truth.visible[t, n]))))


def read_truth(path: str | Path) -> Truth:
    """Read a truth CSV."""
    path, rows = _open_rows(path, TRUTH_COLUMNS, "truth")
    if not rows:
        raise BiomotionError(f"{path}: no data rows")
    fast = _truth_fast(rows)
    if fast is not None:
        return fast
    recs = []
    for i, r in enumerate(rows, start=2):
        if len(r) != 7:
            raise BiomotionError(f"{path}:{i}: expected 7 values, got {len(r)}")
        vis = r[6].strip()
        if vis not in ("0", "1"):
            raise BiomotionError(f"{path}:{i}: visible must be 0 or 1, got {vis!r}")
        recs.append((_frame(path, i, r[0]), _part(path, i, r[1]),
                     *(_float(path, i, v) for v in r[2:6]), vis == "1", i))
    numbers, index = _index_frames([r[0] for r in recs])
    T = len(numbers)
    xy = np.full((T, len(PARTS), 2), np.nan)
    v = np.full((T, len(PARTS), 2), np.nan)
    visible = np.zeros((T, len(PARTS)), bool)
    seen = np.zeros((T, len(PARTS)), bool)
    for f, p, x, y, vx, vy, vis, line in recs:
        t = index[f]
        _once(seen, t, p, path, line, f)
        xy[t, p], v[t, p], visible[t, p] = (x, y), (vx, vy), vis
    return Truth(xy, v, visible, frame_numbers=numbers)


# Fast paths. A well-formed file (the usual case: one this package wrote) is parsed column-wise
# in a few numpy calls, with Python's own int() and float() rules; anything the careful
# row-by-row readers below would refuse makes the fast path give up (None), and the careful
# reader then finds the first bad line and names it. Both give the same result on every file
# the fast path accepts (tested).


def _columns(rows: list, width: int) -> list | None:
    """The rows' columns (tuples of strings), or None when a row has another width."""
    if any(len(r) != width for r in rows):
        return None
    return list(zip(*rows))


def _placed(frames: np.ndarray, parts: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Frame numbers (as `_index_frames`), and each row's frame index; None when a frame number
    is out of range, a part unknown (index < 0) or a (frame, part) repeated."""
    if len(frames) == 0 or (frames < 0).any() or (frames >= 2**53).any() or (parts < 0).any():
        return None
    numbers, _ = _index_frames(np.unique(frames).tolist())
    t = np.searchsorted(numbers, frames)
    key = t * len(PARTS) + parts
    if len(np.unique(key)) < len(key):
        return None
    return numbers, t


def _floats(cols: list, *, allow_empty: bool) -> np.ndarray | None:
    """(rows, len(cols)) floats of string columns ("" -> NaN where allowed); None when a value
    is not a number or not finite."""
    text = np.array(cols, dtype=str).T
    empty = text == ""
    if empty.any() and not allow_empty:
        return None
    try:
        out = np.where(empty, "nan", text).astype(np.float64)
    except (ValueError, OverflowError):
        return None
    if not np.isfinite(out[~empty]).all():
        return None
    return out


def _ints(col) -> np.ndarray | None:
    try:
        return np.array(col, dtype=str).astype(np.int64)
    except (ValueError, OverflowError):
        return None


def _keyed_columns(rows: list) -> tuple | None:
    """The seven columns of a truth or labels file's rows, their frame numbers and part indices
    (−1: unknown part); None when a row has another width or a frame number is no integer."""
    cols = _columns(rows, 7)
    frames = None if cols is None else _ints(cols[0])
    if frames is None:
        return None
    return cols, frames, np.array([PART_INDEX.get(p, -1) for p in cols[1]], dtype=np.int64)


def _truth_fast(rows: list) -> "Truth | None":
    got = _keyed_columns(rows)
    if got is None:
        return None
    cols, frames, parts = got
    vals = _floats(cols[2:6], allow_empty=False)
    vis = np.char.strip(np.array(cols[6], dtype=str))
    if vals is None or not np.isin(vis, ("0", "1")).all():
        return None
    placed = _placed(frames, parts)
    if placed is None:
        return None
    numbers, t = placed
    xy = np.full((len(numbers), len(PARTS), 2), np.nan)
    v = np.full((len(numbers), len(PARTS), 2), np.nan)
    visible = np.zeros((len(numbers), len(PARTS)), bool)
    xy[t, parts], v[t, parts], visible[t, parts] = vals[:, :2], vals[:, 2:], vis == "1"
    return Truth(xy, v, visible, frame_numbers=numbers)


def _labels_fast(rows: list) -> "Labels | None":
    got = _keyed_columns(rows)
    if got is None:
        return None
    cols, frames, parts = got
    text = np.array(cols[2], dtype=str)
    given = text != ""
    nums = _ints(text[given])
    vals = _floats(cols[3:7], allow_empty=True)
    if nums is None or vals is None or (nums < 0).any() or (nums >= 2**31).any():
        return None
    placed = _placed(frames, parts)
    if placed is None:
        return None
    numbers, t = placed
    cand = np.full((len(numbers), len(PARTS)), -1, dtype=int)
    values = np.full((len(numbers), len(PARTS), 4), np.nan)
    labelled = np.zeros(len(PARTS), bool)
    c = np.full(len(rows), -1, dtype=int)
    c[given] = nums
    cand[t, parts], values[t, parts] = c, vals
    labelled[parts] = True
    return Labels(cand, values, labelled=labelled, frame_numbers=numbers)


def _once(seen: np.ndarray, t: int, p: int, path: Path, line: int, frame: int) -> None:
    """Refuse a second row for one (frame, part)."""
    if seen[t, p]:
        raise BiomotionError(f"{path}:{line}: frame {frame} part {PARTS[p]} appears twice")
    seen[t, p] = True


def candidate_lines(t: int, arr: np.ndarray, track: np.ndarray | None = None) -> str:
    """The CSV lines (newline-terminated) of frame ``t``'s candidates ((m, 4) array, track ids
    (m,) or None, −1 for none): one marker line ``t,,,,,,`` when m = 0.

    The same text as Python's csv writer gives for these fields (numbers, no quoting), made
    about three times faster (a candidates file is written beside every run)."""
    if len(arr) == 0:
        return f"{t},,,,,,\n"
    tr = [""] * len(arr) if track is None else ["" if k < 0 else k for k in np.asarray(track).tolist()]
    return "".join([f"{t},{c},{x:.6f},{y:.6f},{vx:.6f},{vy:.6f},{k}\n"
                    for c, ((x, y, vx, vy), k) in enumerate(zip(np.asarray(arr, float).tolist(), tr))])


def write_candidates(cands: Candidates, path: str | Path) -> None:
    """Write a candidates CSV (every frame appears, an empty one as a ``t,,,,,,`` row)."""
    with atomic_write(path) as fh:
        fh.write(",".join(CANDIDATE_COLUMNS) + "\n")
        for t, (f, arr) in enumerate(zip(cands.frame_numbers.tolist(), cands.frames)):
            fh.write(candidate_lines(f, arr, None if cands.tracks is None else cands.tracks[t]))


def read_candidates(path: str | Path) -> Candidates:
    """Read a candidates CSV: frames without rows, or with only a ``t,,,,,,`` row, are empty
    (frame numbers: see the module docstring). ``tracks`` is None for a file without the
    ``track`` column.

    Rows may come in any order: each frame's candidates are put in the order of their
    ``candidate`` numbers, which must be 0..m−1 (so labels name the same candidates as the file).
    """
    path, rows, header = _open_rows(path, CANDIDATE_COLUMNS, "candidates", also=(_CANDIDATE_COLUMNS_V1,))
    width = len(header)
    recs = []
    for i, r in enumerate(rows, start=2):
        if len(r) != width:
            raise BiomotionError(f"{path}:{i}: expected {width} values, got {len(r)}")
        if r[1].strip() == "" and all(v.strip() == "" for v in r[2:]):  # an empty frame
            recs.append((_frame(path, i, r[0]), None))
            continue
        cid = _candidate(path, i, r[1])
        track = -1
        if width == 7 and r[6].strip() != "":
            try:
                track = int(r[6])
            except ValueError:
                raise BiomotionError(f"{path}:{i}: bad track number {r[6]!r}") from None
            if not 0 <= track < 2**53:
                raise BiomotionError(f"{path}:{i}: track number must be 0 or more and below 2^53, got {track}")
        recs.append((_frame(path, i, r[0]), (*(_float(path, i, v) for v in r[2:6]), track), cid, i))
    numbers, index = _index_frames([r[0] for r in recs])
    T = len(numbers)
    per: list[list] = [[] for _ in range(T)]
    ids: list[list] = [[] for _ in range(T)]
    for f, vals, *more in recs:
        if vals is not None:
            per[index[f]].append(vals)
            ids[index[f]].append(more)
    for t in range(T):  # rows in candidate order; labels name candidates by these numbers
        f = int(numbers[t])
        if not ids[t]:
            continue
        got = sorted(range(len(ids[t])), key=lambda k: ids[t][k][0])
        nums = [ids[t][k][0] for k in got]
        if nums != list(range(len(nums))):
            dup = next((nums[k] for k in range(1, len(nums)) if nums[k] == nums[k - 1]), None)
            line = ids[t][got[nums.index(dup) + 1]][1] if dup is not None else ids[t][got[-1]][1]
            raise BiomotionError(f"{path}:{line}: frame {f}: " + (f"candidate {dup} appears twice" if dup is not None
                                 else f"candidate numbers must be 0..{len(nums) - 1}, got {nums[:6]}"
                                      + ("..." if len(nums) > 6 else "")))
        per[t] = [per[t][k] for k in got]
    arrs = [np.array(p, dtype=np.float64).reshape(-1, 5) for p in per]
    tracks = [a[:, 4].astype(np.int64) for a in arrs] if width == 7 else None
    return Candidates([np.ascontiguousarray(a[:, :4]) for a in arrs], tracks, frame_numbers=numbers)


def label_lines(t: int, candidate: np.ndarray, values: np.ndarray, labelled: np.ndarray, parts=PARTS) -> str:
    """The CSV lines (newline-terminated) of frame ``t``'s labels: ``candidate`` (N,) int (−1:
    missing, written with empty fields), ``values`` (N, 4), one line per part that is
    ``labelled`` (N,) bool (the same text as Python's csv writer gives for these fields)."""
    out = []
    for part, c, v, on in zip(parts, np.asarray(candidate).tolist(), np.asarray(values, float).tolist(),
                              np.asarray(labelled).tolist()):
        if on:
            out.append(f"{t},{part},,,,,\n" if c < 0 else
                       f"{t},{part},{c},{v[0]:.6f},{v[1]:.6f},{v[2]:.6f},{v[3]:.6f}\n")
    return "".join(out)


#: Columns of the per-frame record (`label --frames-out`, `run`'s frames.csv).
FRAME_COLUMNS = ("frame", "score", "person", "view", "exact", "cost", "candidates", "scale")


def _num(v) -> str:
    return f"{v:.6g}" if v is not None and np.isfinite(v) else ""


def frame_record_rows(frame_numbers, window, counts) -> list:
    """Rows of `FRAME_COLUMNS` for the frames of one `LabelledWindow` (``frame_numbers``: their
    numbers; score, cost and view empty where undefined; person and exact as 0/1)."""
    view = "" if window.view is None else f"{window.view:g}"
    return [[int(frame_numbers[i]), _num(window.score[i]), int(window.person[i]), view, int(window.exact[i]),
             _num(window.cost[i]), int(counts[i]), f"{window.scale:.6g}"] for i in range(len(window.cost))]


def write_frame_records(windows: list, counts: list, path: str | Path, *, frame_numbers=None) -> None:
    """Write the per-frame record of consecutive `LabelledWindow` s (``counts``: candidates per
    frame; ``frame_numbers``: the frames' numbers, default 0, 1, ...)."""
    numbers = np.arange(len(counts)) if frame_numbers is None else np.asarray(frame_numbers)
    with atomic_write(path) as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(FRAME_COLUMNS)
        t = 0
        for win in windows:
            n = len(win.cost)
            w.writerows(frame_record_rows(numbers[t:t + n], win, counts[t:t + n]))
            t += n


def write_labels(labels: Labels, path: str | Path) -> None:
    """Write a labels CSV: one row per part per frame, empty fields where the part is missing."""
    with atomic_write(path) as fh:
        fh.write(",".join(LABEL_COLUMNS) + "\n")
        for t, f in enumerate(labels.frame_numbers.tolist()):
            fh.write(label_lines(f, labels.candidate[t], labels.values[t], labels.labelled, labels.parts))


def read_labels(path: str | Path) -> Labels:
    """Read a labels CSV."""
    path, rows = _open_rows(path, LABEL_COLUMNS, "labels")
    if not rows:
        raise BiomotionError(f"{path}: no data rows")
    fast = _labels_fast(rows)
    if fast is not None:
        return fast
    recs = []
    for i, r in enumerate(rows, start=2):
        if len(r) != 7:
            raise BiomotionError(f"{path}:{i}: expected 7 values, got {len(r)}")
        c = -1 if r[2] == "" else _candidate(path, i, r[2])
        recs.append((_frame(path, i, r[0]), _part(path, i, r[1]), c, i,
                     *(_float(path, i, v, allow_empty=True) for v in r[3:7])))
    numbers, index = _index_frames([r[0] for r in recs])
    T = len(numbers)
    cand = np.full((T, len(PARTS)), -1, dtype=int)
    vals = np.full((T, len(PARTS), 4), np.nan)
    labelled = np.zeros(len(PARTS), bool)
    seen = np.zeros((T, len(PARTS)), bool)
    for f, p, c, line, *v in recs:
        t = index[f]
        _once(seen, t, p, path, line, f)
        cand[t, p], vals[t, p] = c, v
        labelled[p] = True
    return Labels(cand, vals, labelled=labelled, frame_numbers=numbers)


def _candidate(path: Path, line: int, value: str) -> int:
    try:
        c = int(value)
    except ValueError:
        raise BiomotionError(f"{path}:{line}: bad candidate number {value!r}") from None
    if not 0 <= c < 2**31:
        raise BiomotionError(f"{path}:{line}: candidate number must be 0 or more and below 2^31, got {value[:24]}")
    return c
