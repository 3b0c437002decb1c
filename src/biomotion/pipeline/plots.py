"""Plots of labelling errors (matplotlib, Agg backend: no screen needed), written atomically as PNG.

Figures are made with matplotlib's object interface (`matplotlib.figure.Figure` on an Agg
canvas), not pyplot: no global figure state (plots may be made from any thread, and a figure is
freed with its last reference) and pyplot's import is saved (0.5 s the first time in a process;
`biomotion run` plots once per video that has a truth file).

* `plot_part_errors`: per-part label error, strict and modulo a left/right swap (paper Fig. 8/9).
* `plot_view_errors`: label error against viewing azimuth over several runs (paper Fig. 7).
* `plot_file_errors`: label error of each file of a batch.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from ..errors import BiomotionError
from ..fileio import atomic_path

__all__ = ["plot_part_errors", "plot_view_errors", "plot_file_errors", "plot_experiment", "preload"]


def preload() -> threading.Thread:
    """Import matplotlib's figure and Agg canvas on a background thread, and return it.

    The first plot of a process spends about 0.6 s importing them (`biomotion run` plots once,
    at the end, when the video has a truth file): a caller that will plot starts this early,
    so that the imports overlap its other work. A later import waits for this one to finish
    (Python's import lock); an import error is left for that later import to raise.
    """
    def load() -> None:
        try:
            import matplotlib.backends.backend_agg  # noqa: F401
            import matplotlib.figure  # noqa: F401
        except Exception:  # noqa: BLE001 - the plot itself imports again and reports it
            pass

    thread = threading.Thread(target=load, daemon=True, name="biomotion-preload-matplotlib")
    thread.start()
    return thread


def _figure(width: float, height: float):
    """A new figure of ``width`` × ``height`` inches at 100 dpi on an Agg canvas, and its one axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _save(fig, out: str | Path, *, margins: dict | None = None) -> Path:
    """Write ``fig`` to ``out`` (PNG, atomically). ``margins`` (`Figure.subplots_adjust`
    fractions) for a figure whose layout is known, which saves `Figure.tight_layout`'s extra
    drawing pass; otherwise the layout is fitted."""
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise BiomotionError(f"{out}: plots are written as PNG; use a .png file name")
    if margins:
        fig.subplots_adjust(**margins)
    else:
        fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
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
    fig, ax = _figure(9, 4)
    x = np.arange(len(parts))
    ax.bar(x - 0.2, strict, 0.4, label="strict", color="#d95f02")
    ax.bar(x + 0.2, mod, 0.4, label="modulo left/right swap", color="#1b9e77")
    ax.set_xticks(x, [p.replace("left_", "L ").replace("right_", "R ") for p in parts], rotation=60, ha="right")
    ax.set_ylabel("label error (%)")
    ax.set_title(title or f"per-part error: {result['label_error']:.2%} label-by-label, "
                          f"{result['frame_error']:.2%} frame-by-frame ({result['frames']} frames)")
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    # The 16 part names and a one-line title always fit these margins (what tight_layout chose).
    return _save(fig, out, margins=dict(left=0.07, right=0.985, top=0.91, bottom=0.25))


def plot_view_errors(rows: list[dict], out: str | Path, *, title: str | None = None) -> Path:
    """Label error (strict and modulo L/R) against azimuth; ``rows`` hold ``azimuth`` (deg),
    ``label_error`` and ``label_error_mod_swap`` (fractions), and optionally ``series`` (one line each)."""
    if not rows:
        raise BiomotionError("no runs with both a viewing azimuth and an evaluation to plot")
    fig, ax = _figure(7, 4)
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
    return _save(fig, out)


def plot_file_errors(rows: list[dict], out: str | Path) -> Path:
    """Bar chart of the label error of each file; ``rows`` hold ``name``, ``label_error`` and
    ``label_error_mod_swap``."""
    if not rows:
        raise BiomotionError("no evaluated files to plot")
    fig, ax = _figure(max(5, 0.5 * len(rows) + 2), 4)
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [100 * r["label_error"] for r in rows], 0.4, label="strict", color="#d95f02")
    ax.bar(x + 0.2, [100 * r["label_error_mod_swap"] for r in rows], 0.4, label="modulo left/right swap",
           color="#1b9e77")
    ax.set_xticks(x, [r["name"] for r in rows], rotation=60, ha="right")
    ax.set_ylabel("label error (%)")
    ax.set_title(f"label error per file ({len(rows)} files)")
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, out)


def plot_experiment(results: dict, out: str | Path) -> Path:
    """The figure of one `biomotion.experiments` result (Fig. 5, 7, 8, 9 styles; Tables 1 and 4 as bars)."""
    from ..body import PARTS

    name = results["experiment"]
    title = f"{name}: {results['subject']} subject, {results['mode']}"
    fig, ax = _figure(9, 4)
    if name == "fig5":
        fig.clf()
        for col, key in enumerate(("joint_error", "conditional_error")):
            a = fig.add_subplot(1, 2, col + 1)
            for g, marker in (("a", "+"), ("b", "o")):
                e = np.array(results["graphs"][g][key]) * 100
                a.plot(np.arange(1, len(e) + 1), e, marker, label=f"graph ({g})", mfc="none")
            a.set_xlabel("triangle")
            a.set_ylabel("error (%)")
            a.set_title(("(a) joint" if col == 0 else "(b) conditional") + " density")
            a.legend()
        fig.suptitle(title)
    elif name == "fig7":
        fig.clf()
        panels = ((("train 90", "train 30+90+150"), "(a)"), (("train 0",), "(b)"))
        for col, (curves, tag) in enumerate(panels):
            a = fig.add_subplot(1, 2, col + 1)
            for curve in curves:
                pts = results["curves"][curve]
                az = [p["azimuth"] for p in pts]
                a.plot(az, [100 * (1 - p["frame_error"]) for p in pts], "-o", ms=3, label=f"{curve} strict")
                a.plot(az, [100 * (1 - p["frame_error_mod_swap"]) for p in pts], "--", label=f"{curve} mod L/R")
            a.set_xlabel("test azimuth (deg)")
            a.set_ylabel("frames labelled correctly (%)")
            a.set_ylim(0, 101)
            a.set_title(tag)
            a.legend(fontsize=7)
        fig.suptitle(title)
    elif name in ("table2", "table3"):
        x = np.arange(len(PARTS))
        res = results["results"]
        if name == "table2":
            for k, seq in enumerate(("W3", "HW", "DA")):
                ax.bar(x + (k - 1) * 0.27, [100 * res[seq]["per_part_error"][p] for p in PARTS], 0.27, label=seq)
            ax.set_ylabel("label error (%)")
        else:
            a = res["ALL"]
            fa = np.array([100 * a["per_part_false_accept"][p] for p in PARTS])
            wl = np.array([100 * a["per_part_wrong_label"][p] for p in PARTS])
            ax.bar(x, fa, 0.6, label="false accept")
            ax.bar(x, wl, 0.6, bottom=fa, label="wrong label")
            ax.set_ylabel("error, all sequences (%)")
        ax.set_xticks(x, [p.replace("_", " ") for p in PARTS], rotation=60, fontsize=7)
        ax.legend()
        ax.set_title(title)
    elif name == "table4":
        names = list(results["runs"])
        ax.bar(np.arange(len(names)), [100 * results["runs"][n]["ALL"]["label_error"] for n in names])
        ax.set_xticks(np.arange(len(names)), [n.replace("_", " ") for n in names], rotation=60, fontsize=7)
        ax.set_xlabel("part removed")
        ax.set_ylabel("label error (%)")
        ax.set_title(title)
    else:  # table1
        from ..experiments import PAPER

        graphs = list(results["results"])
        x = np.arange(len(graphs))
        ax.bar(x - 0.2, [100 * results["results"][g]["label_error"] for g in graphs], 0.4, label="ours")
        ax.bar(x + 0.2, [PAPER["table1"][g][0] for g in graphs], 0.4, label="paper")
        ax.set_xticks(x, [f"graph ({g})" for g in graphs])
        ax.set_ylabel("label-by-label error (%)")
        ax.legend()
        ax.set_title(title)
    return _save(fig, out)
