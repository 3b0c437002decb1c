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


#: Options naming files a command reads, and files it writes (folders of run/batch excluded).
_INPUT_DESTS = ("video", "candidates", "truth", "labels", "model", "motion", "asf", "mapping")
_OUTPUT_DESTS = ("out", "truth_out", "json", "plot", "frames_out")
_FOLDER_OUTPUTS = ("run", "batch")


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse an output that is (or resolves to, through links) an input or another output."""
    from pathlib import Path

    inputs = {}
    for dest in _INPUT_DESTS:
        values = getattr(args, dest, None)
        for v in values if isinstance(values, list) else [values]:
            if isinstance(v, str) and Path(v).is_file():
                inputs[Path(v).resolve()] = args._flags.get(dest, dest)
    outputs = []
    for dest in _OUTPUT_DESTS:
        v = getattr(args, dest, None)
        if isinstance(v, str) and not (dest == "out" and args.command in _FOLDER_OUTPUTS):
            outputs.append((Path(v), args._flags.get(dest, dest)))
    if args.command == "synth" and outputs:
        from ..render.synth import output_paths

        _, truth, meta = output_paths(args.out)
        outputs += [(truth, "--out (its truth CSV)"), (meta, "--out (its settings JSON)")]
    seen = {}
    for path, flag in outputs:
        r = path.resolve()
        if r in inputs:
            raise BiomotionError(f"{path}: {flag} would overwrite the input given as {inputs[r]}; choose another name")
        if r in seen:
            raise BiomotionError(f"{path}: {flag} and {seen[r]} name the same file")
        seen[r] = flag


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        _check_outputs(args)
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
