"""Nonlinear sampled modes: interval Jacobian enclosures, Lipschitz screening, and verdicts checked in numpy.

Enclosures (certgen.numeric.interval) are checked against central finite differences of hand-written numpy
versions of the same expressions, never against certgen's own evaluation. A central difference
(f(v + h e_j) - f(v - h e_j)) / 2h is, by Lebourg's mean-value theorem, the j-th component of some
Clarke generalised gradient on the segment, so it must lie in an enclosure of the partial derivative
over any box that contains the segment, at kinks too. Tolerance: 1e-6 absolute (h = 1e-6, values of
size <= 1e3, so the rounding error of the quotient is ~1e-7 and the truncation error ~1e-12).

Verdicts are re-checked with plain numpy on the spec's printed vector field: witnesses of
non-certification are re-evaluated, and certified flow-set claims are sampled at fresh random points
(tolerance: a relative 1e-9 of the sum of the absolute values of the claim's terms, as in
tests/test_sampling.py).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from certgen.cli.app import app
from certgen.numeric.interval import INF, Interval, enclose, enclose_derivative, jacobian_box
from certgen.pipeline import Options, analyze
from certgen.spec.expr import make_symbols, parse_expression
from tests.helpers import ASSETS, SPECS

#: no comparisons: the claims tested here are the certificate's own (comparisons: test_tightness*.py,
#: rules: test_petc.py)
OPTS = Options(points=2000, compare=False)
H = 1e-6
FD_TOL = 1e-6
PTOL = 1e-9
N_SAMPLES = 10_000
#: values next to the kinks of abs (0) and sat (+-1)
KINKS = np.array([0.0, 1e-7, -1e-7, 1.0, -1.0, 1 + 1e-7, 1 - 1e-7, -1 + 1e-7, -1 - 1e-7])

Vec = dict[str, np.ndarray]


def sat(s: np.ndarray) -> np.ndarray:
    return np.clip(s, -1.0, 1.0)


# --- enclosures against finite differences -------------------------------------------------------------


def paper_F(v: Vec) -> list[np.ndarray]:
    """x' = f(x, k(x + w)) for the corrected paper mode 2: f = (x2 + |x1|/4, sat(x1) + u),
    k(z) = -sat(z1) - 2 z1 - 2 z2 (w = e + d_z is the controller's state error)."""
    z1, z2 = v["x1"] + v["w1"], v["x2"] + v["w2"]
    u = -sat(z1) - 2 * z1 - 2 * z2
    return [v["x2"] + 0.25 * np.abs(v["x1"]), sat(v["x1"]) + u]


def paper_phi(v: Vec) -> list[np.ndarray]:
    """e' = f_o(x + e, u_d, x1 + d_y) - f(x, u_d) for the paper's observer z' = (z2 + |y|/4 + 2(y - z1),
    sat(y) + u + 2(y - z1)); u_d cancels, so it is left out."""
    y = v["x1"] + v["dy1"]
    z1, z2 = v["x1"] + v["e1"], v["x2"] + v["e2"]
    return [z2 + 0.25 * np.abs(y) + 2 * (y - z1) - v["x2"] - 0.25 * np.abs(v["x1"]),
            sat(y) + 2 * (y - z1) - sat(v["x1"])]


def _set(name: str, fn: Callable[[Vec, np.ndarray], np.ndarray]) -> Callable[[Vec, np.ndarray], None]:
    def put(v: Vec, c: np.ndarray) -> None:
        v[name] = fn(v, c)

    return put


def _const(name: str) -> Callable[[Vec, np.ndarray], None]:
    return _set(name, lambda v, c: c)


Case = tuple[str, list[str], list[str], Callable[[Vec], list[np.ndarray]], list[Callable[[Vec, np.ndarray], None]]]

CASES: list[Case] = [
    ("tanh friction", ["-x1 - 0.5*tanh(x2) + u1"], ["x1", "x2", "u1"],
     lambda v: [-v["x1"] - 0.5 * np.tanh(v["x2"]) + v["u1"]], [_const("x2")]),
    ("sin and cos", ["sin(x1)*cos(x2) + 0.3*cos(x1 - u1)", "sin(2*x2 - x1)"], ["x1", "x2", "u1"],
     lambda v: [np.sin(v["x1"]) * np.cos(v["x2"]) + 0.3 * np.cos(v["x1"] - v["u1"]), np.sin(2 * v["x2"] - v["x1"])],
     []),
    ("min and max", ["min(x1, 2*x2) - max(x2, -u1, 0.5*x1)"], ["x1", "x2", "u1"],
     lambda v: [np.minimum(v["x1"], 2 * v["x2"]) - np.maximum(np.maximum(v["x2"], -v["u1"]), 0.5 * v["x1"])],
     [_set("x1", lambda v, c: 2 * v["x2"] + c), _set("u1", lambda v, c: -v["x2"] + c),
      _set("x1", lambda v, c: 2 * v["x2"] + c)]),
    ("nested sat(abs(.))", ["sat(abs(x1 - 2*x2)) + abs(sat(x2) - 0.5*x1)"], ["x1", "x2"],
     lambda v: [sat(np.abs(v["x1"] - 2 * v["x2"])) + np.abs(sat(v["x2"]) - 0.5 * v["x1"])],
     [_set("x1", lambda v, c: 2 * v["x2"] + c), _const("x2"), _set("x1", lambda v, c: 2 * sat(v["x2"]) + c)]),
]


def _sample(names: list[str], kinks: list[Callable[[Vec, np.ndarray], None]], rng: np.random.Generator,
            m: int = N_SAMPLES) -> Vec:
    """Points over five decades of scale; a fifth of them put some argument at or next to a kink."""
    v = {k: rng.standard_normal(m) * 10 ** rng.uniform(-2, 1.5, m) for k in names}
    for put in kinks:
        rows = rng.choice(m, m // (5 * len(kinks)), replace=False)
        sub = {k: a[rows] for k, a in v.items()}
        put(sub, rng.choice(KINKS, rows.size))
        for k in names:
            v[k][rows] = sub[k]
    return v


def _fd(fn: Callable[[Vec], list[np.ndarray]], v: Vec, var: str) -> list[np.ndarray]:
    up, dn = dict(v), dict(v)
    up[var] = v[var] + H
    dn[var] = v[var] - H
    return [(a - b) / (2 * H) for a, b in zip(fn(up), fn(dn), strict=True)]


def _assert_inside(box: list[list[Interval]], fn: Callable[[Vec], list[np.ndarray]], v: Vec, names: list[str],
                   label: str) -> None:
    for j, var in enumerate(names):
        for i, d in enumerate(_fd(fn, v, var)):
            iv = box[i][j]
            bad = (d < iv.lo - FD_TOL) | (d > iv.hi + FD_TOL)
            assert not bad.any(), (f"{label}: d f{i}/d {var} = {d[bad][:3]} at "
                                   f"{ {k: a[bad][:3] for k, a in v.items()} } outside [{iv.lo}, {iv.hi}]")


def _exprs(texts: list[str], names: list[str]) -> tuple[list[Any], list[Any]]:
    S = make_symbols(names)
    return [parse_expression(t, "test", S) for t in texts], [S[k] for k in names]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_whole_space_enclosure_contains_sampled_jacobians(case: Case) -> None:
    label, texts, names, fn, kinks = case
    exprs, syms = _exprs(texts, names)
    box = jacobian_box(exprs, syms, {})
    assert all(iv.bounded for row in box for iv in row), box  # all of these are globally Lipschitz
    _assert_inside(box, fn, _sample(names, kinks, np.random.default_rng(1)), names, label)


def test_paper_mode2_enclosures_contain_samples_and_are_the_exact_hulls() -> None:
    """The error and state dynamics certgen derives for the paper's mode 2 (symbolic_mode), against the
    hand derivation above; the boxes are the exact hulls of the partial derivatives (derived by hand:
    sat' in [0, 1], |.|' in [-1, 1], each attained)."""
    from certgen.model.nonlinear import symbolic_mode
    from certgen.spec.load import load_spec

    sm = symbolic_mode(load_spec(SPECS / "zhang_tanwani_2019.yaml").spec.modes[1], 1)
    rng = np.random.default_rng(2)
    kinks = [_const("x1"), _set("w1", lambda v, c: c - v["x1"]), _set("dy1", lambda v, c: c - v["x1"])]
    F_names, phi_names = ["x1", "x2", "w1", "w2"], ["x1", "x2", "e1", "e2", "w1", "w2", "dy1"]
    F_box = jacobian_box(list(sm.F), list(sm.xs + sm.ws), {})
    phi_box = jacobian_box(list(sm.phi), list(sm.xs + sm.es + sm.ws + sm.dys), {})
    _assert_inside(F_box, paper_F, _sample(F_names, kinks[:2], rng), F_names, "x' of mode 2")
    _assert_inside(phi_box, paper_phi, _sample(phi_names, kinks, rng), phi_names, "e' of mode 2")
    F_exact = [[(-0.25, 0.25), (1, 1), (0, 0), (0, 0)], [(-3, -1), (-2, -2), (-3, -2), (-2, -2)]]
    phi_exact = [[(-0.5, 0.5), (0, 0), (-2, -2), (1, 1), (0, 0), (0, 0), (1.75, 2.25)],
                 [(-1, 1), (0, 0), (-2, -2), (0, 0), (0, 0), (0, 0), (2, 3)]]
    assert [[(iv.lo, iv.hi) for iv in row] for row in F_box] == F_exact
    assert [[(iv.lo, iv.hi) for iv in row] for row in phi_box] == phi_exact


BOX_CASES = [
    ("x1**2*x2 - x2**3", lambda v: v["x1"] ** 2 * v["x2"] - v["x2"] ** 3),
    ("sqrt(1 + x1**2) + exp(-x1)*x2", lambda v: np.sqrt(1 + v["x1"] ** 2) + np.exp(-v["x1"]) * v["x2"]),
    ("x1/(2 + sin(x2))", lambda v: v["x1"] / (2 + np.sin(v["x2"]))),
    ("tanh(x1*x2) - abs(x1 - x2)**3", lambda v: np.tanh(v["x1"] * v["x2"]) - np.abs(v["x1"] - v["x2"]) ** 3),
    ("min(x1**2, 1 + x2)*cos(x1) + sat(x2**2 - x1)",
     lambda v: np.minimum(v["x1"] ** 2, 1 + v["x2"]) * np.cos(v["x1"]) + sat(v["x2"] ** 2 - v["x1"])),
]


@pytest.mark.parametrize(("text", "fn"), BOX_CASES, ids=[c[0] for c in BOX_CASES])
def test_box_enclosure_contains_sampled_jacobians(text: str, fn: Callable[[Vec], np.ndarray]) -> None:
    """On bounded boxes (where powers and exp have bounded derivatives) the enclosure must still hold."""
    (expr,), syms = _exprs([text], ["x1", "x2"])
    rng = np.random.default_rng(3)
    for _ in range(25):
        c, r = rng.uniform(-2.5, 2.5, 2), 10 ** rng.uniform(-2, 0.3, 2)
        box = {s: Interval(float(ci - ri), float(ci + ri)) for s, ci, ri in zip(syms, c, r, strict=True)}
        enc = [jacobian_box([expr], syms, box)[0]]
        # the difference quotient's segment must stay in the box
        v = {k: rng.uniform(ci - ri + 2 * H, ci + ri - 2 * H, 400) for k, ci, ri in zip(["x1", "x2"], c, r,
                                                                                         strict=True)}
        _assert_inside(enc, lambda w: [fn(w)], v, ["x1", "x2"], f"{text} on {box}")


@pytest.mark.parametrize(("text", "lo", "hi"), [("abs(x1)", -1.0, 1.0), ("sat(x1)", 0.0, 1.0),
                                                ("tanh(x1)", 0.0, 1.0), ("-x1 - 0.5*tanh(x2) + u1", -1.0, -1.0)])
def test_simple_enclosures_are_exact(text: str, lo: float, hi: float) -> None:
    (expr,), syms = _exprs([text], ["x1", "x2", "u1"])
    assert enclose_derivative(expr, syms[0], {}) == Interval(lo, hi)


def test_friction_enclosure_is_exact_in_the_velocity() -> None:
    (expr,), (x1, x2, u1) = _exprs(["-x1 - 0.5*tanh(x2) + u1"], ["x1", "x2", "u1"])
    assert enclose_derivative(expr, x2, {}) == Interval(-0.5, 0.0)
    assert enclose_derivative(expr, u1, {}) == Interval(1.0, 1.0)
    # on x2 in [1, 2]: -0.5 sech^2 is increasing in |x2|, so the hull is [-0.5 sech^2(1), -0.5 sech^2(2)]
    got = enclose_derivative(expr, x2, {x2: Interval(1.0, 2.0)})
    assert got.lo == pytest.approx(-0.5 * (1 - math.tanh(1) ** 2), rel=1e-15)
    assert got.hi == pytest.approx(-0.5 * (1 - math.tanh(2) ** 2), rel=1e-15)


# --- interval arithmetic -------------------------------------------------------------------------------


def test_zero_times_unbounded_is_zero() -> None:
    R = Interval(-INF, INF)
    assert Interval(0.0, 0.0) * R == Interval(0.0, 0.0)
    assert R * Interval(0.0, 0.0) == Interval(0.0, 0.0)
    assert Interval(0.0, 2.0) * Interval(1.0, INF) == Interval(0.0, INF)  # not nan
    assert Interval(-1.0, 0.0) * Interval(-INF, 5.0) == Interval(-5.0, INF)
    # an end product 0 * -inf first in the list: with nan there, min() would return nan
    assert Interval(0.0, 2.0) * Interval(-INF, 1.0) == Interval(-INF, 2.0)
    assert Interval(-INF, 0.0) * Interval(0.0, 3.0) == Interval(-INF, 0.0)
    # x1 * tanh(x2): d/dx1 is tanh(x2) in [-1, 1]; the x1 * d tanh(x2)/dx1 term is (unbounded) * 0
    (expr,), (x1, _) = _exprs(["x1*tanh(x2)"], ["x1", "x2"])
    assert enclose_derivative(expr, x1, {}) == Interval(-1.0, 1.0)


def test_powers() -> None:
    (sq, cube, quart, neg), (x, _) = _exprs(["x1**2", "x1**3", "x1**4", "x1**(-2)"], ["x1", "x2"])
    assert enclose(sq, {x: Interval(-2.0, 3.0)}) == Interval(0.0, 9.0)  # even power through 0: lower end 0
    assert enclose(sq, {x: Interval(-3.0, -2.0)}) == Interval(4.0, 9.0)
    assert enclose(sq, {}) == Interval(0.0, INF)
    assert enclose(sq, {x: Interval(-INF, -1.0)}) == Interval(1.0, INF)
    assert enclose(quart, {x: Interval(-3.0, -1.0)}) == Interval(1.0, 81.0)
    assert enclose(cube, {x: Interval(-2.0, 1.0)}) == Interval(-8.0, 1.0)
    assert enclose(cube, {x: Interval(-INF, 2.0)}) == Interval(-INF, 8.0)
    assert enclose(neg, {x: Interval(1.0, 2.0)}) == Interval(0.25, 1.0)
    assert not enclose(neg, {x: Interval(-1.0, 1.0)}).bounded
    assert enclose_derivative(sq, x, {x: Interval(-2.0, 3.0)}) == Interval(-4.0, 6.0)


def test_reciprocal() -> None:
    (rec,), (x, _) = _exprs(["1/x1"], ["x1", "x2"])
    assert enclose(rec, {x: Interval(-1.0, 2.0)}) == Interval(-INF, INF)  # through 0: unbounded
    assert enclose(rec, {x: Interval(0.0, 2.0)}) == Interval(-INF, INF)
    assert enclose(rec, {x: Interval(2.0, 4.0)}) == Interval(0.25, 0.5)
    assert enclose(rec, {x: Interval(-4.0, -2.0)}) == Interval(-0.5, -0.25)
    assert enclose(rec, {x: Interval(1.0, INF)}) == Interval(0.0, 1.0)
    assert not enclose_derivative(rec, x, {x: Interval(-1.0, 2.0)}).bounded
    assert enclose_derivative(rec, x, {x: Interval(2.0, 4.0)}) == Interval(-0.25, -1 / 16)


# Regression: exp(1) auto-evaluates to sympy's NumberSymbol E, which is a constant but not is_Number.
def test_constant_number_symbols_are_numbers() -> None:
    (expr,), (x, _) = _exprs(["exp(1)*x1"], ["x1", "x2"])
    got = enclose_derivative(expr, x, {})
    # an irrational constant is enclosed by the floats one ulp either side of its nearest float
    assert got.lo <= math.e <= got.hi and got.hi - got.lo <= 4 * math.ulp(math.e)


# --- the paper's mode 2: certified when corrected, refused as printed ----------------------------------


@pytest.fixture(scope="module")
def paper_cert():
    return analyze(SPECS / "zhang_tanwani_2019.yaml", OPTS)


@pytest.fixture(scope="module")
def printed_cert():
    return analyze(ASSETS / "zhang_tanwani_2019_as_printed.yaml", OPTS)


def test_corrected_nonlinear_mode_is_certified_and_its_lyapunov_claims_hold(paper_cert) -> None:
    """Mode 2 corrected: x' = F(x, 0) = (x2 + |x1|/4, -2 x1 - 2 x2) has the Jacobians [[s/4, 1], [-2, -2]],
    s in [-1, 1] (Clarke), and e' = (e2 - 2 e1, -2 e1) at d_y = 0 (derived by hand above). V_c and V_o
    must decrease at the certificate's rates a_c, a_o on both, and along the true field at random points."""
    assert paper_cert.verdict == "certified", paper_cert.reasons
    m2 = next(m for m in paper_cert.modes if m.name == "mode2")
    Pc, Po = np.array(m2.P_c), np.array(m2.P_o)
    for s in (-1.0, 1.0):
        A = np.array([[0.25 * s, 1.0], [-2.0, -2.0]])
        assert np.linalg.eigvalsh(A.T @ Pc + Pc @ A + m2.a_c * Pc).max() <= 1e-9 * np.linalg.norm(Pc, 2)
    Ao = np.array([[-2.0, 1.0], [-2.0, 0.0]])
    assert np.linalg.eigvalsh(Ao.T @ Po + Po @ Ao + m2.a_o * Po).max() <= 1e-9 * np.linalg.norm(Po, 2)
    rng = np.random.default_rng(4)
    x = rng.standard_normal((20_000, 2)) * 10 ** rng.uniform(-3, 3, (20_000, 1))
    x[:2000, 0] = rng.choice(KINKS, 2000)
    F = np.stack(paper_F({"x1": x[:, 0], "x2": x[:, 1], "w1": 0 * x[:, 0], "w2": 0 * x[:, 0]}), axis=1)
    lhs = 2 * np.einsum("ij,jk,ik->i", x, Pc, F)
    rhs = -m2.a_c * np.einsum("ij,jk,ik->i", x, Pc, x)
    assert np.all(lhs <= rhs + PTOL * (np.abs(lhs) + np.abs(rhs)))
    assert all(c.status != "failed" for c in paper_cert.checks if c.mode == "mode2")


def printed_closed_loop(x: np.ndarray) -> np.ndarray:
    """The printed mode 2 without sampling: x1' = x2 + |x1|/4, x2' = sat(x1) + u, u = sat(x1) - 2 x1 - 2 x2."""
    u = sat(x[0]) - 2 * x[0] - 2 * x[1]
    return np.array([x[1] + 0.25 * abs(x[0]), sat(x[0]) + u])


def fd_jacobian(F: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float = 1e-7) -> np.ndarray:
    return np.stack([(F(x + h * ej) - F(x - h * ej)) / (2 * h) for ej in np.eye(x.size)], axis=1)


def test_printed_nonlinear_mode_is_refused_with_witnesses_that_hold_in_numpy(printed_cert) -> None:
    assert printed_cert.verdict == "not-certified"
    assert any("mode2" in r for r in printed_cert.reasons)
    failed = [c for c in printed_cert.checks if c.status == "failed"]
    assert failed and all(c.mode == "mode2" for c in failed)
    eq = [c for c in failed if "equilibrium" in c.name and c.witness]
    jac = [c for c in failed if "Jacobian" in c.name and c.witness]
    assert eq and jac, [c.name for c in failed]
    for c in eq:
        x = np.array([c.witness["x1"], c.witness["x2"]])
        assert np.linalg.norm(printed_closed_loop(x)) < 1e-9
        assert np.linalg.norm(x) > 1e-3
    for c in jac:
        x = np.array([c.witness["x1"], c.witness["x2"]])
        lam = np.linalg.eigvals(fd_jacobian(printed_closed_loop, x))
        assert lam.real.max() > 0.2  # 0.25 on 0 < x1 < 1 (the smooth piece the witness lies on)
        assert c.worst_margin == pytest.approx(-lam.real.max(), abs=1e-6)


# --- the CLI screens the spec ----------------------------------------------------------------------------

#: a two-mode friction spec; {f2} is the second plant equation of mode 'stiff'
FRICTION = """\
certgen: 1
name: tanh-friction
kind: sampled-output-feedback
dwell: {{N0: 1}}
design: {{lambda: 0.5}}
modes:
  - name: soft
    plant:
      f: ["x2", "-x1 - 0.5*tanh(x2) + u1"]
      h: ["x2"]
    observer:
      f: ["z2", "-z1 - 0.5*tanh(y1) + u1 + 2*(y1 - z2)"]
    controller:
      k: ["-z1 - z2"]
{given}  - name: stiff
    plant:
      f: ["x2", "{f2}"]
      h: ["x2"]
    observer:
      f: ["z2", "-z1 - 0.5*tanh(y1) + u1 + 3*(y1 - z2)"]
    controller:
      k: ["-2*z1 - 2*z2"]
"""


def friction(f2: str = "-x1 - 0.5*tanh(x2) + u1", given: str = "") -> str:
    return FRICTION.format(f2=f2.replace("\\", "\\\\").replace('"', '\\"'), given=given)


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


@pytest.mark.parametrize("term", ["x1**3 + u1", "x1*x2 + u1", "exp(x1) + u1", "sin(x1**2) + u1",
                                  "sqrt(abs(x1)) + u1", "sign(x1) + u1"])
def test_non_lipschitz_term_is_a_spec_error_naming_its_path(write_spec, term: str) -> None:
    res = invoke("analyze", str(write_spec(friction(f2=term))), "--points", "1000")
    assert res.exit_code == 2, res.output
    assert "modes[1].plant.f[1]" in res.output
    assert "Lipschitz" in res.output


# Regression: spec errors found after loading (check_lipschitz) must name the file too (DESIGN.md).
def test_non_lipschitz_message_names_the_file(write_spec) -> None:
    path = write_spec(friction(f2="x1**3 + u1"), name="cubic.yaml")
    res = invoke("analyze", str(path), "--points", "1000")
    assert "cubic.yaml" in res.output


ESCAPES = [
    ("attribute", "x1.__class__"),
    ("dunder", "__import__('os').system('true')"),
    ("dunder name", "x1 + __builtins__"),
    ("lambda", "lambda: x1"),
    ("import", "import os"),
    ("call of a builtin", "eval('1')"),
    ("power tower", "9**9**9**9"),
    ("nested parentheses", "(" * 1900 + "x1" + ")" * 1900),
    ("nested calls", "sat(" * 200 + "x1" + ")" * 200),
    ("nested deeper than the limit", "(" * 300 + "x1" + ")" * 300),
    ("unary chain", "-" * 900 + "x1"),
    ("very long", "+".join(["x1"] * 3000)),
]


@pytest.mark.parametrize(("label", "text"), ESCAPES, ids=[e[0] for e in ESCAPES])
def test_grammar_escapes_are_rejected_fast(write_spec, label: str, text: str) -> None:
    path = write_spec(friction(f2=text))
    invoke("analyze", str(path), "--points", "1000")  # warm the imports
    t0 = time.perf_counter()
    res = invoke("analyze", str(path), "--points", "1000")
    elapsed = time.perf_counter() - t0
    assert res.exit_code == 2, res.output
    assert "modes[1].plant.f[1]" in res.output
    assert elapsed < 5.0, f"{label}: {elapsed:.2f} s"  # a computed 9**9**9**9 would never return


# --- a friction design of our own, end to end ----------------------------------------------------------
#
# Plant: a unit mass on a spring with velocity-saturating friction, x1' = x2, x2' = -x1 - 0.5 tanh(x2) + u,
# measuring the velocity y = x2. Globally Lipschitz: d/dx2 of -0.5 tanh(x2) lies in [-0.5, 0]. The
# observer injects the friction through the measured (sampled) velocity, z2' = ... - 0.5 tanh(y) ...,
# so the error dynamics at d_y = 0 are linear, e' = [[0, 1], [-1, -l]] e, as (L4) needs; the
# controllers u = -z1 - z2 and u = -2 z1 - 2 z2 make the Jacobians [[0, 1], [-1 - c, -c - s/2]],
# s in [0, 1], Hurwitz.

FRICTION_MODES = {"soft": (1.0, 2.0), "stiff": (2.0, 3.0)}  # (controller gain c, observer gain l)


def friction_margin(cert: Any, mode: str, w: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """-rate S - S' along the friction loop, and the absolute size of its terms; rows of w are
    (x1, x2, e1, e2, dy, dz1, dz2, s_o, s_c) with eta = s^2 (the flow set: |dy| <= mu_o s_o, |dz| <= mu_c s_c)."""
    c, gain = FRICTION_MODES[mode]
    mc = next(m for m in cert.modes if m.name == mode)
    sm = next(m for m in cert.sampling.modes if m.name == mode)
    Po, Pc, wt = np.array(mc.P_o), np.array(mc.P_c), mc.weight
    x, e, dy, dz = w[:, 0:2], w[:, 2:4], w[:, 4], w[:, 5:7]
    so, sc = w[:, 7], w[:, 8]
    z = x + e
    zd = z + dz
    ud = -c * zd[:, 0] - c * zd[:, 1]
    yd = x[:, 1] + dy
    xdot = np.stack([x[:, 1], -x[:, 0] - 0.5 * np.tanh(x[:, 1]) + ud], axis=1)
    zdot = np.stack([z[:, 1], -z[:, 0] - 0.5 * np.tanh(yd) + ud + gain * (yd - z[:, 1])], axis=1)
    edot = zdot - xdot
    q = lambda a, M, b: np.einsum("ij,jk,ik->i", a, M, b)  # noqa: E731
    eta_o, eta_c = so**2, sc**2
    terms = [-rate * wt * q(e, Po, e), -rate * q(x, Pc, x), -rate * eta_o, -rate * eta_c,
             -2 * wt * q(e, Po, edot), -2 * q(x, Pc, xdot),
             sm.beta_o * eta_o, -sm.rho_o * x[:, 1] ** 2, -sm.gamma_o * dy**2,
             sm.beta_c * eta_c, -sm.rho_c * np.sum(z**2, axis=1) / 4, -sm.gamma_c * np.sum(dz**2, axis=1)]
    return sum(terms), sum(np.abs(t) for t in terms)


def friction_flow_points(cert: Any, mode: str, m: int, rng: np.random.Generator) -> np.ndarray:
    sm = next(s for s in cert.sampling.modes if s.name == mode)
    xe = rng.standard_normal((m, 4)) * 10 ** rng.uniform(-3, 3, (m, 1))
    so = np.linalg.norm(xe, axis=1) * 10 ** rng.uniform(-3, 3, m)
    sc = np.linalg.norm(xe, axis=1) * 10 ** rng.uniform(-3, 3, m)
    dy = sm.mu_o * so * rng.uniform(-1, 1, m)
    dy[: m // 2] = sm.mu_o * so[: m // 2] * rng.choice([-1.0, 1.0], m // 2)  # on the event boundary
    u = rng.standard_normal((m, 2))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    dz = u * (sm.mu_c * sc * np.where(rng.uniform(size=m) < 0.5, 1.0, rng.uniform(size=m)))[:, None]
    return np.concatenate([xe, dy[:, None], dz, so[:, None], sc[:, None]], axis=1)


def test_friction_design_is_certified_and_its_flow_claim_holds_in_numpy(write_spec) -> None:
    cert = analyze(write_spec(friction()), OPTS)
    assert cert.verdict == "certified", cert.reasons
    rate = cert.sampling.lambda_ * cert.sampling.c0
    assert rate > 0
    assert cert.tau_a_bound == pytest.approx(math.log(max(cert.chi_bar, 1.0)) / rate, rel=1e-12)
    assert cert.tau_a_bound >= math.log(max(cert.chi_bar, 1.0)) / rate
    rng = np.random.default_rng(5)
    for mode in FRICTION_MODES:
        w = friction_flow_points(cert, mode, 50_000, rng)
        margin, size = friction_margin(cert, mode, w, rate)
        worst = int(np.argmin(margin / size))
        assert np.all(margin >= -PTOL * size), (mode, w[worst], margin[worst])


def test_friction_design_with_loose_thresholds_is_refused_with_a_flow_witness(write_spec, tmp_path) -> None:
    """Thresholds mu = 0.5 (far above D2's) break the flow-set decrease: the grid witness must lie in the
    flow set and violate the claim at the rate the check used (lambda c0 clipped at 0), by the same
    normalised margin, in numpy."""
    given = "    given: {mu_o: 0.5, mu_c: 0.5}\n"
    out = tmp_path / "out"
    res = invoke("analyze", str(write_spec(friction(given=given))), "--points", "2000", "-o", str(out),
                 "--format", "json", "--no-compare")
    assert res.exit_code == 1, res.output
    from certgen.certificate import Certificate

    cert = Certificate.model_validate(json.loads(next(Path(out).glob("*.json")).read_text()))
    flows = [c for c in cert.checks if c.name.startswith("flow set:") and c.status == "failed"]
    assert flows and flows[0].mode == "soft"
    chk = flows[0]
    keys = ["x1", "x2", "e1", "e2", "dy1", "dz1", "dz2", "sqrt_eta_o", "sqrt_eta_c"]
    w = np.array([[chk.witness[k] for k in keys]])
    sm = next(s for s in cert.sampling.modes if s.name == "soft")
    assert abs(w[0, 4]) <= sm.mu_o * w[0, 7] * (1 + 1e-12)
    assert np.linalg.norm(w[0, 5:7]) <= sm.mu_c * w[0, 8] * (1 + 1e-12)
    rate = max(cert.sampling.lambda_ * cert.sampling.c0, 0.0)
    margin, size = friction_margin(cert, "soft", w, rate)
    assert margin[0] < -1e-6 * size[0]
    assert margin[0] / float(w[0] @ w[0]) == pytest.approx(chk.worst_margin, rel=1e-6)
    assert any("soft" in r and "flow set" in r for r in cert.reasons)


@pytest.mark.parametrize("text", ["-2*e1 + e2", "2*e1 + 2*e2", "sqrt(2)*e1 - e2/3", "(e1 + e2)*3 - e1",
                                  "e1*e2 + e1", "sat(e1) - e2", "(e1 + 1)**2 - 1 - 2*e1"])
def test_the_simplify_shortcut_keeps_the_jacobian_enclosure(text: str) -> None:
    """certgen.model.nonlinear._simplified skips sympy.simplify for affine forms only; there the Jacobian box of
    the raw form is the simplified form's (both the constant coefficients), and every other form is simplified."""
    import sympy as sp

    from certgen.model.nonlinear import _simplified

    S = make_symbols(["e1", "e2"])
    ex = parse_expression(text, "f", S)
    syms = [S["e1"], S["e2"]]
    got = _simplified(ex)
    affine = ex.is_polynomial(*syms) and sp.Poly(ex, *syms).total_degree() <= 1
    assert (got is ex) == affine, text
    box = {s: Interval(-2.0, 3.0) for s in syms}
    raw, simp = jacobian_box([ex], syms, box), jacobian_box([sp.simplify(ex)], syms, box)
    if affine:
        assert [(iv.lo, iv.hi) for iv in raw[0]] == [(iv.lo, iv.hi) for iv in simp[0]], text
        # and it is the constant coefficient (up to the outward rounding of an irrational one)
        assert all(iv.hi - iv.lo <= 1e-15 * max(1.0, abs(iv.lo)) for iv in raw[0]), text
