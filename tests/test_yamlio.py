"""The bounded YAML reader: YAML 1.2 numbers, bounds on size/depth/aliases/time, clear errors."""

import json
import math
import os

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftop_core.yamlio import (
    YamlFileError,
    YamlLimits,
    parse_yaml,
    read_yaml_file,
    short_repr,
)


def data(text, **limits):
    return parse_yaml(text, "f.yaml", limits=YamlLimits(**limits)).data


def error_of(text, **limits):
    with pytest.raises(YamlFileError) as caught:
        parse_yaml(text, "f.yaml", limits=YamlLimits(**limits))
    message = str(caught.value)
    assert "\n" not in message and message.startswith("f.yaml")
    return message


@pytest.mark.parametrize("text, value", [
    ("1e-3", 1e-3), ("1E3", 1e3), (".5", 0.5), ("-.5", -0.5), ("+2", 2), ("2.", 2.0),
    ("1.5e+3", 1500.0), ("-7", -7), ("0x1F", 31), ("0o17", 15), ("017", 17),
    (".inf", math.inf), ("-.Inf", -math.inf), ("1e999", math.inf), ("true", True),
    ("False", False), ("null", None), ("~", None), ("", None),
    # YAML 1.1 forms that stay text under 1.2 (PyYAML's default reads them otherwise)
    ("yes", "yes"), ("no", "no"), ("on", "on"), ("1_000", "1_000"), ("12:30", "12:30"),
    ("2001-01-01", "2001-01-01"), ("0b101", "0b101"), ("inf", "inf"), ("'1e-3'", "1e-3"),
    ("!!str 5", "5"), ("!!float 3", 3.0), ("!!int -4", -4), ("! 7", "7"),
])
def test_scalars_follow_the_yaml_1_2_core_schema(text, value):
    assert data(f"a: {text}\n") == {"a": value}
    if isinstance(value, float) and not isinstance(value, bool):
        assert type(data(f"a: {text}\n")["a"]) is float


def test_nan_is_a_float():
    assert math.isnan(data("a: .nan\n")["a"])


@pytest.mark.parametrize("text, message", [
    ("a: !!float abc", r"f.yaml:1:4: !!float 'abc' is not a number"),
    ("a: !!int 1.5", r"f.yaml:1:4: !!int '1.5' is not an integer"),
    ("a: !!bool yes", r"!!bool 'yes' is not true or false"),
    ("a: !!binary aGVsbG8=", r"tag 'tag:yaml.org,2002:binary' is not supported"),
    ("a: !!python/object:os.system x", r"is not supported"),
    ("a: !!set {x: null}", r"f.yaml:1:4: tag 'tag:yaml.org,2002:set' is not supported on a"),
    ("a: !local [1]", r"tag '!local' is not supported on a list"),
    ("a: 1" + "0" * 5000, r"f.yaml:1:4: integer with 5001 digits is out of range"),
    ("a: 0x" + "f" * 300, r"out of range"),
])
def test_bad_tags_and_numbers_are_one_line_errors(text, message):
    import re

    assert re.search(message, error_of(text + "\n"))


def test_duplicate_keys_name_the_key_and_both_lines():
    text = "pois:\n  - id: a\n    radius: -5.0\n    radius: 10.0\n"
    assert error_of(text) == ("f.yaml:4:5: duplicate key 'radius' (first at line 3); "
                              "each key may appear once")
    assert "duplicate key 1" in error_of("{1: a, 1: b}\n")


def test_collections_as_keys_are_refused():
    assert "a mapping key must be text or a number, got a list" in error_of("? [1, 2]\n: x\n")


def test_nesting_is_bounded_in_block_and_flow_style_and_through_aliases():
    block = "".join("  " * i + "- \n" for i in range(40))
    assert "nested deeper than 32 levels" in error_of(block, max_depth=32)
    assert "nested deeper than 8 levels" in error_of("[" * 9 + "]" * 9, max_depth=8)
    assert data("[" * 8 + "]" * 8, max_depth=8) == [[[[[[[[]]]]]]]]
    # each alias level is shallow in the text, deep once expanded
    chain = "a0: &a0 [1]\n" + "".join(f"a{i}: &a{i} [*a{i - 1}]\n" for i in range(1, 12))
    assert "with aliases expanded" in error_of(chain, max_depth=10)
    for depth in (1000, 100_000):  # libyaml's own composer would crash the process here
        assert "f.yaml:1:" in error_of("[" * depth + "]" * depth)


def billion_laughs(levels=9):
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def test_alias_expansion_is_bounded_and_recursive_aliases_refused():
    text = billion_laughs()
    assert len(text) < 1700
    message = error_of(text)
    assert "too large: with aliases expanded, more than 1000000 values" in message
    assert len(message) < 200
    small = data(billion_laughs(3))  # 9 + 81 + 729 expanded scalars: fine, shared not copied
    assert small["a2"][0] is small["a1"]
    assert "recursive" in error_of("&a [1, *a]\n")
    assert "refers to no anchor" in error_of("a: *nowhere\n")


def test_size_and_node_count_are_bounded(tmp_path):
    assert "too large: 101 bytes, at most 100" in error_of("a" * 101, max_bytes=100)
    assert "more than 50 values" in error_of("[" + "1, " * 60 + "]", max_nodes=50)
    big = tmp_path / "big.yaml"
    with open(big, "wb") as handle:  # sparse: the size is refused before anything is read
        handle.truncate(10 * 1024**3)
    with pytest.raises(YamlFileError, match=r"big.yaml: too large: 10737418240 bytes"):
        read_yaml_file(big)


def test_reading_time_is_bounded():
    text = "[" + "1, " * 200_000 + "]"
    with pytest.raises(YamlFileError, match=r"reading took longer than 1e-06 s"):
        parse_yaml(text, "f.yaml", limits=YamlLimits(timeout_s=1e-6))


def test_text_encodings(tmp_path):
    assert "f.yaml:2:4: not UTF-8 text (byte 0x89)" in error_of(b"a: 1\nb: \x89PNG\n")
    assert "f.yaml:1:9: binary data (a NUL byte)" in error_of(b"a: [1, 2\x00]\n")
    assert "not valid YAML text: character 0x07" in error_of("a: \x07\n")
    assert data("\ufeffa: 1\n".encode()) == {"a": 1}
    assert data("a: é\n".encode("utf-16")) == {"a": "é"}
    assert data("a: é\n".encode("utf-32")) == {"a": "é"}
    png = tmp_path / "plan.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(YamlFileError, match=r"plan.png:1:1: not UTF-8 text \(byte 0x89\)"):
        read_yaml_file(png)


def test_syntax_errors_name_file_line_and_column_in_one_line():
    message = error_of("a: [1,\n  2\nb: 3\n")
    assert message.startswith("f.yaml:3:") and "not valid YAML" in message
    assert "<unicode string>" not in message and "<byte string>" not in message
    assert "more than one YAML document" in error_of("a: 1\n---\nb: 2\n")


def test_files_that_are_not_regular_files_are_refused(tmp_path):
    with pytest.raises(YamlFileError, match="is a directory"):
        read_yaml_file(tmp_path)
    with pytest.raises(YamlFileError, match="cannot read"):
        read_yaml_file(tmp_path / "missing.yaml")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)  # nobody writes: reading it would block forever
    with pytest.raises(YamlFileError, match="not a regular file"):
        read_yaml_file(fifo)


def test_empty_documents_are_none():
    assert data("") is None and data("# only a comment\n") is None and data("---\n") is None


def test_line_of_points_at_keys_and_items():
    document = parse_yaml("a: 1\nb:\n  - x\n  - {c: 2,\n     d: 3}\n", "f.yaml")
    assert document.line_of(["a"]) == 1
    assert document.line_of(["b", 1]) == 4
    assert document.line_of(["b", 1, "d"]) == 5
    assert document.line_of(["b", 7]) == 2  # not there: the deepest part that is
    assert document.line_of(["zzz"]) is None


def test_short_repr_is_short_for_any_value():
    assert short_repr("p1") == "'p1'"
    for value in ("x" * 10**6, list(range(10**5)), {str(i): [i] * 100 for i in range(1000)},
                  10**5000, [[["deep" * 100]]]):
        assert len(short_repr(value)) <= 80


# printable text that YAML can hold without escapes (libyaml refuses raw control characters,
# and surrogate-pair escapes, which json.dumps writes for characters beyond U+FFFF)
_text = st.text(st.characters(categories=("L", "N", "P", "S", "Zs"), max_codepoint=0xFFFF),
                max_size=12)
_json = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**63)
    | st.floats(allow_nan=False, allow_infinity=False) | _text,
    lambda children: st.lists(children, max_size=4) | st.dictionaries(_text, children,
                                                                       max_size=4),
    max_leaves=30,
)


@settings(max_examples=150, deadline=None)
@given(_json)
def test_json_text_reads_as_json_does(value):
    """JSON is YAML 1.2: any JSON document must read back exactly as json.loads reads it."""
    for text in (json.dumps(value), json.dumps(value, ensure_ascii=False, indent=2)):
        assert parse_yaml(text, "f.json").data == json.loads(text)
