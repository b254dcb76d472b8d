"""Text syntax of STL formulas: a hand-written tokenizer and recursive-descent parser.

Why by hand: the grammar is small, and a hand parser gives the exact column, offending token and
expected alternatives that the error messages promise (generic parser generators report less).

Grammar, lowest precedence first (binary operators of equal precedence group as noted)::

    formula  := implies
    implies  := or ( '->' implies )?              right-associative
    or       := and ( '|' and )*                  one n-ary node per chain
    and      := until ( '&' until )*              one n-ary node per chain
    until    := unary ( 'U' interval unary )?     not associative: write parentheses
    unary    := '!' unary | 'F' interval unary | 'G' interval unary | atom
    atom     := 'true' | 'false' | 'in' '(' NAME ')' | attitude | linear | '(' formula ')'
    attitude := 'point' '(' vec3 ',' ('dir' | 'at') vec3 ',' NUMBER ')'   body axis in a cone [rad]
              | 'near' '(' '[' NUMBER ',' NUMBER ',' NUMBER ',' NUMBER ']' ',' NUMBER ')'   geodesic [rad]
    vec3     := '[' NUMBER ',' NUMBER ',' NUMBER ']'
    linear   := expr ('>=' | '>' | '<=' | '<') expr      (both sides linear in the dimensions)
    expr     := term (('+' | '-') term)*
    term     := ['-'] NUMBER ['*'] NAME | ['-'] NAME | ['-'] NUMBER
    interval := '[' NUMBER ',' NUMBER ']'          seconds, closed

Unicode forms: ◇ (F), □ (G), ∧ (&), ∨ (|), ¬ (!), → (->), ≥ (>=), ≤ (<=); ``&&``, ``||`` and
``=>`` are accepted as well. Strict and non-strict comparisons have the same robustness.

A chain ``a & b & c`` is one n-ary node; ``a & (b & c)`` keeps its parentheses as a nested node,
so that printing and parsing are exact inverses.

Unary operators bind tightest: ``F[0,1] in(A) & in(B)`` is ``(F[0,1] in(A)) & in(B)``.

Input hygiene: numbers must be finite (``1e999`` is refused at its column, so is a coefficient or bound that
overflows when the two sides are combined); nesting (parentheses, prefix operators, ``->`` chains) is
limited to :data:`MAX_NESTING` levels (tree depth, parentheses and prefix operators on a path, each), with an
error at the column where the limit is passed instead of a ``RecursionError``; with ``regions`` an unknown region is reported at its column; with ``wrapped`` a
comparison on a dimension compared on the circle (the angles, when a mission wraps them) is refused at its
column: a half-plane ``yaw >= 1`` has no meaning on the circle, a region over ``yaw`` has.
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection
from dataclasses import dataclass

from spaceval.errors import SpacevalError
from spaceval.spec.attitude import AttitudeNear, Pointing
from spaceval.spec.formula import (
    STATE_DIMS,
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

_UNICODE = {"◇": "F", "◊": "F", "□": "G", "◻": "G", "∧": "&", "∨": "|", "¬": "!", "→": "->", "⇒": "->",
            "≥": ">=", "≤": "<=", "𝒰": "U"}

_TOKEN_RE = re.compile(
    r"""
    (?P<ws>\s+)
  | (?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<op>->|=>|&&|\|\||>=|<=|[!&|()\[\],<>+\-*])
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
    """,
    re.VERBOSE,
)


@dataclass(frozen=True)
class Token:
    kind: str  # 'num', 'op', 'name', 'end'
    text: str
    col: int  # 1-based column in the original text

    def show(self) -> str:
        return "end of formula" if self.kind == "end" else f"'{self.text}'"


class STLSyntaxError(SpacevalError):
    """A parse error: ``column`` is 1-based."""

    def __init__(self, message: str, column: int, source: str | None = None) -> None:
        self.column = column
        where = f"{source}: column {column}" if source else f"column {column}"
        super().__init__(message, where=where)


def tokenize(text: str, source: str | None = None) -> list[Token]:
    tokens: list[Token] = []
    i = 0
    while i < len(text):
        ch = text[i]
        if ch in _UNICODE:
            mapped = _UNICODE[ch]
            kind = "name" if mapped in ("F", "G", "U") else "op"
            tokens.append(Token(kind, {"->": "->"}.get(mapped, mapped), i + 1))
            i += 1
            continue
        m = _TOKEN_RE.match(text, i)
        if not m:
            raise STLSyntaxError(f"unexpected character '{ch}'", i + 1, source)
        kind = m.lastgroup or ""
        if kind != "ws":
            tok = m.group()
            tok = {"=>": "->", "&&": "&", "||": "|"}.get(tok, tok)
            tokens.append(Token(kind, tok, i + 1))
        i = m.end()
    tokens.append(Token("end", "", len(text) + 1))
    return tokens


_KEYWORDS = {"F", "G", "U", "in", "true", "false", "point", "near"}

#: the deepest formula tree, and the most parentheses and the most prefix/'->' operators on one path, that a
#: formula may have (so that the recursive parser, printer and evaluators stay far from Python's recursion
#: limit; a printed tree of this depth parses back)
MAX_NESTING = 64


class _Parser:
    def __init__(self, text: str, dims: tuple[str, ...], source: str | None,
                 regions: Collection[str] | None = None, wrapped: Collection[str] = ()) -> None:
        self.text = text
        self.dims = dims
        self.source = source
        self.regions = regions
        self.wrapped = frozenset(wrapped)
        self.toks = tokenize(text, source)
        self.i = 0
        self.nesting = {"parens": 0, "ops": 0}
        self.depths: dict[int, int] = {}
        self.keep: list[Formula] = []

    # -- helpers
    @property
    def tok(self) -> Token:
        return self.toks[self.i]

    def advance(self) -> Token:
        t = self.toks[self.i]
        self.i += 1
        return t

    def fail(self, expected: str, tok: Token | None = None) -> STLSyntaxError:
        t = tok or self.tok
        return STLSyntaxError(f"unexpected {t.show()}, expected {expected}", t.col, self.source)

    def expect_op(self, op: str, expected: str | None = None) -> Token:
        if self.tok.kind == "op" and self.tok.text == op:
            return self.advance()
        raise self.fail(expected or f"'{op}'")

    def at_op(self, *ops: str) -> bool:
        return self.tok.kind == "op" and self.tok.text in ops

    def at_name(self, *names: str) -> bool:
        return self.tok.kind == "name" and self.tok.text in names

    def nest(self, tok: Token, delta: int = 1) -> None:
        """Enter (``delta = 1``) or leave (-1) a parenthesis or a prefix/'->' operator; refuses a path with
        more than :data:`MAX_NESTING` of either before the recursion gets deep."""
        which = "parens" if tok.text == "(" else "ops"
        n = self.nesting[which] + delta
        self.nesting[which] = n
        if n > MAX_NESTING:
            what = "parentheses" if which == "parens" else "operators ('!', 'F', 'G', '->')"
            raise STLSyntaxError(f"formula nested too deeply (more than {MAX_NESTING} levels of {what})",
                                 tok.col, self.source)

    def node(self, f: Formula, tok: Token) -> Formula:
        """``f`` after checking that the tree has at most :data:`MAX_NESTING` levels of operators above its
        predicates."""
        d = 1 + max((self.depths.get(id(c), 0) for c in f.children()), default=0)
        if d > MAX_NESTING:
            raise STLSyntaxError(f"formula nested too deeply (more than {MAX_NESTING} levels of operators)",
                                 tok.col, self.source)
        self.depths[id(f)] = d
        self.keep.append(f)  # ids stay valid while parsing
        return f

    def finite(self, tok: Token) -> float:
        v = float(tok.text)
        if not math.isfinite(v):
            raise STLSyntaxError(f"number '{tok.text}' is not finite", tok.col, self.source)
        return v

    # -- grammar
    def parse(self) -> Formula:
        if self.tok.kind == "end":
            raise STLSyntaxError("empty formula", 1, self.source)
        phi = self.implies()
        if self.tok.kind != "end":
            if self.at_op(")"):
                raise STLSyntaxError("unbalanced parentheses: ')' without a matching '('", self.tok.col, self.source)
            raise self.fail("an operator ('&', '|', '->', 'U') or end of formula")
        return phi

    def implies(self) -> Formula:
        lhs = self.or_()
        if self.at_op("->"):
            tok = self.advance()
            self.nest(tok)
            rhs = self.implies()
            self.nest(tok, -1)
            return self.node(Implies(lhs, rhs), tok)
        return lhs

    def or_(self) -> Formula:
        first = self.tok
        args = [self.and_()]
        while self.at_op("|"):
            self.advance()
            args.append(self.and_())
        return args[0] if len(args) == 1 else self.node(Or(tuple(args)), first)

    def and_(self) -> Formula:
        first = self.tok
        args = [self.until()]
        while self.at_op("&"):
            self.advance()
            args.append(self.until())
        return args[0] if len(args) == 1 else self.node(And(tuple(args)), first)

    def until(self) -> Formula:
        lhs = self.unary()
        if self.at_name("U"):
            tok = self.advance()
            iv = self.interval("U")
            rhs = self.unary()
            if self.at_name("U"):
                raise STLSyntaxError("'U' is not associative: add parentheses", self.tok.col, self.source)
            return self.node(Until(lhs, iv, rhs), tok)
        return lhs

    def unary(self) -> Formula:
        if self.at_op("!"):
            tok = self.advance()
            self.nest(tok)
            arg = self.unary()
            self.nest(tok, -1)
            return self.node(Not(arg), tok)
        if self.at_name("F", "G"):
            tok = self.advance()
            self.nest(tok)
            iv = self.interval(tok.text)
            arg = self.unary()
            self.nest(tok, -1)
            return self.node(Eventually(iv, arg) if tok.text == "F" else Always(iv, arg), tok)
        return self.atom()

    def interval(self, op: str) -> Interval:
        start = self.expect_op("[", f"'[' after '{op}' (an interval such as [0,10])")
        lo = self.number(f"the interval's lower bound (seconds) after '{op}['")
        self.expect_op(",", "',' between the interval bounds")
        hi = self.number("the interval's upper bound (seconds)")
        self.expect_op("]", "']' closing the interval")
        if lo < 0:
            raise STLSyntaxError(f"interval [{lo:g},{hi:g}] has a negative bound", start.col, self.source)
        if lo > hi:
            raise STLSyntaxError(f"interval [{lo:g},{hi:g}] has lower bound > upper bound", start.col, self.source)
        return Interval(lo, hi)

    def number(self, expected: str) -> float:
        neg = False
        if self.at_op("-"):
            self.advance()
            neg = True
        if self.tok.kind != "num":
            raise self.fail(expected)
        v = self.finite(self.advance())
        return -v if neg else v

    def atom(self) -> Formula:
        t = self.tok
        if self.at_op("("):
            self.nest(t)
            self.advance()
            if self.tok.kind == "end":
                raise STLSyntaxError("unbalanced parentheses: '(' is never closed", t.col, self.source)
            phi = self.implies()
            if self.tok.kind == "end":
                raise STLSyntaxError("unbalanced parentheses: '(' is never closed", t.col, self.source)
            self.expect_op(")", "')' or an operator ('&', '|', '->', 'U')")
            self.nest(t, -1)
            return phi
        if self.at_name("true"):
            self.advance()
            return TrueF()
        if self.at_name("false"):
            self.advance()
            return FalseF()
        if self.at_name("in"):
            self.advance()
            self.expect_op("(", "'(' after 'in'")
            if self.tok.kind != "name":
                raise self.fail("a region name inside in(...)")
            ntok = self.advance()
            name = ntok.text
            if self.regions is not None and name not in self.regions:
                raise STLSyntaxError(f"unknown region '{name}' in in({name}) "
                                     f"(defined: {', '.join(self.regions) or 'none'})", ntok.col, self.source)
            self.expect_op(")", "')' closing in(...)")
            return InRegion(name)
        if self.at_name("point", "near"):
            return self.attitude()
        if t.kind in ("num", "name") or self.at_op("-"):
            if t.kind == "name" and t.text in ("U",):
                raise self.fail("a formula")
            return self.linear()
        raise self.fail("a formula: 'true', 'false', 'in(REGION)', a comparison such as 'x >= 1', "
                        "'!', 'F[a,b]', 'G[a,b]' or '('")

    def vec(self, n: int, what: str) -> tuple[float, ...]:
        self.expect_op("[", f"'[' opening {what}")
        out = [self.number(f"a number in {what}")]
        for _ in range(n - 1):
            self.expect_op(",", f"',' in {what} ({n} numbers)")
            out.append(self.number(f"a number in {what}"))
        self.expect_op("]", f"']' closing {what} ({n} numbers)")
        return tuple(out)

    def attitude(self) -> Formula:
        start = self.advance()
        self.expect_op("(", f"'(' after '{start.text}'")
        try:
            if start.text == "point":
                axis = self.vec(3, "the body axis [bx, by, bz]")
                self.expect_op(",", "',' after the body axis")
                if not self.at_name("dir", "at"):
                    raise self.fail("'dir' (a world direction) or 'at' (a world point)")
                at = self.advance().text == "at"
                target = self.vec(3, "the world point [x, y, z]" if at else "the world direction [dx, dy, dz]")
                self.expect_op(",", "',' before the cone's half-angle")
                angle = self.number("the cone's half-angle [rad]")
                self.expect_op(")", "')' closing point(...)")
                return Pointing.make(axis, target, angle, at)
            q = self.vec(4, "the quaternion [qw, qx, qy, qz]")
            self.expect_op(",", "',' before the angle")
            angle = self.number("the largest geodesic angle [rad]")
            self.expect_op(")", "')' closing near(...)")
            return AttitudeNear.make(q, angle)
        except SpacevalError as exc:
            if isinstance(exc, STLSyntaxError):
                raise
            raise STLSyntaxError(exc.message, start.col, self.source) from None

    def linear(self) -> Formula:
        first = self.tok
        lhs_c, lhs_k = self.expr()
        if not self.at_op(">=", ">", "<=", "<"):
            raise self.fail("a comparison operator ('>=', '>', '<=', '<')")
        op = self.advance().text
        rhs_c, rhs_k = self.expr()
        coefs = dict(lhs_c)
        for k, v in rhs_c.items():
            coefs[k] = coefs.get(k, 0.0) - v
        const = rhs_k - lhs_k  # lhs_lin - rhs_lin  op  rhs_k - lhs_k
        if op in ("<=", "<"):
            coefs = {k: -v for k, v in coefs.items()}
            const = -const
        if all(v == 0.0 for v in coefs.values()):
            col = self.toks[self.i - 1].col
            raise STLSyntaxError("comparison does not involve any state dimension", col, self.source)
        if not (math.isfinite(const) and all(math.isfinite(v) for v in coefs.values())):
            raise STLSyntaxError("comparison overflows: its combined coefficients or bound are not finite",
                                 first.col, self.source)
        angles = sorted(k for k, v in coefs.items() if v != 0.0 and k in self.wrapped)
        if angles:
            raise STLSyntaxError(
                f"comparison on the angle '{angles[0]}': angles are compared on the circle, and a comparison "
                f"has no meaning there; use a region over {angles[0]} (wrapped like the other regions) or set "
                f"wrap_angles: false", first.col, self.source)
        return Linear.make(coefs, const)

    def expr(self) -> tuple[dict[str, float], float]:
        coefs: dict[str, float] = {}
        const = 0.0
        sign = 1.0
        if self.at_op("-"):
            self.advance()
            sign = -1.0
        elif self.at_op("+"):
            self.advance()
        while True:
            name, value = self.term()
            if name is None:
                const += sign * value
            else:
                coefs[name] = coefs.get(name, 0.0) + sign * value
            if self.at_op("+", "-"):
                sign = 1.0 if self.advance().text == "+" else -1.0
                continue
            return coefs, const

    def term(self) -> tuple[str | None, float]:
        if self.tok.kind == "num":
            value = self.finite(self.advance())
            if self.at_op("*"):
                self.advance()
                return self.dim_name(), value
            if self.tok.kind == "name" and self.tok.text not in _KEYWORDS:
                return self.dim_name(), value
            return None, value
        if self.tok.kind == "name":
            return self.dim_name(), 1.0
        raise self.fail("a number or a state dimension")

    def dim_name(self) -> str:
        t = self.tok
        if t.kind != "name" or t.text in _KEYWORDS:
            raise self.fail(f"a state dimension ({', '.join(self.dims)})")
        if t.text not in self.dims:
            raise STLSyntaxError(
                f"unknown dimension '{t.text}' (known: {', '.join(self.dims)})", t.col, self.source
            )
        self.advance()
        return t.text


def parse(text: str, dims: tuple[str, ...] = STATE_DIMS, source: str | None = None,
          regions: Collection[str] | None = None, wrapped: Collection[str] = ()) -> Formula:
    """Parse STL text into a formula tree.

    ``dims`` are the dimension names allowed in linear predicates; ``source`` prefixes error
    locations (e.g. ``planar.yaml:8: field formula``); ``regions`` (optional) the region names that
    ``in(...)`` may use; ``wrapped`` the dimensions compared on the circle, on which comparisons are refused.
    Raises :class:`STLSyntaxError` with the column.
    """
    if not isinstance(text, str):
        raise STLSyntaxError("formula must be text", 1, source)
    return _Parser(text, tuple(dims), source, regions, wrapped).parse()
