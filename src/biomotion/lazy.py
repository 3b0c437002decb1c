"""Packages whose public names are imported from their submodules on first use (PEP 562).

A package that lists ``name -> submodule`` gets a module ``__getattr__`` that imports the
submodule when the name is first asked for (and keeps it in the package's namespace), so
importing the package, or one light submodule of it, does not load the rest.
"""

from __future__ import annotations

import sys
from importlib import import_module

__all__ = ["lazy_names"]


def lazy_names(package: str, where: dict) -> tuple:
    """``(__getattr__, __dir__)`` for the package named ``package`` whose public names are
    ``where`` (name -> submodule name, relative to the package)."""
    def __getattr__(name: str):
        try:
            module = where[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(import_module(f".{module}", package), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__
