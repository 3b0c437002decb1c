"""Background-thread pipeline stages.

OpenCV (decoding, filtering, Lucas-Kanade) and numpy's array loops release the GIL, so a stage
run on a thread overlaps with the next stage on another: on two cores a decode → detect → track
chain runs at the speed of its slowest stage rather than of their sum.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator

__all__ = ["prefetch"]

_DONE = object()


class _Failed:
    def __init__(self, exc: BaseException):
        self.exc = exc


def prefetch(items: Iterable, fn: Callable | None = None, *, depth: int = 4) -> Iterator:
    """Yield ``fn(item)`` (or the items themselves) for each item, in order, computed on a
    background thread up to ``depth`` items ahead.

    An exception raised by the iterable or by ``fn`` is re-raised here, at the item where it
    happened. Closing the generator early (``break``, an error in the consumer, garbage
    collection) stops the thread and closes the iterable, so a chain of stages winds down
    whole instead of leaving threads running into interpreter shutdown.
    """
    q: queue.Queue = queue.Queue(maxsize=max(1, depth))
    stop = threading.Event()

    def put(x) -> bool:
        while not stop.is_set():
            try:
                q.put(x, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    source = iter(items)

    def run() -> None:
        try:
            for item in source:
                if not put(item if fn is None else fn(item)):
                    return
        except BaseException as exc:  # handed to the consumer
            put(_Failed(exc))
            return
        finally:  # a source that is itself a stage (a generator, a prefetch) stops its thread too
            close = getattr(source, "close", None)
            if close is not None:
                close()
        put(_DONE)

    thread = threading.Thread(target=run, daemon=True, name="biomotion-prefetch")
    thread.start()
    try:
        while True:
            x = q.get()
            if x is _DONE:
                return
            if isinstance(x, _Failed):
                raise x.exc
            yield x
    finally:
        stop.set()
        thread.join()
