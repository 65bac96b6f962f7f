"""The one YAML layer: loading with line marks, duplicate keys refused, typed readers, the writer."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from body_models.yamlfiles import (
    Flow, FlowMapping, Scalar, YamlFileError, YamlReader, dump_yaml, key_node_at, line_of, load_yaml,
    load_yaml_data, node_at,
)


class MyError(ValueError):
    pass


@pytest.mark.parametrize("text, message", [
    ("a: 1\nb: 2\na: 3\n", r"^f\.yaml line 3: a: duplicate key 'a' \(first on line 1\)$"),
    ("groups:\n  thigh_l: [a, b, c]\n  shank_l: [d]\n  thigh_l: [e]\n",
     r"^f\.yaml line 4: groups\.thigh_l: duplicate key 'thigh_l' \(first on line 2\)$"),
    ("markers:\n- name: A\n  group: g\n  name: B\n",
     r"^f\.yaml line 4: markers\[0\]\.name: duplicate key 'name' \(first on line 2\)$"),
    ("{x: 1, x: 1}\n", r"^f\.yaml line 1: x: duplicate key 'x' \(first on line 1\)$"),
])
def test_duplicate_keys_are_refused_with_file_line_and_key(text, message):
    with pytest.raises(MyError, match=message):
        load_yaml(text, source="f.yaml", error=MyError)


def test_merge_keys_and_distinct_keys_are_not_duplicates():
    data, _ = load_yaml_data("base: &b {x: 1}\nuse:\n  <<: *b\n  y: 2\n1: a\n'1': b\n", source="f")
    assert data["use"] == {"x": 1, "y": 2} and data[1] == "a" and data["1"] == "b"


def test_syntax_errors_name_file_and_line_in_the_callers_words():
    with pytest.raises(YamlFileError, match=r"^f\.yaml line 3: YAML syntax error: "):
        load_yaml("a: 1\nb: [1, 2\nc: 3\n", source="f.yaml")
    with pytest.raises(MyError, match=r"^f\.yaml: not YAML at line 2 "):
        load_yaml("a: 1\n  b: 2\n", source="f.yaml", error=MyError, syntax_message="{source}: not YAML at line {line} ({problem})")


def test_empty_document_is_none():
    assert load_yaml("", source="f") is None
    assert load_yaml_data("# nothing\n", source="f") == (None, None)


def test_node_lookups_give_lines():
    root = load_yaml("a:\n  b: [1, 2]\n  c: {d: x}\n", source="f")
    assert line_of(node_at(root, "a", "c", "d")) == 3
    assert line_of(key_node_at(root, "a", "c")) == 3
    assert node_at(root, "a", "b", 5) is None and node_at(root, "zz") is None and key_node_at(None, "a") is None
    assert line_of(None) is None


def _reader_fails(text, call, match):
    root = load_yaml(text, source="r.yaml", error=MyError)
    reader = YamlReader("r.yaml", MyError)
    with pytest.raises(MyError, match=match):
        call(reader, root)


@pytest.mark.parametrize("text, call, match", [
    ("a: 1\n", lambda r, n: r.mapping(n, "", ("a", "b")), r"^r\.yaml line 1: missing field 'b'$"),
    ("a: 1\nc: 2\n", lambda r, n: r.mapping(n, "", ("a",)),
     r"^r\.yaml line 2: c: unknown field \(expected one of \['a'\], or an 'x_' extension\)$"),
    ("- 1\n", lambda r, n: r.mapping(n, "top", ("a",)),
     r"^r\.yaml line 1: top: expected a mapping with fields \['a'\], got a list of 1 items$"),
    ("a: x\n", lambda r, n: r.number(node_at(n, "a"), "a", "a number (mm)"),
     r"^r\.yaml line 1: a: expected a number \(mm\), got str 'x'$"),
    ("a: true\n", lambda r, n: r.integer(node_at(n, "a"), "a"), r"^r\.yaml line 1: a: expected an integer, got bool True$"),
    ("\na: [1, 2]\n", lambda r, n: r.vector(node_at(n, "a"), "a", "3 numbers (mm)"),
     r"^r\.yaml line 2: a: expected 3 numbers \(mm\) \[x, y, z\], got a list of 2 items$"),
    ("a: [1, 2, q]\n", lambda r, n: r.vector(node_at(n, "a"), "a"), r"^r\.yaml line 1: a\[2\]: expected a number, got str 'q'$"),
    ("a: [x, '', z]\n", lambda r, n: r.names(node_at(n, "a"), "a"), r"^r\.yaml line 1: a\[1\]: expected a non-empty string, got str ''$"),
    ("a: {b: 1}\n", lambda r, n: r.names(node_at(n, "a"), "a", "marker names"),
     r"^r\.yaml line 1: a: expected a list of marker names, got a mapping$"),
    ("a: null\n", lambda r, n: r.string(node_at(n, "a"), "a"), r"^r\.yaml line 1: a: expected a non-empty string, got nothing \(null\)$"),
])
def test_typed_readers_name_file_line_expected_and_got(text, call, match):
    _reader_fails(text, call, match)


def test_typed_readers_return_values():
    root = load_yaml("v: [1, 2.5, -3]\nn: [a, b]\ni: 4\ns: ''\nz: null\n", source="r")
    r = YamlReader("r")
    top = r.mapping(root, "", ("v", "n", "i", "s", "z"))
    assert r.vector(top["v"], "v") == [1.0, 2.5, -3.0]
    assert r.names(top["n"], "n") == ["a", "b"]
    assert r.integer(top["i"], "i") == 4
    assert r.string(top["s"], "s", allow_empty=True) == ""
    assert r.is_null(top["z"], "z") and r.is_null(None, "absent") and not r.is_null(top["i"], "i")


def test_package_readers_refuse_duplicate_keys(tmp_path):
    """Issue 13: a groups YAML or a --per-group file with a key twice was merged silently."""
    from labeler.marker_groups import GroupSpecError, load_groups
    from layoutopt.design import DesignError, read_per_group_file

    g = tmp_path / "g.yaml"
    g.write_text("groups:\n  a: [p, q, r]\n  b: [s, t, u]\n  a: [v, w, x]\n", encoding="utf-8")
    with pytest.raises(GroupSpecError, match=r"g\.yaml line 4: groups\.a: duplicate key 'a' \(first on line 2\)"):
        load_groups(g)
    c = tmp_path / "counts.yaml"
    c.write_text("thigh_l: 4\nshank_l: 3\nthigh_l: 5\n", encoding="utf-8")
    with pytest.raises(DesignError, match=r"counts\.yaml line 3: thigh_l: duplicate key 'thigh_l' \(first on line 1\)"):
        read_per_group_file(c)


def test_writer_styles():
    text = dump_yaml({"a": Flow([1.0, 0.1]), "b": [FlowMapping(name="x", at=Scalar("2.5"))], "c": "l1\nl2",
                      "d": None, "e": []}, header="# h\n")
    assert text == '# h\na: [1.0, 0.1]\nb:\n- {name: x, at: 2.5}\nc: "l1\\nl2"\nd: null\ne: []\n'


_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                     st.floats(allow_nan=False, width=64), st.text(st.characters(blacklist_categories=("Cs",)), max_size=12))
_keys = st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=8)
_docs = st.recursive(_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.lists(inner, max_size=4).map(Flow),
    st.dictionaries(_keys, inner, max_size=4)), max_leaves=12)


def _same(a, b):
    if isinstance(a, float):
        return isinstance(b, float) and (a == b and math.copysign(1, a) == math.copysign(1, b) or (math.isinf(a) and a == b))
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


@settings(max_examples=150, deadline=None)
@given(doc=st.dictionaries(_keys, _docs, max_size=5), allow_unicode=st.booleans())
def test_writer_round_trips_through_the_reader(doc, allow_unicode):
    """Law: reading what dump_yaml wrote gives the same data back (floats bit for bit, key order kept)."""
    data, _ = load_yaml_data(dump_yaml(doc, allow_unicode=allow_unicode), source="rt")
    assert _same(doc, {} if data is None else data)


@settings(max_examples=60, deadline=None)
@given(names=st.lists(st.text(st.characters(blacklist_categories=("Cs", "Cc", "Zl", "Zp")), min_size=1, max_size=6)
                      .filter(lambda s: s.strip() == s and s), min_size=3, max_size=5, unique=True))
def test_markerset_file_round_trips_any_marker_names(names, tmp_path_factory):
    from labeler.markerset import markerset_from_positions
    from labeler.markerset_file import read_markerset, write_markerset

    rng = np.random.default_rng(0)
    ms = markerset_from_positions(names, {"g": names}, rng.normal(0, 100, (len(names), 3)))
    path = tmp_path_factory.mktemp("ms") / "ms.yaml"
    write_markerset(path, ms)
    assert read_markerset(path).names == tuple(names)
