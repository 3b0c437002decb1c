"""Limits on sizes, counts and rates, so that one bad number cannot exhaust memory or time.

Each limit is far above what the tool's own work needs and can be raised, when a user means
it, with an environment variable ``BIOMOTION_MAX_<NAME>`` (e.g. ``BIOMOTION_MAX_FRAMES=5000000``).
docs/FORMATS.md ("Limits") lists them.

=================  ==========  ====================================================
name               default     what it bounds
=================  ==========  ====================================================
``frames``         1,000,000   frames of one motion or video made (4.6 h at 60 Hz)
``points``         1,000       spurious points (``corrupt``) or distractors (``synth``) a frame
``point_frames``   20,000,000  those points times the frames (memory: 4 numbers each)
``pixels``         8,294,400   width × height of a rendered video (3840 × 2160)
``side``           8,192       width or height of a rendered video, in pixels
``candidates``     256         candidates of one frame that the labeller searches
=================  ==========  ====================================================

Frame rates are held to [1, 1000] Hz and image scales to [1, 100,000] px/m (not overridable:
outside them the output is meaningless rather than large).
"""

from __future__ import annotations

import os

from .errors import BiomotionError

__all__ = ["LIMITS", "limit", "check_limit", "FPS_RANGE", "PX_PER_M_RANGE", "check_fps"]

LIMITS = {"frames": 1_000_000, "points": 1_000, "point_frames": 20_000_000, "pixels": 3840 * 2160, "side": 8192,
          "candidates": 256}
FPS_RANGE = (1.0, 1000.0)
PX_PER_M_RANGE = (1.0, 100_000.0)


def limit(name: str) -> int:
    """The limit ``name`` (`LIMITS`), or ``$BIOMOTION_MAX_<NAME>`` when set to a positive integer."""
    var = f"BIOMOTION_MAX_{name.upper()}"
    text = os.environ.get(var)
    if text is None:
        return LIMITS[name]
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise BiomotionError(f"{var}={text!r}: expected a positive integer")
    return value


def check_limit(value: float, name: str, *, what: str, param: str | None = None) -> None:
    """Raise `BiomotionError` (naming ``param``) when ``value`` is over the limit ``name``."""
    cap = limit(name)
    if value > cap:
        raise BiomotionError(f"{what} {value:,.0f} is over the limit of {cap:,} (set BIOMOTION_MAX_{name.upper()} "
                             "to raise it)", params=(param,) if param else ())


def check_fps(fps: float, *, param: str = "fps") -> None:
    """A frame rate must be finite and within `FPS_RANGE`."""
    lo, hi = FPS_RANGE
    if not (fps == fps and lo <= fps <= hi):
        raise BiomotionError(f"{param} must be a frame rate in [{lo:g}, {hi:g}] Hz, got {fps}", params=(param,))
