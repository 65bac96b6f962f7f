"""Marker groups of real marker sets: presets and groups files.

A groups file says which markers of a trial form each rigid group, and the
parent of a group that has fewer than 3 markers::

    groups:
      head: [LFHD, RFHD, LBHD, RBHD]
      thorax: [C7, T10, CLAV, STRN, RBAC]
      thigh_l: {markers: [LTHI, LKNE], parent: pelvis}

(an optional top-level ``schema: asymmark-groups/1`` is accepted). Presets
ship as such files in ``labeler/data``: ``cmu41`` (CMU 41 markers), ``pig``
(Vicon Plug-in-Gait), ``gait2392`` (OpenSim subject01).

Decisions, shared by the presets:

- a marker on a joint (KNE, ELB, ANK, SHO) belongs to ONE neighbour. It sits
  near the joint's axis, so its distances to both neighbours stay nearly
  constant; it goes where it completes a group of 4 or more markers, since
  a 4th marker tells a group from its mirror image and a triangle cannot
  (left and right feet are mirror triangles). ``cmu41``: SHO thorax, ELB
  forearm, KNE thigh, ANK foot; ``pig``: the same (its foot ANK HEE TOE
  is a rigid triangle); ``gait2392``: the elbow on the upper arm. Each preset
  file gives its reasons and measurements;
- feet (HEE, TOE, MT5) and hands (FIN) are groups of their own with a
  parent (``foot_l`` under ``shank_l``, ``hand_l`` under ``forearm_l``), so
  they are labeled too;
- a label of a trial that is in no group is *not part of the model*: the
  evaluation keeps its points in the data as points the labeler must leave
  unlabeled (ghosts), which is what a real unlabeled capture holds.

Refused, with :class:`GroupSpecError`: a marker in two groups, a group of
fewer than 3 markers without a parent, a parent that is not a group, a
parent cycle, and (given a trial's labels) names the trial does not have.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Mapping, Sequence

import numpy as np

from body_models.files import write_text_atomic
from body_models.yamlfiles import dump_yaml, key_node_at, line_of, load_yaml_data, load_yaml_file
from labeler.errors import LabelerError

__all__ = ["GroupSpec", "GroupSpecError", "PRESETS", "load_groups", "groups_from_mapping", "write_groups"]

_log = logging.getLogger(__name__)

PRESETS = ("cmu41", "gait2392", "pig")
"""Names of the group presets shipped in ``labeler/data``."""

SCHEMA = "asymmark-groups/1"


class GroupSpecError(LabelerError):
    """A groups file or preset is malformed, or does not fit a trial's labels."""


@dataclass(frozen=True, eq=False)
class GroupSpec:
    """Rigid marker groups of a marker set: members and parents.

    Parameters
    ----------
    groups : mapping of str -> tuple of str
        Group name -> its marker names, in file order.
    parents : mapping of str -> str or None
        Group name -> parent group name (None for none).
    source : str
        The preset name or file the spec came from (used in messages).

    Examples
    --------
    >>> spec = groups_from_mapping({"groups": {"a": ["p", "q", "r"], "b": {"markers": ["s"], "parent": "a"}}})
    >>> spec.markers, spec.parents["b"], spec.group_of("s")
    (('p', 'q', 'r', 's'), 'a', 'b')
    """

    groups: Mapping
    parents: Mapping
    source: str = ""

    def __post_init__(self):
        groups = {str(k): tuple(str(m) for m in v) for k, v in dict(self.groups).items()}
        parents = {k: (None if dict(self.parents).get(k) is None else str(dict(self.parents)[k])) for k in groups}
        extra = set(dict(self.parents)) - set(groups)
        if extra:
            raise GroupSpecError(f"{self._where()}parents: expected keys among the groups, got {sorted(extra)}")
        _validate(groups, parents, self._where())
        object.__setattr__(self, "groups", MappingProxyType(groups))
        object.__setattr__(self, "parents", MappingProxyType(parents))
        object.__setattr__(self, "source", str(self.source))

    def _where(self) -> str:
        return f"groups {self.source}: " if self.source else "groups: "

    @property
    def group_names(self) -> tuple:
        """Group names (G,), in file order."""
        return tuple(self.groups)

    @property
    def markers(self) -> tuple:
        """All marker names (M,), group by group in file order."""
        return tuple(m for members in self.groups.values() for m in members)

    @property
    def n_markers(self) -> int:
        """Number of markers M."""
        return len(self.markers)

    def group_of(self, marker: str) -> str:
        """The group of a marker."""
        for g, members in self.groups.items():
            if marker in members:
                return g
        raise GroupSpecError(f"{self._where()}marker {marker!r}: expected a marker of a group, got none")

    def marker_columns(self, labels: Sequence[str]) -> np.ndarray:
        """Index of every marker (in :attr:`markers` order) among a trial's labels.

        A marker matches a label of the same name, or else a label whose part
        after the last ``:`` is its name (``Subject:LFHD``).

        Parameters
        ----------
        labels : (L,) sequence of str

        Returns
        -------
        (M,) int64

        Raises
        ------
        GroupSpecError
            Some markers are not among the labels.

        Examples
        --------
        >>> spec = groups_from_mapping({"groups": {"a": ["p", "q", "r"]}})
        >>> spec.marker_columns(["x", "s1:r", "q", "p"]).tolist()
        [3, 2, 1]
        """
        labels = [str(s) for s in labels]
        exact = {s: i for i, s in enumerate(labels)}
        short: dict[str, int] = {}
        for i, s in enumerate(labels):
            short.setdefault(s.rsplit(":", 1)[-1], i)
        out, unknown = [], []
        for m in self.markers:
            i = exact.get(m, short.get(m))
            if i is None:
                unknown.append(m)
            out.append(-1 if i is None else i)
        if unknown:
            shown = labels if len(labels) <= 60 else labels[:60] + ["..."]
            raise GroupSpecError(
                f"{self._where()}expected marker names found in the trial's labels, got unknown names "
                f"{unknown}; the trial has {shown}"
            )
        return np.asarray(out, dtype=np.int64)

    def as_mapping(self) -> dict:
        """The spec in groups-file form (``{"schema": ..., "groups": {...}}``)."""
        gs = {}
        for g, members in self.groups.items():
            p = self.parents[g]
            gs[g] = list(members) if p is None else {"markers": list(members), "parent": p}
        return {"schema": SCHEMA, "groups": gs}


def _validate(groups: dict, parents: dict, where: str) -> None:
    if not groups:
        raise GroupSpecError(f"{where}expected at least one group, got none")
    owner: dict[str, str] = {}
    for g, members in groups.items():
        if len(members) == 0:
            raise GroupSpecError(f"{where}group {g!r}: expected at least one marker, got none")
        for m in members:
            if m in owner:
                where_else = "twice in it" if owner[m] == g else f"in {owner[m]!r} and {g!r}"
                raise GroupSpecError(f"{where}marker {m!r} is in two groups ({where_else}): expected each marker in one group")
            owner[m] = g
    for g, p in parents.items():
        if p is not None and p not in groups:
            raise GroupSpecError(f"{where}group {g!r}: parent {p!r} is not a group; expected one of {list(groups)}")
        if p == g:
            raise GroupSpecError(f"{where}group {g!r}: expected a parent other than itself, got {p!r}")
        if len(groups[g]) < 3 and p is None:
            raise GroupSpecError(
                f"{where}group {g!r} has {len(groups[g])} marker(s) and no parent: "
                "a group of fewer than 3 markers must name a parent group"
            )
    for g in groups:
        seen, cur = {g}, parents[g]
        while cur is not None:
            if cur in seen:
                raise GroupSpecError(f"{where}parents: expected a tree, got a cycle through {g!r}")
            seen.add(cur)
            cur = parents[cur]


def _mark(node) -> str:
    line = line_of(node)
    return f"line {line}: " if line is not None else ""


def groups_from_mapping(data, *, source: str = "", nodes=None) -> GroupSpec:
    """Build a :class:`GroupSpec` from a parsed groups file (a dict).

    Parameters
    ----------
    data : dict
        ``{"groups": {name: [markers] | {"markers": [...], "parent": name}}}``.
    source : str
        Name used in error messages.
    nodes : yaml.Node, optional
        The composed YAML node of ``data``, so that errors name their line.
    """
    where = f"groups {source}: " if source else "groups: "
    def node_of(*keys):
        return key_node_at(nodes, *keys)

    if not isinstance(data, Mapping) or "groups" not in data:
        got = type(data).__name__ if not isinstance(data, Mapping) else f"keys {sorted(map(str, data))}"
        raise GroupSpecError(f"{where}expected a mapping with a 'groups' key, got {got}")
    schema = data.get("schema", SCHEMA)
    if schema != SCHEMA:
        raise GroupSpecError(f"{where}{_mark(node_of('schema'))}schema: expected {SCHEMA!r}, got {schema!r}")
    extra = set(map(str, data)) - {"groups", "schema"}
    if extra:
        raise GroupSpecError(f"{where}expected only the keys 'schema' and 'groups', got also {sorted(extra)}")
    raw = data["groups"]
    if not isinstance(raw, Mapping):
        raise GroupSpecError(
            f"{where}{_mark(node_of('groups'))}groups: expected a mapping of group name -> markers, "
            f"got {type(raw).__name__}"
        )
    groups, parents = {}, {}
    for g, v in raw.items():
        line = _mark(node_of("groups", g))
        parent = None
        if isinstance(v, Mapping):
            unknown = set(map(str, v)) - {"markers", "parent"}
            if unknown or "markers" not in v:
                raise GroupSpecError(
                    f"{where}{line}group {g!r}: expected {{markers: [...], parent: name}}, got keys {sorted(map(str, v))}"
                )
            parent = v.get("parent")
            v = v["markers"]
        if not isinstance(v, (list, tuple)) or not all(isinstance(m, (str, int, float)) and not isinstance(m, bool) for m in v):
            raise GroupSpecError(f"{where}{line}group {g!r}: expected a list of marker names, got {v!r}")
        groups[str(g)] = [str(m) for m in v]
        parents[str(g)] = None if parent is None else str(parent)
    try:
        return GroupSpec(groups, parents, source)
    except GroupSpecError as exc:
        raise GroupSpecError(_add_line(str(exc), node_of, groups)) from None


def _add_line(msg: str, node_of, groups) -> str:
    """Insert the YAML line of the group a message names, when known."""
    for g in groups:
        if f"group {g!r}" in msg or f"and {g!r}" in msg:
            line = _mark(node_of("groups", g))
            if line:
                head, sep, rest = msg.partition(": ")
                return f"{head}: {line}{rest}" if sep else f"{line}{msg}"
    return msg


def load_groups(source, *, labels: Sequence[str] | None = None) -> GroupSpec:
    """Load a preset (``cmu41``, ``pig``, ``gait2392``) or a groups YAML file.

    Parameters
    ----------
    source : str, Path or dict
        A preset name, a path to a groups file, or an already parsed mapping.
    labels : (L,) sequence of str, optional
        A trial's labels: every marker of the spec must be among them.

    Returns
    -------
    GroupSpec

    Raises
    ------
    GroupSpecError
        Unknown preset or missing file, malformed file (with its line), a
        marker in two groups, a group of fewer than 3 markers without a
        parent, or names not among ``labels``.

    Examples
    --------
    >>> spec = load_groups("cmu41")
    >>> spec.n_markers, spec.groups["head"]
    (41, ('LFHD', 'RFHD', 'LBHD', 'RBHD'))
    """
    if isinstance(source, Mapping):
        spec = groups_from_mapping(source, source="(mapping)")
    else:
        name = str(source)
        syntax = "groups {source}: line {line}: not valid YAML ({problem})"
        if name in PRESETS:
            text = resources.files("labeler").joinpath("data", f"{name}.yaml").read_text(encoding="utf-8")
            label = f"preset {name!r}"
            data, node = load_yaml_data(text, source=label, error=GroupSpecError, syntax_message=syntax)
        else:
            path = Path(name)
            if not path.is_file():
                raise GroupSpecError(
                    f"groups: expected a preset ({', '.join(PRESETS)}) or a groups YAML file, got {name!r} "
                    "(no such preset or file)"
                )
            label = str(path)
            data, node = load_yaml_file(path, error=GroupSpecError, what="groups YAML file", syntax_message=syntax)
        spec = groups_from_mapping(data, source=label, nodes=node)
    if labels is not None:
        spec.marker_columns(labels)
    return spec


def write_groups(path, spec: GroupSpec) -> None:
    """Write a :class:`GroupSpec` as a groups YAML file (read back by :func:`load_groups`)."""
    text = dump_yaml(spec.as_mapping(), width=80, allow_unicode=False, default_flow_style=None)
    write_text_atomic(path, text, option="groups")
