"""biomotion: detect and label the body parts of a point-light walker in video.

An implementation of Song, Goncalves, Di Bernardo & Perona, "Monocular Perception of Biological
Motion — Detection and Labeling" (ICCV 1999), from rendered pixels to labels.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
