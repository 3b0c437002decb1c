"""ASF/AMC reader (Acclaim skeleton + motion, as in the CMU database).

Forward kinematics (Acclaim convention): each bone b has a fixed local frame C_b (``axis``,
Euler angles applied in the listed order) and per-frame rotations M_b from its ``dof`` values
(applied in the listed order). With column vectors,

    G_b = G_parent · C_b · M_b · C_b⁻¹,     end_b = end_parent + G_b · (length_b · direction_b),

starting at the root, whose position is ``position`` + (TX, TY, TZ) and whose rotation uses the
root ``orientation``/``axis`` and RX RY RZ. A part named by bone X sits at the *start* of X (the
end of X's parent); the head is the end of ``head``. Lengths are in the file's unit (CMU: "CMU
units", 0.056444 m, i.e. ``:units length 0.45`` inches); angles in degrees unless ``:units angle
rad``. AMC files do not store the frame rate: the CMU rate, 120 Hz, is the default.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..body import PARTS
from ..errors import BiomotionError
from .core import Motion, kinematic_reader, resample_transforms

__all__ = ["read_asf_amc", "ASF_PARTS"]

#: part -> (bone, "start" or "end")
ASF_PARTS: dict[str, tuple[str, str]] = {
    "head": ("head", "end"), "neck": ("upperneck", "start"),
    **{f"{side}_{part}": (f"{s}{bone}", "start") for side, s in (("left", "l"), ("right", "r"))
       for part, bone in (("shoulder", "humerus"), ("elbow", "radius"), ("wrist", "wrist"),
                          ("hip", "femur"), ("knee", "tibia"), ("ankle", "foot"), ("foot", "toes"))},
}


@dataclass
class _Bone:
    name: str
    direction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    length: float = 0.0
    axis: np.ndarray = field(default_factory=lambda: np.zeros(3))
    axis_order: str = "XYZ"
    dof: list[str] = field(default_factory=list)
    parent: str | None = None


_DOFS = {"rx", "ry", "rz", "tx", "ty", "tz", "l"}


def _parse_asf(path: Path) -> tuple[dict[str, _Bone], float, bool, list[str]]:
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError as exc:
        raise BiomotionError(f"cannot read {path}: {exc.strerror}") from None
    if not any(ln.strip() for ln in lines):
        raise BiomotionError(f"{path}: empty file")
    bones: dict[str, _Bone] = {"root": _Bone("root")}
    root_order = ["TX", "TY", "TZ", "RX", "RY", "RZ"]
    length_unit, degrees = 1.0, True
    section, cur = None, None
    try:
        for raw in lines:
            ln = raw.split("#")[0].strip()
            if not ln:
                continue
            if ln.startswith(":"):
                parts = ln.split()
                section = parts[0][1:]
                continue
            words = ln.split()
            if section == "units":
                if words[0] == "length":
                    length_unit = float(words[1])
                    if not (np.isfinite(length_unit) and length_unit > 0):
                        raise ValueError(f":units length must be a positive number, got {words[1]}")
                elif words[0] == "angle":
                    degrees = words[1].startswith("deg")
            elif section == "root":
                if words[0] == "order":
                    root_order = [w.upper() for w in words[1:]]
                elif words[0] == "axis":
                    bones["root"].axis_order = words[1].upper()
                elif words[0] == "orientation":
                    bones["root"].axis = np.array([float(w) for w in words[1:4]])
            elif section == "bonedata":
                if words[0] == "begin":
                    cur = _Bone("")
                elif words[0] == "end":
                    if cur is None or not cur.name:
                        raise ValueError("bone without a name")
                    bones[cur.name] = cur
                    cur = None
                elif cur is not None:
                    key = words[0]
                    if key == "name":
                        cur.name = words[1]
                    elif key == "direction":
                        cur.direction = np.array([float(w) for w in words[1:4]])
                    elif key == "length":
                        cur.length = float(words[1])
                        if not (np.isfinite(cur.length) and cur.length >= 0):
                            raise ValueError(f"bone {cur.name!r}: length must be a number >= 0, got {words[1]}")
                    elif key == "axis":
                        cur.axis = np.array([float(w) for w in words[1:4]])
                        cur.axis_order = words[4].upper() if len(words) > 4 else "XYZ"
                    elif key == "dof":
                        cur.dof = [w.lower() for w in words[1:]]
                        if len(set(cur.dof)) != len(cur.dof) or not set(cur.dof) <= _DOFS:
                            raise ValueError(f"bone {cur.name!r}: dof must name distinct channels of "
                                             f"{', '.join(sorted(_DOFS))}, got {' '.join(cur.dof)}")
            elif section == "hierarchy":
                if words[0] in ("begin", "end"):
                    continue
                parent = words[0]
                for child in words[1:]:
                    if child not in bones:
                        raise ValueError(f"hierarchy names unknown bone {child!r}")
                    bones[child].parent = parent
    except (ValueError, IndexError) as exc:
        raise BiomotionError(f"{path}: malformed ASF ({exc})") from None
    if len(bones) < 2:
        raise BiomotionError(f"{path}: malformed ASF (no bones)")
    if len(set(root_order)) != len(root_order) or not set(root_order) <= {"TX", "TY", "TZ", "RX", "RY", "RZ"}:
        raise BiomotionError(f"{path}: malformed ASF (root order {' '.join(root_order)})")
    for b in bones.values():
        if sorted(b.axis_order) != ["X", "Y", "Z"] or np.shape(b.axis) != (3,) or np.shape(b.direction) != (3,):
            raise BiomotionError(f"{path}: malformed ASF (bone {b.name!r}: axis or direction is not 3 numbers "
                                 "with an order of X, Y and Z)")
        if not (np.isfinite(b.axis).all() and np.isfinite(b.direction).all()):
            raise BiomotionError(f"{path}: NaN or infinite axis or direction for bone {b.name!r}")
    if bones["root"].parent is not None:
        raise BiomotionError(f"{path}: malformed ASF (the hierarchy makes the root a child of "
                             f"{bones['root'].parent!r}: a cycle through the root)")
    for name in bones:  # every chain of parents must end at the root (a cycle would never end)
        seen, cur = set(), name
        while cur != "root":
            if cur in seen or cur not in bones:
                raise BiomotionError(f"{path}: malformed ASF (bone {name!r} does not hang from the root: "
                                     f"{'a cycle in the hierarchy' if cur in seen else f'unknown parent {cur!r}'})")
            seen.add(cur)
            cur = bones[cur].parent
            if cur is None:
                raise BiomotionError(f"{path}: malformed ASF (bone {name!r} is not in the hierarchy)")
    return bones, length_unit, degrees, root_order


def _parse_amc(path: Path, bones: dict[str, _Bone]) -> list[dict[str, np.ndarray]]:
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError as exc:
        raise BiomotionError(f"cannot read {path}: {exc.strerror}") from None
    frames: list[dict[str, np.ndarray]] = []
    try:
        for raw in lines:
            ln = raw.strip()
            if not ln or ln.startswith("#") or ln.startswith(":"):
                continue
            words = ln.split()
            if words[0].isdigit() and len(words) == 1:
                frames.append({})
                continue
            if not frames:
                raise ValueError("values before the first frame number")
            if words[0] not in bones:
                raise ValueError(f"unknown bone {words[0]!r}")
            vals = np.array([float(w) for w in words[1:]])
            if not np.isfinite(vals).all():
                raise BiomotionError(f"{path}: NaN or infinite value for bone {words[0]!r}")
            frames[-1][words[0]] = vals
    except ValueError as exc:
        raise BiomotionError(f"{path}: malformed AMC ({exc})") from None
    if not frames:
        raise BiomotionError(f"{path}: AMC file has no frames")
    return frames


@kinematic_reader
def read_asf_amc(asf_path: str | Path, amc_path: str | Path, *, fps: float = 120.0,
                 scale: float | None = None, out_fps: float | None = None) -> Motion:
    """Read an ASF skeleton and an AMC motion and map them to the 16 parts.

    Parameters
    ----------
    asf_path, amc_path : paths
    fps : float
        Frame rate of the AMC (not stored in the file); CMU: 120.
    scale : float, optional
        Metres per file length unit; default 0.0254 / (``:units length``), i.e. CMU's 0.056444.
    out_fps : float, optional
        Resample to this rate (bone rotations by slerp, so bones stay rigid); default ``fps``.
    """
    asf_path, amc_path = Path(asf_path), Path(amc_path)
    bones, length_unit, degrees, root_order = _parse_asf(asf_path)
    frames = _parse_amc(amc_path, bones)
    unit = 0.0254 / length_unit if scale is None else scale
    F = len(frames)

    def euler(order_axes: str, values: np.ndarray) -> np.ndarray:
        # extrinsic rotations in the listed order == matrix R_last ... R_first
        return Rotation.from_euler(order_axes.lower(), values, degrees=degrees).as_matrix()

    children: dict[str, list[str]] = {}
    for b in bones.values():
        if b.parent is not None:
            children.setdefault(b.parent, []).append(b.name)

    for i, fr in enumerate(frames):  # every frame gives each bone as many values as its dof
        for name, vals in fr.items():
            want = len(root_order) if name == "root" else len(bones[name].dof)
            if len(vals) != want:
                raise BiomotionError(f"{amc_path}: frame {i + 1}: bone {name!r} has {len(vals)} values, "
                                     f"its ASF {'order' if name == 'root' else 'dof'} has {want}")
    # Local rotations L_b = C_b · M_b · C_b⁻¹ of every bone (root first), then resampling.
    root_vals = np.array([fr.get("root", np.zeros(len(root_order))) for fr in frames])
    if root_vals.shape[1] != len(root_order):
        raise BiomotionError(f"{amc_path}: root has {root_vals.shape[1]} values, ASF order has {len(root_order)}")
    trans = np.zeros((F, 3))
    rot_axes, rot_cols = "", []
    for c, name in enumerate(root_order):
        if name.startswith("T"):
            trans[:, "XYZ".index(name[1])] = root_vals[:, c]
        else:
            rot_axes += name[1]
            rot_cols.append(root_vals[:, c])
    order = ["root"]
    for name in order:
        order.extend(children.get(name, []))
    local = np.empty((F, len(order), 3, 3))
    for b_i, name in enumerate(order):
        b = bones[name]
        c_b = euler(b.axis_order, b.axis[None])[0]
        if name == "root":
            axes, vals = rot_axes, (np.stack(rot_cols, 1) if rot_cols else None)
        else:
            vals = np.array([fr.get(name, np.zeros(len(b.dof))) for fr in frames]) if b.dof else None
            if vals is not None and vals.shape[1] != len(b.dof):
                raise BiomotionError(f"{amc_path}: bone {name!r} has {vals.shape[1]} values, ASF dof has {len(b.dof)}")
            rcols = [i for i, d in enumerate(b.dof) if d.startswith("r")]
            axes = "".join(b.dof[i][1] for i in rcols).upper()
            vals = vals[:, rcols] if vals is not None and rcols else None
        m_b = euler(axes, vals) if vals is not None else np.broadcast_to(np.eye(3), (F, 3, 3))
        local[:, b_i] = c_b @ m_b @ c_b.T
    out_fps = fps if out_fps is None else float(out_fps)
    all_trans = np.zeros((F, len(order), 3))
    all_trans[:, 0] = trans
    local, all_trans = resample_transforms(Rotation.from_matrix(local.reshape(-1, 3, 3)), all_trans, fps, out_fps)
    F = local.shape[0]

    index = {name: i for i, name in enumerate(order)}
    glob: dict[str, np.ndarray] = {"root": local[:, 0]}
    starts: dict[str, np.ndarray] = {"root": all_trans[:, 0]}
    ends: dict[str, np.ndarray] = {"root": all_trans[:, 0]}
    for name in order[1:]:
        b = bones[name]
        glob[name] = glob[b.parent] @ local[:, index[name]]
        starts[name] = ends[b.parent]
        ends[name] = starts[name] + np.einsum("fij,j->fi", glob[name], b.direction * b.length)

    out = np.full((F, len(PARTS), 3), np.nan)
    lacking = []
    for p_i, part in enumerate(PARTS):
        bone, where = ASF_PARTS[part]
        if bone not in starts:
            lacking.append(part)
            continue
        out[:, p_i] = (starts if where == "start" else ends)[bone]
    out *= unit
    return Motion(out, float(out_fps), PARTS, source=str(amc_path),
                  meta={"format": "asf/amc", "asf": str(asf_path), "unit_m": unit,
                        "lacking_parts": lacking, "source_fps": float(fps)})
