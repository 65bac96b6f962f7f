"""Group definitions: which rig bones each surface group and skeleton segment takes.

The definitions are data, read from a YAML file (default: the package's
``body_models/data/groups.yaml``, which documents the keys). Users add groups
(hands, feet) or merge them by writing their own file.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from body_models.errors import BodyModelError
from body_models.yamlfiles import load_yaml_data, load_yaml_file


GROUP_NAMES = (
    "head", "thorax", "pelvis", "upperarm_l", "upperarm_r", "forearm_l", "forearm_r",
    "thigh_l", "thigh_r", "shank_l", "shank_r",
)
"""The 11 rigid segment groups of the default body (docs/conventions.md)."""
LIMB_GROUPS = tuple(g for g in GROUP_NAMES if g.endswith(("_l", "_r")))
"""The limb groups (left and right pairs)."""


class GroupDefinitionError(BodyModelError):
    """A group definition file is malformed (names the file, key, expected and got)."""


@dataclass(frozen=True)
class GroupDefinitions:
    """Group and segment definitions read from a groups YAML file.

    Attributes
    ----------
    group_names : tuple of str, (G,)
        Surface groups, in file order.
    group_segment : tuple of str, (G,)
        Skeleton segment carrying each group (the group's frame is its frame).
    group_bones : tuple of tuple of str, (G,)
        Rig bones whose vertices each group holds.
    skin_segments : dict of str to tuple of str
        Skeleton segment -> rig bones whose skin weights it sums.
    joint_bones : dict of str to (str, str, str)
        Bone for nearest-bone segmentation -> (from joint, to joint, segment).
    ungrouped_bones : tuple of str
        Joint bones whose vertices get no group (-1).
    derived_joints : dict of str to (str, str, float)
        Joint -> (at, away_from, fraction): ``at + fraction * (at - away_from)``.
    joint_band_mm : float, mm
        Width of the joint bands.
    band_joints : tuple of str
        Joint centres with a band around them (see :func:`body_models.segments.joint_band_mask`).
    min_island_vertices : int
        Group pieces smaller than this are merged into their surroundings.
    source : str
        The file read.
    """

    group_names: tuple[str, ...]
    group_segment: tuple[str, ...]
    group_bones: tuple[tuple[str, ...], ...]
    skin_segments: dict[str, tuple[str, ...]]
    joint_bones: dict[str, tuple[str, str, str]]
    ungrouped_bones: tuple[str, ...]
    derived_joints: dict[str, tuple[str, str, float]]
    joint_band_mm: float
    band_joints: tuple[str, ...]
    min_island_vertices: int
    source: str

    @property
    def required_joints(self) -> tuple[str, ...]:
        """Joints a joint-centre file must give (the ends of the joint bones not derived)."""
        names = []
        for start, end, _ in self.joint_bones.values():
            for name in (start, end):
                if name not in names and name not in self.derived_joints:
                    names.append(name)
        return tuple(names)


def _require(mapping, key, kind, source, where):
    if not isinstance(mapping, dict) or key not in mapping:
        raise GroupDefinitionError(f"{source}: {where}: expected a key {key!r}, got {sorted(mapping) if isinstance(mapping, dict) else type(mapping).__name__}")
    value = mapping[key]
    if kind is list and not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
        raise GroupDefinitionError(f"{source}: {where}.{key}: expected a list of names, got {value!r}")
    if kind is str and not isinstance(value, str):
        raise GroupDefinitionError(f"{source}: {where}.{key}: expected a name, got {value!r}")
    if kind is float and not isinstance(value, (int, float)):
        raise GroupDefinitionError(f"{source}: {where}.{key}: expected a number, got {value!r}")
    return value


def parse_group_definitions(data: dict, source: str = "<groups>") -> GroupDefinitions:
    """Check and convert a parsed groups YAML mapping.

    Parameters
    ----------
    data : dict
        The mapping read from a groups YAML file (see ``body_models/data/groups.yaml``).
    source : str
        Name of the file, for error messages.

    Returns
    -------
    GroupDefinitions

    Raises
    ------
    GroupDefinitionError
        A key is missing or of the wrong type, a group names an unknown segment,
        or a rig bone belongs to two skeleton segments.
    """
    if not isinstance(data, dict):
        raise GroupDefinitionError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    skin = _require(data, "skin_segments", dict, source, "top level")
    if not isinstance(skin, dict) or not skin:
        raise GroupDefinitionError(f"{source}: skin_segments: expected a mapping segment -> rig bones, got {skin!r}")
    skin_segments = {seg: tuple(_require(skin, seg, list, source, "skin_segments")) for seg in skin}
    seen: dict[str, str] = {}
    for seg, bones in skin_segments.items():
        for bone in bones:
            if bone in seen:
                raise GroupDefinitionError(f"{source}: skin_segments: rig bone {bone!r} listed under both {seen[bone]!r} and {seg!r}; expected each bone once")
            seen[bone] = seg
    groups = _require(data, "groups", dict, source, "top level")
    if not isinstance(groups, dict) or not groups:
        raise GroupDefinitionError(f"{source}: groups: expected a mapping group -> {{segment, bones}}, got {groups!r}")
    group_segment, group_bones = [], []
    for name, spec in groups.items():
        segment = _require(spec, "segment", str, source, f"groups.{name}")
        if segment not in skin_segments:
            raise GroupDefinitionError(f"{source}: groups.{name}.segment: expected one of {list(skin_segments)}, got {segment!r}")
        group_segment.append(segment)
        group_bones.append(tuple(_require(spec, "bones", list, source, f"groups.{name}")))
    joint_spec = _require(data, "joint_bones", dict, source, "top level")
    joint_bones = {}
    for name, spec in joint_spec.items():
        segment = _require(spec, "segment", str, source, f"joint_bones.{name}")
        if segment not in skin_segments:
            raise GroupDefinitionError(f"{source}: joint_bones.{name}.segment: expected one of {list(skin_segments)}, got {segment!r}")
        joint_bones[name] = (_require(spec, "from", str, source, f"joint_bones.{name}"), _require(spec, "to", str, source, f"joint_bones.{name}"), segment)
    ungrouped = tuple(data.get("ungrouped_bones", []) or [])
    unknown = [b for b in ungrouped if b not in joint_bones]
    if unknown:
        raise GroupDefinitionError(f"{source}: ungrouped_bones: expected names of joint_bones, got unknown {unknown}")
    derived = {}
    for name, spec in (data.get("derived_joints") or {}).items():
        derived[name] = (_require(spec, "at", str, source, f"derived_joints.{name}"), _require(spec, "away_from", str, source, f"derived_joints.{name}"), float(_require(spec, "fraction", float, source, f"derived_joints.{name}")))
    band = float(_require(data, "joint_band_mm", float, source, "top level"))
    band_joints = tuple(_require(data, "band_joints", list, source, "top level")) if "band_joints" in data else ()
    if band < 0:
        raise GroupDefinitionError(f"{source}: joint_band_mm: expected >= 0, got {band}")
    return GroupDefinitions(
        group_names=tuple(groups),
        group_segment=tuple(group_segment),
        group_bones=tuple(group_bones),
        skin_segments=skin_segments,
        joint_bones=joint_bones,
        ungrouped_bones=ungrouped,
        derived_joints=derived,
        joint_band_mm=band,
        band_joints=band_joints,
        min_island_vertices=int(data.get("min_island_vertices", 0)),
        source=source,
    )


def load_group_definitions(path: str | Path | None = None) -> GroupDefinitions:
    """Read group definitions from a YAML file (default: the package's ``groups.yaml``).

    Parameters
    ----------
    path : str or Path, optional
        A groups YAML file; None reads ``body_models/data/groups.yaml``.

    Returns
    -------
    GroupDefinitions

    Examples
    --------
    >>> definitions = load_group_definitions()
    >>> len(definitions.group_names), definitions.group_names[0]
    (11, 'head')
    """
    syntax = "{source}: expected valid YAML, got a parse error: line {line}: {problem}"
    if path is None:
        source = "body_models/data/groups.yaml"
        text = resources.files("body_models").joinpath("data/groups.yaml").read_text(encoding="utf-8")
        data, _ = load_yaml_data(text, source=source, error=GroupDefinitionError, syntax_message=syntax)
    else:
        source = str(Path(path))
        data, _ = load_yaml_file(path, error=GroupDefinitionError, what="groups YAML file", syntax_message=syntax)
    return parse_group_definitions(data, source)
