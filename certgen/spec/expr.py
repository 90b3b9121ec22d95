"""The only door from spec strings to sympy: a whitelist parser, never ``eval``/``sympify``.

Grammar (precedence low to high; ``**`` is right-associative)::

    expr  := term (("+" | "-") term)*
    term  := unary (("*" | "/") unary)*
    unary := ("+" | "-") unary | power
    power := atom ("**" unary)?
    atom  := NUMBER | SYMBOL | FUNC "(" expr ("," expr)* ")" | "(" expr ")"

Numbers become exact rationals. Exponents must be integer constants of modest size, and constant
powers are bounded in magnitude, so inputs such as ``9**9**9**9`` are rejected at once instead of
being computed. Every constant subexpression must be a real number of magnitude at most
10**MAX_LOG10_CONSTANT (so ``1e300*1e300``, ``exp(exp(1000))`` and ``sqrt(-1)`` are errors here, not
overflows or complex numbers in a later stage), and nested powers may not push a degree past
MAX_DEGREE. Length, token count and nesting depth are bounded so that hostile strings fail fast.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING

from certgen.errors import SpecError

if TYPE_CHECKING:
    import sympy

MAX_LENGTH = 4000
MAX_TOKENS = 1000
MAX_DEPTH = 48
MAX_EXPONENT = 16
MAX_LOG10_CONSTANT = 300
#: largest exponent that nested powers such as ``((x1**16)**16)`` may build
MAX_DEGREE = 256
_MAX_CONSTANT = 10**MAX_LOG10_CONSTANT

#: name -> (minimum arity, maximum arity)
FUNCTIONS: dict[str, tuple[int, int]] = {
    "abs": (1, 1),
    "sat": (1, 1),
    "sign": (1, 1),
    "min": (2, 8),
    "max": (2, 8),
    "sqrt": (1, 1),
    "exp": (1, 1),
    "sin": (1, 1),
    "cos": (1, 1),
    "tanh": (1, 1),
}

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d{1,40}(?:\.\d{0,40})?|\.\d{1,40})(?:[eE][+-]?\d{1,3})?)"
    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*)|(?P<op>\*\*|[-+*/(),]))"
)


@dataclass(frozen=True)
class _Tok:
    kind: str
    text: str
    pos: int


def _tokenize(text: str, path: str) -> list[_Tok]:
    toks: list[_Tok] = []
    pos = 0
    n = len(text)
    while pos < n:
        if text[pos].isspace():
            pos += 1
            continue
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            ch = text[pos]
            hint = {
                ".": "attribute access is not allowed",
                "[": "indexing is not allowed",
                "_": "names may not start with an underscore",
                ":": "lambda and slicing are not allowed",
                "=": "assignment and comparison are not allowed",
                "^": "use ** for powers, e.g. x1**2 (^ is not an operator here)",
            }.get(ch, "allowed are numbers, declared symbols, + - * / ** ( ) , and whitelisted functions")
            raise SpecError(path, f"unexpected character {ch!r} at column {pos + 1}: {hint}")
        kind = m.lastgroup or "op"
        tok = m.group(kind)
        toks.append(_Tok(kind, tok, pos))
        if len(toks) > MAX_TOKENS:
            raise SpecError(path, f"expression has more than {MAX_TOKENS} tokens")
        pos = m.end()
    return toks


class _Parser:
    def __init__(self, text: str, path: str, symbols: Mapping[str, sympy.Symbol]) -> None:
        import sympy

        self.sp = sympy
        self.path = path
        self.symbols = symbols
        self.toks = _tokenize(text, path)
        self.i = 0
        self.depth = 0

    # -- helpers -------------------------------------------------------------------------------
    def _peek(self) -> _Tok | None:
        return self.toks[self.i] if self.i < len(self.toks) else None

    def _take(self) -> _Tok:
        tok = self._peek()
        if tok is None:
            raise SpecError(self.path, "expression ends unexpectedly")
        self.i += 1
        return tok

    def _expect(self, text: str) -> None:
        tok = self._peek()
        if tok is None or tok.text != text:
            found = "end of expression" if tok is None else repr(tok.text)
            raise SpecError(self.path, f"expected {text!r}, found {found}")
        self.i += 1

    def _enter(self) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise SpecError(self.path, f"expression is nested deeper than {MAX_DEPTH} levels")

    def _leave(self) -> None:
        self.depth -= 1

    # -- grammar -------------------------------------------------------------------------------
    def parse(self) -> sympy.Expr:
        if not self.toks:
            raise SpecError(self.path, "empty expression")
        out = self.expr()
        tok = self._peek()
        if tok is not None:
            raise SpecError(self.path, f"unexpected {tok.text!r} at column {tok.pos + 1}")
        return out

    def expr(self) -> sympy.Expr:
        self._enter()
        out = self.term()
        while (tok := self._peek()) is not None and tok.text in "+-" and tok.kind == "op":
            self.i += 1
            rhs = self.term()
            out = self._checked(out + rhs if tok.text == "+" else out - rhs)
        self._leave()
        return out

    def term(self) -> sympy.Expr:
        out = self.unary()
        while (tok := self._peek()) is not None and tok.text in ("*", "/"):
            self.i += 1
            rhs = self.unary()
            if tok.text == "*":
                out = self._checked(out * rhs)
            else:
                if rhs.is_zero:
                    raise SpecError(self.path, "division by zero")
                out = self._checked(out / rhs)
        return out

    def unary(self) -> sympy.Expr:
        tok = self._peek()
        if tok is not None and tok.text in ("+", "-") and tok.kind == "op":
            self.i += 1
            self._enter()
            inner = self.unary()
            self._leave()
            return -inner if tok.text == "-" else inner
        return self.power()

    def power(self) -> sympy.Expr:
        base = self.atom()
        tok = self._peek()
        if tok is None or tok.text != "**":
            return base
        self.i += 1
        self._enter()
        exponent = self.unary()
        self._leave()
        if not (exponent.is_Integer and abs(int(exponent)) <= MAX_EXPONENT):
            raise SpecError(
                self.path, f"exponent must be an integer constant between -{MAX_EXPONENT} and {MAX_EXPONENT}"
            )
        k = int(exponent)
        if base.is_number:
            value = abs(float(base)) if base.is_real else math.inf
            if value != 0 and abs(k) * abs(math.log10(value)) > MAX_LOG10_CONSTANT:
                raise SpecError(self.path, "constant power too large")
            if value == 0 and k < 0:
                raise SpecError(self.path, "division by zero")
        out = self._checked(base**k)
        if out.is_Pow and out.exp.is_Integer and abs(int(out.exp)) > MAX_DEGREE:
            raise SpecError(self.path, f"nested powers build the exponent {out.exp}; at most {MAX_DEGREE} allowed")
        return out

    def atom(self) -> sympy.Expr:
        sp = self.sp
        tok = self._take()
        if tok.kind == "num":
            frac = Fraction(tok.text)
            if frac != 0 and abs(math.log10(abs(frac.numerator)) - math.log10(frac.denominator)) > 300:
                raise SpecError(self.path, f"number {tok.text!r} is out of range")
            return sp.Rational(frac.numerator, frac.denominator)
        if tok.kind == "name":
            name = tok.text
            if name.startswith("_") or "__" in name:
                raise SpecError(self.path, f"name {name!r} is not allowed (no underscore names)")
            nxt = self._peek()
            if nxt is not None and nxt.text == "(":
                return self._call(name)
            if name in self.symbols:
                return self.symbols[name]
            if name in FUNCTIONS:
                raise SpecError(self.path, f"function {name!r} must be called with arguments")
            allowed = ", ".join(sorted(self.symbols)) or "none"
            raise SpecError(
                self.path,
                f"unknown name {name!r}; declared symbols here: {allowed}; functions: "
                + ", ".join(sorted(FUNCTIONS)),
            )
        if tok.text == "(":
            self._enter()
            inner = self.expr()
            self._expect(")")
            self._leave()
            return inner
        raise SpecError(self.path, f"unexpected {tok.text!r} at column {tok.pos + 1}")

    def _call(self, name: str) -> sympy.Expr:
        if name not in FUNCTIONS:
            raise SpecError(
                self.path,
                f"function {name!r} is not allowed; allowed functions: " + ", ".join(sorted(FUNCTIONS)),
            )
        self._expect("(")
        self._enter()
        args = [self.expr()]
        while (tok := self._peek()) is not None and tok.text == ",":
            self.i += 1
            args.append(self.expr())
        self._expect(")")
        self._leave()
        lo, hi = FUNCTIONS[name]
        if not lo <= len(args) <= hi:
            raise SpecError(self.path, f"{name}() takes {lo}..{hi} arguments, got {len(args)}")
        arg = args[0]
        if arg.is_number:
            # checked before building: exp of a large constant is not representable, sqrt of a
            # negative one is complex
            v = float(arg)
            if name == "exp" and v > MAX_LOG10_CONSTANT * math.log(10):
                raise SpecError(self.path, f"exp() of the constant {v:.6g} is out of range")
            if name == "sqrt" and v < 0:
                raise SpecError(self.path, f"sqrt() of the negative constant {v:.6g}")
        return self._checked(_build_call(name, args))

    def _checked(self, value: sympy.Expr) -> sympy.Expr:
        """``value``, after checking that a constant is real, finite and not too large."""
        if not value.is_number:
            return value
        if value.is_Rational:
            if abs(value.p) > _MAX_CONSTANT * value.q:
                raise SpecError(self.path, f"a constant exceeds 1e{MAX_LOG10_CONSTANT} in magnitude")
            return value
        try:
            z = complex(value.evalf(20))
        except (TypeError, ValueError, OverflowError) as exc:
            raise SpecError(self.path, "a constant subexpression has no finite real value") from exc
        if z.imag != 0 or not math.isfinite(z.real) or abs(z.real) > float(_MAX_CONSTANT):
            raise SpecError(self.path, f"a constant subexpression has the value {z:.6g}; expected a real "
                                       f"number of magnitude at most 1e{MAX_LOG10_CONSTANT}")
        return value


def _build_call(name: str, args: list[sympy.Expr]) -> sympy.Expr:
    import sympy as sp

    table: dict[str, Callable[..., sympy.Expr]] = {
        "abs": sp.Abs,
        "sat": lambda s: sp.Min(1, sp.Max(-1, s)),
        "sign": sp.sign,
        "min": sp.Min,
        "max": sp.Max,
        "sqrt": sp.sqrt,
        "exp": sp.exp,
        "sin": sp.sin,
        "cos": sp.cos,
        "tanh": sp.tanh,
    }
    return table[name](*args)


def make_symbols(names: Iterable[str]) -> dict[str, sympy.Symbol]:
    """Real sympy symbols for the declared names (``x1``, ``z2``, ``u1`` ...)."""
    import sympy as sp

    return {n: sp.Symbol(n, real=True) for n in names}


def parse_expression(text: object, path: str, symbols: Mapping[str, sympy.Symbol]) -> sympy.Expr:
    """Parse one spec expression over the declared ``symbols``.

    Parameters
    ----------
    text:
        The untrusted string from the spec (anything else is rejected).
    path:
        YAML path used in error messages, e.g. ``modes[1].plant.f[0]``.
    symbols:
        The symbols this expression may use.

    Raises
    ------
    SpecError
        With the YAML path, the offending token and what is allowed.
    """
    if isinstance(text, bool) or not isinstance(text, (str, int, float)):
        raise SpecError(path, f"expected an expression string, got {type(text).__name__}")
    if isinstance(text, (int, float)):
        if not math.isfinite(text):
            raise SpecError(path, "number must be finite")
        text = repr(text)
    if len(text) > MAX_LENGTH:
        raise SpecError(path, f"expression is {len(text)} characters long; at most {MAX_LENGTH} allowed")
    return _Parser(text, path, symbols).parse()
