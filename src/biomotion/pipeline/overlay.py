"""Overlay video: the input frames with labelled dots, part names, skeleton lines and the
names of the parts labelled missing; unchosen candidates (clutter) as small grey rings."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..body import BONES, PART_INDEX, PARTS
from ..fileio import atomic_path
from ..tracks import Candidates, Labels
from ..video import VideoWriter, codec_for, read_video_frames, video_info

__all__ = ["draw_labels", "write_overlay"]

_LEFT, _RIGHT, _MID, _GREY = (80, 200, 255), (255, 160, 60), (120, 255, 120), (128, 128, 128)  # BGR


def _colour(part: str):
    return _LEFT if part.startswith("left_") else _RIGHT if part.startswith("right_") else _MID


def _short(part: str) -> str:
    return part.replace("left_", "L ").replace("right_", "R ")


def draw_labels(grey: np.ndarray, candidate: np.ndarray, values: np.ndarray, labelled: np.ndarray, *,
                candidates: np.ndarray | None = None, names: bool = True) -> np.ndarray:
    """One overlay frame (BGR uint8, (H, W, 3)) from a grey frame (H, W) and its labels.

    ``candidate`` (16,) int is the chosen candidate per part (−1 missing), ``values`` (16, 4)
    the chosen (x, y, vx, vy), ``labelled`` (16,) bool the parts the model covers;
    ``candidates`` (m, 4), when given, are drawn as grey rings. Parts labelled missing are listed
    in the top-left corner.
    """
    img = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR) if grey.ndim == 2 else grey.copy()
    if candidates is not None:
        for x, y, *_ in candidates:
            cv2.circle(img, (int(round(x - 0.5)), int(round(y - 0.5))), 7, _GREY, 1, cv2.LINE_AA)
    xy = values[:, :2]
    ok = candidate >= 0
    for a, b in BONES:
        i, j = PART_INDEX[a], PART_INDEX[b]
        if ok[i] and ok[j]:
            p, q = (xy[i] - 0.5).round().astype(int), (xy[j] - 0.5).round().astype(int)
            cv2.line(img, tuple(map(int, p)), tuple(map(int, q)), _colour(b), 1, cv2.LINE_AA)
    for i in np.flatnonzero(ok):
        p = tuple(int(v) for v in (xy[i] - 0.5).round())
        cv2.circle(img, p, 3, _colour(PARTS[i]), -1, cv2.LINE_AA)
        if names:
            cv2.putText(img, _short(PARTS[i]), (p[0] + 5, p[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.3,
                        _colour(PARTS[i]), 1, cv2.LINE_AA)
    missing = [_short(PARTS[i]) for i in np.flatnonzero(labelled & ~ok)]
    if missing:
        text = "missing: " + ", ".join(missing) if len(missing) < len(PARTS) else "missing: all parts"
        cv2.putText(img, text, (6, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _GREY, 1, cv2.LINE_AA)
    return img


def write_overlay(video: str | Path, labels: Labels, out: str | Path, *, candidates: Candidates | None = None,
                  names: bool = True) -> int:
    """Draw ``labels`` on the frames of ``video`` and write ``out`` (atomically); return frames written."""
    info = video_info(video)
    codec = codec_for(out, None)
    n = 0
    with atomic_path(out) as tmp, VideoWriter(tmp, fps=info["fps"] or 30.0, size=(info["width"], info["height"]),
                                              codec=codec, name=out) as w:
        for t, grey in enumerate(read_video_frames(video)):
            if t < labels.n_frames:
                c = candidates.frames[t] if candidates is not None and t < candidates.n_frames else None
                img = draw_labels(grey, labels.candidate[t], labels.values[t], labels.labelled, candidates=c,
                                  names=names)
            else:
                img = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
            w.write(img)
            n += 1
    return n
