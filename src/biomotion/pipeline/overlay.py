"""Overlay video: the input frames with labelled dots, part names and skeleton lines."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..body import BONES, PART_INDEX, PARTS
from ..fileio import atomic_path
from ..render.video import VideoWriter, codec_for, read_video_frames, video_info
from ..tracks import Candidates, Labels

__all__ = ["write_overlay"]

_LEFT, _RIGHT, _MID = (80, 200, 255), (255, 160, 60), (120, 255, 120)  # BGR


def _colour(part: str):
    return _LEFT if part.startswith("left_") else _RIGHT if part.startswith("right_") else _MID


def write_overlay(video: str | Path, labels: Labels, out: str | Path, *, candidates: Candidates | None = None,
                  names: bool = True) -> int:
    """Draw ``labels`` on the frames of ``video`` and write ``out`` (atomically); return frames written.

    Unchosen candidates (clutter) are drawn as small grey circles when ``candidates`` is given.
    """
    info = video_info(video)
    codec = codec_for(out, None)
    n = 0
    with atomic_path(out) as tmp, VideoWriter(tmp, fps=info["fps"] or 30.0, size=(info["width"], info["height"]),
                                              codec=codec) as w:
        for t, grey in enumerate(read_video_frames(video)):
            img = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
            if candidates is not None and t < candidates.n_frames:
                for x, y, *_ in candidates.frames[t]:
                    cv2.circle(img, (int(round(x - 0.5)), int(round(y - 0.5))), 7, (128, 128, 128), 1, cv2.LINE_AA)
            if t < labels.n_frames:
                xy = labels.values[t, :, :2]
                ok = labels.candidate[t] >= 0
                for a, b in BONES:
                    i, j = PART_INDEX[a], PART_INDEX[b]
                    if ok[i] and ok[j]:
                        p, q = (xy[i] - 0.5).round().astype(int), (xy[j] - 0.5).round().astype(int)
                        cv2.line(img, tuple(map(int, p)), tuple(map(int, q)), _colour(b), 1, cv2.LINE_AA)
                for i in np.flatnonzero(ok):
                    p = tuple(int(v) for v in (xy[i] - 0.5).round())
                    cv2.circle(img, p, 3, _colour(PARTS[i]), -1, cv2.LINE_AA)
                    if names:
                        cv2.putText(img, PARTS[i].replace("left_", "L ").replace("right_", "R "), (p[0] + 5, p[1] - 4),
                                    cv2.FONT_HERSHEY_SIMPLEX, 0.3, _colour(PARTS[i]), 1, cv2.LINE_AA)
            w.write(img)
            n += 1
    return n
