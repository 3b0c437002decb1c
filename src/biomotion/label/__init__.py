"""The labeler: triplet Gaussians on a triangulated graph, exact DP, missing parts, clutter.

The names below are imported from their submodules when first used (`biomotion.lazy`).
"""

from ..lazy import lazy_names

_WHERE = {"brute_force": "bruteforce", "CompiledModel": "dp", "FrameResult": "dp", "compile_model": "dp",
          "dp_frame": "dp", "solve_frame": "dp", "solve_frames": "dp", "LabelModel": "model",
          "TriangleModel": "model", "fit_model": "model", "widen_model": "model", "load_model": "model", "save_model": "model"}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE)
