"""BVH reader: hierarchy, per-joint channel orders, forward kinematics, mapping to the 16 parts.

Forward kinematics: each joint's world transform is parent · Translate(t) · R, where t is the
joint's position channels when it has them (they *replace* OFFSET: Bandai-Namco's 6-channel
joints, and every root) and its OFFSET otherwise, and R is the product of the rotation channels
in the order the joint's CHANNELS line lists them (intrinsic rotations, degrees). A joint's
position is the origin of its frame; an End Site is the offset applied in its parent's frame.

Four skeleton conventions are recognised by their joint names (see the data README): CMU cgspeed
"max", CMU "MotionBuilder", the Second-Life/DAZ names of the CMU salsa files, and Bandai-Namco.
Each fixes which joint gives each of the 16 parts and the length unit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..body import PARTS
from ..errors import BiomotionError, warn
from .core import Motion, kinematic_reader, resample_transforms

__all__ = ["CONVENTIONS", "read_bvh", "parse_bvh", "BvhJoint"]

CMU_UNIT_M = 0.0254 / 0.45  # one "CMU unit" in metres (= 0.056444)


def _sided(template: dict[str, str], left: str, right: str, **fixed: str) -> dict[str, str]:
    out = dict(fixed)
    for part, joint in template.items():
        out["left_" + part] = joint.replace("{s}", left)
        out["right_" + part] = joint.replace("{s}", right)
    return out


#: convention name -> (unit in metres, part -> joint name; "X/end" means X's End Site).
CONVENTIONS: dict[str, tuple[float, dict[str, str]]] = {
    "cmu-max": (CMU_UNIT_M, _sided(
        {"shoulder": "{s}Shoulder", "elbow": "{s}Elbow", "wrist": "{s}Wrist", "hip": "{s}Hip",
         "knee": "{s}Knee", "ankle": "{s}Ankle", "foot": "{s}Toe"}, "Left", "Right",
        head="Head/end", neck="Neck")),
    "cmu-motionbuilder": (CMU_UNIT_M, _sided(
        {"shoulder": "{s}Arm", "elbow": "{s}ForeArm", "wrist": "{s}Hand", "hip": "{s}UpLeg",
         "knee": "{s}Leg", "ankle": "{s}Foot", "foot": "{s}ToeBase"}, "Left", "Right",
        # Neck1 (mid-neck), not Neck: MotionBuilder's "Neck" sits at the base of the neck, below
        # the shoulder line (CMU 12_01: 0.035 m below; ASF lowerneck is 0.044 m above), and
        # "Neck1" matches the ASF neck (0.02-0.07 m above the shoulders, 0.20 m below the head top)
        head="Head/end", neck="Neck1")),
    "daz": (1.0, _sided(
        {"shoulder": "{s}Shldr", "elbow": "{s}ForeArm", "wrist": "{s}Hand", "hip": "{s}Thigh",
         "knee": "{s}Shin", "ankle": "{s}Foot", "foot": "{s}Foot/end"}, "l", "r",
        head="head", neck="neck")),
    "bandai-namco": (0.01, _sided(
        {"shoulder": "UpperArm_{s}", "elbow": "LowerArm_{s}", "wrist": "Hand_{s}", "hip": "UpperLeg_{s}",
         "knee": "LowerLeg_{s}", "ankle": "Foot_{s}", "foot": "Toes_{s}"}, "L", "R",
        head="Head/end", neck="Neck")),
}


@dataclass
class BvhJoint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)
    channel_start: int = 0
    end_offset: np.ndarray | None = None


def parse_bvh(text: str, *, source: str = "BVH") -> tuple[list[BvhJoint], np.ndarray, float]:
    """Parse BVH text into joints, the motion matrix (F, n_channels) and the frame time (s)."""
    tokens = text.split()
    if not tokens:
        raise BiomotionError(f"{source}: empty file")
    if tokens[0] != "HIERARCHY":
        raise BiomotionError(f"{source}: not a BVH file (no HIERARCHY header)")
    joints: list[BvhJoint] = []
    stack: list[int] = []
    pos = 1
    n_channels = 0
    pending_end = False

    def need(k: int) -> list[str]:
        nonlocal pos
        if pos + k > len(tokens):
            raise BiomotionError(f"{source}: malformed BVH (unexpected end of hierarchy)")
        out = tokens[pos:pos + k]
        pos += k
        return out

    def floats(vals: list[str], what: str) -> np.ndarray:
        try:
            arr = np.array([float(v) for v in vals])
        except ValueError:
            raise BiomotionError(f"{source}: malformed BVH ({what}: {' '.join(vals)!r})") from None
        if not np.isfinite(arr).all():
            raise BiomotionError(f"{source}: NaN or infinite value in {what}")
        return arr

    while pos < len(tokens):
        tok = tokens[pos]
        pos += 1
        if tok in ("ROOT", "JOINT"):
            (name,) = need(1)
            joints.append(BvhJoint(name=name, parent=stack[-1] if stack else -1, offset=np.zeros(3)))
            if tok == "ROOT" and stack:
                raise BiomotionError(f"{source}: malformed BVH (ROOT inside a joint)")
        elif tok == "End":
            need(1)  # "Site"
            pending_end = True
        elif tok == "{":
            stack.append(-2 if pending_end else len(joints) - 1)
            if not joints:
                raise BiomotionError(f"{source}: malformed BVH ('{{' before any joint)")
        elif tok == "}":
            if not stack:
                raise BiomotionError(f"{source}: malformed BVH (unbalanced braces)")
            closed = stack.pop()
            if closed == -2:
                pending_end = False
        elif tok == "OFFSET":
            off = floats(need(3), "OFFSET")
            if not stack:
                raise BiomotionError(f"{source}: malformed BVH (OFFSET outside a joint)")
            if pending_end:
                parent = next((j for j in reversed(stack) if j >= 0), None)
                if parent is None:
                    raise BiomotionError(f"{source}: malformed BVH (End Site outside a joint)")
                joints[parent].end_offset = off
            else:
                joints[stack[-1]].offset = off
        elif tok == "CHANNELS":
            (count,) = need(1)
            try:
                k = int(count)
            except ValueError:
                k = -1
            if not 0 <= k <= 6:
                raise BiomotionError(f"{source}: malformed BVH (CHANNELS count {count[:20]!r}: expected 0 to 6)")
            chans = need(k)
            bad = [c for c in chans if c.lower() not in
                   ("xposition", "yposition", "zposition", "xrotation", "yrotation", "zrotation")]
            if bad:
                raise BiomotionError(f"{source}: malformed BVH (unknown channel {bad[0]!r})")
            if len({c.lower() for c in chans}) != len(chans):
                raise BiomotionError(f"{source}: malformed BVH (a channel listed twice: {' '.join(chans)})")
            if not stack or stack[-1] < 0:
                raise BiomotionError(f"{source}: malformed BVH (CHANNELS outside a joint)")
            j = joints[stack[-1]]
            if j.channels:
                raise BiomotionError(f"{source}: malformed BVH (joint {j.name!r} has CHANNELS twice)")
            j.channels, j.channel_start = [c.lower() for c in chans], n_channels
            n_channels += k
        elif tok == "MOTION":
            break
        else:
            raise BiomotionError(f"{source}: malformed BVH (unexpected {tok!r} in hierarchy)")
    else:
        raise BiomotionError(f"{source}: malformed BVH (no MOTION section)")
    if stack or not joints:
        raise BiomotionError(f"{source}: malformed BVH (unbalanced braces or no joints)")
    # MOTION header: "Frames: N" "Frame Time: dt"
    try:
        if tokens[pos] != "Frames:" or tokens[pos + 2:pos + 4] != ["Frame", "Time:"]:
            raise ValueError
        n_frames = int(tokens[pos + 1])
        frame_time = float(tokens[pos + 4])
    except (IndexError, ValueError):
        raise BiomotionError(f"{source}: malformed BVH (bad MOTION header)") from None
    data = tokens[pos + 5:]
    if n_frames <= 0:
        raise BiomotionError(f"{source}: BVH has no frames")
    if len(data) < n_frames * n_channels:
        raise BiomotionError(f"{source}: malformed BVH (expected {n_frames} frames of {n_channels} "
                             f"values, got {len(data)} values)")
    if n_channels and len(data) > n_frames * n_channels:
        warn(f"{source}: its header says Frames: {n_frames} but it holds {len(data) / max(n_channels, 1):.0f} "
             f"frames of data; reading the first {n_frames}")
    try:
        motion = np.array(data[:n_frames * n_channels], dtype=np.float64).reshape(n_frames, n_channels)
    except ValueError:
        raise BiomotionError(f"{source}: malformed BVH (non-numeric motion data)") from None
    if not np.isfinite(motion).all():
        raise BiomotionError(f"{source}: NaN or infinite value in the motion data")
    if not (frame_time > 0 and np.isfinite(frame_time)):
        raise BiomotionError(f"{source}: bad frame time {frame_time}")
    return joints, motion, frame_time


def local_transforms(joints: list[BvhJoint], motion: np.ndarray) -> tuple[Rotation, np.ndarray]:
    """Per-frame local rotations (a Rotation of shape (F·J,), frame-major) and translations (F, J, 3)."""
    F = motion.shape[0]
    mats = np.empty((F, len(joints), 3, 3))
    trans = np.empty((F, len(joints), 3))
    for idx, j in enumerate(joints):
        t = np.broadcast_to(j.offset, (F, 3)).copy()
        rot_axes, rot_cols = "", []
        has_pos = False
        for c_i, ch in enumerate(j.channels):
            col = motion[:, j.channel_start + c_i]
            if ch.endswith("position"):
                if not has_pos:
                    t = np.zeros((F, 3))
                    has_pos = True
                t[:, "xyz".index(ch[0])] = col
            else:
                rot_axes += ch[0].upper()
                rot_cols.append(col)
        mats[:, idx] = (Rotation.from_euler(rot_axes, np.stack(rot_cols, 1), degrees=True).as_matrix()
                        if rot_axes else np.eye(3))
        trans[:, idx] = t
    return Rotation.from_matrix(mats.reshape(-1, 3, 3)), trans


def forward_kinematics(joints: list[BvhJoint], local_rot: np.ndarray, trans: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """World positions of joints (F, J, 3) and of their end sites (F, J, 3; NaN where none).

    ``local_rot`` (F, J, 3, 3) and ``trans`` (F, J, 3) are each joint's local transform.
    """
    F, J = trans.shape[:2]
    rots = np.empty((J, F, 3, 3))
    posw = np.empty((J, F, 3))
    ends = np.full((F, J, 3), np.nan)
    for idx, j in enumerate(joints):
        if j.parent < 0:
            rots[idx], posw[idx] = local_rot[:, idx], trans[:, idx]
        else:
            pr = rots[j.parent]
            posw[idx] = posw[j.parent] + np.einsum("fij,fj->fi", pr, trans[:, idx])
            rots[idx] = pr @ local_rot[:, idx]
        if j.end_offset is not None:
            ends[:, idx] = posw[idx] + np.einsum("fij,j->fi", rots[idx], j.end_offset)
    return posw.transpose(1, 0, 2), ends


def _detect_convention(names: set[str]) -> tuple[str, float, dict[str, str]]:
    best, best_hits = None, -1
    for conv, (unit, mapping) in CONVENTIONS.items():
        hits = sum(m.split("/")[0] in names for m in mapping.values())
        if hits > best_hits:
            best, best_hits = conv, hits
    assert best is not None
    if best_hits < 8:
        raise BiomotionError(
            "unknown BVH joint names: cannot map this skeleton to the 16 parts (known conventions: "
            f"{', '.join(CONVENTIONS)}); joints found: {', '.join(sorted(names)[:12])}...")
    unit, mapping = CONVENTIONS[best]
    return best, unit, mapping


@kinematic_reader
def read_bvh(path: str | Path, *, scale: float | None = None, fps: float | None = None) -> Motion:
    """Read a BVH file and map it to the 16 parts.

    Parameters
    ----------
    path : path to a ``.bvh`` file
    scale : float, optional
        Metres per file unit; by default the unit of the recognised convention (CMU: 0.056444,
        Bandai-Namco: 0.01 (cm), DAZ salsa files: 1, already in metres as scaled by their maker).
    fps : float, optional
        Resample to this rate before forward kinematics (joint rotations by slerp, translations
        linearly), so bones stay rigid; default: the file's own rate.

    Returns
    -------
    Motion
        At the file's own frame rate; ``meta`` has the convention, unit and parts the file lacks.
    """
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise BiomotionError(f"cannot read {path}: {exc.strerror}") from None
    joints, motion, frame_time = parse_bvh(text, source=str(path))
    names = {j.name for j in joints}
    conv, unit, mapping = _detect_convention(names)
    unit = unit if scale is None else scale
    rot, trans = local_transforms(joints, motion)
    src_fps = 1.0 / frame_time
    src_fps = float(round(src_fps)) if abs(src_fps - round(src_fps)) < 0.01 else src_fps  # 0.0333333 s -> 30 Hz
    out_fps = src_fps if fps is None else float(fps)
    rot_m, trans = resample_transforms(rot, trans, src_fps, out_fps)
    pos, ends = forward_kinematics(joints, rot_m, trans)
    index = {j.name: i for i, j in enumerate(joints)}
    out = np.full((pos.shape[0], len(PARTS), 3), np.nan)
    lacking = []
    for p_i, part in enumerate(PARTS):
        ref = mapping[part]
        name, _, end = ref.partition("/")
        if name not in index or (end and joints[index[name]].end_offset is None):
            lacking.append(part)
            continue
        out[:, p_i] = (ends if end else pos)[:, index[name]]
    out *= unit
    return Motion(out, out_fps, PARTS, source=str(path),
                  meta={"format": "bvh", "convention": conv, "unit_m": unit, "lacking_parts": lacking,
                        "source_fps": src_fps})
