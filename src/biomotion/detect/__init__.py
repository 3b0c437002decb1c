"""Detection and tracking: candidate points with velocities from video frames.

The names below are imported from their submodules when first used (`biomotion.lazy`).
"""

from ..lazy import lazy_names

_WHERE = {"BlobParams": "params", "detect_blobs": "blobs", "estimate_noise": "blobs", "DetectStats": "tracking",
          "TrackParams": "params", "detect_video": "tracking", "iter_candidates": "tracking", "velocities": "tracking"}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE)
