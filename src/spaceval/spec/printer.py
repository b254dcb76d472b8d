"""Formula → text, in the syntax of :mod:`spaceval.spec.parser`, such that ``parse(to_text(φ)) == φ``.

Parentheses are written only where precedence needs them; numbers use the shortest text that reads
back to the same float (``repr``), integral values without a trailing ``.0``.
"""

from __future__ import annotations

import re

from spaceval.spec.attitude import AttitudeNear, Pointing
from spaceval.spec.formula import (
    Always,
    And,
    Eventually,
    FalseF,
    Formula,
    Implies,
    InRegion,
    Interval,
    Linear,
    Not,
    Or,
    TrueF,
    Until,
)

# precedence levels: higher binds tighter
_IMPLIES, _OR, _AND, _UNTIL, _UNARY, _ATOM = range(6)


def num(v: float) -> str:
    if float(v).is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(float(v))


def _interval(iv: Interval) -> str:
    return f"[{num(iv.lo)},{num(iv.hi)}]"


def _linear(f: Linear) -> str:
    parts: list[str] = []
    for i, (name, c) in enumerate(f.coefs):
        sign = "-" if c < 0 else "+"
        mag = abs(c)
        body = name if mag == 1.0 else f"{num(mag)}*{name}"
        if i == 0:
            parts.append(("-" if c < 0 else "") + body)
        else:
            parts.append(f" {sign} {body}")
    return "".join(parts) + f" >= {num(f.bound)}"


def _level(f: Formula) -> int:
    if isinstance(f, Implies):
        return _IMPLIES
    if isinstance(f, Or):
        return _OR
    if isinstance(f, And):
        return _AND
    if isinstance(f, Until):
        return _UNTIL
    if isinstance(f, (Not, Eventually, Always)):
        return _UNARY
    if isinstance(f, Linear):
        return _UNTIL  # a comparison must be parenthesised under unary operators? no: see _wrap
    return _ATOM


def _wrap(f: Formula, min_level: int) -> str:
    s = to_text(f)
    lvl = _ATOM if isinstance(f, Linear) else _level(f)
    return f"({s})" if lvl < min_level else s


def to_text(f: Formula) -> str:
    """Text of ``f`` that parses back to an equal tree."""
    if isinstance(f, TrueF):
        return "true"
    if isinstance(f, FalseF):
        return "false"
    if isinstance(f, InRegion):
        return f"in({f.region})"
    if isinstance(f, Linear):
        return _linear(f)
    if isinstance(f, Pointing):
        vec = ", ".join
        return (f"point([{vec(num(v) for v in f.axis)}], {'at' if f.at_point else 'dir'} "
                f"[{vec(num(v) for v in f.target)}], {num(f.angle)})")
    if isinstance(f, AttitudeNear):
        return f"near([{', '.join(num(v) for v in f.q)}], {num(f.angle)})"
    if isinstance(f, Not):
        return "!" + _wrap_unary_arg(f.arg)
    if isinstance(f, Eventually):
        return f"F{_interval(f.interval)} " + _wrap_unary_arg(f.arg)
    if isinstance(f, Always):
        return f"G{_interval(f.interval)} " + _wrap_unary_arg(f.arg)
    if isinstance(f, Until):
        return f"{_wrap_unary_arg(f.lhs)} U{_interval(f.interval)} {_wrap_unary_arg(f.rhs)}"
    if isinstance(f, And):
        # an And nested directly in an And would be flattened by the parser: parenthesise it
        return " & ".join(_wrap(a, _UNTIL) if not isinstance(a, And) else f"({to_text(a)})" for a in f.args)
    if isinstance(f, Or):
        return " | ".join(_wrap(a, _AND) if not isinstance(a, Or) else f"({to_text(a)})" for a in f.args)
    if isinstance(f, Implies):
        return f"{_wrap(f.lhs, _OR)} -> {_wrap(f.rhs, _IMPLIES)}"
    raise TypeError(f"not a formula node: {f!r}")


def _wrap_unary_arg(f: Formula) -> str:
    s = to_text(f)
    if isinstance(f, Linear):
        return f"({s})"
    return s if _level(f) >= _UNARY else f"({s})"


_FLOAT = re.compile(r"(?<![\w.])[-+]?\d+\.\d+(?:[eE][-+]?\d+)?")


def short_numbers(text: str, digits: int = 4) -> str:
    """``text`` (a formula, for reading, not parsing) with every decimal number shortened to ``digits``
    significant digits (``F[21.385627353443564,26.73…]`` → ``F[21.39,26.73]``); integers are left as written."""
    return _FLOAT.sub(lambda m: f"{float(m.group()):.{digits}g}", text)
