"""The labeler: triplet Gaussians on a triangulated graph, exact DP, missing parts, clutter."""

from .bruteforce import brute_force
from .dp import CompiledModel, FrameResult, compile_model, dp_frame, solve_frame, solve_frames
from .model import LabelModel, TriangleModel, fit_model, load_model, save_model

__all__ = ["brute_force", "CompiledModel", "FrameResult", "compile_model", "dp_frame", "solve_frame", "solve_frames",
           "LabelModel", "TriangleModel", "fit_model", "load_model", "save_model"]
