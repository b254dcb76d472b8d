"""YAML data files with line numbers, so that every validation message names file, line and field.

Missions and platforms are YAML. :func:`load_yaml` returns a :class:`YamlDoc` whose ``data`` is plain
Python (dicts, lists, str, int, float, bool, None) and which remembers the line of every node, so a
validator can say ``planar.yaml:12: field regions.A.widths: ...``.
"""

from __future__ import annotations

import ast
import math
import operator
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from spaceval.errors import SpacevalError

Key = str | int

#: limits on what a data file may be: missions and platforms are a few kilobytes; these bound the memory
#: and time a hostile file can take (a "billion laughs" alias bomb, deep nesting, huge numbers)
MAX_BYTES = 1_000_000
MAX_DEPTH = 64  # nesting of mappings and sequences
MAX_ALIASES = 100  # *alias references in one file
MAX_NODES = 50_000  # nodes after expanding aliases (the shipped files have < 1000)
MAX_NUMBER_TEXT = 200  # characters of a number written as an expression ("pi/2")


@dataclass
class YamlDoc:
    """A parsed YAML file: plain ``data`` plus the line (1-based) of each node, keyed by its path."""

    file: str
    data: Any
    lines: dict[tuple[Key, ...], int] = field(default_factory=dict)

    def line(self, path: Sequence[Key]) -> int | None:
        """Line of the node at ``path``, or of its nearest recorded ancestor."""
        p = tuple(path)
        while p not in self.lines and p:
            p = p[:-1]
        return self.lines.get(p)

    def where(self, path: Sequence[Key]) -> str:
        line = self.line(path)
        loc = f"{self.file}:{line}" if line is not None else self.file
        if path:
            loc += f": field {dotted(path)}"
        return loc

    def error(self, path: Sequence[Key], message: str) -> SpacevalError:
        return SpacevalError(message, where=self.where(path))


def dotted(path: Sequence[Key]) -> str:
    out = ""
    for k in path:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out


_PLAIN_TAGS = ("tag:yaml.org,2002:map", "tag:yaml.org,2002:seq")


class _Builder:
    """Plain data from a composed YAML node graph, with the line of every node, bounded in size and free of
    cycles (an alias may point back into its own node)."""

    def __init__(self, loader: yaml.SafeLoader, file: str) -> None:
        self.loader, self.file = loader, file
        self.lines: dict[tuple[Key, ...], int] = {}
        self.count = 0
        self.active: set[int] = set()

    def where(self, node: yaml.Node) -> str:
        return f"{self.file}:{node.start_mark.line + 1}"

    def scalar(self, node: yaml.Node) -> Any:
        try:
            return self.loader.construct_object(node, deep=True)
        except (ValueError, OverflowError) as exc:  # e.g. an integer of 5000 digits
            raise SpacevalError(f"invalid value ({str(exc).split(';')[0]})", where=self.where(node)) from None

    def build(self, node: yaml.Node, path: tuple[Key, ...]) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            raise SpacevalError(f"the file expands to more than {MAX_NODES} values (through aliases?)",
                                where=self.where(node))
        self.lines[path] = node.start_mark.line + 1
        if not isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
            return self.scalar(node)
        if node.tag not in _PLAIN_TAGS:
            raise SpacevalError(f"unsupported YAML tag {node.tag}", where=self.where(node))
        if id(node) in self.active:
            raise SpacevalError("an alias refers to a node that contains it (a recursive structure)",
                                where=self.where(node))
        self.active.add(id(node))
        try:
            if isinstance(node, yaml.SequenceNode):
                return [self.build(v, (*path, i)) for i, v in enumerate(node.value)]
            out: dict[str, Any] = {}
            for knode, vnode in node.value:
                if not isinstance(knode, yaml.ScalarNode):
                    raise SpacevalError("mapping keys must be plain scalars", where=self.where(knode))
                key = self.scalar(knode)
                if not isinstance(key, (str, int, float, bool)):
                    raise SpacevalError("mapping keys must be plain scalars", where=self.where(knode))
                key = str(key)
                if key in out:
                    raise SpacevalError(f"duplicate key '{key}'", where=self.where(knode))
                out[key] = self.build(vnode, (*path, key))
                self.lines[(*path, key)] = knode.start_mark.line + 1
            return out
        finally:
            self.active.discard(id(node))


_FLOW = re.compile(r"'[^'\n]*'|\"(?:[^\"\\\n]|\\.)*\"|#[^\n]*|[\[\]{}]")


def _prescan(text: str, file: str) -> None:
    """Bound nesting depth and aliases from the event stream (the parser is iterative; PyYAML's composer,
    which runs next, recurses once per nesting level)."""
    # flow brackets first, with a regular expression: PyYAML's scanner is quadratic in the number of open
    # flow collections (seconds for a thousand '[')
    depth = 0
    for m in _FLOW.finditer(text):
        c = m.group()
        if c in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                raise SpacevalError(f"nested more than {MAX_DEPTH} levels deep",
                                    where=f"{file}:{text.count(chr(10), 0, m.start()) + 1}")
        elif c in "]}":
            depth = max(depth - 1, 0)
    depth = aliases = 0
    for ev in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(ev, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                raise SpacevalError(f"nested more than {MAX_DEPTH} levels deep",
                                    where=f"{file}:{ev.start_mark.line + 1}")
        elif isinstance(ev, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
        elif isinstance(ev, yaml.AliasEvent):
            aliases += 1
            if aliases > MAX_ALIASES:
                raise SpacevalError(f"more than {MAX_ALIASES} aliases (*name)", where=f"{file}:{ev.start_mark.line + 1}")


def parse_yaml(text: str, file: str = "<string>") -> YamlDoc:
    """Parse YAML text; a syntax error becomes a :class:`SpacevalError` naming its line and column.

    Bounded: at most :data:`MAX_DEPTH` levels of nesting, :data:`MAX_ALIASES` aliases and :data:`MAX_NODES`
    values after expanding them; no recursive structures; numbers that Python cannot represent are errors."""
    if text.startswith("\ufeff"):
        text = text[1:]
    loader = yaml.SafeLoader(text)
    try:
        _prescan(text, file)
        root = loader.get_single_node()
        builder = _Builder(loader, file)
        data = None if root is None else builder.build(root, ())
        lines = builder.lines
    except RecursionError:
        raise SpacevalError("the file is nested too deeply", where=file) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{file}:{mark.line + 1}:{mark.column + 1}" if mark else file
        what = exc.problem or exc.context or "invalid YAML"
        if exc.context and exc.context_mark and exc.problem_mark and exc.context_mark.line != mark.line:
            what += f" ({exc.context} started at line {exc.context_mark.line + 1})"
        raise SpacevalError(f"YAML syntax error: {what}", where=where) from None
    except yaml.YAMLError as exc:
        raise SpacevalError(f"YAML error: {exc}", where=file) from None
    finally:
        loader.dispose()
    return YamlDoc(file=file, data=data, lines=lines)


def read_text(path: str | Path, max_bytes: int | None = MAX_BYTES, what: str = "file") -> str:
    """The text of a UTF-8 file (a byte-order mark is dropped), as a :class:`SpacevalError` if missing,
    unreadable, larger than ``max_bytes`` or not UTF-8 (naming the line of the first bad byte)."""
    p = Path(path)
    try:
        if p.is_dir():
            raise SpacevalError(f"is a directory, not a {what}", where=str(p))
        size = p.stat().st_size
        if max_bytes is not None and size > max_bytes:
            raise SpacevalError(f"{what} is {size} bytes, larger than the limit of {max_bytes} bytes", where=str(p))
        raw = p.read_bytes()
    except FileNotFoundError:
        raise SpacevalError(f"{what} not found", where=str(p)) from None
    except OSError as exc:
        raise SpacevalError(f"cannot read {what} ({exc.strerror or exc})", where=str(p)) from None
    if max_bytes is not None and len(raw) > max_bytes:
        raise SpacevalError(f"{what} is larger than the limit of {max_bytes} bytes", where=str(p))
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise SpacevalError(f"not UTF-8 text: byte 0x{raw[exc.start]:02x} cannot be decoded (save the {what} "
                            "as UTF-8)", where=f"{p}:{line}") from None


def load_yaml(path: str | Path) -> YamlDoc:
    """Read and parse a YAML file; a missing, unreadable, oversized or non-UTF-8 file is a
    :class:`SpacevalError`."""
    return parse_yaml(read_text(path), file=str(path))


# --- numbers -------------------------------------------------------------------------------------------

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}
_CONSTS = {"pi": math.pi, "tau": math.tau}


def _eval_num(node: ast.AST) -> float:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id in _CONSTS:
        return _CONSTS[node.id]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _eval_num(node.operand)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        return _BINOPS[type(node.op)](_eval_num(node.left), _eval_num(node.right))
    raise ValueError("not a number")


def to_number(value: Any) -> float:
    """A finite float from a YAML scalar: a number, or a string such as ``"pi/2"`` or ``"-3*pi/4"``.

    Raises ``ValueError`` on anything else (booleans, other names, NaN or infinite values).
    """
    if isinstance(value, bool):
        raise ValueError("a boolean is not a number")
    if isinstance(value, (int, float)):
        try:
            v = float(value)
        except OverflowError:
            raise ValueError("the number is too large") from None
    elif isinstance(value, str):
        if len(value) > MAX_NUMBER_TEXT:
            raise ValueError(f"a number written as text may have at most {MAX_NUMBER_TEXT} characters")
        try:
            v = _eval_num(ast.parse(value.strip(), mode="eval").body)
        except (SyntaxError, ValueError, ZeroDivisionError, OverflowError, RecursionError, MemoryError):
            shown = value if len(value) <= 40 else value[:37] + "..."
            raise ValueError(f"'{shown}' is not a number (numbers, pi and + - * / are allowed)") from None
    else:
        raise ValueError(f"expected a number, got {type(value).__name__}")
    if not math.isfinite(v):
        raise ValueError("the number must be finite")
    return v


# --- field accessors used by the validators --------------------------------------------------------------

_MISSING = object()


class Fields:
    """Typed access to a YAML mapping with errors that name file, line and field."""

    def __init__(self, doc: YamlDoc, path: Sequence[Key] = ()) -> None:
        self.doc = doc
        self.path = tuple(path)
        node: Any = doc.data
        for k in self.path:
            node = node[k]
        if not isinstance(node, dict):
            raise doc.error(self.path, f"expected a mapping, got {_kind(node)}")
        self.node: dict[str, Any] = node

    def error(self, key: Key | Sequence[Key], message: str) -> SpacevalError:
        keys = (key,) if isinstance(key, (str, int)) else tuple(key)
        return self.doc.error((*self.path, *keys), message)

    def has(self, key: str) -> bool:
        return key in self.node and self.node[key] is not None

    def missing(self, key: str) -> SpacevalError:
        """A required field absent: at the line of its mapping (top level: the file alone), not of the
        nearest other node. A key present with no value is reported at its own line."""
        path = (*self.path, key)
        line = self.doc.lines.get(path) if key in self.node else (
            self.doc.lines.get(self.path) if self.path else None)
        loc = f"{self.doc.file}:{line}" if line is not None else self.doc.file
        what = "required field has no value" if key in self.node else "missing required field"
        return SpacevalError(what, where=f"{loc}: field {dotted(path)}")

    def sub(self, key: str) -> Fields:
        if key not in self.node or self.node[key] is None:
            raise self.missing(key)
        return Fields(self.doc, (*self.path, key))

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self.node or self.node[key] is None:
            if default is _MISSING:
                raise self.missing(key)
            return default
        return self.node[key]

    def string(self, key: str, default: Any = _MISSING) -> str:
        v = self.raw(key, default)
        if v is default and default is not _MISSING:
            return v
        if not isinstance(v, str) or not v.strip():
            raise self.error(key, f"expected a non-empty string, got {_kind(v)}")
        return v

    def number(self, key: str, default: Any = _MISSING, *, positive: bool = False, nonneg: bool = False,
               maximum: float | None = None) -> float:
        v = self.raw(key, default)
        if v is default and default is not _MISSING:
            return v
        try:
            x = to_number(v)
        except ValueError as exc:
            raise self.error(key, str(exc)) from None
        if positive and not x > 0:
            raise self.error(key, f"must be positive, got {x:g}")
        if nonneg and x < 0:
            raise self.error(key, f"must be non-negative, got {x:g}")
        if maximum is not None and x > maximum:
            raise self.error(key, f"must be at most {maximum:g}, got {x:g}")
        return x

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            raise self.error(key, f"expected true or false, got {_kind(v)}")
        return v

    def vector(self, key: str, length: int | None = None, default: Any = _MISSING) -> list[float]:
        v = self.raw(key, default)
        if v is default and default is not _MISSING:
            return v
        if not isinstance(v, list):
            raise self.error(key, f"expected a list of numbers, got {_kind(v)}")
        if length is not None and len(v) != length:
            raise self.error(key, f"expected {length} numbers, got {len(v)}")
        out = []
        for i, item in enumerate(v):
            try:
                out.append(to_number(item))
            except ValueError as exc:
                raise self.error((key, i), str(exc)) from None
        return out

    def string_list(self, key: str, default: Any = _MISSING) -> list[str]:
        v = self.raw(key, default)
        if v is default and default is not _MISSING:
            return v
        if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
            raise self.error(key, f"expected a list of names, got {_kind(v)}")
        return list(v)

    def reject_unknown(self, allowed: set[str]) -> None:
        for k in self.node:
            if k not in allowed:
                raise self.error(k, f"unknown field (allowed: {', '.join(sorted(allowed))})")


def _kind(v: Any) -> str:
    if v is None:
        return "nothing"
    if isinstance(v, bool):
        return f"boolean {str(v).lower()}"
    if isinstance(v, (int, float)):
        return f"number {v}"
    if isinstance(v, str):
        return f"string '{v}'"
    if isinstance(v, list):
        return "a list"
    if isinstance(v, dict):
        return "a mapping"
    return type(v).__name__
