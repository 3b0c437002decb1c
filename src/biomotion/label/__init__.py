"""The labeler: triplet Gaussians on a triangulated graph, exact DP, missing parts, clutter.

The names below are imported from their submodules when first used.
"""

from importlib import import_module

_WHERE = {"brute_force": "bruteforce", "CompiledModel": "dp", "FrameResult": "dp", "compile_model": "dp",
          "dp_frame": "dp", "solve_frame": "dp", "solve_frames": "dp", "LabelModel": "model",
          "TriangleModel": "model", "fit_model": "model", "load_model": "model", "save_model": "model"}

__all__ = list(_WHERE)

def __getattr__(name: str):
    """Import a submodule's public name on first use (PEP 562): importing the package, or a
    light submodule of it, does not load the rest."""
    try:
        module = _WHERE[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list:
    return sorted(set(globals()) | set(__all__))
