"""One video end to end: decode → detect → track → label (→ overlay, → evaluate), streaming.

`run_video` chains the stages on threads (`biomotion.threads.prefetch`): decoding, blob
detection, tracking and labelling each run on their own thread, a few frames or one labelling
window (`biomotion.label.run.DEFAULT_CHUNK` frames) ahead of the next; the main thread writes
the CSV rows and hands overlay frames to an encoder thread, which draws them on frames from a
second decoder of the same video. Memory is bounded by one window, whatever the video's length.
With ``threaded=False`` the same stages run one after another on the calling thread (for a
process among as many as there are cores, `biomotion.pipeline.batch`).

Outputs in ``out_dir`` (docs/FORMATS.md): ``candidates.csv``, ``labels.csv``, ``frames.csv`` (the
per-frame record: person-present score and decision, view, exact), ``overlay.mp4``
(unless ``overlay=False``), and, where a truth CSV sits beside the video (``X.truth.csv`` for
``X.mp4``), ``eval.json``, ``eval.txt`` (the error table) and ``errors.png`` (per-part errors).
Each is written under a temporary name and renamed once complete; ``run.json`` (versions,
settings, timings, per-frame costs) is written last, so its presence means the run finished.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import json
import platform
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .. import __version__
from ..errors import BiomotionError
from ..fileio import atomic_paths, atomic_write
from ..label.defaults import DEFAULT_WIDEN
from ..label.run import DEFAULT_TEMPORAL_STREAM, DEFAULT_TIME_BUDGET
from ..tracks import CANDIDATE_COLUMNS, FRAME_COLUMNS, LABEL_COLUMNS, candidate_lines, frame_record_rows, label_lines

__all__ = ["RUN_FILES", "truth_beside", "run_video", "run_complete"]

#: The files a complete run leaves in its folder (eval files only where truth exists).
RUN_FILES = ("candidates.csv", "labels.csv", "frames.csv", "overlay.mp4", "run.json")


def truth_beside(video: str | Path) -> Path | None:
    """The truth CSV of a video (``X.truth.csv`` beside ``X.mp4``), or None."""
    p = Path(video).with_suffix(".truth.csv")
    return p if p.is_file() else None


def run_complete(out_dir: str | Path) -> bool:
    """Whether ``out_dir`` holds a finished run (its ``run.json`` is written last)."""
    p = Path(out_dir) / "run.json"
    if not p.is_file():
        return False
    try:
        return json.loads(p.read_text(encoding="utf-8")).get("status") == "done"
    except (OSError, ValueError):
        return False


def _versions() -> dict:
    import cv2
    import scipy

    return {"biomotion": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "opencv": cv2.__version__}


def _windows(frames: Iterator[np.ndarray], size: int) -> Iterator[list]:
    win: list = []
    for f in frames:
        win.append(f)
        if len(win) == size:
            yield win
            win = []
    if win:
        yield win


def _load_compiled(path: Path):
    """The model or mixture at ``path`` and its compiled components, read once per process for
    each version of the file (a batch worker runs many videos with one model: 0.3 s saved each)."""
    try:
        st = path.stat()
        key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    except OSError:  # let the loader give its clear error
        key = (str(path), None, None)
    return _load_compiled_cached(*key) if key[1] is not None else _compile(path)


def _compile(path: Path):
    from ..label import compile_model
    from ..label.mixture import load_labeller

    labeller = load_labeller(path)
    return labeller, [compile_model(m) for m in labeller.models]


@functools.lru_cache(maxsize=4)
def _load_compiled_cached(resolved: str, mtime_ns: int, size: int):
    return _compile(Path(resolved))


def run_video(video: str | Path, out_dir: str | Path, *, model: str | Path | None = None,
              allow_missing: bool = False, scale: float | str | None = "auto", max_nodes: int | None = None,
              blob=None, track=None, overlay: bool = True, truth: str | Path | None | bool = None,
              progress: bool = False, chunk: int | None = None, temporal: str = DEFAULT_TEMPORAL_STREAM,
              time_budget: float | None = DEFAULT_TIME_BUDGET,
              person_threshold: float | str | None = "auto", threaded: bool = True,
              widen: float = DEFAULT_WIDEN) -> dict:
    """Process one video end to end; return the run record (what ``run.json`` holds).

    Parameters
    ----------
    video : path of the video (anything OpenCV decodes; mp4v ``.mp4``, FFV1 ``.mkv``/``.avi``)
    out_dir : folder for the outputs (created)
    model : model or view-mixture JSON; None uses the default model shipped with biomotion
    allow_missing, scale, max_nodes, chunk : labelling settings (`biomotion.label.run.SequenceLabeller`)
    temporal : "online" (default: the track votes of earlier frames, `biomotion.label.temporal`)
        or "off" (each frame alone)
    time_budget, person_threshold : the search budget per frame (seconds) and the person-present
        threshold (nats per part, or "auto": the one tuned for ``widen``), as `SequenceLabeller`
        (None: no time limit, no decision)
    widen : the covariance widening factor of labelling, as `SequenceLabeller` (default
        `DEFAULT_WIDEN`, 2; 1: the fitted model)
    blob, track : `BlobParams`, `TrackParams` (None: defaults)
    overlay : write ``overlay.mp4``
    truth : a truth CSV to evaluate against; None looks beside the video, False never evaluates
    progress : show a progress bar on stderr
    threaded : run the stages on threads, overlapping (the default); False runs them one after
        another on this thread, with a single-threaded decoder: for several videos processed
        side by side in as many processes as cores (`batch`), where threads only oversubscribe
        the cores (the same outputs)

    Returns
    -------
    dict with ``status`` "done", the video's properties, settings, timings (seconds, frames/s),
    detection and labelling statistics, the per-frame labelling cost, and ``eval`` (the
    headline errors) where truth exists.
    """
    from ..detect import BlobParams, TrackParams
    from ..label.default import default_model_path
    from ..label.occlusion import marker_radius_px
    from ..label.run import DEFAULT_CHUNK, DEFAULT_MAX_NODES, SequenceLabeller
    from ..video import video_info

    t_start = time.perf_counter()
    video = Path(video)
    out_dir = Path(out_dir)
    info = video_info(video)  # a clear error for a missing or unreadable video, before any output
    chunk = DEFAULT_CHUNK if chunk is None else int(chunk)
    max_nodes = DEFAULT_MAX_NODES if max_nodes is None else int(max_nodes)
    if chunk < 1:
        raise BiomotionError(f"chunk must be at least 1 frame, got {chunk}")
    truth_path = truth_beside(video) if truth is None else (None if truth is False else Path(truth))
    model_path = Path(model) if model else default_model_path()
    labeller, compiled = _load_compiled(model_path)
    seq = SequenceLabeller(compiled, allow_missing=allow_missing, scale=scale,
                           view_azimuths=labeller.azimuths, max_nodes=max_nodes, temporal=temporal,
                           time_budget=time_budget, person_threshold=person_threshold, widen=widen,
                           marker_radius=marker_radius_px(labeller.provenance))
    blob = blob or BlobParams()
    track = track or TrackParams()
    if any((out_dir / f).resolve() == video.resolve() for f in RUN_FILES):
        raise BiomotionError(f"{video}: the outputs in {out_dir} would overwrite the input video")
    if truth_path is not None:  # the evaluation's plot: its imports overlap the labelling
        from .plots import preload

        preload()
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BiomotionError(f"cannot create folder {out_dir}: {exc.strerror}") from None
    try:
        return _run(video, out_dir, info, seq, blob, track, overlay, truth_path, model, model_path, progress,
                    chunk, t_start, threaded)
    except BaseException:
        if created:  # leave nothing behind: the folder was ours and holds no finished file
            with contextlib.suppress(OSError):
                out_dir.rmdir()
        raise


def _run(video, out_dir, info, seq, blob, track, overlay, truth_path, model, model_path, progress, chunk,
         t_start, threaded) -> dict:
    from ..detect import DetectStats, iter_candidates
    from ..threads import prefetch
    from ..video import ThreadedWriter, VideoWriter, read_video_frames
    from .overlay import draw_labels

    dstats = DetectStats()
    fps = info["fps"] or 30.0
    costs: list[float] = []
    counts: list[int] = []
    inexact: list[int] = []
    views: list = []
    t_overlay = 0.0
    n = 0
    bar = tqdm(total=info["frames"] or None, desc=video.name, unit="frame", disable=not progress, leave=False)
    with contextlib.ExitStack() as stack:
        # all four outputs are published together, after the files and the encoder are closed
        names = ["candidates.csv", "frames.csv", "labels.csv"] + (["overlay.mp4"] if overlay else [])
        cand_tmp, frames_tmp, lab_tmp, *ov_tmp = stack.enter_context(atomic_paths(*(out_dir / f for f in names)))
        frames_fh = stack.enter_context(open(frames_tmp, "w", newline="", encoding="utf-8"))
        fw = csv.writer(frames_fh, lineterminator="\n")
        fw.writerow(FRAME_COLUMNS)
        cand_fh = stack.enter_context(open(cand_tmp, "w", newline="", encoding="utf-8"))
        lab_fh = stack.enter_context(open(lab_tmp, "w", newline="", encoding="utf-8"))
        cand_fh.write(",".join(CANDIDATE_COLUMNS) + "\n")
        lab_fh.write(",".join(LABEL_COLUMNS) + "\n")
        writer = None
        decoder_threads = None if threaded else 1  # unthreaded: both decoders single-threaded (docstring)
        if overlay:
            writer = stack.enter_context(ThreadedWriter(
                VideoWriter(ov_tmp[0], fps=fps, size=(info["width"], info["height"]), codec="mp4v",
                            name=out_dir / "overlay.mp4"),
                prepare=lambda item: draw_labels(*item[:4], candidates=item[4])))
            originals = stack.enter_context(contextlib.closing(
                read_video_frames(video, threaded=threaded, decoder_threads=decoder_threads)))
        frames = read_video_frames(video, threaded=threaded, decoder_threads=decoder_threads)
        cands = iter_candidates(frames, blob=blob, track=track, stats=dstats, threaded=threaded)

        def label(w: list) -> tuple:
            return w, seq.label_window([a for a, _ in w], [i for _, i in w])

        if threaded:
            labelled = prefetch(_windows(prefetch(cands, depth=16), chunk), label, depth=1)
        else:
            labelled = (label(w) for w in _windows(cands, chunk))
        stack.enter_context(contextlib.closing(labelled))
        for win, res in labelled:
            for i, (arr, ids) in enumerate(win):
                t = n + i
                cand_fh.write(candidate_lines(t, arr, ids))
                lab_fh.write(label_lines(t, res.candidate[i], res.values[i], seq.labelled))
                if writer is not None:
                    t0 = time.perf_counter()
                    grey = next(originals, None)
                    if grey is None:
                        raise BiomotionError(f"{video}: the second decoding pass gave fewer frames")
                    writer.write((grey, res.candidate[i], res.values[i], seq.labelled, arr))
                    t_overlay += time.perf_counter() - t0
            fw.writerows(frame_record_rows(range(n, n + len(win)), res, [len(a) for a, _ in win]))
            costs.extend(float(c) for c in res.cost)
            counts.extend(len(a) for a, _ in win)
            inexact.extend(n + int(i) for i in np.flatnonzero(~res.exact))
            views.append({"first_frame": n, "frames": len(win), "view": res.view, "scale": res.scale})
            n += len(win)
            bar.update(len(win))
        if n == 0:
            raise BiomotionError(f"{video}: no frames could be decoded")
    bar.close()
    t_pipeline = time.perf_counter() - t_start

    record = {
        "status": "done", "video": str(video), "out_dir": str(out_dir), "versions": _versions(),
        "video_info": info, "frames": n,
        "settings": {"model": "default" if not model else str(model_path), "model_file": str(model_path),
                     "allow_missing": seq.allow_missing, "scale": seq.scale, "max_nodes": seq.max_nodes,
                     "time_budget_s": seq.time_budget, "person_threshold": seq.person_threshold,
                     "widen": seq.widen, "fitted_threshold": seq.fitted_threshold,
                     "chunk": chunk, "temporal": seq.temporal,
                     "overlay": bool(overlay), "blob": asdict(blob), "track": asdict(track)},
        "timings": {"seconds": t_pipeline, "fps": n / t_pipeline if t_pipeline > 0 else None,
                    "detect_busy_s": dstats.seconds_detect, "track_busy_s": dstats.seconds_track,
                    "label_busy_s": seq.stats.seconds, "overlay_handoff_s": t_overlay},
        "detect": asdict(dstats), "label": seq.stats.to_dict(),
        "windows": views,
        "per_frame": {"cost": [c if np.isfinite(c) else None for c in costs], "candidates": counts,
                      "inexact": inexact},
    }
    meta = video.with_suffix(".json")
    if meta.is_file():  # a synthetic video's settings: keep its viewpoint for plots over runs
        with contextlib.suppress(OSError, ValueError):
            view = json.loads(meta.read_text(encoding="utf-8")).get("view")
            if isinstance(view, dict):
                record["view"] = view
    if truth_path is not None:
        record["eval"] = _evaluate(out_dir, truth_path)
    record["timings"]["total_seconds"] = time.perf_counter() - t_start
    with atomic_write(out_dir / "run.json") as fh:
        json.dump(record, fh, indent=1, default=str)
    return record


def _evaluate(out_dir: Path, truth_path: Path) -> dict:
    from ..tracks import read_labels, read_truth
    from .evaluate import evaluate_labels, format_report
    from .plots import plot_part_errors

    res = evaluate_labels(read_labels(out_dir / "labels.csv"), read_truth(truth_path))
    with atomic_write(out_dir / "eval.json") as fh:
        json.dump(res, fh, indent=1)
    with atomic_write(out_dir / "eval.txt") as fh:
        fh.write(format_report(res) + "\n")
    plot_part_errors(res, out_dir / "errors.png")
    return {"truth": str(truth_path), **{k: res[k] for k in ("label_error", "frame_error", "label_error_mod_swap",
                                                             "frame_error_mod_swap", "label_error_mirror",
                                                             "frame_error_mirror", "false_accept_rate",
                                                             "false_reject_rate", "wrong_label_rate")}}
