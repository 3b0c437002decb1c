"""The ``biomotion`` command line: the parser, and the one place errors become exit statuses.

Each sub-command lives in its own module of `biomotion.pipeline.commands`, reading and writing
the plain files of docs/FORMATS.md. A user mistake (missing file, bad format, bad option) ends
with one ``biomotion: error: ...`` line on stderr and exit status 2; outputs are written
atomically, so a failed command leaves no file behind. Library errors name parameters
(``px_per_m``); here they are shown with the command's own flag (``--px-per-m``).
"""

from __future__ import annotations

import argparse
import re
import sys

from .. import __version__
from ..errors import BiomotionError
from .commands import COMMANDS

__all__ = ["main", "build_parser"]

#: Library parameter names whose flag is not simply the name with dashes.
_FLAG_ALIASES = {"radius_m": "--radius", "glow_px": "--glow", "n_frames": "--frames", "synth_options": "--synth"}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="biomotion",
        description="Detect and label the body parts of a point-light walker "
                    "(Song, Goncalves, Di Bernardo & Perona, ICCV 1999).")
    parser.add_argument("--version", action="version", version=f"biomotion {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in COMMANDS:
        p = mod.add_parser(sub)
        p.set_defaults(func=mod.main, _flags=_flags_of(p))
    return parser


def _flags_of(p: argparse.ArgumentParser) -> dict:
    flags = {}
    for action in p._actions:
        longs = [o for o in action.option_strings if o.startswith("--")]
        if longs:
            flags[action.dest] = longs[0]
    return flags


def _with_flags(exc: BiomotionError, flags: dict) -> str:
    """The error message with each parameter it names written as the command's flag."""
    msg = str(exc)
    for name in getattr(exc, "params", ()):
        flag = flags.get(name) or _FLAG_ALIASES.get(name)
        if flag:
            msg = re.sub(rf"(?<![\w-]){re.escape(name)}(?!\w)", flag, msg)
    return msg


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BiomotionError as exc:
        print(f"biomotion: error: {_with_flags(exc, args._flags)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("biomotion: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1


if __name__ == "__main__":
    sys.exit(main())
