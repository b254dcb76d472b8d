"""YAML data files with line numbers, so that every validation message names file, line and field.

Missions and platforms are YAML. :func:`load_yaml` returns a :class:`YamlDoc` whose ``data`` is plain
Python (dicts, lists, str, int, float, bool, None) and which remembers the line of every node, so a
validator can say ``planar.yaml:12: field regions.A.widths: ...``.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from spaceval.errors import SpacevalError

Key = str | int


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


def _construct(node: yaml.Node, path: tuple[Key, ...], lines: dict, loader: yaml.SafeLoader, file: str) -> Any:
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for knode, vnode in node.value:
            key = loader.construct_object(knode, deep=True)
            if not isinstance(key, (str, int, float, bool)):
                raise SpacevalError("mapping keys must be plain scalars", where=f"{file}:{knode.start_mark.line + 1}")
            key = str(key)
            if key in out:
                raise SpacevalError(f"duplicate key '{key}'", where=f"{file}:{knode.start_mark.line + 1}")
            out[key] = _construct(vnode, (*path, key), lines, loader, file)
            lines[(*path, key)] = knode.start_mark.line + 1
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(v, (*path, i), lines, loader, file) for i, v in enumerate(node.value)]
    return loader.construct_object(node, deep=True)


def parse_yaml(text: str, file: str = "<string>") -> YamlDoc:
    """Parse YAML text; a syntax error becomes a :class:`SpacevalError` naming its line and column."""
    loader = yaml.SafeLoader(text)
    try:
        root = loader.get_single_node()
        lines: dict[tuple[Key, ...], int] = {}
        data = None if root is None else _construct(root, (), lines, loader, file)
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


def load_yaml(path: str | Path) -> YamlDoc:
    """Read and parse a YAML file; a missing or unreadable file is a :class:`SpacevalError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpacevalError("file not found", where=str(p)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpacevalError(f"cannot read file ({exc.__class__.__name__}: {exc})", where=str(p)) from None
    return parse_yaml(text, file=str(p))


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
        v = float(value)
    elif isinstance(value, str):
        try:
            v = _eval_num(ast.parse(value.strip(), mode="eval").body)
        except (SyntaxError, ValueError, ZeroDivisionError):
            raise ValueError(f"'{value}' is not a number (numbers, pi and + - * / are allowed)") from None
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

    def sub(self, key: str) -> Fields:
        if key not in self.node:
            raise self.error(key, "missing required field")
        return Fields(self.doc, (*self.path, key))

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self.node or self.node[key] is None:
            if default is _MISSING:
                raise self.error(key, "missing required field")
            return default
        return self.node[key]

    def string(self, key: str, default: Any = _MISSING) -> str:
        v = self.raw(key, default)
        if v is default and default is not _MISSING:
            return v
        if not isinstance(v, str) or not v.strip():
            raise self.error(key, f"expected a non-empty string, got {_kind(v)}")
        return v

    def number(self, key: str, default: Any = _MISSING, *, positive: bool = False, nonneg: bool = False) -> float:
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
