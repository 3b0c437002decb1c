"""Detection and tracking: candidate points with velocities from video frames."""

from .blobs import BlobParams, detect_blobs, estimate_noise
from .tracking import DetectStats, TrackParams, detect_video, iter_candidates, velocities

__all__ = ["BlobParams", "detect_blobs", "estimate_noise", "DetectStats", "TrackParams", "detect_video", "iter_candidates",
           "velocities"]
