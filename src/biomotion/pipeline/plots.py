"""Plots of labelling errors (matplotlib, Agg backend: no screen needed), written atomically as PNG.

* `plot_part_errors`: per-part label error, strict and modulo a left/right swap (paper Fig. 8/9).
* `plot_view_errors`: label error against viewing azimuth over several runs (paper Fig. 7).
* `plot_file_errors`: label error of each file of a batch.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import BiomotionError
from ..fileio import atomic_path

__all__ = ["plot_part_errors", "plot_view_errors", "plot_file_errors"]


def _figure(width: float, height: float):
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt, plt.subplots(figsize=(width, height), dpi=100)


def _save(plt, fig, out: str | Path) -> Path:
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise BiomotionError(f"{out}: plots are written as PNG; use a .png file name")
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return out


def plot_part_errors(result: dict, out: str | Path, *, title: str | None = None) -> Path:
    """Bar chart of ``result["per_part_error"]`` and its mod-swap twin (`evaluate_labels` output).

    Parameters
    ----------
    result : dict from `biomotion.pipeline.evaluate.evaluate_labels`
    out : path of the PNG to write
    title : optional title (default: the overall errors)
    """
    parts = list(result["per_part_error"])
    strict = np.array([result["per_part_error"][p] for p in parts]) * 100
    mod = np.array([result["per_part_error_mod_swap"][p] for p in parts]) * 100
    plt, (fig, ax) = _figure(9, 4)
    x = np.arange(len(parts))
    ax.bar(x - 0.2, strict, 0.4, label="strict", color="#d95f02")
    ax.bar(x + 0.2, mod, 0.4, label="modulo left/right swap", color="#1b9e77")
    ax.set_xticks(x, [p.replace("left_", "L ").replace("right_", "R ") for p in parts], rotation=60, ha="right")
    ax.set_ylabel("label error (%)")
    ax.set_title(title or f"per-part error: {result['label_error']:.2%} label-by-label, "
                          f"{result['frame_error']:.2%} frame-by-frame ({result['frames']} frames)")
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    return _save(plt, fig, out)


def plot_view_errors(rows: list[dict], out: str | Path, *, title: str | None = None) -> Path:
    """Label error (strict and modulo L/R) against azimuth; ``rows`` hold ``azimuth`` (deg),
    ``label_error`` and ``label_error_mod_swap`` (fractions), and optionally ``series`` (one line each)."""
    if not rows:
        raise BiomotionError("no runs with both a viewing azimuth and an evaluation to plot")
    plt, (fig, ax) = _figure(7, 4)
    series = sorted({r.get("series", "") for r in rows})
    for name in series:
        sel = sorted((r for r in rows if r.get("series", "") == name), key=lambda r: r["azimuth"])
        az = [r["azimuth"] for r in sel]
        lab = f"{name}: " if name else ""
        ax.plot(az, [100 * r["label_error"] for r in sel], "o-", label=lab + "strict")
        ax.plot(az, [100 * r["label_error_mod_swap"] for r in sel], "s--", label=lab + "modulo left/right")
    ax.set_xlabel("azimuth relative to the subject (deg; 0 = right side, 90 = front)")
    ax.set_ylabel("label error (%)")
    ax.set_title(title or f"label error against viewpoint ({len(rows)} runs)")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(plt, fig, out)


def plot_file_errors(rows: list[dict], out: str | Path) -> Path:
    """Bar chart of the label error of each file; ``rows`` hold ``name``, ``label_error`` and
    ``label_error_mod_swap``."""
    if not rows:
        raise BiomotionError("no evaluated files to plot")
    plt, (fig, ax) = _figure(max(5, 0.5 * len(rows) + 2), 4)
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [100 * r["label_error"] for r in rows], 0.4, label="strict", color="#d95f02")
    ax.bar(x + 0.2, [100 * r["label_error_mod_swap"] for r in rows], 0.4, label="modulo left/right swap",
           color="#1b9e77")
    ax.set_xticks(x, [r["name"] for r in rows], rotation=60, ha="right")
    ax.set_ylabel("label error (%)")
    ax.set_title(f"label error per file ({len(rows)} files)")
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    return _save(plt, fig, out)
