"""Numerical robustness: badly scaled modes, modes on the edge of stability and near-singular given P.

Each case must end in exit 0, 1 or 3 with a message, and a certificate (exit 0) must be right: it
is re-verified here in 60-digit arithmetic (mpmath), independently of certgen's float checks, on the
inequalities the ADT bound rests on (Corollary 1, identity jumps):

* M_p = blkdiag(P_c, w P_o) > 0 and the dissipation inequality of V_p(z) = z'M_p z for
  z' = [[A, B], [0, F]] z + [0; G] d, i.e. [[Acl'M + M Acl + a_p M, M E], [E'M, -gamma_p I]] <= 0;
* chi_bar M_p - M_q >= 0 for every switch p -> q;
* tau_a_bound >= ln(chi_bar) / a with a = min_p a_p.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mpmath as mp
import pytest

from certgen.certificate import Certificate
from certgen.cli.app import run_one
from certgen.spec.load import load_spec
from tests.helpers import SPECS

#: digits of the independent verification
DPS = 60
#: an eigenvalue counts as <= 0 when it is below this, relative to the matrix's 1-norm
REL_TOL = mp.mpf(10) ** -40
POINTS = 1000

I2 = "[[-1.0, 0.0], [0.0, -1.0]]"


def _mode(name: str, A: str, B: str, F: str, G: str, given: str = "") -> str:
    out = f"  - name: {name}\n    A: {A}\n    B: {B}\n    F: {F}\n    G: {G}\n"
    return out + (f"    given: {given}\n" if given else "")


PLAIN = _mode("plain", I2, "[[1.0], [0.0]]", "[[-1.0]]", "[[1.0]]")

CASES: dict[str, str] = {
    # badly scaled: entries from 1e-6 to 1e6 (the LMI stage solves for A/||A||)
    "scaled_mixed": _mode("m", "[[-1.0e6, 1.0e-6], [1.0e-6, -1.0e6]]", "[[1.0e6], [1.0e-6]]", "[[-1.0e-6]]",
                          "[[1.0e6]]") + PLAIN,
    "scaled_small": _mode("m", "[[-1.0e-6, 0.0], [0.0, -2.0e-6]]", "[[1.0e-6], [0.0]]", "[[-1.0e-6]]",
                          "[[1.0e-6]]")
    + _mode("n", "[[-2.0e-6, 0.0], [1.0e-6, -1.0e-6]]", "[[0.0], [1.0e-6]]", "[[-3.0e-6]]", "[[1.0e-6]]"),
    "scaled_large": _mode("m", "[[-1.0e6, 0.0], [0.0, -2.0e6]]", "[[1.0e6], [0.0]]", "[[-1.0e6]]", "[[1.0e6]]")
    + _mode("n", "[[-2.0e6, 0.0], [1.0e6, -1.0e6]]", "[[0.0], [1.0e6]]", "[[-3.0e6]]", "[[1.0e6]]"),
    "scaled_diagonal_spread": _mode("m", "[[-1.0e-6, 0.0], [0.0, -1.0e6]]", "[[1.0], [1.0]]", "[[-1.0]]",
                                    "[[1.0]]") + PLAIN,
    "scaled_non_normal": _mode("m", "[[-1.0e-6, 1.0e6], [0.0, -1.0e-6]]", "[[1.0], [1.0]]", "[[-1.0]]",
                               "[[1.0]]") + PLAIN,
    # on the edge of stability: an eigenvalue at -1e-9 (and its unstable mirror image)
    "edge_plant": _mode("m", "[[-1.0e-9, 0.0], [0.0, -1.0]]", "[[1.0], [0.0]]", "[[-1.0]]", "[[1.0]]") + PLAIN,
    "edge_estimator": _mode("m", I2, "[[1.0], [0.0]]", "[[-1.0e-9]]", "[[1.0]]") + PLAIN,
    "edge_jordan_block": _mode("m", "[[-1.0e-9, 1.0], [0.0, -1.0e-9]]", "[[1.0], [0.0]]", "[[-1.0]]", "[[1.0]]")
    + PLAIN,
    "edge_unstable": _mode("m", "[[1.0e-9, 0.0], [0.0, -1.0]]", "[[1.0], [0.0]]", "[[-1.0]]", "[[1.0]]") + PLAIN,
    # near-singular given P (eigenvalues 1e-12 and 2; 1e-15 and 1; a 1e-300 P_o; exactly singular)
    "given_P_c_near_singular": _mode("m", I2, "[[1.0], [0.0]]", "[[-1.0]]", "[[1.0]]",
                                     "{P_c: [[1.0, 0.999999999999], [0.999999999999, 1.0]]}") + PLAIN,
    "given_P_c_tiny_eigenvalue": _mode("m", I2, "[[1.0], [0.0]]", "[[-1.0]]", "[[1.0]]",
                                       "{P_c: [[1.0, 0.0], [0.0, 1.0e-15]]}") + PLAIN,
    "given_P_o_tiny": _mode("m", I2, "[[1.0], [0.0]]", "[[-1.0]]", "[[1.0]]", "{P_o: [[1.0e-300]]}") + PLAIN,
    "given_P_c_singular": _mode("m", I2, "[[1.0], [0.0]]", "[[-1.0]]", "[[1.0]]",
                                "{P_c: [[1.0, 1.0], [1.0, 1.0]]}") + PLAIN,
}


def _write(tmp_path: Path, name: str, modes: str) -> Path:
    p = tmp_path / f"{name}.yaml"
    p.write_text(f"certgen: 1\nname: {name.replace('_', '-')}\nkind: cascade\nmodes:\n{modes}", encoding="utf-8")
    return p


# --- the independent verifier ---------------------------------------------------------------------

def _m(rows: list[list[float]]) -> mp.matrix:
    return mp.matrix([[mp.mpf(x) for x in r] for r in rows])


def _place(out: mp.matrix, block: mp.matrix, r: int, c: int) -> None:
    for i in range(block.rows):
        for j in range(block.cols):
            out[r + i, c + j] = block[i, j]


def _eig(S: mp.matrix) -> list[mp.mpf]:
    return list(mp.eigsy((S + S.T) / 2, eigvals_only=True))


@dataclass(frozen=True)
class Verdict:
    problems: list[str]
    chi: mp.mpf
    needed_tau: mp.mpf


def verify_certificate(spec_path: Path, cert: Certificate) -> Verdict:
    """Re-check a jump-free cascade certificate in DPS-digit arithmetic; lists every violated claim."""
    spec = load_spec(spec_path).spec
    problems: list[str] = []
    Ms: dict[str, mp.matrix] = {}
    with mp.workdps(DPS):
        for mode, mc in zip(spec.modes, cert.modes, strict=True):
            A, B, F, G = _m(mode.A), _m(mode.B), _m(mode.F), _m(mode.G)  # type: ignore[union-attr]
            nc, no, nd = A.rows, F.rows, G.cols
            M = mp.zeros(nc + no, nc + no)
            _place(M, _m(mc.P_c), 0, 0)
            _place(M, mp.mpf(mc.weight) * _m(mc.P_o), nc, nc)
            if min(_eig(M)) <= 0:
                problems.append(f"{mc.name}: M_p is not positive definite")
            Acl = mp.zeros(nc + no, nc + no)
            _place(Acl, A, 0, 0)
            _place(Acl, B, 0, nc)
            _place(Acl, F, nc, nc)
            E = mp.zeros(nc + no, nd)
            _place(E, G, nc, 0)
            n = nc + no
            L = mp.zeros(n + nd, n + nd)
            _place(L, Acl.T * M + M * Acl + mp.mpf(mc.a_p) * M, 0, 0)
            _place(L, M * E, 0, n)
            _place(L, (M * E).T, n, 0)
            _place(L, -mp.mpf(mc.gamma_p) * mp.eye(nd), n, n)
            top = max(_eig(L))
            if top > REL_TOL * mp.mnorm(L, 1):
                problems.append(f"{mc.name}: V_p' <= -a_p V_p + gamma_p |d|^2 fails (lambda_max = {top})")
            Ms[mc.name] = M
        chi = mp.mpf(1)
        for p, Mp in Ms.items():
            Linv = mp.inverse(mp.cholesky(Mp))
            for q, Mq in Ms.items():
                if p != q:
                    chi = max(chi, max(_eig(Linv * Mq * Linv.T)))
        if len(Ms) > 1 and cert.chi_bar is not None and mp.mpf(cert.chi_bar) < chi:
            problems.append(f"chi_bar = {cert.chi_bar!r} is below the true jump gain {chi}")
        a = min(mp.mpf(mc.a_p) for mc in cert.modes)
        needed = mp.log(chi) / a if chi > 1 else mp.mpf(0)
        if cert.tau_a_bound is None or mp.mpf(cert.tau_a_bound) < needed * (1 - mp.mpf(10) ** -14):
            problems.append(f"tau_a_bound = {cert.tau_a_bound!r} is below ln(chi)/a = {needed}")
    return Verdict(problems, chi, needed)


# --- the cases ------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(CASES))
def test_hard_case_ends_in_a_sound_verdict(name: str, tmp_path: Path) -> None:
    spec = _write(tmp_path, name, CASES[name])
    code, cert, msg = run_one(spec, None, POINTS, None)
    assert code in (0, 1, 3), msg
    assert "internal error" not in msg, msg
    if code == 3:
        assert msg.startswith("numerical failure: ") and len(msg) > 40, msg
        return
    assert cert is not None
    if code == 1:
        assert cert.reasons and all(r.strip() for r in cert.reasons)
        return
    verdict = verify_certificate(spec, cert)
    assert verdict.problems == [], verdict.problems


@pytest.mark.parametrize("objective", ["lyapunov", "max-decay"])
def test_edge_of_stability_gives_a_huge_but_sound_bound(objective: str, tmp_path: Path) -> None:
    spec = _write(tmp_path, "edge", CASES["edge_plant"])
    code, cert, msg = run_one(spec, objective, POINTS, None)
    assert code == 0, msg
    assert cert is not None and cert.tau_a_bound is not None
    # a_c <= |lambda| / 1 up to the eigen-structure: the decay rate can not beat the slowest mode
    assert min(m.a_c for m in cert.modes) <= 1e-9
    assert verify_certificate(spec, cert).problems == []


def test_unstable_mode_names_mode_and_eigenvalue(tmp_path: Path) -> None:
    spec = _write(tmp_path, "unstable", CASES["edge_unstable"])
    code, cert, msg = run_one(spec, None, POINTS, None)
    assert code == 1 and cert is not None
    assert any("mode 'm'" in r and "not Hurwitz" in r and "1e-09" in r for r in cert.reasons), cert.reasons


def test_singular_given_P_is_refused_with_its_eigenvalue(tmp_path: Path) -> None:
    spec = _write(tmp_path, "singular", CASES["given_P_c_singular"])
    code, cert, msg = run_one(spec, None, POINTS, None)
    assert code == 1 and cert is not None
    assert any("given P_c fails" in r and "lambda_min(P_c) = " in r for r in cert.reasons), cert.reasons
    assert cert.tau_a_bound is None


def test_verifier_catches_a_tampered_certificate(tmp_path: Path) -> None:
    """The verifier is not vacuous: an overstated rate or an understated bound is caught."""
    spec = SPECS / "cascade_two_mode.yaml"
    code, cert, msg = run_one(spec, None, POINTS, None)
    assert code == 0 and cert is not None, msg
    assert verify_certificate(spec, cert).problems == []
    fast = [m.model_copy(update={"a_p": m.a_p * 1.5}) for m in cert.modes]
    assert any("fails" in p for p in verify_certificate(spec, cert.model_copy(update={"modes": fast})).problems)
    assert cert.tau_a_bound is not None
    short = cert.model_copy(update={"tau_a_bound": cert.tau_a_bound * (1 - 1e-9)})
    assert any("tau_a_bound" in p for p in verify_certificate(spec, short).problems)
    low_chi = cert.model_copy(update={"chi_bar": float(verify_certificate(spec, cert).chi) * (1 - 1e-9)})
    assert any("chi_bar" in p for p in verify_certificate(spec, low_chi).problems)


# Regression: ||P_c B||^2 ~ 1e600 used to raise OverflowError (internal error).
def test_huge_given_P_is_a_numerical_failure_not_an_internal_error(tmp_path: Path) -> None:
    spec = _write(tmp_path, "huge", _mode("m", I2, "[[1.0], [0.0]]", "[[-1.0]]", "[[1.0]]",
                                          "{P_c: [[1.0e300, 0.0], [0.0, 1.0e300]]}") + PLAIN)
    code, cert, msg = run_one(spec, None, POINTS, None)
    assert code in (1, 3) and "internal error" not in msg, msg
