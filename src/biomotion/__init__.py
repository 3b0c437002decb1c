"""biomotion: detect and label the body parts of a point-light walker in video.

An implementation of Song, Goncalves, Di Bernardo & Perona, "Monocular Perception of Biological
Motion — Detection and Labeling" (ICCV 1999), from rendered pixels to labels.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]

# OpenCV and FFmpeg log each failed frame write or premature end of file on stderr; biomotion
# checks those conditions itself and reports them in one line each, so their logs are quietened
# (unless the user has set these variables).
import os as _os

_os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
_os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
del _os
