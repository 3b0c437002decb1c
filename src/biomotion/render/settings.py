"""The settings that decide a synthetic video's pixels (`biomotion.render.synth`), in a module of
their own: the command line takes its options' defaults from them without loading OpenCV and
the motion readers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BiomotionError
from ..limits import check_limit

__all__ = ["SynthSettings"]


@dataclass
class SynthSettings:
    """Everything that decides a synthetic video's pixels (all lengths in metres unless *_px)."""

    radius_m: float = 0.03
    marker_level: float = 235.0
    background_level: float = 25.0
    noise: float = 2.0
    texture: bool = False
    texture_amplitude: float = 20.0
    texture_scale_px: float = 48.0
    distractors: int = 0
    distractor_speed_px: tuple[float, float] = (0.5, 4.0)
    distractor_lifetime: tuple[int, int] = (30, 120)
    distractor_size: tuple[float, float] = (0.7, 1.3)
    flicker: float = 0.0
    dropout: float = 0.0
    glow_px: float = 0.6
    msaa: bool = True
    seed: int = 0

    def check(self) -> None:
        if not (np.isfinite(self.radius_m) and self.radius_m > 0):
            raise BiomotionError(f"radius_m must be positive, got {self.radius_m}", params=("radius_m",))
        if not all(np.isfinite(v) and v >= 0 for v in (self.noise, self.flicker, self.glow_px)):
            raise BiomotionError("noise, flicker and glow_px must be finite and >= 0", params=("noise", "flicker", "glow_px"))
        if not (np.isfinite(self.dropout) and 0 <= self.dropout <= 1):
            raise BiomotionError(f"dropout must be a probability in [0, 1], got {self.dropout}", params=("dropout",))
        if self.distractors < 0:
            raise BiomotionError("distractors must be >= 0", params=("distractors",))
        check_limit(self.distractors, "points", what="distractors", param="distractors")
        if self.seed < 0:
            raise BiomotionError(f"seed must be >= 0, got {self.seed}", params=("seed",))
        lo, hi = self.distractor_speed_px
        if not 0 <= lo <= hi:
            raise BiomotionError("distractor speed range must satisfy 0 <= min <= max")
