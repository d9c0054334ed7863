"""YAML model files read as data, with bounded resources (the one home of PyYAML).

:func:`load` turns YAML text into plain Python values (dicts, lists, strings, numbers) and the
source position of every node, and refuses, *before* anything is expanded or constructed:

* a file larger than :data:`MAX_BYTES`;
* nesting deeper than :data:`MAX_DEPTH` (PyYAML's composer recurses);
* more than :data:`MAX_ALIASES` aliases, a recursive alias, or a document whose aliases would
  expand it to more than :data:`MAX_NODES` nodes (a "billion laughs" file of a few hundred
  bytes otherwise expands to gigabytes in any walk that follows aliases);
* integers longer than :data:`MAX_NUMBER_CHARS` characters;
* duplicate keys in one mapping (YAML says keys are unique; PyYAML keeps the last one
  silently, so ``dynamics: {p: v, p: -p}`` would certify a different model).

Every refusal is a :class:`YamlInputError` with the 1-based line and column of the offending
node; :mod:`stlc.model.schema` turns it into a :class:`~stlc.errors.ModelError` with a caret.
Construction uses PyYAML's ``SafeLoader`` (no Python objects, no tags beyond the YAML core
schema), applied to the already-checked node graph, so positions are collected without
expanding aliases: a node shared through an alias is recorded under the first path that
reaches it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import yaml

MAX_BYTES = 1 << 20          # 1 MiB: a model file is a page of text
MAX_DEPTH = 64
MAX_ALIASES = 100
MAX_NODES = 100_000          # after expanding aliases
MAX_NUMBER_CHARS = 100

_NUMERIC = re.compile(r"[-+]?(0[xo]?)?[0-9_]+(\.[0-9_]*)?([eE][-+]?[0-9]+)?")

KeyPath = tuple[Any, ...]


class YamlInputError(Exception):
    """A YAML file refused as input; ``line``/``column`` are 1-based (None when unknown)."""

    def __init__(self, message: str, line: int | None = None, column: int | None = None,
                 hint: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.line = line
        self.column = column
        self.hint = hint


@dataclass
class Loaded:
    """The values of a YAML document and the position of its nodes by key path."""

    data: Any
    pos: dict[KeyPath, tuple[int, int, str | None]] = field(default_factory=dict)
    key_pos: dict[KeyPath, tuple[int, int]] = field(default_factory=dict)


def _at(mark) -> tuple[int | None, int | None]:
    return (mark.line + 1, mark.column + 1) if mark is not None else (None, None)


def _scan_events(text: str) -> None:
    """Depth, alias count and long numbers, from the event stream (no recursion, no nodes)."""
    depth = 0
    aliases = 0
    for ev in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(ev, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                raise YamlInputError(f"the YAML is nested more than {MAX_DEPTH} levels deep",
                                     *_at(ev.start_mark), hint="a model file is a few levels deep")
        elif isinstance(ev, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
        elif isinstance(ev, yaml.AliasEvent):
            aliases += 1
            if aliases > MAX_ALIASES:
                raise YamlInputError(f"the YAML uses more than {MAX_ALIASES} aliases (*name)",
                                     *_at(ev.start_mark),
                                     hint="write the values out; a model file needs no aliases")
        elif isinstance(ev, yaml.ScalarEvent):
            v = ev.value
            if (ev.style in (None, "") and len(v) > MAX_NUMBER_CHARS
                    and _NUMERIC.fullmatch(v.strip())):
                raise YamlInputError(f"a number of {len(v)} characters is too long",
                                     *_at(ev.start_mark),
                                     hint=f"numbers are double-precision values; write at most "
                                          f"{MAX_NUMBER_CHARS} characters")


def _children(node) -> list:
    if isinstance(node, yaml.MappingNode):
        return [c for kv in node.value for c in kv]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _expanded_size(root) -> int:
    """Nodes of the document with every alias expanded, by a DFS over the node graph (each
    distinct node once); a node reachable from itself is a recursive alias."""
    size: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[Any, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        k = id(node)
        if done:
            on_path.discard(k)
            total = 1 + sum(size[id(c)] for c in _children(node))
            if total > MAX_NODES:
                raise YamlInputError(f"through its aliases the YAML expands to more than "
                                     f"{MAX_NODES:,} nodes", *_at(node.start_mark),
                                     hint="write the values out; a model file needs no aliases")
            size[k] = total
            continue
        if k in size:
            continue
        if k in on_path:
            raise YamlInputError("a recursive alias: this node contains itself", *_at(node.start_mark))
        on_path.add(k)
        stack.append((node, True))
        for c in _children(node):
            if id(c) in on_path:
                raise YamlInputError("a recursive alias: this node contains itself", *_at(c.start_mark))
            if id(c) not in size:
                stack.append((c, False))
    return size[id(root)]


def _key_text(node) -> str:
    return str(node.value) if isinstance(node, yaml.ScalarNode) else f"<{node.id}>"


def _check_duplicates_and_positions(root, out: Loaded) -> None:
    """Duplicate keys are errors; positions by key path (each distinct node once)."""
    seen: set[int] = set()
    stack: list[tuple[KeyPath, Any]] = [((), root)]
    while stack:
        path, node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        out.pos[path] = (node.start_mark.line + 1, node.start_mark.column + 1, getattr(node, "style", None))
        if isinstance(node, yaml.MappingNode):
            first: dict[tuple[str, str], Any] = {}
            for k, v in node.value:
                key = _key_text(k)
                if key == "<<" and k.tag == "tag:yaml.org,2002:merge":
                    continue
                ident = (k.tag, key)
                if ident in first:
                    prev = first[ident]
                    raise YamlInputError(
                        f"duplicate key '{key}' (first at line {prev.start_mark.line + 1})",
                        *_at(k.start_mark), hint="each key may appear once in a mapping")
                first[ident] = k
                out.key_pos[path + (key,)] = (k.start_mark.line + 1, k.start_mark.column + 1)
                stack.append((path + (key,), v))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                stack.append((path + (i,), v))


def load(text: str) -> Loaded:
    """Check and construct one YAML document (see the module docstring).  YAML syntax errors
    are :class:`yaml.YAMLError` as PyYAML raises them; refusals are :class:`YamlInputError`."""
    n = len(text.encode("utf-8", "surrogatepass"))
    if n > MAX_BYTES:
        raise YamlInputError(f"the file has {n:,} bytes; a model file may have at most {MAX_BYTES:,}",
                             hint="is this really a model file?")
    _scan_events(text)
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    out = Loaded(None)
    if root is None:
        return out
    _expanded_size(root)
    _check_duplicates_and_positions(root, out)
    loader = yaml.SafeLoader("")
    try:
        out.data = loader.construct_document(root)
    except (ValueError, OverflowError) as exc:
        raise YamlInputError(f"a value cannot be read: {exc}") from None
    finally:
        loader.dispose()
    return out


def safe_values(text: str) -> Any:
    """Only the values of :func:`load` (for trusted, packaged files as well as user files)."""
    return load(text).data


YAMLError = yaml.YAMLError
