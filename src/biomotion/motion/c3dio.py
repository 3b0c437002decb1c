"""C3D reader (via ezc3d) with a marker-to-part mapping file.

C3D files store named markers, not body parts, so a mapping file says which marker (or the mean
of which markers) gives each part, and which axis of the file is up. The mapping is JSON::

    {"parts": {"head": "HEAD", "left_wrist": ["LWRA", "LWRB"], ...},
     "up": "z"}                      # "x", "y" or "z" (default "z", the usual C3D convention)

Units come from the file's POINT:UNITS (mm, cm or m); the result is metres with Y up: a Z-up
file maps (x, y, z) -> (x, z, -y), keeping the coordinate system right-handed. A marker whose
residual is negative (the C3D mark of an invalid sample) or whose coordinates are NaN is absent.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..body import PARTS
from ..errors import BiomotionError, warn
from .core import Motion

__all__ = ["read_c3d", "read_c3d_mapping", "UNIT_SCALE"]

UNIT_SCALE = {"mm": 0.001, "cm": 0.01, "m": 1.0}


def read_c3d_mapping(path: str | Path) -> tuple[dict[str, list[str]], str]:
    """Read a mapping JSON; return ({part: [marker, ...]}, up axis)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise BiomotionError(f"cannot read mapping {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise BiomotionError(f"{path}: not a mapping file (not UTF-8 text)") from None
    except json.JSONDecodeError as exc:
        raise BiomotionError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    except RecursionError:
        raise BiomotionError(f"{path}: not a mapping file (JSON nested too deep)") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("parts"), dict):
        raise BiomotionError(f"{path}: mapping must be a JSON object with a 'parts' object")
    mapping = {}
    for part, markers in doc["parts"].items():
        if part not in PARTS:
            raise BiomotionError(f"{path}: unknown part {part!r}")
        markers = [markers] if isinstance(markers, str) else markers
        if not isinstance(markers, list) or not markers or not all(isinstance(m, str) for m in markers):
            raise BiomotionError(f"{path}: part {part!r} must map to a marker name or a list of names")
        mapping[part] = list(markers)
    up = str(doc.get("up", "z")).lower()
    if up not in ("x", "y", "z"):
        raise BiomotionError(f"{path}: 'up' must be x, y or z, got {up!r}")
    return mapping, up


def _to_y_up(xyz: np.ndarray, up: str) -> np.ndarray:
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    if up == "y":
        return xyz
    if up == "z":
        return np.stack([x, z, -y], -1)
    return np.stack([-y, x, z], -1)  # x up: rotate about z by +90°


def _header_frames(path: Path) -> int | None:
    """The frame count the C3D header announces (its first and last frame numbers, 16-bit words
    3 and 4), read from the file itself: ezc3d adjusts its copy to the frames it could read.
    None when the header does not look like a little-endian one."""
    import struct

    with open(path, "rb") as fh:
        head = fh.read(10)
    if len(head) < 10 or head[1] != 0x50:
        return None
    first, last = struct.unpack("<HH", head[6:10])
    return last - first + 1 if 1 <= first <= last else None


def read_c3d(path: str | Path, mapping_path: str | Path) -> Motion:
    """Read a C3D file and map its markers to the 16 parts using ``mapping_path``."""
    import ezc3d

    path = Path(path)
    mapping, up = read_c3d_mapping(mapping_path)
    if not path.is_file():
        raise BiomotionError(f"cannot read {path}: no such file")
    if path.stat().st_size == 0:
        raise BiomotionError(f"{path}: empty file")
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises RuntimeError/IOError subclasses on bad files
        raise BiomotionError(f"{path}: not a readable C3D file ({exc})") from None
    point = c["parameters"]["POINT"]
    labels = [s.strip() for s in point["LABELS"]["value"]]
    rate = float(np.asarray(point["RATE"]["value"]).ravel()[0])
    units = str(point["UNITS"]["value"][0]).strip().lower() if "UNITS" in point else "mm"
    if units not in UNIT_SCALE:
        raise BiomotionError(f"{path}: unknown POINT:UNITS {units!r}")
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, n_markers, F)
    residuals = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)  # (1, n, F)
    xyz = pts[:3].transpose(2, 1, 0).copy()  # (F, n, 3)
    xyz[residuals[0].T < 0] = np.nan
    F = xyz.shape[0]
    announced = _header_frames(path)
    if announced is not None and F < announced:
        warn(f"{path}: only {F} of the {announced} frames its header announces could be read (a truncated file?); "
             "using those")
    out = np.full((F, len(PARTS), 3), np.nan)
    lacking = []
    for p_i, part in enumerate(PARTS):
        names = mapping.get(part)
        if not names:
            lacking.append(part)
            continue
        missing = [n for n in names if n not in labels]
        if missing:
            raise BiomotionError(f"{path}: mapping names markers not in the file: {', '.join(missing)}")
        out[:, p_i] = xyz[:, [labels.index(n) for n in names]].mean(axis=1)
    out = _to_y_up(out, up) * UNIT_SCALE[units]
    if not rate > 0:
        raise BiomotionError(f"{path}: bad POINT:RATE {rate}")
    return Motion(out, rate, PARTS, source=str(path),
                  meta={"format": "c3d", "mapping": str(mapping_path), "units": units, "unit_m": UNIT_SCALE[units], "up": up,
                        "lacking_parts": lacking, "source_fps": rate})
