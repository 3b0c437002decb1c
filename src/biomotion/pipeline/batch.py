"""Many videos: `run_video` on each, in local processes or on a Dask cluster, resumable.

Each input video ``NAME.ext`` gets its own folder ``OUTDIR/NAME/`` holding what `run_video`
writes. A file whose folder already holds a finished run (`run_complete`) is skipped; a file
that fails is recorded with its error and never stops the others. `write_summary` lists every
file (``summary.csv`` and ``summary.json``) with its status (done, skipped, failed), frames,
seconds and, where truth exists, its label errors, and plots those errors (``errors.png``).

With ``synth`` the inputs are motion sources instead: each is first rendered (as
``biomotion synth`` would, once per azimuth) to ``OUTDIR/NAME/NAME.mp4`` with its truth and
settings beside it, then run and evaluated, so one command makes and scores a test set.

Cores. One `run_video` overlaps its stages on threads and keeps about 1.6 of two cores busy;
with as many worker processes as cores (or more) the threads of the workers only contend for
the same cores, so each worker then runs its videos' stages one after another
(``run_video(threaded=False)``) and OpenCV single-threaded; with fewer workers than cores (and on
a remote Dask cluster, whose machines this process cannot see) the stages overlap as in `run`.
The outputs are the same either way.
"""

from __future__ import annotations

import glob
import json
import os
import shlex
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import BiomotionError

__all__ = ["VIDEO_EXTENSIONS", "BatchJob", "collect_videos", "plan_jobs", "plan_synth_jobs", "process_job",
           "run_batch", "write_summary", "SUMMARY_COLUMNS", "usable_cores"]

VIDEO_EXTENSIONS = (".mp4", ".m4v", ".mov", ".mkv", ".avi")
SUMMARY_COLUMNS = ("name", "input", "status", "frames", "seconds", "fps", "label_error", "label_error_mod_swap",
                   "frame_error", "out_dir", "error")


@dataclass
class BatchJob:
    """One file of a batch: its input, output folder and, for ``--synth``, what to render."""

    name: str
    input: str
    out_dir: str
    synth_argv: list | None = None  # synth options (argv) when the input is a motion to render first
    settings: dict = field(default_factory=dict)  # run_video keyword arguments


def _list_file(path: Path) -> list[str]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BiomotionError(f"cannot read list file {path}: {exc}") from None
    base = path.parent
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            p = Path(line)
            out.append(str(p if p.is_absolute() else base / p))
    return out


def collect_videos(inputs: list[str]) -> list[Path]:
    """Expand files, folders (their videos, not recursive), glob patterns and list files (``.txt``
    or ``.list``: one path per line, relative to the list's folder, ``#`` comments) into videos,
    in the order given, without repeats."""
    out: list[Path] = []
    seen = set()

    def add(p: Path) -> None:
        key = str(p.resolve())
        if key not in seen:
            seen.add(key)
            out.append(p)

    for item in inputs:
        p = Path(item)
        if p.is_dir():
            for f in sorted(p.iterdir()):
                if f.is_file() and f.suffix.lower() in VIDEO_EXTENSIONS:
                    add(f)
        elif p.is_file() and p.suffix.lower() in (".txt", ".list"):
            for f in collect_videos(_list_file(p)):
                add(f)
        elif p.is_file():
            add(p)
        elif glob.has_magic(item):
            hits = sorted(glob.glob(item))
            if not hits:
                raise BiomotionError(f"{item}: the pattern matches no file")
            for f in hits:
                if Path(f).is_file():
                    add(Path(f))
        else:
            raise BiomotionError(f"{item}: no such file or folder")
    if not out:
        raise BiomotionError("no videos among the inputs (" + ", ".join(inputs) + ")")
    return out


def _check_names(jobs: list[BatchJob]) -> list[BatchJob]:
    by_name: dict[str, list[str]] = {}
    for j in jobs:
        by_name.setdefault(j.name, []).append(j.input)
    clash = {k: v for k, v in by_name.items() if len(v) > 1}
    if clash:
        k, v = next(iter(clash.items()))
        raise BiomotionError(f"inputs {', '.join(v)} share the name {k!r}: their output folders would collide "
                             "(rename one)")
    return jobs


def plan_jobs(inputs: list[str], out: str | Path, settings: dict) -> list[BatchJob]:
    """One job per video of ``inputs`` (`collect_videos`), output in ``out/<video stem>/``."""
    return _check_names([BatchJob(v.stem, str(v), str(Path(out) / v.stem), None, dict(settings))
                         for v in collect_videos(inputs)])


def plan_synth_jobs(sources: list[str], out: str | Path, settings: dict, *, synth_options: str = "",
                    azimuths: list[float] | None = None) -> list[BatchJob]:
    """One job per motion source (a synthetic style or a motion file) and azimuth: render with
    ``synth_options`` (the options of ``biomotion synth``, as one string), then run."""
    from .commands.synth import synth_option_parser

    try:
        base = shlex.split(synth_options or "")
    except ValueError as exc:
        raise BiomotionError(f"bad synth_options {synth_options!r}: {exc}", params=("synth_options",)) from None
    for flag in ("--motion", "--out"):
        if flag in base:
            raise BiomotionError(f"synth_options may not include {flag} (the inputs and the output folder decide it)",
                                 params=("synth_options",))
    parser = synth_option_parser()
    jobs = []
    for src in sources:
        stem = Path(src).stem if Path(src).suffix else src
        for az in (azimuths if azimuths else [None]):
            name = stem if az is None else f"{stem}-az{az:03.0f}" if float(az).is_integer() else f"{stem}-az{az:g}"
            video = Path(out) / name / f"{name}.mp4"
            argv = ["--azimuth", "0", *base, *([] if az is None else ["--azimuth", f"{az:g}"]),
                    "--motion", src, "--out", str(video)]
            parser.parse_args(argv)  # a bad option fails here, before any work
            jobs.append(BatchJob(name, src, str(Path(out) / name), argv, dict(settings)))
    return _check_names(jobs)


def _row(job: BatchJob, status: str, **values) -> dict:
    """A summary row of ``job`` (every column of `SUMMARY_COLUMNS`; None where unknown)."""
    row = {c: None for c in SUMMARY_COLUMNS}
    row.update(name=job.name, input=job.input, out_dir=job.out_dir, status=status, error="")
    row.update(values)
    return row


def process_job(job: BatchJob, *, render_only: bool = False) -> dict:
    """Run one job (rendering first for ``--synth``); never raises: a failure is a ``failed`` row."""
    from .run import run_video

    t0 = time.perf_counter()
    row = _row(job, "failed")
    try:
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        video = Path(job.input)
        if job.synth_argv is not None:
            from .commands.synth import render, synth_option_parser

            args = synth_option_parser().parse_args(job.synth_argv)
            video = Path(args.out)
            if not (video.is_file() and video.with_suffix(".truth.csv").is_file()):
                render(args, video, command=None, progress=False)
            if render_only:
                row.update(status="done", seconds=time.perf_counter() - t0, video=str(video))
                return row
        rec = run_video(video, job.out_dir, progress=False, **{"threaded": not _SERIAL_RUNS, **job.settings})
        row.update(status="done", frames=rec["frames"])
        _fill_eval(row, rec)
    except BiomotionError as exc:
        row["error"] = str(exc)
    except Exception as exc:  # a bug or an unexpected library failure: keep the batch going, keep the trace
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc()
    row["seconds"] = time.perf_counter() - t0
    if row["frames"]:
        row["fps"] = row["frames"] / row["seconds"]
    return row


def _fill_eval(row: dict, rec: dict) -> None:
    ev = rec.get("eval") or {}
    for k in ("label_error", "label_error_mod_swap", "frame_error"):
        if k in ev:
            row[k] = ev[k]


def _skipped(job: BatchJob) -> dict | None:
    from .run import run_complete

    if not run_complete(job.out_dir):
        return None
    rec = json.loads((Path(job.out_dir) / "run.json").read_text(encoding="utf-8"))
    row = _row(job, "skipped", frames=rec.get("frames"), seconds=0.0)
    _fill_eval(row, rec)
    return row


#: Whether this worker process runs each video's stages one after another (`_init_worker`).
_SERIAL_RUNS = False


def usable_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _init_worker(single_threaded: bool, serial: bool = False) -> None:
    """A worker process's set-up: OpenCV on one thread when several workers share the machine;
    ``serial``: `process_job` runs videos without stage threads (module docstring, "Cores")."""
    global _SERIAL_RUNS
    _SERIAL_RUNS = bool(serial)
    if single_threaded:
        import cv2

        cv2.setNumThreads(1)


def run_batch(jobs: list[BatchJob], *, workers: int = 1, scheduler: str | None = None, progress: bool = False,
              render_only: bool = False, resume: bool = True) -> list[dict]:
    """Process ``jobs``; return one summary row per job, in the order of ``jobs``.

    Parameters
    ----------
    workers : local processes (or Dask workers with ``scheduler="local"``)
    scheduler : None for a local process pool; ``"local"`` for a Dask LocalCluster; otherwise
        the address of a Dask scheduler (``tcp://host:8786``)
    resume : skip jobs whose folder holds a finished run
    """
    from tqdm import tqdm

    if workers < 1:
        raise BiomotionError(f"workers must be at least 1, got {workers}")
    rows: dict[int, dict] = {}
    todo = []
    for i, job in enumerate(jobs):
        got = _skipped(job) if resume and not render_only else None
        if got is not None:
            rows[i] = got
        else:
            todo.append(i)
    bar = tqdm(total=len(jobs), initial=len(rows), desc="batch", unit="file", disable=not progress)
    if todo:
        if scheduler:
            results = _run_dask(jobs, todo, workers, scheduler, render_only)
        else:
            results = _run_local(jobs, todo, workers, render_only)
        for i, row in results:
            rows[i] = row
            bar.update(1)
    bar.close()
    return [rows[i] for i in range(len(jobs))]


def _worker_context(multiprocessing):
    """Where local workers come from: a fork server that has loaded and warmed up what a run
    needs (`biomotion.pipeline.worker_preload`) once for all of them, so no worker pays that
    again; spawned fresh interpreters where there is no fork server (Windows). Never a fork of
    this process, which may hold threads."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["biomotion.pipeline.worker_preload"])  # used when the server starts
    return ctx


def _run_local(jobs, todo, workers, render_only):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    workers = min(workers, len(todo))
    ctx = _worker_context(multiprocessing)
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(workers > 1, workers >= usable_cores())) as pool:
        futures = {pool.submit(process_job, jobs[i], render_only=render_only): i for i in todo}
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                yield i, fut.result()
            except Exception as exc:  # the worker process died (killed, out of memory)
                yield i, _row(jobs[i], "failed", error=f"worker failed: {type(exc).__name__}: {exc}")


def _run_dask(jobs, todo, workers, scheduler, render_only):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise BiomotionError("a scheduler needs Dask distributed: pip install 'biomotion[distributed]'") from None
    cluster = None
    try:
        if scheduler == "local":
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0")
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout=10)
            except (OSError, TimeoutError, ValueError) as exc:
                raise BiomotionError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        try:
            client.run(_init_worker, workers > 1, scheduler == "local" and workers >= usable_cores())
            futures = {client.submit(process_job, jobs[i], render_only=render_only, pure=False): i for i in todo}
            for fut in as_completed(list(futures)):
                i = futures[fut]
                try:
                    yield i, fut.result()
                except Exception as exc:  # the task's worker died
                    yield i, _row(jobs[i], "failed", error=f"worker failed: {type(exc).__name__}: {exc}")
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def write_summary(rows: list[dict], out: str | Path, *, plot: bool = True) -> dict:
    """Write ``out/summary.csv``, ``out/summary.json`` and (where errors exist) ``out/errors.png``;
    return the counts of each status."""
    import csv

    from ..fileio import atomic_write

    out = Path(out)
    counts = {s: sum(r["status"] == s for r in rows) for s in ("done", "skipped", "failed")}
    with atomic_write(out / "summary.csv") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(SUMMARY_COLUMNS)
        for r in rows:
            w.writerow(["" if r.get(c) is None else (f"{r[c]:.6g}" if isinstance(r[c], float) else r[c])
                        for c in SUMMARY_COLUMNS])
    with atomic_write(out / "summary.json") as fh:
        json.dump({"counts": counts, "files": rows}, fh, indent=1, default=str)
    evaluated = [r for r in rows if r.get("label_error") is not None]
    if plot and evaluated:
        from .plots import plot_file_errors

        plot_file_errors(evaluated, out / "errors.png")
    return counts
