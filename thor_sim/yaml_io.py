"""The one YAML reader of every file thor-sim reads (sweeps, episode specs, layouts, map
YAMLs, command-line values).

It is :class:`yaml.SafeLoader` (plain data only: no tags that build objects, so a file
cannot run code; libyaml's ``CSafeLoader`` when PyYAML has it) with three refusals, each a one-line :class:`YamlError` naming the file,
the line and the key:

- a key given twice in one mapping (YAML itself keeps the last one silently; a duplicated
  ``resolution`` or ``n_episodes`` would change the run without a word). Keys merged in
  with ``<<: *anchor`` may be overridden, as YAML intends;
- a document larger than :data:`~thor_sim.limits.MAX_YAML_NODES` values once its aliases
  are expanded;
- a file that is not UTF-8 text.

Syntax errors are one line too: ``expected ',' or ']', but got ':' (line 3, column 2)``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, SequenceNode

from thor_sim.data.errors import DataError, fmt_value
from thor_sim.limits import MAX_YAML_NODES

__all__ = [
    "UniqueKeyLoader",
    "YamlError",
    "parse_json",
    "parse_yaml",
    "read_text",
    "read_yaml",
    "yaml_problem",
]

_MERGE_TAG = "tag:yaml.org,2002:merge"


class YamlError(DataError):
    """A YAML file that cannot be read. ``reason`` is one line: the problem and where
    (``duplicate key 'seed' at line 4 (first at line 2; ...)``); ``not_text`` is True when
    the file is not UTF-8 text (the reason then names the first bad byte)."""

    def __init__(self, message: str, *, file: str | None = None, not_text: bool = False) -> None:
        super().__init__(message, file=file)
        self.not_text = not_text


class _Refused(yaml.YAMLError):
    """Raised inside the loader; turned into :class:`YamlError` by :func:`parse_yaml`."""

    def __init__(self, message: str, line: int | None) -> None:
        super().__init__(message)
        self.message = message
        self.line = line


def _expanded_size(node: Node, memo: dict[int, int], limit: int) -> int:
    """Values of ``node`` with every alias expanded (stops counting past ``limit``)."""
    key = id(node)
    if key in memo:
        return memo[key]
    memo[key] = 1  # a recursive alias counts once while it is being counted
    total = 1
    if isinstance(node, SequenceNode):
        children: list[Node] = list(node.value)
    elif isinstance(node, MappingNode):
        children = [n for pair in node.value for n in pair]
    else:
        children = []
    for child in children:
        total += _expanded_size(child, memo, limit)
        if total > limit:
            break
    memo[key] = total
    return total


_SafeLoader: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml: ~5x faster


class UniqueKeyLoader(_SafeLoader):  # type: ignore[misc,valid-type]
    """``yaml.SafeLoader`` refusing duplicate keys and alias-expanded documents larger than
    :data:`~thor_sim.limits.MAX_YAML_NODES` values."""

    def construct_document(self, node: Node) -> Any:
        if _expanded_size(node, {}, MAX_YAML_NODES) > MAX_YAML_NODES:
            raise _Refused(
                f"the document holds more than {MAX_YAML_NODES} values once its aliases are "
                "expanded",
                node.start_mark.line + 1,
            )
        return super().construct_document(node)

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable: the base class refuses it
                    continue
                line = key_node.start_mark.line + 1
                if first is not None:
                    raise _Refused(
                        f"duplicate key {fmt_value(key)} (first at line {first}; YAML would "
                        "keep only the last one)",
                        line,
                    )
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


def yaml_problem(exc: yaml.YAMLError) -> str:
    """One line describing a YAML error and where it is (``... at line 3, column 2``)."""
    if isinstance(exc, _Refused):
        return exc.message if exc.line is None else _at_line(exc.message, exc.line)
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        problem = " ".join(str(exc.problem or exc.context or "syntax error").split())
        if exc.context and exc.problem:
            problem = f"{problem} ({' '.join(exc.context.split())})"
        if mark is not None:
            return f"{problem} at line {mark.line + 1}, column {mark.column + 1}"
        return problem
    return " ".join(str(exc).split())


def _at_line(message: str, line: int) -> str:
    """``duplicate key 'k' (first ...)`` → ``duplicate key 'k' at line 4 (first ...)``."""
    head, sep, tail = message.partition(" (")
    return f"{head} at line {line}{sep}{tail}"


def parse_yaml(text: str, source: str) -> Any:
    """The document of YAML ``text`` read from ``source`` (a file name or e.g. ``--env``);
    :class:`YamlError` (one line: source, problem, line) when it does not parse."""
    try:
        return yaml.load(text, Loader=UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise YamlError(yaml_problem(exc), file=source) from None


def parse_json(text: str, source: str) -> Any:
    """The document of JSON ``text`` from ``source``, duplicate keys refused as in YAML;
    :class:`YamlError` (one line) when it does not parse."""

    def unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in pairs:
            if key in out:
                raise _Refused(f"duplicate key {fmt_value(key)}", None)
            out[key] = value
        return out

    try:
        return json.loads(text, object_pairs_hook=unique)
    except json.JSONDecodeError as exc:
        raise YamlError(
            f"{exc.msg} at line {exc.lineno}, column {exc.colno}", file=source
        ) from None
    except _Refused as exc:
        raise YamlError(exc.message, file=source) from None


def read_text(path: str | Path) -> str:
    """A file's UTF-8 text; :class:`YamlError` naming the file and the first bad byte."""
    path = Path(path)
    data = path.read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise YamlError(
            f"not a UTF-8 text file (byte 0x{data[exc.start]:02x} at offset {exc.start})",
            file=str(path),
            not_text=True,
        ) from None


def read_yaml(path: str | Path) -> Any:
    """The document of the YAML file ``path`` (see :func:`parse_yaml` and :func:`read_text`)."""
    return parse_yaml(read_text(path), str(path))
