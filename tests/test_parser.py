"""The whitelist expression parser (certgen.spec.expr), the only door from spec strings to sympy.

Hostile strings must raise SpecError quickly, with the YAML path in the message; valid strings must
mean what ordinary arithmetic says (checked against an independent evaluator at random points).
"""

from __future__ import annotations

import math
import operator
import re
import time

import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from certgen.errors import SpecError
from certgen.spec.expr import MAX_DEPTH, MAX_LENGTH, make_symbols, parse_expression

PATH = "modes[1].plant.f[0]"
SYMS = make_symbols(["x1", "x2", "u1"])
#: a hostile string must be rejected within this many seconds (typical: well under 10 ms)
FAST = 0.5

HOSTILE: list[tuple[str, str]] = [
    # (text, regex the message must match)
    ("x1.__class__", r"attribute access"),
    ("x1.real", r"attribute access"),
    ("sat.__code__", r"attribute access"),
    ("__import__", r"underscore"),
    ("__builtins__", r"underscore"),
    ("x1__", r"underscore"),
    ("_x1", r"underscore"),
    ("__import__('os').system('touch pwned')", r"character \"'\""),
    ("lambda: 1", r"lambda"),
    ("lambda x1: x1", r"unexpected 'x1'|lambda"),
    ("open(x1)", r"function 'open' is not allowed"),
    ("eval(x1)", r"function 'eval' is not allowed"),
    ("exec(x1)", r"function 'exec' is not allowed"),
    ("getattr(x1, x2)", r"function 'getattr' is not allowed"),
    ("sympify(x1)", r"function 'sympify' is not allowed"),
    ("Symbol(x1)", r"function 'Symbol' is not allowed"),
    ("log(x1)", r"function 'log' is not allowed"),
    ("9**9**9**9", r"exponent must be an integer constant"),
    ("2**2**2**2**2", r"exponent must be an integer constant"),
    ("10**300 * 10**300", r"exponent must be an integer constant"),
    ("1e300 * 1e300", r"exceeds 1e300"),
    ("(1e300 * 1e300)**2", r"exceeds 1e300"),
    ("1e300**2", r"constant power too large"),
    ("((x1**16)**16)**16", r"at most 256"),
    ("exp(1000)", r"exp\(\) of the constant"),
    ("exp(exp(exp(exp(1000))))", r"exp\(\) of the constant"),
    ("sqrt(-1)", r"sqrt\(\) of the negative constant"),
    ("sqrt(-2) * x1", r"sqrt\(\) of the negative constant"),
    ("x1**x2", r"exponent must be an integer constant"),
    ("x1**0.5", r"exponent must be an integer constant"),
    ("x1**(1/2)", r"exponent must be an integer constant"),
    ("x1**17", r"exponent must be an integer constant"),
    ("1e999", r"out of range"),
    ("1e-999", r"out of range"),
    ("1/0", r"division by zero"),
    ("x1/(x2 - x2)", r"division by zero"),
    ("0**-1", r"division by zero"),
    ("1/sqrt(0)", r"division by zero"),
    ("x3", r"unknown name 'x3'; declared symbols here: u1, x1, x2"),
    ("z1 + x1", r"unknown name 'z1'"),
    ("pi", r"unknown name 'pi'"),
    ("E", r"unknown name 'E'"),
    ("I", r"unknown name 'I'"),
    ("oo", r"unknown name 'oo'"),
    ("nan", r"unknown name 'nan'"),
    ("True", r"unknown name 'True'"),
    ("sin", r"must be called with arguments"),
    ("sin()", r"unexpected '\)'"),
    ("sin(x1, x2)", r"takes 1\.\.1 arguments, got 2"),
    ("min(x1)", r"takes 2\.\.8 arguments, got 1"),
    ("max(" + ", ".join(["x1"] * 9) + ")", r"takes 2\.\.8 arguments, got 9"),
    ("x1[0]", r"indexing"),
    ("x1 = 2", r"assignment"),
    ("x1 == 2", r"assignment and comparison"),
    ("x1 if x2 else u1", r"unexpected 'if'"),
    ("x1; x2", r"character ';'"),
    ("x1 x2", r"unexpected 'x2'"),
    ("x1,", r"unexpected ','"),
    ("(x1", r"expected '\)', found end of expression"),
    ("x1)", r"unexpected '\)'"),
    ("()", r"unexpected '\)'"),
    ("", r"empty expression"),
    ("   ", r"empty expression"),
    ("\x00", r"unexpected character"),
    ("x1 + \u202ex2", r"unexpected character"),
    ("\uff58" + "1", r"unexpected character"),
    ("x1\u00b2", r"unexpected character"),
    ("0x10", r"unexpected 'x10'"),
    ("1_000", r"unexpected '_000'"),
    ("1.5.3", r"unexpected '\.3'"),
    ("@x1", r"unexpected character '@'"),
    ("x1 % 2", r"unexpected character '%'"),
    ("x1 // 2", r"unexpected '/'"),
    ("~x1", r"unexpected character '~'"),
    ("`x1`", r"unexpected character '`'"),
    ("{x1}", r"unexpected character '\{'"),
    ("(" * 10_000 + "x1" + ")" * 10_000, r"characters long; at most"),
    ("(" * 60 + "x1" + ")" * 60, rf"nested deeper than {MAX_DEPTH}"),
    ("-" * 60 + "x1", rf"nested deeper than {MAX_DEPTH}"),
    ("sin(" * 60 + "x1" + ")" * 60, rf"nested deeper than {MAX_DEPTH}"),
    ("x1" + "+x1" * 600, r"more than 1000 tokens"),
    ("a" * 1_000_000, rf"1000000 characters long; at most {MAX_LENGTH}"),
    ("9" * 41, r"unexpected '9'"),
]


@pytest.mark.parametrize(("text", "match"), HOSTILE, ids=[f"h{i:02d}" for i in range(len(HOSTILE))])
def test_hostile_expression_is_a_fast_spec_error_with_its_path(text: str, match: str) -> None:
    start = time.perf_counter()
    with pytest.raises(SpecError) as info:
        parse_expression(text, PATH, SYMS)
    elapsed = time.perf_counter() - start
    assert elapsed < FAST, f"rejection took {elapsed:.3f} s"
    assert info.value.path == PATH
    assert PATH in str(info.value)
    assert re.search(match, info.value.message), info.value.message
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("value", [None, True, [], {}, b"x1", 1 + 2j, float("nan"), float("inf")])
def test_non_string_is_a_spec_error(value: object) -> None:
    with pytest.raises(SpecError, match=re.escape(PATH)):
        parse_expression(value, PATH, SYMS)


def test_numbers_are_exact_rationals() -> None:
    assert parse_expression("0.1", PATH, SYMS) == sp.Rational(1, 10)
    assert parse_expression("1e-3", PATH, SYMS) == sp.Rational(1, 1000)
    assert parse_expression(0.5, PATH, SYMS) == sp.Rational(1, 2)
    assert parse_expression(3, PATH, SYMS) == 3


def test_sat_is_the_papers_saturation() -> None:
    e = parse_expression("sat(x1)", PATH, SYMS)
    x1 = SYMS["x1"]
    for v, want in [(-3, -1), (-1, -1), (sp.Rational(-1, 2), sp.Rational(-1, 2)), (0, 0), (2, 1)]:
        assert e.subs(x1, v) == want


# --- an independent evaluator: random well-formed expressions mean what arithmetic says ----------

_BIN = {"+": operator.add, "-": operator.sub, "*": operator.mul, "/": operator.truediv}
_FUN = {"sin": math.sin, "cos": math.cos, "tanh": math.tanh, "abs": abs, "sat": lambda s: min(1.0, max(-1.0, s))}


def _tree(depth: int) -> st.SearchStrategy[tuple[str, object]]:
    leaf = st.one_of(
        st.sampled_from(["x1", "x2", "u1"]).map(lambda n: (n, ("sym", n))),
        st.integers(1, 9).map(lambda k: (str(k), ("num", float(k)))),
        st.sampled_from(["0.5", "2.25", "1e-1"]).map(lambda t: (t, ("num", float(t)))),
    )
    if depth == 0:
        return leaf

    sub = _tree(depth - 1)

    def binary(args: tuple[tuple[str, object], str, tuple[str, object]]) -> tuple[str, object]:
        (ta, a), op, (tb, b) = args
        return f"({ta}) {op} ({tb})", ("bin", op, a, b)

    def call(args: tuple[str, tuple[str, object]]) -> tuple[str, object]:
        name, (ta, a) = args
        return f"{name}({ta})", ("fun", name, a)

    def power(args: tuple[tuple[str, object], int]) -> tuple[str, object]:
        (ta, a), k = args
        return f"({ta})**{k}", ("pow", a, k)

    def neg(arg: tuple[str, object]) -> tuple[str, object]:
        ta, a = arg
        return f"-({ta})", ("neg", a)

    return st.one_of(
        leaf,
        st.tuples(sub, st.sampled_from(["+", "-", "*"]), sub).map(binary),
        st.tuples(st.sampled_from(sorted(_FUN)), sub).map(call),
        st.tuples(sub, st.integers(0, 3)).map(power),
        sub.map(neg),
    )


def _eval(node: object, env: dict[str, float]) -> float:
    assert isinstance(node, tuple)
    kind = node[0]
    if kind == "sym":
        return env[node[1]]
    if kind == "num":
        return float(node[1])
    if kind == "bin":
        return float(_BIN[node[1]](_eval(node[2], env), _eval(node[3], env)))
    if kind == "fun":
        return float(_FUN[node[1]](_eval(node[2], env)))
    if kind == "pow":
        return _eval(node[1], env) ** node[2]
    return -_eval(node[1], env)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_tree(3), st.tuples(*[st.floats(-2, 2, allow_nan=False)] * 3))
def test_valid_expressions_evaluate_like_arithmetic(tree: tuple[str, object], point: tuple[float, ...]) -> None:
    text, node = tree
    env = dict(zip(["x1", "x2", "u1"], point, strict=True))
    expr = parse_expression(text, PATH, SYMS)
    got = complex(expr.subs({SYMS[k]: sp.Float(v, 30) for k, v in env.items()}).evalf(30))
    want = _eval(node, env)
    assert got.imag == 0
    assert math.isclose(got.real, want, rel_tol=1e-9, abs_tol=1e-9), (text, got, want)


@pytest.mark.parametrize(("text", "want"), [
    ("-2**2", -4), ("2**-1", sp.Rational(1, 2)), ("2**3**2", 512), ("(2**3)**2", 64), ("8/4/2", 1),
    ("2 - 3 - 4", -5), ("-(-(3))", 3), ("+-+2", -2), ("2*-3", -6), ("min(3, 1, 2)", 1), ("max(-1, -5)", -1),
])
def test_precedence_and_associativity(text: str, want: object) -> None:
    assert parse_expression(text, PATH, SYMS) == want


# --- random strings: SpecError or a sound expression, never anything else -------------------------

_ALPHABET = "0123456789 x1z2u+-*/()..,,__eEabcdghiklmnopqrstw**"
_TOKENS = ["x1", "x2", "u1", "z1", "1", "9", "0", "0.5", "1e300", "1e-300", "+", "-", "*", "/", "**", "(",
           ")", ",", ".", "_", "__class__", "sin(", "exp(", "sqrt(", "min(", "sat(", "eval(", "lambda", ":",
           "16", "17", " "]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.text(alphabet=_ALPHABET, max_size=60),
                 st.lists(st.sampled_from(_TOKENS), max_size=40).map("".join)))
def test_random_strings_raise_only_spec_errors(text: str) -> None:
    start = time.perf_counter()
    try:
        expr = parse_expression(text, PATH, SYMS)
    except SpecError as exc:
        assert PATH in str(exc)
    else:
        assert expr.free_symbols <= set(SYMS.values())
        if expr.is_number:
            v = complex(expr.evalf(20))
            assert v.imag == 0 and math.isfinite(v.real) and abs(v.real) <= 1e300, (text, v)
    assert time.perf_counter() - start < 2.0
