"""Bounded YAML reading: files of any content give data or one clear error naming file and line.

One reader for every YAML file ftop reads (problem files in ``ftop`` and the nodes'
``problem_file`` parameters). It is built on libyaml's C parser (PyYAML's ``CParser``, the
parser of ``yaml.CSafeLoader``), with a composer and constructor of its own so that the
input is bounded before anything large is built:

- size: at most ``max_bytes`` are read; a larger file is refused without reading it all, and
  only regular files are read (a FIFO or a device could block or never end);
- text: UTF-8 (a BOM is allowed; UTF-16/32 with a BOM too, as YAML allows); other bytes are
  refused with their line and column;
- structure: nesting depth and the node count are bounded *with aliases expanded*, so a
  "billion laughs" file is refused at the alias that crosses the bound, and recursive aliases
  are refused; libyaml's own composer recurses in C and would crash the process on deep
  nesting, so it is never used;
- time: an optional ``timeout_s`` bounds the parse (checked every few thousand events);
- one document per file; duplicate mapping keys are refused, naming the key and both lines.

Scalars follow the YAML 1.2 core schema, which reads the numbers people write: ``1e-3``,
``1E3``, ``.5``, ``-.5``, ``+2``, ``0x1F``, ``0o17``, ``.inf``, ``.nan`` (YAML 1.1, PyYAML's
default, reads ``1e-3`` as a string). Booleans are ``true``/``false`` (``yes``, ``no``, ``on``,
``off`` stay text), null is ``null``, ``~`` or nothing. Explicit tags ``!!str``, ``!!int``,
``!!float``, ``!!bool``, ``!!null``, ``!!seq``, ``!!map`` are checked (``!!float abc`` is an
error, not a crash); every other tag is refused. Integers beyond the float range are refused
(they would overflow every computation that uses them). Merge keys (``<<``) are YAML 1.1 only:
here ``<<`` is an ordinary key.

Errors are raised as ``error(message)`` with a caller-chosen exception type; the message is
one line, starts with ``<file>:<line>:<column>:`` where a position applies, and quotes values
through :func:`short_repr` (never a whole large value).
"""

from __future__ import annotations

import math
import os
import re
import reprlib
import stat
import sys
import time
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml._yaml import CParser  # libyaml's parser; PyYAML ships it in its wheels

__all__ = [
    "YamlLimits",
    "YamlDocument",
    "YamlFileError",
    "DEFAULT_LIMITS",
    "read_yaml_file",
    "parse_yaml",
    "short_repr",
    "reads_back_as_string",
]


class YamlFileError(ValueError):
    """A YAML file that cannot be read; the message names the file (and line)."""


#: Deepest nesting any reader may allow (the composer and builder recurse once per level).
MAX_DEPTH = 200


@dataclass(frozen=True)
class YamlLimits:
    """Bounds of one read.

    Attributes:
        max_bytes: largest file accepted, bytes.
        max_depth: deepest nesting of collections (the top-level collection is depth 1),
            aliases expanded.
        max_nodes: most nodes (scalars and collections) with every alias expanded.
        timeout_s: wall-clock bound of the parse, s (None: no bound beyond the others).
    """

    max_bytes: int = 4 * 1024 * 1024
    max_depth: int = 64
    max_nodes: int = 1_000_000
    timeout_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("max_bytes", "max_depth", "max_nodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"YamlLimits.{name} must be >= 1, got {getattr(self, name)}")
        if self.max_depth > MAX_DEPTH:  # the reader recurses once per level
            raise ValueError(f"YamlLimits.max_depth must be <= {MAX_DEPTH}, got {self.max_depth}")
        if self.timeout_s is not None and not self.timeout_s > 0:
            raise ValueError(f"YamlLimits.timeout_s must be > 0 s, got {self.timeout_s}")


DEFAULT_LIMITS = YamlLimits()

_REPR = reprlib.Repr()
_REPR.maxstring = 60
_REPR.maxother = 60
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 6
_REPR.maxlevel = 3
_REPR.maxlong = 40


def short_repr(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to a readable length (about ``limit`` characters), on one line.

    Containers show their first few items and ``...``; long strings and numbers are cut in
    the middle. Safe for any size of value: only what is shown is converted.
    """
    if isinstance(value, int) and value.bit_length() > 3 * limit:
        return f"<integer of about {int(value.bit_length() * math.log10(2)) + 1} digits>"
    if isinstance(value, str) and len(value) <= limit:
        text = repr(value)
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) < 10**limit:
        text = repr(value)
    else:
        text = _REPR.repr(value)
    if len(text) > limit + 10:  # reprlib may still be long (nested containers of long items)
        text = text[: limit // 2] + "..." + text[-(limit // 2):]
    return text


# ----------------------------------------------------------------------------- scalars (1.2 core)

_NULL = re.compile(r"~|null|Null|NULL|")
_TRUE = re.compile(r"true|True|TRUE")
_FALSE = re.compile(r"false|False|FALSE")
_INT_DEC = re.compile(r"[-+]?[0-9]+")
_INT_OCT = re.compile(r"0o[0-7]+")
_INT_HEX = re.compile(r"0x[0-9a-fA-F]+")
_FLOAT = re.compile(r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?")
_INF = re.compile(r"[-+]?\.(?:inf|Inf|INF)")
_NAN = re.compile(r"\.(?:nan|NaN|NAN)")
# every non-string plain scalar of the core schema in one pattern (one match per scalar)
_PLAIN = re.compile(
    "|".join(f"(?P<{name}>{pattern.pattern})" for name, pattern in (
        ("int", _INT_DEC), ("oct", _INT_OCT), ("hex", _INT_HEX), ("float", _FLOAT),
        ("inf", _INF), ("nan", _NAN), ("null", _NULL), ("true", _TRUE), ("false", _FALSE),
    ))
)

_TAG_PREFIX = "tag:yaml.org,2002:"
_STR, _INT, _FLOAT_TAG, _BOOL, _NULL_TAG = (
    _TAG_PREFIX + name for name in ("str", "int", "float", "bool", "null")
)
_SEQ, _MAP = _TAG_PREFIX + "seq", _TAG_PREFIX + "map"
_FLOAT_MAX = sys.float_info.max
_PLAIN_TAGS = {"int": _INT, "oct": _INT, "hex": _INT, "float": _FLOAT_TAG, "inf": _FLOAT_TAG,
               "nan": _FLOAT_TAG, "null": _NULL_TAG, "true": _BOOL, "false": _BOOL}


def _plain_tag(text: str) -> str:
    """Tag of an untagged plain scalar (YAML 1.2 core schema)."""
    match = _PLAIN.fullmatch(text)
    return _STR if match is None else _PLAIN_TAGS[match.lastgroup or ""]


def reads_back_as_string(text: str) -> bool:
    """True if ``text`` written as a plain (unquoted) scalar is read back as this string."""
    return _plain_tag(text) == _STR


def _scalar_value(tag: str, text: str) -> tuple[Any, str | None]:
    """(value, None), or (None, reason) if ``text`` is not a valid ``tag`` scalar."""
    if tag == _STR:
        return text, None
    if tag == _INT:
        sign = -1 if text.startswith("-") else 1
        body = text.lstrip("+-")
        if _INT_HEX.fullmatch(body) or _INT_OCT.fullmatch(body):
            digits, base = body[2:], 16 if body[1] == "x" else 8
        elif body.isdigit() and body.isascii():
            digits, base = body, 10
        else:
            return None, f"!!int {short_repr(text)} is not an integer"
        # more digits than the float range has: refuse before converting (and before the
        # interpreter's own limit on int() of long strings)
        if len(digits.lstrip("0")) > 310:
            return None, f"integer with {len(digits)} digits is out of range (|x| <= 1.8e308)"
        value = sign * int(digits, base)
        if abs(value) > _FLOAT_MAX:
            return None, f"integer {short_repr(value)} is out of range (|x| <= 1.8e308)"
        return value, None
    if tag == _FLOAT_TAG:
        if _INF.fullmatch(text):
            return (-math.inf if text.startswith("-") else math.inf), None
        if _NAN.fullmatch(text):
            return math.nan, None
        if _FLOAT.fullmatch(text) or _INT_DEC.fullmatch(text):
            return float(text), None
        return None, f"!!float {short_repr(text)} is not a number"
    if tag == _BOOL:
        if _TRUE.fullmatch(text):
            return True, None
        if _FALSE.fullmatch(text):
            return False, None
        return None, f"!!bool {short_repr(text)} is not true or false"
    if tag == _NULL_TAG:
        if _NULL.fullmatch(text):
            return None, None
        return None, f"!!null {short_repr(text)} is not null"
    return None, f"tag {short_repr(tag)} is not supported on a scalar"


# ----------------------------------------------------------------------------- the document


class _Node:
    """A composed node: kind 's'calar, 'q' (sequence) or 'm'apping; 1-based line/column."""

    __slots__ = ("kind", "value", "line", "column", "size", "height")

    def __init__(self, kind: str, value: Any, line: int, column: int) -> None:
        self.kind = kind
        self.value = value  # scalar: the Python value; q: [_Node]; m: [(_Node, _Node)]
        self.line = line
        self.column = column
        self.size = 1  # nodes below and including this one, aliases expanded
        self.height = 1  # nesting depth below and including this one, aliases expanded


@dataclass(frozen=True)
class YamlDocument:
    """The data of one YAML file and where each part of it was written.

    Attributes:
        data: the constructed value (dict, list, str, int, float, bool or None).
        source: the file name used in messages.
    """

    data: Any
    source: str
    _root: _Node | None

    def line_of(self, path: Sequence[Hashable]) -> int | None:
        """1-based line of the value at ``path`` (mapping keys and list indices), or None.

        A mapping key in ``path`` matches a key of the file equal to it or whose text is
        equal to it; the line of a mapping entry is the line of its key.
        """
        node, line = self._root, None
        for part in path:
            if node is None:
                return None
            if node.kind == "m":
                for key, value in node.value:
                    if key.kind == "s" and (key.value == part or str(key.value) == str(part)):
                        node, line = value, key.line
                        break
                else:
                    return line
            elif node.kind == "q" and isinstance(part, int) and 0 <= part < len(node.value):
                node = node.value[part]
                line = node.line
            else:
                return line
        return line


class _Frame:
    """A collection being composed: its node, the key awaiting its value (mappings)."""

    __slots__ = ("node", "key", "nodes_before")

    def __init__(self, node: _Node, nodes_before: int) -> None:
        self.node = node
        self.key: _Node | None = None
        self.nodes_before = nodes_before


class _Reader:
    """Composes the events of libyaml's parser into bounded nodes, then builds the data.

    Composition is a loop over events with an explicit stack (no recursion per level), and
    every bound is checked as the events come, so that nothing larger than the limits is ever
    built.
    """

    def __init__(self, text: bytes, source: str, error: type[Exception],
                 limits: YamlLimits) -> None:
        self.parser = CParser(text)
        self.source = source
        self.error = error
        self.limits = limits
        self.raw = text  # UTF-8: libyaml's reader errors give byte offsets into it

    def fail(self, line: int | None, column: int | None, message: str) -> Exception:
        where = self.source
        if line is not None:
            where += f":{line}" + (f":{column}" if column is not None else "")
        return self.error(f"{where}: {message}")

    def _yaml_error(self, failure: yaml.YAMLError) -> Exception:
        if isinstance(failure, yaml.reader.ReaderError):
            line = column = None
            if 0 <= failure.position <= len(self.raw):
                line = self.raw.count(b"\n", 0, failure.position) + 1
                column = failure.position - (self.raw.rfind(b"\n", 0, failure.position) + 1) + 1
            what = (f"character {failure.character:#04x}" if isinstance(failure.character, int)
                    else "a character")
            return self.fail(line, column, f"not valid YAML text: {what}: {failure.reason}")
        if isinstance(failure, yaml.MarkedYAMLError):
            mark = failure.problem_mark or failure.context_mark
            problem = " ".join(str(failure.problem or "syntax error").split())
            context = ""
            if failure.context and failure.context_mark is not None \
                    and failure.context_mark is not mark:
                context = (f" ({' '.join(str(failure.context).split())}, "
                           f"line {failure.context_mark.line + 1})")
            message = f"not valid YAML: {problem}{context}"
            if mark is None:
                return self.fail(None, None, message)
            return self.fail(mark.line + 1, mark.column + 1, message)
        return self.fail(None, None, f"not valid YAML: {' '.join(str(failure).split())}")

    def compose(self) -> _Node | None:
        """The root node of the single document (None for an empty stream)."""
        try:
            return self._compose()
        except yaml.YAMLError as failure:
            raise self._yaml_error(failure) from None

    def _compose(self) -> _Node | None:  # noqa: C901 - one loop over the event kinds
        get_event = self.parser.get_event
        limits = self.limits
        max_nodes, max_depth = limits.max_nodes, limits.max_depth
        deadline = None if limits.timeout_s is None else time.monotonic() + limits.timeout_s
        anchors: dict[str, _Node] = {}
        stack: list[_Frame] = []
        root: _Node | None = None
        nodes = 0
        events = 0
        get_event()  # stream start
        event = get_event()
        if type(event) is yaml.StreamEndEvent:
            return None
        while True:  # the document's events, from the document start to its end
            event = get_event()
            kind = type(event)
            events += 1
            if deadline is not None and events % 2048 == 0 and time.monotonic() > deadline:
                raise self.fail(event.start_mark.line + 1, None,
                                f"reading took longer than {limits.timeout_s:g} s; refused")
            if kind is yaml.DocumentEndEvent:
                break
            if kind is yaml.SequenceEndEvent or kind is yaml.MappingEndEvent:
                frame = stack.pop()
                node = frame.node
                node.size = nodes - frame.nodes_before
                if stack:
                    parent = stack[-1].node
                    if node.height + 1 > parent.height:
                        parent.height = node.height + 1
                continue
            mark = event.start_mark
            depth = len(stack) + 1
            if kind is yaml.ScalarEvent:
                node = self._scalar(event, mark)
                nodes += 1
                if nodes > max_nodes:
                    raise self._too_many(mark, False)
            elif kind is yaml.AliasEvent:
                node = anchors.get(event.anchor)
                if node is None:
                    raise self.fail(mark.line + 1, mark.column + 1,
                                    f"alias *{short_repr(event.anchor)[1:-1]} refers to no "
                                    "anchor before it")
                if any(frame.node is node for frame in stack):
                    raise self.fail(mark.line + 1, mark.column + 1,
                                    f"alias *{short_repr(event.anchor)[1:-1]} refers to a "
                                    "collection that contains it (recursive); refused")
                nodes += node.size
                if nodes > max_nodes:
                    raise self._too_many(mark, True)
                if depth + node.height - 1 > max_depth:
                    raise self._too_deep(mark, True)
            elif kind is yaml.SequenceStartEvent or kind is yaml.MappingStartEvent:
                sequence = kind is yaml.SequenceStartEvent
                tag = event.tag
                if tag is not None and tag != "!" and tag != (_SEQ if sequence else _MAP):
                    raise self.fail(mark.line + 1, mark.column + 1,
                                    f"tag {short_repr(tag)} is not supported on a "
                                    f"{'list' if sequence else 'mapping'}")
                if depth > max_depth:
                    raise self._too_deep(mark, False)
                node = _Node("q" if sequence else "m", [], mark.line + 1, mark.column + 1)
                nodes += 1
                if nodes > max_nodes:
                    raise self._too_many(mark, False)
            else:  # pragma: no cover - libyaml emits no other event inside a document
                raise self.fail(mark.line + 1, None, f"unexpected YAML {kind.__name__}")
            if kind is not yaml.AliasEvent and event.anchor is not None:
                anchors[event.anchor] = node
            if stack:
                frame = stack[-1]
                parent = frame.node
                if parent.kind == "q":
                    parent.value.append(node)
                elif frame.key is None:
                    frame.key = node
                else:
                    parent.value.append((frame.key, node))
                    frame.key = None
                if kind is not yaml.SequenceStartEvent and kind is not yaml.MappingStartEvent \
                        and node.height + 1 > parent.height:
                    parent.height = node.height + 1
            else:
                root = node
            if kind is yaml.SequenceStartEvent or kind is yaml.MappingStartEvent:
                stack.append(_Frame(node, nodes - 1))
        extra = get_event()
        if type(extra) is not yaml.StreamEndEvent:
            raise self.fail(extra.start_mark.line + 1, None,
                            "more than one YAML document in the file (a second '---'); "
                            "a file holds one document")
        return root

    def _scalar(self, event: Any, mark: Any) -> _Node:
        tag, text = event.tag, event.value
        if tag is None and not event.style:  # plain and untagged: the 1.2 core schema
            match = _PLAIN.fullmatch(text)
            if match is None:
                return _Node("s", text, mark.line + 1, mark.column + 1)
            tag = _PLAIN_TAGS[match.lastgroup or ""]
        elif tag is None or tag == "!":
            tag = _STR
        value, reason = _scalar_value(tag, text)
        if reason is not None:
            raise self.fail(mark.line + 1, mark.column + 1, reason)
        return _Node("s", value, mark.line + 1, mark.column + 1)

    def _too_many(self, mark: Any, alias: bool) -> Exception:
        what = "with aliases expanded, " if alias else ""
        return self.fail(mark.line + 1, mark.column + 1,
                         f"too large: {what}more than {self.limits.max_nodes} values; refused")

    def _too_deep(self, mark: Any, alias: bool) -> Exception:
        what = " with aliases expanded" if alias else ""
        return self.fail(mark.line + 1, mark.column + 1,
                         f"nested deeper than {self.limits.max_depth} levels{what}; refused")

    def build(self, node: _Node, memo: dict[int, Any]) -> Any:
        """The Python value of ``node`` (a node reached twice through aliases: one object)."""
        if node.kind == "s":
            return node.value
        known = memo.get(id(node))
        if known is not None:
            return known
        if node.kind == "q":
            items: list[Any] = []
            memo[id(node)] = items
            for child in node.value:
                items.append(child.value if child.kind == "s" else self.build(child, memo))
            return items
        mapping: dict[Any, Any] = {}
        memo[id(node)] = mapping
        first_line: dict[Any, int] = {}
        for key_node, value_node in node.value:
            if key_node.kind != "s":
                raise self.fail(key_node.line, key_node.column,
                                "a mapping key must be text or a number, got "
                                f"{'a list' if key_node.kind == 'q' else 'a mapping'}")
            key = key_node.value
            if key in first_line:
                raise self.fail(key_node.line, key_node.column,
                                f"duplicate key {short_repr(key)} (first at line "
                                f"{first_line[key]}); each key may appear once")
            first_line[key] = key_node.line
            mapping[key] = (value_node.value if value_node.kind == "s"
                            else self.build(value_node, memo))
        return mapping


def _decode(data: bytes, source: str, error: type[Exception]) -> bytes:
    """The text as UTF-8 bytes without a byte-order mark, or raise naming the bad byte."""
    for bom, codec in ((b"\x00\x00\xfe\xff", "utf-32-be"), (b"\xff\xfe\x00\x00", "utf-32-le"),
                       (b"\xfe\xff", "utf-16-be"), (b"\xff\xfe", "utf-16-le")):
        if data.startswith(bom):
            try:
                text = data[len(bom):].decode(codec)
            except UnicodeDecodeError as failure:
                raise error(f"{source}: not valid {codec.upper()} text (after its byte-order "
                            f"mark) at byte {failure.start + len(bom)}") from None
            try:
                return _decode(text.encode("utf-8"), source, error)
            except UnicodeEncodeError:
                raise error(f"{source}: not valid {codec.upper()} text (a lone surrogate)") \
                    from None
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as failure:
        line = data.count(b"\n", 0, failure.start) + 1
        column = failure.start - (data.rfind(b"\n", 0, failure.start) + 1) + 1
        raise error(f"{source}:{line}:{column}: not UTF-8 text (byte {data[failure.start]:#04x}); "
                    "expected a YAML text file") from None
    nul = data.find(b"\x00")
    if nul >= 0:
        line = data.count(b"\n", 0, nul) + 1
        column = nul - (data.rfind(b"\n", 0, nul) + 1) + 1
        raise error(f"{source}:{line}:{column}: binary data (a NUL byte); expected a YAML "
                    "text file")
    return data[3:] if data.startswith(b"\xef\xbb\xbf") else data


def parse_yaml(
    data: str | bytes, source: str, error: type[Exception] = YamlFileError,
    limits: YamlLimits = DEFAULT_LIMITS,
) -> YamlDocument:
    """Parse YAML text (str, or bytes in UTF-8/16/32) into a :class:`YamlDocument`.

    ``source`` names the text in messages (a file name); every failure raises
    ``error(message)`` with a one-line message. An empty document has ``data`` None.
    """
    if isinstance(data, str):
        try:
            raw = data.encode("utf-8")
        except UnicodeEncodeError as failure:  # lone surrogates
            raise error(f"{source}: not valid text (character {failure.start})") from None
    else:
        raw = data
    if len(raw) > limits.max_bytes:
        raise error(f"{source}: too large: {len(raw)} bytes, at most {limits.max_bytes}")
    text = _decode(raw, source, error)
    reader = _Reader(text, source, error, limits)
    try:
        root = reader.compose()
        value = None if root is None else reader.build(root, {})
    finally:
        reader.parser.dispose()
    return YamlDocument(data=value, source=source, _root=root)


def _read_bounded(file: Path, limit: int, error: type[Exception]) -> bytes:
    """At most ``limit`` bytes of a regular file, or raise (never blocks on a FIFO)."""
    try:
        descriptor = os.open(file, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)
                             | getattr(os, "O_CLOEXEC", 0))
    except OSError as failure:
        raise error(f"{file}: cannot read: {failure.strerror or failure}") from None
    try:
        info = os.fstat(descriptor)
        if stat.S_ISDIR(info.st_mode):
            raise error(f"{file}: is a directory, not a file")
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{file}: not a regular file (a pipe or a device?); give a file")
        if info.st_size > limit:
            raise error(f"{file}: too large: {info.st_size} bytes, at most {limit}")
        chunks, total = [], 0
        while total <= limit:
            chunk = os.read(descriptor, min(1 << 20, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > limit:
            raise error(f"{file}: too large: more than {limit} bytes")
        return b"".join(chunks)
    except OSError as failure:
        raise error(f"{file}: cannot read: {failure.strerror or failure}") from None
    finally:
        os.close(descriptor)


def read_yaml_file(
    path: str | Path, error: type[Exception] = YamlFileError,
    limits: YamlLimits = DEFAULT_LIMITS,
) -> YamlDocument:
    """Read and parse a YAML file within ``limits``; failures raise ``error("<file>...: ...")``.

    See the module docstring for what is accepted. An empty file gives ``data`` None.
    """
    file = Path(path)
    return parse_yaml(_read_bounded(file, limits.max_bytes, error), str(file), error, limits)
