"""Exact labelling by dynamic programming on a decomposable triangulated graph (paper §3, §5).

Cost of a labelling L (part -> candidate or "missing") is −log of the approximate joint density
(paper eqs. 3, 6, 7):

    cost(L) = Σ_stages [−log p(L_free, L_a, L_b) + log p(L_a, L_b)] − log p(final triangle),

each p the Gaussian of the triangle's presence pattern times the missing-part and prior terms
(`TriangleModel.extra_cost`). The labeller is in three modules, each readable alone:

* `biomotion.label.compiled` — the model compiled into per-candidate and per-pair quadratic
  terms (the split of the Gaussian exponent that keeps the DP O(N·m³) without building
  (m, m, m, 10) arrays);
* `biomotion.label.kernels` — the DP itself, on a batch of frames (numpy) or on one frame
  (compiled with numba); distinct candidates are enforced inside each triangle only, so its
  optimum is a lower bound;
* `biomotion.label.search` — the branch and bound over that relaxation that finds the best
  labelling giving each candidate to at most one part, within a budget per frame, and the
  person-present score.

This module gathers their public names.
"""

from __future__ import annotations

from .compiled import CompiledModel, compile_model
from .kernels import batch_tables
from .search import FrameResult, dp_frame, nobody, none_cost, solve_frame, solve_frames

__all__ = ["CompiledModel", "compile_model", "FrameResult", "solve_frame", "solve_frames", "dp_frame", "batch_tables",
           "none_cost", "nobody"]
