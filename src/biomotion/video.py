"""Video files with OpenCV: codec choice, a checked writer, and a frame reader.

OpenCV's pip wheels cannot encode H.264, so ``mp4v`` (MPEG-4 part 2, ``.mp4``) is the default;
``ffv1`` (lossless, ``.mkv`` or ``.avi``) is for when frames must be exact. A writer that cannot
open raises `BiomotionError` instead of silently writing nothing.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .errors import BiomotionError, warn

__all__ = ["CODECS", "check_name", "codec_for", "VideoWriter", "ThreadedWriter", "read_video_frames", "video_info",
           "readable_frames"]

#: codec name -> (fourcc, allowed extensions)
CODECS = {"mp4v": ("mp4v", (".mp4", ".m4v", ".mov")), "ffv1": ("FFV1", (".mkv", ".avi"))}


def check_name(path: str | Path) -> None:
    """OpenCV crashes (SIGSEGV) on file names that are not valid UTF-8: refuse them first."""
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        raise BiomotionError(f"{str(path).encode('utf-8', 'replace').decode()}: the file name is not valid UTF-8 "
                             "(OpenCV cannot open it); rename the file") from None


def codec_for(path: str | Path, codec: str | None) -> str:
    """The codec to use for ``path``: the one asked for (checked against the extension) or the
    extension's default (.mp4 -> mp4v, .mkv/.avi -> ffv1)."""
    check_name(path)
    ext = Path(path).suffix.lower()
    if codec is None:
        for name, (_, exts) in CODECS.items():
            if ext in exts:
                return name
        raise BiomotionError(f"{path}: unknown video extension {ext!r} (use .mp4, .mkv or .avi)")
    codec = codec.lower()
    if codec not in CODECS:
        raise BiomotionError(f"unknown codec {codec!r}; choose one of {', '.join(CODECS)}")
    if ext not in CODECS[codec][1]:
        raise BiomotionError(f"codec {codec} cannot be written to a {ext or 'file without extension'} "
                             f"file; use {' or '.join(CODECS[codec][1])}")
    return codec


class VideoWriter:
    """A cv2.VideoWriter for grey frames (stored as 3-channel), checked to be open and, on
    `close`, checked to hold every frame written.

    OpenCV's writer reports nothing when the disk fills or a file size limit cuts the file
    (it logs a warning and carries on), so `close` reopens the file and compares its frame
    count and last frame with what was written. ``name`` is the file name used in messages
    (the final name, when ``path`` is a temporary one).
    """

    def __init__(self, path: str | Path, *, fps: float, size: tuple[int, int], codec: str,
                 name: str | Path | None = None):
        check_name(path)
        self.path = str(path)
        self.name = str(name or path)
        self.size = size
        self.count = 0
        fourcc = cv2.VideoWriter_fourcc(*CODECS[codec][0])
        self._w = cv2.VideoWriter(self.path, fourcc, float(fps), size, True)
        if not self._w.isOpened():
            self._w = None
            raise BiomotionError(_open_failure(self.name, codec, fps, size))

    def write(self, grey: np.ndarray) -> None:
        self._w.write(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR) if grey.ndim == 2 else grey)
        self.count += 1

    def close(self, *, verify: bool = True) -> None:
        """Finish the file; with ``verify``, raise `BiomotionError` unless it reads back whole."""
        if self._w is None:
            return
        self._w.release()
        self._w = None
        if verify:
            readable = readable_frames(self.path, self.count)
            if readable != self.count:
                raise BiomotionError(f"cannot write {self.name}: only {max(readable, 0)} of its {self.count} frames "
                                     "could be read back (is the disk full, or a file size limit set? see ulimit -f)")

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        self.close(verify=exc_type is None)


def _open_failure(name: str, codec: str, fps: float, size: tuple[int, int]) -> str:
    """Why a video writer would not open, as well as can be told."""
    from .fileio import check_writable

    try:
        check_writable(name)
    except BiomotionError as exc:
        return str(exc)
    return (f"cannot open a {codec} video writer for {name} at {size[0]}x{size[1]} and {fps:g} frames/s "
            "(OpenCV's encoder refused these settings)")


def readable_frames(path: str | Path, expected: int) -> int:
    """How many frames of a video just written can be read back: ``expected`` when its
    container says so and its last frame decodes; else the container's count, or −1 when it
    does not open at all."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            return -1
        n = cap.get(cv2.CAP_PROP_FRAME_COUNT)
        n = int(n) if np.isfinite(n) and 0 <= n < 2**31 else -1
        if n != expected or expected == 0:
            return n
        if expected > 1:
            cap.set(cv2.CAP_PROP_POS_FRAMES, expected - 1)
        ok, _ = cap.read()
        return expected if ok else expected - 1
    finally:
        cap.release()


class ThreadedWriter:
    """Encode frames on a background thread (OpenCV and numpy release the GIL while they work),
    so producing the next frame overlaps encoding this one. Errors surface on `write`/`close`.
    ``writer`` is anything with ``write(frame)`` and ``close(verify=...)`` — another
    ThreadedWriter makes a chain of stages.

    ``prepare``, when given, turns each item passed to `write` into the frame on that thread
    too (``synth`` composites the background there while the main thread renders); ``setup``
    is called once on that thread before the first item (to get ready while the caller makes
    its first frame).
    """

    def __init__(self, writer, *, depth: int = 8, prepare=None, setup=None):
        import queue
        import threading

        self._writer = writer
        self._prepare = prepare
        self._setup = setup
        self._q: "queue.Queue" = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        if self._setup is not None:
            try:
                self._setup()
            except BaseException as exc:  # pragma: no cover - reported in write()/close()
                self._error = exc
        while True:
            frame = self._q.get()
            if frame is None:
                return
            if self._error is None:
                try:
                    self._writer.write(frame if self._prepare is None else self._prepare(frame))
                except BaseException as exc:  # pragma: no cover - reported in close()
                    self._error = exc

    def write(self, frame) -> None:
        if self._error is not None:
            raise self._error
        self._q.put(frame)

    def close(self, *, verify: bool = True) -> None:
        """Drain the queue, stop the thread and close the writer (``verify`` is passed on)."""
        self._q.put(None)
        self._t.join()
        self._writer.close(verify=verify and self._error is None)
        if self._error is not None:
            raise self._error

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        self.close(verify=exc_type is None)


def video_info(path: str | Path) -> dict:
    """Frame count, rate and size of a video; `BiomotionError` if it cannot be opened."""
    check_name(path)
    path = Path(path)
    if not path.exists():
        raise BiomotionError(f"cannot read {path}: no such file")
    if path.is_dir():
        raise BiomotionError(f"{path} is a folder, not a video")
    if path.stat().st_size == 0:
        raise BiomotionError(f"{path}: empty file (zero length)")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise BiomotionError(f"{path}: not a readable video file")
        ok, frame = cap.read()
        if not ok or frame is None:
            raise BiomotionError(f"{path}: not a readable video file (no decodable frame)")
        code = int(cap.get(cv2.CAP_PROP_FOURCC))
        fourcc = "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4)).strip("\x00 ")
        return {"frames": int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), "fps": float(cap.get(cv2.CAP_PROP_FPS)) or 0.0,
                "width": frame.shape[1], "height": frame.shape[0], "fourcc": fourcc}
    finally:
        cap.release()


def _open_capture(path: str | Path, *, decoder_threads: int | None = None) -> cv2.VideoCapture:
    """cv2.VideoCapture, with FFmpeg's decoder limited to ``decoder_threads`` when given."""
    if decoder_threads is not None and hasattr(cv2, "CAP_PROP_N_THREADS"):
        cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_N_THREADS, int(decoder_threads)])
        if cap.isOpened():
            return cap
        cap.release()
    return cv2.VideoCapture(str(path))


def read_video_frames(path: str | Path, *, threaded: bool = False, decoder_threads: int | None = None):
    """Yield the frames of a video as grey uint8 arrays (H, W); warn (`BiomotionWarning`) when
    fewer decode than the container announces.

    With ``threaded`` they are decoded on a background thread, a few frames ahead of the caller.
    There a fast codec (mp4v) gets a single-threaded decoder — the caller's work runs beside it
    and FFmpeg's frame threads on top of that oversubscribe the cores (a noisy 640×480 mp4v
    video with detection running: 400 → 476 frames/s) — while FFV1, whose decoding is the slow
    stage (~6 ms a frame), keeps FFmpeg's threads (1.8× slower without them).
    ``decoder_threads`` sets FFmpeg's thread count for an unthreaded reader (None: FFmpeg's
    default, one a core).
    """
    info = video_info(path)
    if threaded:
        from .threads import prefetch

        threads = None if info["fourcc"].upper() == "FFV1" else 1
        yield from prefetch(_frames(path, decoder_threads=threads, announced=info["frames"]), depth=8)
        return
    yield from _frames(path, decoder_threads=decoder_threads, announced=info["frames"])


def _frames(path: str | Path, *, decoder_threads: int | None = None, announced: int = 0):
    cap = _open_capture(path, decoder_threads=decoder_threads)
    n = 0
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            n += 1
            yield cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
    finally:
        cap.release()
    if 0 < n < announced:
        warn(f"{path}: only {n} of the {announced} frames its container announces could be decoded "
             "(a truncated or damaged file?); using those")
