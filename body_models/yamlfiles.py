"""The one reading and writing layer for the project's YAML files.

Every YAML file the three packages read is opened by :func:`read_yaml_text`
(through :func:`load_yaml_file`, or directly by a reader that walks the nodes
alone, the layout's), goes through :func:`load_yaml`
(PyYAML's safe composer, so each value keeps its line) and, for fields,
:class:`YamlReader` (typed readers for mappings, lists, names, numbers and
vectors). Every YAML file they write is produced by :func:`dump_yaml` and
written with :mod:`body_models.files` (atomic and checked).

Errors. The layer raises the error class its caller passes (``error=``), so
each package keeps its own (``LayoutFileError``, ``MarkerSetFileError``,
``GroupSpecError``, ...); by default :class:`YamlFileError`. Every message
starts with the file (``source``) and the line::

    layout.yaml line 12: markers[3].group: expected a non-empty string, got int 3

Duplicate keys, which PyYAML silently merges (the last one wins), are refused
for every file: ``groups.yaml line 7: groups.thigh_l: duplicate key 'thigh_l'
(first on line 3)``.

Examples
--------
>>> root = load_yaml("a: 1\\nb: [1, 2, 3]\\n", source="x.yaml")
>>> r = YamlReader("x.yaml")
>>> top = r.mapping(root, "", ("a", "b"))
>>> r.number(top["a"], "a"), r.vector(top["b"], "b")
(1.0, [1.0, 2.0, 3.0])
>>> load_yaml("a: 1\\na: 2\\n", source="x.yaml")
Traceback (most recent call last):
...
body_models.yamlfiles.YamlFileError: x.yaml line 2: a: duplicate key 'a' (first on line 1)
>>> print(dump_yaml({"name": "x", "at": Flow([1.0, 2.5])}), end="")
name: x
at: [1.0, 2.5]
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from body_models.errors import BodyModelError

__all__ = [
    "Flow",
    "FlowMapping",
    "YamlFileError",
    "Scalar",
    "YamlReader",
    "dump_yaml",
    "line_of",
    "load_yaml",
    "key_node_at",
    "load_yaml_data",
    "load_yaml_file",
    "read_yaml_text",
    "node_at",
    "node_data",
]

SYNTAX_MESSAGE = "{source} line {line}: YAML syntax error: {problem}"
"""Default message of a YAML syntax error (fields ``source``, ``line``, ``problem``)."""


class YamlFileError(BodyModelError):
    """A YAML file is malformed (the default error class of this layer)."""


# --------------------------------------------------------------------------- loading


def line_of(node) -> int | None:
    """1-based line where a YAML node starts, or None (no node)."""
    mark = getattr(node, "start_mark", None)
    return None if mark is None else mark.line + 1


def _construct(node) -> Any:
    return yaml.SafeLoader("").construct_document(node)


def _key_value(key_node, constructor) -> Any:
    if not isinstance(key_node, yaml.ScalarNode):
        return None  # a mapping or list as key: left to the readers
    if key_node.tag == "tag:yaml.org,2002:str":
        return key_node.value
    try:
        return constructor.construct_object(key_node)
    except yaml.YAMLError:
        return key_node.value


def _check_duplicates(root, source: str, error) -> None:
    """Refuse a mapping that gives the same key twice, anywhere in the tree."""
    stack = [(root, "")]
    seen_nodes = set()
    constructor = yaml.SafeLoader("")
    while stack:
        node, path = stack.pop()
        if id(node) in seen_nodes:  # aliases may share nodes
            continue
        seen_nodes.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first: dict = {}
            for key_node, value_node in node.value:
                key = _key_value(key_node, constructor)
                sub = f"{path}.{key}" if path else str(key)
                if key is not None and not (key_node.tag == "tag:yaml.org,2002:merge"):
                    try:
                        hash(key)
                    except TypeError:
                        key = repr(key)
                    if key in first:
                        raise error(f"{source} line {line_of(key_node)}: {sub}: duplicate key {key!r} "
                                    f"(first on line {first[key]})")
                    first[key] = line_of(key_node)
                stack.append((value_node, sub))
        elif isinstance(node, yaml.SequenceNode):
            for k, item in enumerate(node.value):
                stack.append((item, f"{path}[{k}]"))


def load_yaml(text: str, *, source: str, error=YamlFileError, syntax_message: str = SYNTAX_MESSAGE):
    """Compose YAML text into a node tree (safe: plain data only), duplicate keys refused.

    Parameters
    ----------
    text : str
        The YAML document.
    source : str
        Name of the file in error messages.
    error : type of Exception
        Class raised on a syntax error or a duplicate key (the caller's own,
        e.g. ``LayoutFileError``); default :class:`YamlFileError`.
    syntax_message : str
        Format of a syntax error, with fields ``source``, ``line`` and
        ``problem`` (default ``"{source} line {line}: YAML syntax error: {problem}"``).

    Returns
    -------
    yaml.Node or None
        The root node (None for an empty document). Every node has
        ``start_mark`` (see :func:`line_of`).
    """
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 1
        problem = "; ".join(p for p in (exc.context, exc.problem) if p)
        raise error(syntax_message.format(source=source, line=line, problem=problem)) from None
    except yaml.YAMLError as exc:
        raise error(syntax_message.format(source=source, line=1, problem=str(exc))) from None
    if root is not None:
        _check_duplicates(root, source, error)
    return root


def node_data(node, *, source: str = "<string>", error=YamlFileError) -> Any:
    """The Python value of a node (dicts, lists, str, int, float, bool, None, dates)."""
    if node is None:
        return None
    try:
        return _construct(node)
    except yaml.YAMLError as exc:
        raise error(f"{source} line {line_of(node)}: cannot read value: {exc}") from None


def load_yaml_data(text: str, *, source: str, error=YamlFileError, syntax_message: str = SYNTAX_MESSAGE):
    """:func:`load_yaml`, then the document's value: returns ``(data, root_node)``."""
    root = load_yaml(text, source=source, error=error, syntax_message=syntax_message)
    return node_data(root, source=source, error=error), root


def load_yaml_file(path, *, error=YamlFileError, what: str = "YAML file", syntax_message: str = SYNTAX_MESSAGE):
    """Read a YAML file: :func:`load_yaml_data` of its text, returns ``(data, root_node)``.

    Parameters
    ----------
    path : str or Path
        The file; its name is the ``source`` of every message.
    error : type of Exception
        The caller's error class, raised when the file cannot be read (also
        on a syntax error or a duplicate key).
    what : str
        What the file should be, for the message of an unreadable file:
        ``"PATH: expected a readable {what}, got No such file or directory"``.
    syntax_message : str
        As for :func:`load_yaml`.

    Examples
    --------
    >>> load_yaml_file("absent.yaml", what="groups YAML file")
    Traceback (most recent call last):
    ...
    body_models.yamlfiles.YamlFileError: absent.yaml: expected a readable groups YAML file, got No such file or directory
    """
    text = read_yaml_text(path, error=error, what=what)
    return load_yaml_data(text, source=str(path), error=error, syntax_message=syntax_message)


def read_yaml_text(path, *, error=YamlFileError, what: str = "YAML file") -> str:
    """The text of a YAML file (UTF-8), or ``error("PATH: expected a readable WHAT, got REASON")``.

    How :func:`load_yaml_file` reads a file; a reader that walks the nodes
    alone (:func:`load_yaml` of the text, no plain data) calls it directly.

    >>> read_yaml_text("absent.yaml", what="layout file")
    Traceback (most recent call last):
    ...
    body_models.yamlfiles.YamlFileError: absent.yaml: expected a readable layout file, got No such file or directory
    """
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except IsADirectoryError:
        raise error(f"{path}: expected a readable {what}, got a directory") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: expected a readable {what}, got {getattr(exc, 'strerror', None) or exc}") from None


def node_at(root, *keys):
    """The value node at a path of mapping keys and list indices, or None when absent.

    >>> line_of(node_at(load_yaml("a:\\n  b: [1, 2]\\n", source="x"), "a", "b", 1))
    2
    """
    node = root
    for k in keys:
        items = getattr(node, "value", None)
        if not isinstance(items, list):
            return None
        if isinstance(node, yaml.SequenceNode):
            if not isinstance(k, int) or not 0 <= k < len(items):
                return None
            node = items[k]
            continue
        for key_node, value_node in items:
            if getattr(key_node, "value", None) == str(k):
                node = value_node
                break
        else:
            return None
    return node


def key_node_at(root, *keys):
    """The key node of the last key of a path of mapping keys, or None (its line is the key's)."""
    if not keys:
        return None
    parent = node_at(root, *keys[:-1])
    if not isinstance(parent, yaml.MappingNode):
        return None
    for key_node, _ in parent.value:
        if getattr(key_node, "value", None) == str(keys[-1]):
            return key_node
    return None


# --------------------------------------------------------------------------- typed readers


class YamlReader:
    """Typed readers over a composed node tree; every error names file, line, field, expected and got.

    Parameters
    ----------
    source : str
        The file name in messages.
    error : type of Exception
        Class raised (default :class:`YamlFileError`).

    A reader takes the node and its field path (``markers[3].group``) and
    returns the Python value or raises ``error("{source} line {n}: {path}:
    expected ..., got ...")``.
    """

    def __init__(self, source: str, error=YamlFileError):
        self.source = source
        self.error = error
        self._constructor = yaml.SafeLoader("")

    def fail(self, node, path: str, message: str):
        """Raise the error at the node's line: ``"{source} line {n}: {path}: {message}"``."""
        line = line_of(node) or 1
        where = f"{path}: " if path else ""
        raise self.error(f"{self.source} line {line}: {where}{message}")

    def value(self, node, path: str):
        """The node's Python value."""
        try:
            return self._constructor.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            self.fail(node, path, f"cannot read value: {exc}")

    def kind(self, node) -> str:
        """What a node holds, in words, for the "got" part of a message."""
        if isinstance(node, yaml.MappingNode):
            return "a mapping"
        if isinstance(node, yaml.SequenceNode):
            return f"a list of {len(node.value)} items"
        v = self.value(node, "")
        return "nothing (null)" if v is None else f"{type(v).__name__} {v!r}"

    def is_null(self, node, path: str) -> bool:
        """True when the node is absent or a YAML null."""
        return node is None or (isinstance(node, yaml.ScalarNode) and self.value(node, path) is None)

    def mapping(self, node, path: str, required=(), optional=(), *, extensions: str | None = "x_") -> dict:
        """A mapping with known fields: ``{key: value node}``.

        Missing ``required`` fields and fields neither required nor optional
        (unless they start with ``extensions``) are refused.
        """
        fields = list(required) + list(optional)
        if not isinstance(node, yaml.MappingNode):
            self.fail(node, path, f"expected a mapping with fields {fields}, got {self.kind(node)}")
        out = {}
        for key_node, value_node in node.value:
            key = self.value(key_node, path)
            sub = f"{path}.{key}" if path else str(key)
            if not isinstance(key, str):
                self.fail(key_node, path, f"expected string keys, got {key!r}")
            if key in out:
                self.fail(key_node, sub, "duplicate field")
            if key not in fields and not (extensions and key.startswith(extensions)):
                ext = f", or an '{extensions}' extension" if extensions else ""
                self.fail(key_node, sub, f"unknown field (expected one of {fields}{ext})")
            out[key] = value_node
        for key in required:
            if key not in out:
                self.fail(node, path, f"missing field '{key}'")
        return out

    def mapping_any(self, node, path: str) -> dict:
        """A mapping of any string keys: ``{key: value node}``."""
        if not isinstance(node, yaml.MappingNode):
            self.fail(node, path, f"expected a mapping, got {self.kind(node)}")
        out = {}
        for key_node, value_node in node.value:
            key = self.value(key_node, path)
            if not isinstance(key, str):
                self.fail(key_node, path, f"expected string keys, got {key!r}")
            if key in out:
                self.fail(key_node, f"{path}.{key}", "duplicate field")
            out[key] = value_node
        return out

    def sequence(self, node, path: str, what: str) -> list:
        """A list: its item nodes."""
        if not isinstance(node, yaml.SequenceNode):
            self.fail(node, path, f"expected a list of {what}, got {self.kind(node)}")
        return list(node.value)

    def string(self, node, path: str, allow_empty: bool = False) -> str:
        """A string (non-empty unless ``allow_empty``)."""
        v = self.value(node, path) if isinstance(node, yaml.ScalarNode) else None
        if not isinstance(v, str) or (not v and not allow_empty):
            self.fail(node, path, f"expected {'a' if allow_empty else 'a non-empty'} string, got {self.kind(node)}")
        return v

    def names(self, node, path: str, what: str = "names") -> list[str]:
        """A list of non-empty strings."""
        return [self.string(item, f"{path}[{k}]") for k, item in enumerate(self.sequence(node, path, what))]

    def number(self, node, path: str, what: str = "a number") -> float:
        """An int or float (not a bool), as float."""
        v = self.value(node, path) if isinstance(node, yaml.ScalarNode) else None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(node, path, f"expected {what}, got {self.kind(node)}")
        return float(v)

    def integer(self, node, path: str, what: str = "an integer") -> int:
        """An int (not a bool)."""
        v = self.value(node, path) if isinstance(node, yaml.ScalarNode) else None
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(node, path, f"expected {what}, got {self.kind(node)}")
        return v

    def vector(self, node, path: str, what: str = "3 numbers", n: int = 3) -> list[float]:
        """A list of ``n`` numbers, as floats."""
        items = node.value if isinstance(node, yaml.SequenceNode) else None
        if items is None or len(items) != n:
            axes = "[x, y, z]" if n == 3 else f"[{n} values]"
            self.fail(node, path, f"expected {what} {axes}, got {self.kind(node)}")
        return [self.number(item, f"{path}[{k}]") for k, item in enumerate(items)]


# --------------------------------------------------------------------------- writing


class Flow(list):
    """A list written in flow style: ``[x, y, z]``."""


class FlowMapping(dict):
    """A mapping written in flow style: ``{name: a, parent: null}``."""


class _Dumper(yaml.SafeDumper):
    pass


_LINE_BREAKS = frozenset("\n\r\x85\u2028\u2029")


def _represent_str(dumper, value: str):
    # PyYAML writes NEL (U+0085) raw in single-quoted scalars and then reads it
    # as a line break; double quotes escape every line break exactly.
    style = '"' if _LINE_BREAKS.intersection(value) else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


class Scalar(str):
    """A number already formatted (e.g. rounded), written as it is, plain: ``12.5``, ``.nan``."""


_Dumper.add_representer(Flow, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True))
_Dumper.add_representer(FlowMapping, lambda d, v: d.represent_mapping("tag:yaml.org,2002:map", v, flow_style=True))
_Dumper.add_representer(Scalar, lambda d, v: d.represent_scalar("tag:yaml.org,2002:float", str(v)))
_Dumper.add_representer(str, _represent_str)


def dump_yaml(doc, *, header: str = "", width: int = 4096, allow_unicode: bool = True,
              default_flow_style: bool | None = False) -> str:
    """The YAML text of plain data: the one writer of the project's YAML files.

    Keys keep their order; floats are written with Python's shortest
    round-trip ``repr`` (so reading gives back the same bits), except
    :class:`Scalar` values, written as given; :class:`Flow` lists and
    :class:`FlowMapping` mappings in flow style; strings holding a line
    break double-quoted. Write the text with
    :func:`body_models.files.write_text_atomic`.

    Parameters
    ----------
    doc : mapping, list or scalar
    header : str
        Text put before the document (comment lines ending with a newline).
    width : int
        Line width before PyYAML folds flow collections and long scalars.
    allow_unicode : bool
        Non-ASCII characters written as they are (else escaped).
    default_flow_style : bool or None
        PyYAML's: False block style everywhere, None flow style for lists and
        mappings holding only scalars.
    """
    return header + yaml.dump(doc, Dumper=_Dumper, sort_keys=False, allow_unicode=allow_unicode, width=width,
                              default_flow_style=default_flow_style)
