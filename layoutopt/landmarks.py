"""Palpable landmarks of a body, and each marker measured from them as a suit maker measures.

A suit maker places a marker with a tape from something they can feel under
the skin. :func:`palpable_landmarks` finds the usual ones on a body's skin
from its joint centres: a ray from the joint centre in the landmark's
anatomical direction, to where it leaves the skin (the malleoli and the
femoral and humeral epicondyles lateral and medial of the ankle, knee and
elbow; the acromion above the shoulder joint; the greater trochanter lateral
of the hip; the ASIS anterior and lateral of the hip joint; the PSIS behind
the pelvis; C7 behind the base of the neck; the jugular notch in front of it;
the radial and ulnar styloids at the wrist). :func:`marker_measurements`
gives each marker's nearest landmark in the rest pose, the distance and its
up / anterior / lateral parts, and the straight-line (tape) distances to the
other markers of its group.

Directions in the world rest pose: up +Z, anterior -Y, the subject's left +X
(see docs/conventions.md); "lateral" is away from the body's midline on the
marker's side.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from body_models.meshqueries import body_mesh, cast_rays
from body_models.segments import segment_frames

__all__ = ["LANDMARKS", "MarkerMeasurement", "palpable_landmarks", "marker_measurements", "measurement_text"]

_UP, _ANTERIOR, _LEFT = np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0])

LANDMARKS = {
    # name: (joint centre, direction as (up, anterior, lateral) weights; lateral is the side's)
    "lateral malleolus": ("ankle", (0.0, 0.0, 1.0)),
    "medial malleolus": ("ankle", (0.0, 0.0, -1.0)),
    "lateral femoral epicondyle": ("knee", (0.0, 0.0, 1.0)),
    "medial femoral epicondyle": ("knee", (0.0, 0.0, -1.0)),
    "greater trochanter": ("hip", (0.0, 0.0, 1.0)),
    "ASIS": ("hip", (0.35, 1.0, 0.45)),
    "acromion": ("shoulder", (1.0, 0.0, 0.35)),
    "lateral humeral epicondyle": ("elbow", (0.0, 0.0, 1.0)),
    "medial humeral epicondyle": ("elbow", (0.0, 0.0, -1.0)),
    "radial styloid": ("wrist", (0.0, 0.0, 1.0)),
    "ulnar styloid": ("wrist", (0.0, 0.0, -1.0)),
    "C7": ("neck", (0.0, -1.0, 0.0)),
    "jugular notch": ("neck", (-0.3, 1.0, 0.0)),
    "PSIS": ("pelvis", (0.0, -1.0, 0.25)),
}
"""Landmarks: the joint centre their ray starts from and its direction (up, anterior, lateral)."""

_MIDLINE = ("neck",)


@dataclass(frozen=True)
class MarkerMeasurement:
    """A marker measured from its nearest landmark: ``landmark`` (e.g. 'left ASIS'),
    ``distance_mm``, ``up_mm``, ``anterior_mm``, ``lateral_mm`` (its parts; lateral on the
    marker's side), and ``tapes_mm`` {other marker of the group: straight-line distance, mm}."""

    name: str
    landmark: str
    distance_mm: float
    up_mm: float
    anterior_mm: float
    lateral_mm: float
    tapes_mm: dict

    def as_dict(self) -> dict:
        """JSON-ready dictionary."""
        return {"landmark": self.landmark, "distance_mm": self.distance_mm, "up_mm": self.up_mm,
                "anterior_mm": self.anterior_mm, "lateral_mm": self.lateral_mm, "tapes_mm": dict(self.tapes_mm)}


def _lateral(side: str) -> np.ndarray:
    return _LEFT if side == "l" else -_LEFT


def palpable_landmarks(body) -> dict:
    """Landmarks on the body's skin in the rest pose.

    Parameters
    ----------
    body : body_models.mesh.Body

    Returns
    -------
    dict name -> (3,) float64, mm
        ``'left lateral malleolus'``, ``'right ASIS'``, ``'C7'`` ... (midline
        landmarks without a side). A ray that misses the skin gives no entry.

    Examples
    --------
    >>> from body_models.mesh import load_default_body
    >>> marks = palpable_landmarks(load_default_body())
    >>> bool(marks["left lateral malleolus"][0] > marks["left medial malleolus"][0])
    True
    """
    mesh = body_mesh(body)
    jc = dict(zip(body.skeleton.joint_centre_names, np.asarray(body.skeleton.joint_centres, dtype=np.float64)))
    origins, directions, names = [], [], []
    for name, (joint, (w_up, w_ant, w_lat)) in LANDMARKS.items():
        sides = [""] if joint in _MIDLINE or joint == "pelvis" and w_lat == 0 else ["l", "r"]
        for side in sides:
            key = joint if not side or joint == "pelvis" else f"{joint}_{side}"
            if key not in jc:
                continue
            d = w_up * _UP + w_ant * _ANTERIOR + (w_lat * _lateral(side) if side else 0.0)
            origins.append(jc[key])
            directions.append(d / np.linalg.norm(d))
            names.append(f"{'left ' if side == 'l' else 'right ' if side == 'r' else ''}{name}")
    hits, rays, _ = cast_rays(mesh, np.array(origins), np.array(directions), multiple_hits=True)
    out = {}
    for k, name in enumerate(names):
        mine = hits[rays == k]
        if len(mine):
            # the first exit from the skin: the hit nearest the joint centre
            out[name] = mine[np.argmin(np.linalg.norm(mine - origins[k], axis=1))]
    return out


def marker_measurements(layout, body, landmarks: dict | None = None) -> list[MarkerMeasurement]:
    """Each marker measured from its nearest palpable landmark, and its tapes within the group.

    Parameters
    ----------
    layout : Layout
    body : body_models.mesh.Body
        The body the layout was designed on.
    landmarks : dict, optional
        From :func:`palpable_landmarks` (computed when not given).

    Returns
    -------
    list of MarkerMeasurement
        In layout order.
    """
    marks = palpable_landmarks(body) if landmarks is None else landmarks
    names = list(marks)
    pts = np.array([marks[n] for n in names])
    frames = segment_frames(body)
    index = {str(g): i for i, g in enumerate(body.group_names)}
    world = np.array([(frames[index[layout.group_names[g]]] @ np.append(p, 1.0))[:3]
                      for p, g in zip(np.asarray(layout.positions), layout.marker_group)])
    out = []
    for i, name in enumerate(layout.names):
        d = np.linalg.norm(pts - world[i], axis=1)
        k = int(np.argmin(d))
        off = world[i] - pts[k]
        side = "l" if world[i][0] >= 0 else "r"
        gi = layout.marker_group[i]
        tapes = {str(layout.names[j]): round(float(np.linalg.norm(world[j] - world[i])), 1)
                 for j in range(layout.n_markers) if j != i and layout.marker_group[j] == gi}
        out.append(MarkerMeasurement(str(name), names[k], round(float(d[k]), 1), round(float(off @ _UP), 1),
                                     round(float(off @ _ANTERIOR), 1), round(float(off @ _lateral(side)), 1), tapes))
    return out


def measurement_text(m: MarkerMeasurement) -> str:
    """One line for the sheet: the landmark, distance and its parts, then the tapes.

    Examples
    --------
    >>> measurement_text(MarkerMeasurement("A1", "C7", 52.0, 30.0, -12.5, 40.0, {"A2": 101.0}))
    'From C7: 52 mm (30 up, 12 posterior, 40 lateral). Tape to A2 101 mm.'
    """
    def part(v, pos, neg):
        return f"{abs(v):.0f} {pos if v >= 0 else neg}"

    tapes = ", ".join(f"{k} {v:.0f}" for k, v in m.tapes_mm.items())
    text = (f"From {m.landmark}: {m.distance_mm:.0f} mm ({part(m.up_mm, 'up', 'down')}, "
            f"{part(m.anterior_mm, 'anterior', 'posterior')}, {part(m.lateral_mm, 'lateral', 'medial')}).")
    return text + (f" Tape to {tapes} mm." if tapes else "")
