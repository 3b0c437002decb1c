"""Seeded synthetic gaits: the embedded default motion source.

A person is a kinematic chain driven by joint angles, so every bone keeps its length exactly:

* pelvis: position on a ground path (constant speed along a heading), yaw oscillation;
* legs: hip flexion/abduction, knee flexion, ankle dorsiflexion in the pelvis frame; the foot is a
  rigid (ankle, toe, heel) triangle, its marker on the toe base (`TOE_BASE`);
* trunk: forward lean, counter-rotation and lateral sway; the shoulders and head hang rigidly off
  the neck; arms: shoulder flexion/abduction and elbow flexion in the trunk frame.

Ground contact: each frame the whole body is shifted vertically so that the lowest heel or toe
point touches the ground (y = 0); a jump or a bounce lifts it further, never lower. Gait phase
runs at half the cadence (a stride is two steps); the hip swing amplitude follows from the step
length, θ = asin(step / (2·leg)), so the feet roughly keep pace with the pelvis.

Styles
------
``walk``        relaxed straight walk.
``walk-turns``  a walk whose heading changes every few seconds (paper's W3).
``happy-walk``  livelier: bigger arm swing and elbow flex, head and hip motion, a bounce.
``dance``       agitated non-periodic limb motion (sums of random sinusoids), turns, jumps.

Each seed draws body proportions (every segment ±5% around a 1.75 m person), speed, cadence and
phase. Units: metres, seconds, Y up; at heading 0 the subject walks along +X with its right side
towards +Z (so azimuth 0 sees the right side, docs/FORMATS.md).
"""

from __future__ import annotations

import numpy as np

from ..body import PARTS
from ..errors import BiomotionError
from .core import Motion

__all__ = ["STYLES", "TOE_BASE", "synthesize"]

STYLES = ("walk", "walk-turns", "happy-walk", "dance")

# Segment lengths as fractions of stature (anthropometric tables, rounded).
_SEGMENTS = {
    "hip_half": 0.052, "thigh": 0.245, "shank": 0.246, "ankle_h": 0.039, "foot": 0.115,
    "heel": 0.035, "torso": 0.30, "neck_shoulder_drop": 0.025, "shoulder_half": 0.118,
    "head": 0.105, "upper_arm": 0.186, "forearm": 0.146,
}

#: Where the foot marker sits along the foot, as a fraction of the ankle-to-toe-tip length
#: (``foot``): the toe base (the metatarsophalangeal joint), about 0.14 m from the ankle of a
#: 1.75 m person. Every motion-capture source maps its foot part to that joint (CMU ``ltoes``,
#: ``LeftToeBase``, Bandai-Namco ``Toes_L``: 0.10-0.13 m from the ankle in the fifteen people
#: of docs/GENERALISATION.md); until 2026-12-22 the marker was at the toe tip (0.21 m from the
#: ankle), a foot 60% longer than any of theirs.
TOE_BASE = 0.7


def _rot_y(a: np.ndarray) -> np.ndarray:
    """Rotation about the vertical axis by angle ``a``; shape (T, 3, 3)."""
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rot_z(a: np.ndarray) -> np.ndarray:
    """Rotation about Z (the subject's right axis): pitch; a negative angle leans forward."""
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _rot_x(a: np.ndarray) -> np.ndarray:
    """Rotation about X (the subject's forward axis): roll / lateral sway."""
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _apply(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Apply per-frame rotations r (T,3,3) to vectors v (T,3) or (3,)."""
    return np.einsum("tij,tj->ti", r, np.broadcast_to(v, (r.shape[0], 3)))


def _limb_dir(flex: np.ndarray, abd: np.ndarray, side: float) -> np.ndarray:
    """Unit direction of a limb segment hanging down, flexed forward by ``flex`` and abducted
    outwards (towards ``side``·Z) by ``abd``, in the local frame (x fwd, y up, z right)."""
    ca = np.cos(abd)
    return np.stack([np.sin(flex) * ca, -np.cos(flex) * ca, side * np.sin(abd)], -1)


def _random_signal(rng: np.random.Generator, t: np.ndarray, *, n: int, fmin: float, fmax: float) -> np.ndarray:
    """A smooth non-periodic signal in [-1, 1]-ish: a normalised sum of random sinusoids."""
    f = rng.uniform(fmin, fmax, n)
    ph = rng.uniform(0, 2 * np.pi, n)
    a = rng.uniform(0.5, 1.0, n)
    s = (a[:, None] * np.sin(2 * np.pi * f[:, None] * t[None] + ph[:, None])).sum(0)
    return s / a.sum() * 1.6


def _heading_with_turns(rng: np.random.Generator, t: np.ndarray, *, every: tuple[float, float],
                        angle: tuple[float, float], duration: float) -> np.ndarray:
    """Heading (radians) that changes by a random angle every few seconds, with smooth turns."""
    psi = np.zeros_like(t)
    start = rng.uniform(*every) * 0.6
    while start < t[-1]:
        turn = np.deg2rad(rng.uniform(*angle)) * rng.choice([-1.0, 1.0])
        u = np.clip((t - start) / duration, 0.0, 1.0)
        psi += turn * (0.5 - 0.5 * np.cos(np.pi * u))
        start += duration + rng.uniform(*every)
    return psi


def synthesize(style: str = "walk", *, seed: int = 0, n_frames: int = 300, fps: float = 60.0,
               stature: float = 1.75) -> Motion:
    """Generate a seeded synthetic motion.

    Parameters
    ----------
    style : {"walk", "walk-turns", "happy-walk", "dance"}
    seed : int
        Seeds body proportions, speed, cadence, phase and every random choice.
    n_frames : int
        Number of frames T.
    fps : float
        Frame rate (Hz); default 60 as in the paper.
    stature : float
        Nominal body height in metres (each segment then varies ±5% with the seed).

    Returns
    -------
    Motion
        positions (T, 16, 3) in metres, Y up; ``meta`` records speed (m/s), cadence (steps/s),
        segment lengths (m) and the style.
    """
    if style not in STYLES:
        raise BiomotionError(f"unknown motion style {style!r}; choose one of {', '.join(STYLES)} or give a file")
    if n_frames < 2:
        raise BiomotionError(f"need at least 2 frames, got {n_frames}")
    if not (fps > 0 and stature > 0):
        raise BiomotionError("fps and stature must be positive")
    rng = np.random.default_rng(seed)
    seg = {k: v * stature * (1 + rng.uniform(-0.05, 0.05)) for k, v in _SEGMENTS.items()}
    leg = seg["thigh"] + seg["shank"]
    t = np.arange(n_frames) / fps
    T = n_frames
    zeros = np.zeros(T)
    deg = np.deg2rad

    dance = style == "dance"
    happy = style == "happy-walk"
    if dance:
        cadence = rng.uniform(1.6, 2.4)
        speed = rng.uniform(0.0, 0.4)
    else:
        cadence = rng.uniform(1.65, 2.05) * (1.05 if happy else 1.0)
        step = rng.uniform(0.38, 0.44) * stature * (1.05 if happy else 1.0)
        speed = cadence * step
    phase0 = rng.uniform(0, 2 * np.pi)
    phi = 2 * np.pi * (cadence / 2) * t + phase0  # stride phase (left leg)

    # Heading and the ground path of the pelvis.
    if style == "walk-turns":
        heading = _heading_with_turns(rng, t, every=(2.0, 4.0), angle=(30, 120), duration=1.2)
    elif dance:
        heading = _heading_with_turns(rng, t, every=(1.0, 2.5), angle=(45, 180), duration=0.6)
        heading += 0.3 * _random_signal(rng, t, n=3, fmin=0.2, fmax=0.8)
    else:
        heading = np.full(T, rng.uniform(-0.05, 0.05))
    fwd = np.stack([np.cos(heading), zeros, -np.sin(heading)], -1)
    if dance:
        # Wandering around a small area rather than walking a line.
        vel = speed * np.stack([_random_signal(rng, t, n=3, fmin=0.1, fmax=0.5), zeros,
                                _random_signal(rng, t, n=3, fmin=0.1, fmax=0.5)], -1)
    else:
        vel = speed * fwd
    path = np.concatenate([np.zeros((1, 3)), np.cumsum((vel[1:] + vel[:-1]) / 2, 0) / fps], 0)

    # Joint angles (radians) per side: s=+1 right, s=-1 left; the right leg is half a stride later.
    amp_hip = np.arcsin(np.clip(step / (2 * leg), 0, 0.9)) if not dance else deg(25)
    arm_swing = deg(rng.uniform(28, 36) if happy else rng.uniform(12, 18))
    elbow0 = deg(30 if happy else 15)
    angles = {}
    for side, ph in ((-1.0, phi), (1.0, phi + np.pi)):
        if dance:
            hip = deg(10) + amp_hip * _random_signal(rng, t, n=4, fmin=0.3, fmax=1.8)
            knee = deg(35) + deg(35) * _random_signal(rng, t, n=4, fmin=0.3, fmax=1.8)
            hip_abd = deg(8) + deg(10) * _random_signal(rng, t, n=3, fmin=0.2, fmax=1.2)
            ankle = deg(10) * _random_signal(rng, t, n=3, fmin=0.3, fmax=1.5)
            sh = deg(40) * _random_signal(rng, t, n=4, fmin=0.3, fmax=2.0)
            sh_abd = deg(45) + deg(45) * _random_signal(rng, t, n=4, fmin=0.2, fmax=1.5)
            elbow = deg(55) + deg(45) * _random_signal(rng, t, n=4, fmin=0.3, fmax=2.0)
        else:
            # Hip: forward at heel strike (ph = 0), back at toe-off; second harmonic for shape.
            hip = deg(4) + amp_hip * (np.cos(ph) + 0.12 * np.cos(2 * ph))
            # Knee: small flexion in stance (ph ~ 0.3 rad), big in swing (peak ph ~ 4.4 rad).
            swing = np.exp(2.2 * (np.cos(ph - 4.35) - 1))
            stance = np.exp(3.0 * (np.cos(ph - 0.5) - 1))
            knee = deg(4) + deg(58) * swing + deg(12) * stance
            ankle = deg(6) * np.cos(ph + 0.6) - deg(10) * np.exp(3.0 * (np.cos(ph - 3.6) - 1))
            hip_abd = deg(2.5) + deg(1.5) * np.cos(ph)
            # Arms swing against the legs of the same side.
            sh = deg(2) - arm_swing * np.cos(ph)
            sh_abd = deg(6) + zeros
            elbow = elbow0 + deg(10 if not happy else 20) * (1 - np.cos(ph)) / 2
        angles[side] = dict(hip=hip, knee=knee, ankle=ankle, hip_abd=hip_abd, sh=sh, sh_abd=sh_abd,
                            elbow=elbow)

    # Pelvis and trunk orientation.
    yaw_amp = deg(rng.uniform(3, 6) * (1.5 if happy else 1.0))
    if dance:
        pelvis_yaw = heading + deg(15) * _random_signal(rng, t, n=3, fmin=0.3, fmax=1.5)
        trunk_yaw = pelvis_yaw + deg(20) * _random_signal(rng, t, n=3, fmin=0.3, fmax=1.5)
        lean = deg(5) + deg(12) * _random_signal(rng, t, n=3, fmin=0.2, fmax=1.0)
        sway = deg(10) * _random_signal(rng, t, n=3, fmin=0.2, fmax=1.2)
        nod = deg(15) * _random_signal(rng, t, n=3, fmin=0.3, fmax=1.5)
    else:
        pelvis_yaw = heading + yaw_amp * np.sin(phi)
        trunk_yaw = heading - 0.8 * yaw_amp * np.sin(phi)
        lean = deg(rng.uniform(2, 6)) + deg(1.5) * np.cos(2 * phi)
        sway = deg(2.0 * (2.0 if happy else 1.0)) * np.sin(phi)
        nod = deg(4 if happy else 1.5) * np.sin(2 * phi + 0.5)
    r_pelvis = _rot_y(pelvis_yaw)
    r_trunk = _rot_y(trunk_yaw) @ _rot_x(sway) @ _rot_z(-lean)

    pos = {}
    pelvis = path.copy()
    for side, name in ((-1.0, "left"), (1.0, "right")):
        a = angles[side]
        hip = pelvis + _apply(r_pelvis, np.array([0.0, 0.0, side * seg["hip_half"]]))
        knee = hip + seg["thigh"] * _apply(r_pelvis, _limb_dir(a["hip"], a["hip_abd"], side))
        shank_ang = a["hip"] - a["knee"]
        ankle = knee + seg["shank"] * _apply(r_pelvis, _limb_dir(shank_ang, a["hip_abd"], side))
        foot_ang = shank_ang + a["ankle"]
        d_foot = _apply(r_pelvis, np.stack([np.cos(foot_ang), np.sin(foot_ang), zeros], -1))
        n_down = _apply(r_pelvis, np.stack([np.sin(foot_ang), -np.cos(foot_ang), zeros], -1))
        pos[f"{name}_hip"], pos[f"{name}_knee"], pos[f"{name}_ankle"] = hip, knee, ankle
        # the foot marker on the toe base (where every motion-capture source puts its "toe" joint),
        # the soles below still reach the toe tip
        pos[f"{name}_foot"] = ankle + TOE_BASE * seg["foot"] * d_foot + 0.5 * seg["ankle_h"] * n_down
        pos[f"_{name}_toe_sole"] = ankle + seg["foot"] * d_foot + seg["ankle_h"] * n_down
        pos[f"_{name}_heel_sole"] = ankle - seg["heel"] * d_foot + seg["ankle_h"] * n_down

    neck = pelvis + seg["torso"] * _apply(r_trunk, np.array([0.0, 1.0, 0.0]))
    pos["neck"] = neck
    pos["head"] = neck + seg["head"] * _apply(r_trunk @ _rot_z(-nod), np.array([0.15, 1.0, 0.0]) / np.hypot(0.15, 1.0))
    for side, name in ((-1.0, "left"), (1.0, "right")):
        a = angles[side]
        shoulder = neck + _apply(r_trunk, np.array([0.0, -seg["neck_shoulder_drop"], side * seg["shoulder_half"]]))
        elbow = shoulder + seg["upper_arm"] * _apply(r_trunk, _limb_dir(a["sh"], a["sh_abd"], side))
        wrist = elbow + seg["forearm"] * _apply(r_trunk, _limb_dir(a["sh"] + a["elbow"], a["sh_abd"], side))
        pos[f"{name}_shoulder"], pos[f"{name}_elbow"], pos[f"{name}_wrist"] = shoulder, elbow, wrist

    # Ground contact: lift the whole body so the lowest sole point is on the ground.
    soles = np.stack([pos[k][:, 1] for k in pos if k.endswith("_sole")], -1)
    lift = -soles.min(axis=1)
    if happy:
        lift = lift + 0.025 * stature / 1.75 * (1 + np.cos(2 * phi)) / 2
    if dance:
        # Occasional jumps: parabolic flights of 0.25–0.45 s.
        jt = 0.5 + rng.uniform(0.5, 2.0)
        while jt < t[-1]:
            dur = rng.uniform(0.25, 0.45)
            u = (t - jt) / dur
            lift = lift + np.where((u > 0) & (u < 1), 9.81 * dur**2 / 2 * u * (1 - u), 0.0)
            jt += dur + rng.uniform(0.8, 2.5)
    positions = np.stack([pos[p] for p in PARTS], 1)
    positions[:, :, 1] += lift[:, None]
    meta = {"style": style, "seed": seed, "speed_m_s": float(speed), "cadence_steps_s": float(cadence),
            "segments_m": {k: float(v) for k, v in seg.items()}}
    return Motion(positions, float(fps), PARTS, source=f"{style}:seed={seed}", meta=meta)
