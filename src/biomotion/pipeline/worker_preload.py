"""What a local `batch` worker needs before its first video, loaded once for all the workers.

`biomotion.pipeline.batch` starts its worker processes from a fork server (multiprocessing's
"forkserver" start method) that imports this module first. Importing it imports what
`run_video` uses and warms it up: numba's compiler target and the compiled kernels read from
numba's cache (`warm_up`: the blob detector's compiled parts on a small made-up blob, then
the default model compiled and one short window of made-up candidates labelled), and
matplotlib for the error plots. Measured in a fresh process on the 2-core development VM: the
imports take about 1.4 s, the first video then about 1.2 s more than the next ones (numba's
first use of its target, ~1 s, and the cached kernels), matplotlib 0.6 s. Every worker forked
from the server starts with that done, where each spawned worker paid it again, all of them
at once.

The warm-up's results are thrown away; a failure in it is ignored (the worker then pays
the cost itself, as a spawned one does).
"""

from __future__ import annotations

import numpy as np

from .run import _load_compiled, run_video  # noqa: F401 - the imports are the point

__all__ = ["warm_up"]


def warm_up() -> None:
    """Run each compiled stage of `run_video` once on small made-up inputs (see the module
    docstring); the results are discarded.

    No OpenCV function runs here: with blob detection run here (OpenCV calls in the server),
    batches of several videos hung in their forked workers (OpenCV's thread pool does not
    survive a fork), so the blob detector's compiled parts are called directly, with the
    argument types `detect_blobs` gives them."""
    from ..detect import blobs
    from ..label.default import default_model_path
    from ..label.run import SequenceLabeller
    from .plots import preload

    preload().join()
    resid = np.zeros((24, 24), np.uint8)
    labels = np.zeros((24, 24), np.int32)
    resid[4:9, 4:12], labels[4:9, 4:12] = 120, 1
    blobs._blob_sums(resid, labels, 2, 8, 8, 640, 480)
    ys, xs = (v.astype(np.int64) for v in np.nonzero(labels))
    blobs._refine_cluster(xs, ys, np.ones(len(xs)) * 0.9, np.array([[6.0, 6.5], [10.0, 6.5]]), 2.5,
                          blobs.BlobParams())
    labeller, compiled = _load_compiled(default_model_path())
    rng = np.random.default_rng(0)
    frames = [np.c_[rng.uniform(0, 400, (20, 2)), rng.normal(0, 2, (20, 2))] for _ in range(3)]
    tracks = [np.arange(20) for _ in frames]
    seq = SequenceLabeller(compiled, allow_missing=True, scale="auto", view_azimuths=labeller.azimuths,
                           temporal="online")
    seq.label_window(frames, tracks)


try:
    warm_up()
except Exception:  # noqa: BLE001 - optional: the worker loads what it needs itself
    pass
