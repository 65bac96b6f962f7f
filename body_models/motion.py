"""Motions: frames of joint angles with a root transform, and a synthetic motion library.

A :class:`Motion` holds ``q (T, D)`` in the layout of
``body_models.skeleton.Skeleton.dof_names`` (root translation in mm from the
rest position, then rotations and joint angles in rad relative to the rest
pose) at ``rate_hz``. :func:`synthetic_motion` generates, deterministically for
a seed, ``walk``, ``run``, ``turn`` (in place), ``squat``, ``jump``,
``arm_raise``, ``reach`` and ``rom`` (random poses within the joint limits,
smoothly interpolated). Curves are written as anatomical angles (degrees in
the tables below; see the skeleton's sign conventions) and converted with
``q = angle - skeleton.rest_angles``; every motion is clipped to the joint
limits. The pelvis height follows the leg geometry: each frame the lowest
foot point (ankle or toe joint) is put back at its rest height, and feet that
carry the body do not slide (walk and run move forward at the speed of the
stance foot; the others keep the feet's mean position).

Gait curves are smooth approximations of the normal adult sagittal joint
angles of Winter (Biomechanics and Motor Control of Human Movement, 4th ed.,
2009) and Perry & Burnfield (Gait Analysis, 2nd ed., 2010): hip flexion
about +30 deg at heel strike to -10 deg at 50 % of the cycle, knee flexion
about 15-20 deg in loading response and 60 deg in swing, ankle 10 deg
dorsiflexion late in stance and 15-20 deg plantarflexion at toe off; running
after Novacheck (Gait & Posture 7, 1998): knee about 40 deg in stance and
100 deg in swing.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from body_models.errors import BodyModelError
from body_models import skeleton as _skeleton

logger = logging.getLogger(__name__)

SYNTHETIC_MOTIONS = ("walk", "run", "turn", "squat", "jump", "arm_raise", "reach", "rom")


class MotionError(BodyModelError):
    """Bad input to a motion function (names what was expected and what arrived)."""


@dataclass(frozen=True, eq=False)
class Motion:
    """Frames of joint angles.

    Attributes
    ----------
    name : str
    q : (T, D) float64
        Root translation (mm, from the rest position) and rotation, then joint
        angles (rad), relative to the rest pose, in the order of ``dof_names``.
    rate_hz : float, Hz
        Frame rate.
    dof_names : tuple of str, (D,)
    """

    name: str
    q: np.ndarray
    rate_hz: float
    dof_names: tuple

    def __post_init__(self):
        q = np.array(self.q, dtype=np.float64)
        names = tuple(str(n) for n in self.dof_names)
        if q.ndim != 2 or q.shape[1] != len(names):
            raise MotionError(f"Motion {self.name!r}: expected q of shape (T, {len(names)}), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise MotionError(f"Motion {self.name!r}: expected finite q, got NaN or inf in {int((~np.isfinite(q)).any(axis=1).sum())} frames")
        rate = float(self.rate_hz)
        if not (np.isfinite(rate) and rate > 0):
            raise MotionError(f"Motion {self.name!r}: expected rate_hz > 0, got {self.rate_hz!r}")
        q.setflags(write=False)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "rate_hz", rate)
        object.__setattr__(self, "dof_names", names)

    @property
    def n_frames(self) -> int:
        """T, the number of frames."""
        return len(self.q)

    @property
    def duration_s(self) -> float:
        """Duration in seconds, ``n_frames / rate_hz``."""
        return self.n_frames / self.rate_hz

    @property
    def times_s(self) -> np.ndarray:
        """(T,) float64, s: the time of each frame, from 0."""
        return np.arange(self.n_frames) / self.rate_hz

    def root_transforms(self, skeleton) -> np.ndarray:
        """World-from-pelvis transform of each frame.

        Parameters
        ----------
        skeleton : body_models.skeleton.Skeleton
            The skeleton the motion is for (same ``dof_names``).

        Returns
        -------
        (T, 4, 4) float64, mm
        """
        check_motion_skeleton(self, skeleton)
        q = np.zeros_like(self.q)
        root = np.flatnonzero(np.asarray(skeleton.dof_segment) == 0)
        q[:, root] = self.q[:, root]
        return _skeleton.forward_kinematics(skeleton, q)[:, 0]

    def transforms(self, skeleton) -> np.ndarray:
        """(T, S, 4, 4) float64: world-from-segment of every frame (forward kinematics)."""
        check_motion_skeleton(self, skeleton)
        return _skeleton.forward_kinematics(skeleton, self.q)


def check_motion_skeleton(motion: Motion, skeleton) -> None:
    """Raise :class:`MotionError` unless the motion's DOF are the skeleton's."""
    if tuple(motion.dof_names) != tuple(skeleton.dof_names):
        raise MotionError(f"Motion {motion.name!r}: expected the skeleton's {len(skeleton.dof_names)} dof_names, got {len(motion.dof_names)} different names")


# --------------------------------------------------------------------------- curve helpers


def _bump(phase, centre, width):
    """Periodic Gaussian bump of unit height on the cycle [0, 1)."""
    d = (phase - centre + 0.5) % 1.0 - 0.5
    return np.exp(-0.5 * (d / width) ** 2)


def _ease(times, values, t):
    """Cosine-eased interpolation through keyframes (zero velocity at each, no overshoot)."""
    times = np.asarray(times, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    t = np.clip(t, times[0], times[-1])
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    u = (t - times[k]) / (times[k + 1] - times[k])
    s = 0.5 - 0.5 * np.cos(np.pi * u)
    return values[k] + s[..., None] * (values[k + 1] - values[k]) if values.ndim > 1 else values[k] + s * (values[k + 1] - values[k])


class _Pose:
    """Anatomical angles (deg) and root translation (mm) per frame, converted to q."""

    def __init__(self, skeleton, n_frames):
        self.skeleton = skeleton
        self.angles = np.zeros((n_frames, skeleton.n_dofs))
        self.rotational = np.array([n not in _skeleton._TRANSLATION_DOFS for n in skeleton.dof_names])

    def set(self, name, degrees):
        self.angles[:, self.skeleton.dof_index(name)] = degrees

    def add(self, name, degrees):
        self.angles[:, self.skeleton.dof_index(name)] += degrees

    def both(self, name, left, right=None):
        """Set ``name`` (with ``{s}`` for the side) on both sides."""
        self.set(name.format(s="l"), left)
        self.set(name.format(s="r"), left if right is None else right)

    def q(self):
        q = np.where(self.rotational, np.radians(self.angles) - self.skeleton.rest_angles, self.angles)
        return _skeleton.clip_to_limits(self.skeleton, q)


def _contact_points(skeleton):
    names = list(skeleton.joint_centre_names)
    return [names.index(n) for n in ("ankle_l", "toe_l", "ankle_r", "toe_r")]


_GROUND_SMOOTH_S = 0.02  # range of motion: sigma of the smoothing of the height correction, s


def _ground(skeleton, q, *, anchor_feet: bool, smooth_frames: float = 0.0):
    """Shift the root so the lowest foot point is at its rest height (and, optionally, the feet stay put).

    ``smooth_frames`` > 0: the height correction is smoothed (Gaussian sigma, frames). In a range of
    motion, where the lowest point passes from one foot (or heel, toe) to another, the bare minimum
    has a kink, and the whole body would change its vertical speed at once, by up to 3.5 m/s; the
    feet then dip below the floor for a few frames (13 mm at most over ten 10 s ranges of motion).
    """
    q = q.copy()
    contacts = _contact_points(skeleton)
    points = _skeleton.joint_positions(skeleton, _skeleton.forward_kinematics(skeleton, q))[:, contacts]
    rest = skeleton.joint_centres[contacts]
    tx, ty, tz = (skeleton.dof_index(f"pelvis_t{a}") for a in "xyz")
    lowest = (points[:, :, 2] - rest[:, 2]).min(axis=1)
    if smooth_frames > 0:
        lowest = gaussian_filter1d(lowest, smooth_frames, mode="nearest")
    q[:, tz] -= lowest
    if anchor_feet:
        shift = (points[:, :, :2] - rest[:, :2]).mean(axis=1)
        q[:, tx] -= shift[:, 0]
        q[:, ty] -= shift[:, 1]
    return q


def _walk_forward(skeleton, q, rate_hz, heading, contact=None):
    """Add a constant forward speed equal to the mean backward speed of the stance foot.

    ``contact`` (T, 2) bool marks the frames where each foot is on the floor;
    by default the lower foot is.
    """
    contacts = _contact_points(skeleton)
    points = _skeleton.joint_positions(skeleton, _skeleton.forward_kinematics(skeleton, q))[:, contacts]
    rise = points[:, :, 2] - skeleton.joint_centres[contacts, 2]
    height = rise.reshape(len(q), 2, 2).min(axis=2)  # (T, 2) lowest point of each foot, from rest
    forward = points[:, :, :2] @ heading  # (T, 4) along the heading
    forward = forward.reshape(len(q), 2, 2).mean(axis=2)
    stance = np.argmin(height, axis=1)
    velocity = np.gradient(forward, axis=0) * rate_hz  # (T, 2)
    frames = np.arange(len(q))
    if contact is None:
        speed = -float(np.mean(velocity[frames, stance]))
    else:
        speed = -float(np.mean(velocity[contact]))
    t = np.arange(len(q)) / rate_hz
    q = q.copy()
    q[:, skeleton.dof_index("pelvis_tx")] += max(speed, 0.0) * t * heading[0]
    q[:, skeleton.dof_index("pelvis_ty")] += max(speed, 0.0) * t * heading[1]
    return q


def _jitter(rng, scale=0.1):
    return float(np.clip(1.0 + scale * rng.standard_normal(), 1 - 2.5 * scale, 1 + 2.5 * scale))


# --------------------------------------------------------------------------- the library


def _gait(pose, t, rng, *, run: bool):
    stride_s = (0.72 if run else 1.1) * _jitter(rng, 0.05)
    a = {k: _jitter(rng) for k in ("hip", "knee", "ankle", "arm", "pelvis")}
    phase_l = (t / stride_s + rng.uniform(0, 1)) % 1.0
    for side, phase in (("l", phase_l), ("r", (phase_l + 0.5) % 1.0)):
        if run:
            hip = 10 + 30 * a["hip"] * np.cos(2 * np.pi * (phase - 0.05))
            knee = 20 + 25 * a["knee"] * _bump(phase, 0.2, 0.08) + 85 * a["knee"] * _bump(phase, 0.7, 0.13)
            ankle = 12 * a["ankle"] * _bump(phase, 0.2, 0.07) - 25 * a["ankle"] * _bump(phase, 0.45, 0.07)
            shoulder = -25 * a["arm"] * np.cos(2 * np.pi * (phase - 0.05))
            elbow = 85 + 10 * np.cos(2 * np.pi * (phase - 0.05))
        else:
            hip = 10 + 20 * a["hip"] * np.cos(2 * np.pi * (phase - 0.05))
            knee = 5 + 13 * a["knee"] * _bump(phase, 0.15, 0.07) + 55 * a["knee"] * _bump(phase, 0.72, 0.11)
            ankle = -6 * a["ankle"] * _bump(phase, 0.06, 0.04) + 10 * a["ankle"] * _bump(phase, 0.42, 0.12) - 24 * a["ankle"] * _bump(phase, 0.63, 0.06)
            shoulder = -12 * a["arm"] * np.cos(2 * np.pi * (phase - 0.05))
            elbow = 20 - 8 * np.cos(2 * np.pi * (phase - 0.05))
        pose.set(f"hip_{side}_flexion", hip)
        pose.set(f"knee_{side}_flexion", knee)
        pose.set(f"ankle_{side}_flexion", ankle)
        pose.set(f"shoulder_{side}_flexion", shoulder)
        pose.set(f"elbow_{side}_flexion", elbow)
        pose.set(f"shoulder_{side}_abduction", 8.0)
        pose.set(f"hip_{side}_adduction", 2.0 * np.cos(2 * np.pi * phase))
    cycle = 2 * np.pi * phase_l
    pose.set("pelvis_rotation", -4 * a["pelvis"] * np.cos(cycle))
    pose.set("lumbar_rotation", 3 * a["pelvis"] * np.cos(cycle))
    pose.set("pelvis_list", 3 * a["pelvis"] * np.sin(2 * cycle))
    pose.set("pelvis_tilt", (8 if run else 3) + 2 * np.cos(2 * cycle))
    pose.set("lumbar_flexion", 8.0 if run else 2.0)
    if not run:  # walking: each foot in stance for 60 % of the cycle
        return np.stack([phase_l < 0.6, (phase_l + 0.5) % 1.0 < 0.6], axis=1), None
    # Running: each foot on the floor for 35 % of the cycle, two flight phases of 15 %.
    contact = np.stack([phase_l < 0.35, (phase_l >= 0.5) & (phase_l < 0.85)], axis=1)
    flight = np.clip(np.maximum((phase_l - 0.35) / 0.15, (phase_l - 0.85) / 0.15), 0.0, 1.0)
    flight = np.where(contact.any(axis=1), 0.0, flight)
    return contact, 60.0 * _jitter(rng) * 4.0 * flight * (1.0 - flight)


def _turn(pose, t, duration, rng):
    direction = 1.0 if rng.uniform() < 0.5 else -1.0
    yaw = 170.0 * _jitter(rng, 0.05) * _ease([0, 0.1 * duration, 0.9 * duration, duration], [0, 0, 1, 1], t)
    pose.set("pelvis_rotation", direction * yaw)
    step_s = 0.6 * _jitter(rng, 0.05)
    phase = t / step_s
    moving = _ease([0, 0.08 * duration, 0.9 * duration, duration], [0, 1, 1, 0], t)
    for side, offset in (("l", 0.0), ("r", 0.5)):
        lift = moving * _bump(phase % 1.0, offset + 0.25, 0.12)
        pose.set(f"hip_{side}_flexion", 25 * lift)
        pose.set(f"knee_{side}_flexion", 45 * lift)
        pose.set(f"ankle_{side}_flexion", 5 * lift)
        pose.set(f"shoulder_{side}_abduction", 10.0)
        pose.set(f"elbow_{side}_flexion", 25.0)
    pose.set("neck_rotation", 15 * direction * moving)


def _squat(pose, t, duration, rng):
    n_squats = 2
    period = duration / n_squats
    depth = _jitter(rng, 0.08)
    s = depth * 0.5 * (1 - np.cos(2 * np.pi * t / period))
    s = np.clip(s, 0, 1)
    pose.set("pelvis_tilt", 10 * s)
    pose.set("lumbar_flexion", 20 * s)
    pose.both("hip_{s}_flexion", 85 * s)
    pose.both("hip_{s}_adduction", -8 * s)
    pose.both("knee_{s}_flexion", 118 * s)
    pose.both("ankle_{s}_flexion", 28 * s)
    pose.both("shoulder_{s}_flexion", 80 * s)
    pose.both("shoulder_{s}_abduction", 8.0)
    pose.both("elbow_{s}_flexion", 10.0)


def _jump(pose, t, duration, rng):
    n_jumps = 2
    period = duration / n_jumps
    u = (t % period) / period
    keys = [0.0, 0.15, 0.40, 0.50, 0.65, 0.80, 1.0]
    crouch = _ease(keys, [0, 0, 1, 0, 0, 0.6, 0], u) * _jitter(rng, 0.08)
    plantar = _ease(keys, [0, 0, 0, 1, 0.6, 0, 0], u)
    shoulder = _ease([0.0, 0.15, 0.30, 0.55, 0.65, 0.80, 1.0], [0, 0, -45, 150, 120, 0, 0], u)
    pose.set("pelvis_tilt", 20 * crouch)
    pose.set("lumbar_flexion", 15 * crouch)
    pose.both("hip_{s}_flexion", 75 * crouch)
    pose.both("knee_{s}_flexion", 95 * crouch)
    pose.both("ankle_{s}_flexion", 25 * crouch - 35 * plantar)
    pose.both("shoulder_{s}_flexion", shoulder)
    pose.both("shoulder_{s}_abduction", 8.0)
    pose.both("elbow_{s}_flexion", 15 + 10 * crouch)
    height_mm = 250.0 * _jitter(rng, 0.1)
    flight = np.clip((u - 0.5) / 0.15, 0, 1)
    return height_mm * 4 * flight * (1 - flight)


def _arm_raise(pose, t, duration, rng):
    top = 160.0 * _jitter(rng, 0.05)
    half = duration / 2
    both = _ease([0, 0.1 * half, 0.5 * half, 0.9 * half, half], [0, 0, 1, 0, 0], t)
    left = _ease([half, 1.05 * half, 1.25 * half, 1.45 * half, 2 * half], [0, 0, 1, 0, 0], t)
    right = _ease([half, 1.5 * half, 1.7 * half, 1.9 * half, 2 * half], [0, 0, 1, 0, 0], t)
    pose.both("shoulder_{s}_abduction", 8 + (top - 8) * both)
    pose.set("shoulder_l_flexion", top * left)
    pose.set("shoulder_r_flexion", top * right)
    pose.both("elbow_{s}_flexion", 8.0)
    pose.both("elbow_{s}_pronation", 20 * both)


def _reach(pose, t, duration, rng):
    n = 4
    period = duration / n
    base = {"shoulder_{s}_abduction": 8.0, "elbow_{s}_flexion": 25.0}
    for name, value in base.items():
        pose.both(name, value)
    for k in range(n):
        side = "r" if k % 2 == 0 else "l"
        other = 1 if side == "r" else -1
        w = _ease([k * period, (k + 0.45) * period, (k + 0.55) * period, (k + 1) * period], [0, 1, 1, 0], t)
        flexion = rng.uniform(60, 150)
        abduction = rng.uniform(0, 40)
        lean = rng.uniform(5, 25) if flexion < 100 else rng.uniform(-10, 5)
        pose.add(f"shoulder_{side}_flexion", flexion * w)
        pose.add(f"shoulder_{side}_abduction", abduction * w)
        pose.add(f"elbow_{side}_flexion", -20 * w)
        pose.add(f"shoulder_{side}_rotation", rng.uniform(-20, 20) * w)
        pose.add("lumbar_flexion", lean * w)
        pose.add("lumbar_rotation", 15 * other * w)
        pose.add("neck_rotation", 10 * other * w)


def _rom(skeleton, t, duration, rng):
    key_s = 0.5
    times = np.arange(0, duration + key_s, key_s)
    rotational = np.array([n not in _skeleton._TRANSLATION_DOFS for n in skeleton.dof_names])
    lo, hi = skeleton.dof_limits[:, 0].copy(), skeleton.dof_limits[:, 1].copy()
    root_rot = rotational & (np.asarray(skeleton.dof_segment) == 0)
    spread = np.radians(np.array([45.0, 15.0, 10.0]))  # rotation, tilt, list
    lo[root_rot], hi[root_rot] = -spread, spread
    keys = rng.uniform(lo, hi, size=(len(times), skeleton.n_dofs))
    keys[:, ~rotational] = 0.0
    keys[0] = 0.0  # start at rest
    return _ease(times, keys, t)


def synthetic_motion(name: str, skeleton, *, duration_s: float = 4.0, rate_hz: float = 120.0, rng=None) -> Motion:
    """A synthetic motion for a skeleton, deterministic for a seed.

    Parameters
    ----------
    name : str
        One of ``SYNTHETIC_MOTIONS``: ``walk``, ``run`` (with flight phases), ``turn`` (in place,
        about 170 degrees), ``squat`` (two), ``jump`` (two countermovement
        jumps), ``arm_raise`` (both arms sideways, then each forward),
        ``reach`` (four reaches, alternating arms), ``rom`` (random poses
        within the joint limits every 0.5 s, smoothly interpolated).
    skeleton : body_models.skeleton.Skeleton
    duration_s : float, keyword-only, s
    rate_hz : float, keyword-only, Hz
    rng : numpy.random.Generator, int or None, keyword-only
        Varies amplitudes, phases, stride time and reach targets a little
        (``rom``: the poses).

    Returns
    -------
    Motion
        Within the joint limits.

    Raises
    ------
    MotionError
        Unknown name, or a duration or rate that is not positive.

    Examples
    --------
    >>> skeleton = _skeleton.build_skeleton(_skeleton.demo_joint_centres())
    >>> walk = synthetic_motion("walk", skeleton, duration_s=2.0, rng=0)
    >>> walk.n_frames, walk.rate_hz
    (240, 120.0)
    """
    if name not in SYNTHETIC_MOTIONS:
        raise MotionError(f"synthetic motion: expected one of {list(SYNTHETIC_MOTIONS)}, got {name!r}")
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise MotionError(f"synthetic motion {name!r}: expected duration_s > 0, got {duration_s!r}")
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise MotionError(f"synthetic motion {name!r}: expected rate_hz > 0, got {rate_hz!r}")
    rng = np.random.default_rng(rng)
    n_frames = max(int(round(duration_s * rate_hz)), 1)
    t = np.arange(n_frames) / rate_hz
    pose = _Pose(skeleton, n_frames)
    lift = contact = None
    if name == "rom":
        q = _skeleton.clip_to_limits(skeleton, _rom(skeleton, t, duration_s, rng))
    else:
        if name in ("walk", "run"):
            contact, lift = _gait(pose, t, rng, run=name == "run")
        elif name == "turn":
            _turn(pose, t, duration_s, rng)
        elif name == "squat":
            _squat(pose, t, duration_s, rng)
        elif name == "jump":
            lift = _jump(pose, t, duration_s, rng)
        elif name == "arm_raise":
            _arm_raise(pose, t, duration_s, rng)
        else:
            _reach(pose, t, duration_s, rng)
        q = pose.q()
    q = _ground(skeleton, q, anchor_feet=name not in ("walk", "run"),
                smooth_frames=_GROUND_SMOOTH_S * rate_hz if name == "rom" else 0.0)
    if name in ("walk", "run"):
        anterior = skeleton.rest_transforms[0, :2, 1]
        q = _walk_forward(skeleton, q, rate_hz, anterior / max(np.linalg.norm(anterior), 1e-12), contact)
    if lift is not None:
        q[:, skeleton.dof_index("pelvis_tz")] += lift
    q = _skeleton.clip_to_limits(skeleton, q)
    return Motion(name=name, q=q, rate_hz=float(rate_hz), dof_names=skeleton.dof_names)
