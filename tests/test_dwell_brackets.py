"""The dwell-time brackets in cascade certificates (issue #19): the certified MDT and the destabilising signals,
re-checked here by an independent matrix-exponential product built from the spec, in both directions."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from certgen.numeric import fmt_up
from certgen.pipeline import Options, run_analysis
from certgen.spec.load import load_spec
from tests.helpers import SPECS


def _rho_of_signal(model: object, modes: list[str], dwells: list[float]) -> float:
    by = {m.name: m for m in model.modes}  # type: ignore[attr-defined]
    M = None
    for i, (name, T) in enumerate(zip(modes, dwells, strict=True)):
        m = by[name]
        A = np.block([[m.A, m.B], [np.zeros((m.F.shape[0], m.A.shape[0])), m.F]])
        step = sla.expm(A * T)
        nxt = modes[(i + 1) % len(modes)]
        jump = model.jumps.get((name, nxt))  # type: ignore[attr-defined]
        J = np.eye(A.shape[0]) if jump is None else jump.J
        step = J @ step
        M = step if M is None else step @ M
    assert M is not None
    return float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.mark.parametrize("spec", ["cascade_two_mode.yaml"])
def test_the_bracket_holds_in_both_directions(spec: str) -> None:
    analysis = run_analysis(load_spec(SPECS / spec), Options(points=500, compare=True))
    cert, d = analysis.certificate, analysis.certificate.dwell
    assert d is not None and d.mdt is not None and d.mdt_lower is not None
    # every reported destabilising signal is destabilising (independent product, jumps included)
    for w in (d.mdt_lower, d.adt_lower):
        if w is not None:
            assert _rho_of_signal(analysis.model, w.modes, w.dwells) > 1
    # an MDT witness's bound is its shortest dwell
    assert min(d.mdt_lower.dwells) == pytest.approx(d.mdt_lower.bound, rel=1e-12)
    # certified values are never below a destabilising signal's (else the certificate would be false)
    assert d.mdt >= d.mdt_lower.bound
    if d.adt_lower is not None:
        assert cert.tau_a_bound is not None and cert.tau_a_bound >= d.adt_lower.bound
    # the MDT certificate is tight on this spec: within 5% of the unstable signal found
    assert d.mdt / d.mdt_lower.bound <= 1.05


def test_nonlinear_cascades_get_only_the_common_lyapunov_bracket() -> None:
    # e^{AT} is not affine in A, so Geromel & Colaneri and the monodromy witnesses do not apply to an enclosure;
    # one common quadratic V at every vertex does (docs/dwell_time.md §D8; tests/test_common_lyapunov.py checks it
    # along the true vector field)
    analysis = run_analysis(load_spec(SPECS / "cascade_nonlinear.yaml"), Options(points=500, compare=True))
    d = analysis.certificate.dwell
    assert d is not None and d.common and d.mdt == 0.0 and d.mdt_lower is None and d.adt_lower is None


def _sym_basis(n: int, d: int) -> np.ndarray:
    """Orthonormal basis of the symmetric tensors of order d on R^n, written here (one column per monomial)."""
    import itertools

    cols = []
    for combo in itertools.combinations_with_replacement(range(n), d):
        v = np.zeros(n**d)
        for perm in set(itertools.permutations(combo)):
            v[np.ravel_multi_index(perm, (n,) * d)] = 1.0
        cols.append(v / np.linalg.norm(v))
    return np.array(cols).T


def _kron_pow(M: np.ndarray, d: int) -> np.ndarray:
    out = np.ones((1, 1))
    for _ in range(d):
        out = np.kron(out, M)
    return out


def _lifted(A: np.ndarray, d: int) -> np.ndarray:
    """The generator of w = U'x^(x d) along x' = Ax: U' (sum of I (x) .. (x) A (x) .. (x) I) U."""
    n = A.shape[0]
    U = _sym_basis(n, d)
    S = sum(np.kron(np.kron(_kron_pow(np.eye(n), k), A), _kron_pow(np.eye(n), d - 1 - k)) for k in range(d))
    return U.T @ S @ U


def _lifted_map(M: np.ndarray, d: int) -> np.ndarray:
    U = _sym_basis(M.shape[0], d)
    return U.T @ _kron_pow(M, d) @ U


def _block(model: object, states: list[int]) -> tuple[list[np.ndarray], dict[tuple[int, int], np.ndarray]]:
    """The spec's unforced cascade on (x, e), restricted to the coordinates [start, stop), with its jumps."""
    lo, hi = states
    modes = model.modes  # type: ignore[attr-defined]
    As = [np.block([[m.A, m.B], [np.zeros((m.F.shape[0], m.A.shape[0])), m.F]])[lo:hi, lo:hi] for m in modes]
    Js = {}
    for i, mi in enumerate(modes):
        for j, mj in enumerate(modes):
            if i != j:
                jump = model.jumps.get((mi.name, mj.name))  # type: ignore[attr-defined]
                Js[(i, j)] = (np.eye(hi - lo) if jump is None else jump.J[lo:hi, lo:hi])
    return As, Js


def _gc_margin_independent(As: list[np.ndarray], Js: dict[tuple[int, int], np.ndarray], P: list[np.ndarray],
                           T: float, degree: int) -> float:
    """Geromel & Colaneri at T on the degree-d lift, written here: P_i > 0, A_i'P_i + P_iA_i < 0,
    (J e^{A_i T})' P_j (J e^{A_i T}) < P_i, with every matrix lifted by the tensor power."""
    worst = np.inf
    for i, A in enumerate(As):
        Ad = _lifted(A, degree)
        worst = min(worst, np.linalg.eigvalsh(P[i])[0], -np.linalg.eigvalsh(Ad.T @ P[i] + P[i] @ Ad)[-1])
        for j in range(len(As)):
            if i != j:
                M = _lifted_map(Js[(i, j)] @ sla.expm(A * T), degree)
                worst = min(worst, -np.linalg.eigvalsh(M.T @ P[j] @ M - P[i])[-1])
    return float(worst)


def _adt_of_block(As: list[np.ndarray], Js: dict[tuple[int, int], np.ndarray], P: list[np.ndarray],
                  degree: int) -> float:
    """Hespanha & Morse's ln(mu)/a recomputed here: a the smallest generalised eigenvalue of -(A_d'P + PA_d)
    against P, mu the largest of J_d'P_jJ_d against P_i."""
    a = min(sla.eigh(-(_lifted(A, degree).T @ Pi + Pi @ _lifted(A, degree)), Pi, eigvals_only=True)[0]
            for A, Pi in zip(As, P, strict=True))
    mu = max(sla.eigh(_lifted_map(J, degree).T @ P[j] @ _lifted_map(J, degree), P[i], eigvals_only=True)[-1]
             for (i, j), J in Js.items())
    assert a > 0
    return float(np.log(mu) / a) if mu > 1 else 0.0


@pytest.mark.parametrize("spec", ["dwell_pair_3.yaml", "cascade_two_mode.yaml"])
def test_adt_for_every_n0_is_bracketed_and_recomputed(spec: str) -> None:
    """Issue #19: the N0-uniform ADT of the unforced cascade (per diagonal block, on lifts) is recomputed here
    from the stored P, lies above the destabilising N0 = 2 signal found, within 1.2 of it (pair 3: the issue's
    target; certified <= 10.2), and signals just above both certified bounds have a stable monodromy."""
    import json

    from certgen.certificate import Certificate
    from certgen.check.verify import verify_certificate

    loaded = load_spec(SPECS / spec)
    analysis = run_analysis(loaded, Options(points=500, compare=True))
    cert, d = analysis.certificate, analysis.certificate.dwell
    assert d is not None and d.adt is not None and d.adt_lower is not None and d.mdt is not None
    for blk in d.adt_blocks:
        As, Js = _block(analysis.model, blk.states)
        assert _adt_of_block(As, Js, [np.asarray(P) for P in blk.P], blk.degree) <= blk.bound * (1 + 1e-9) + 1e-12
    assert d.adt == max(blk.bound for blk in d.adt_blocks)
    assert d.adt_lower.bound <= d.adt <= 1.2 * d.adt_lower.bound
    if spec == "dwell_pair_3.yaml":
        assert d.adt <= 10.2
    # both directions: periodic signals with every dwell just above the MDT, or alternating dwells whose
    # average is just above the ADT bound (N0 = 2 admissible), have spectral radius < 1 (tolerance 1e-9)
    names = [m.name for m in analysis.model.modes]
    for t1 in (1.001 * d.mdt, 1.3 * d.mdt, 3.0 * d.mdt):
        assert _rho_of_signal(analysis.model, names, [t1, 1.001 * d.mdt]) < 1 + 1e-9
    T = 1.001 * d.adt
    for frac in (0.05, 0.3, 0.5):
        assert _rho_of_signal(analysis.model, names, [2 * T * frac, 2 * T * (1 - frac)]) < 1 + 1e-9
    # the claim is in the guarantee when it beats Corollary 1, and a hand-edited P fails certgen verify
    if cert.tau_a_bound is not None and d.adt < cert.tau_a_bound:
        assert f"tau_a > {fmt_up(d.adt)} (for every N0)" in cert.guarantee
    data = json.loads(cert.to_json())
    worst = max(range(len(d.adt_blocks)), key=lambda k: d.adt_blocks[k].bound)
    P0 = np.asarray(data["dwell"]["adt_blocks"][worst]["P"][0])
    data["dwell"]["adt_blocks"][worst]["P"][0] = (P0 * 0.2).tolist()
    bad = verify_certificate(Certificate.model_validate(data), loaded, analysis.model)
    assert any("ADT certificate at the stored P" in c.name for c in bad.failed)


@pytest.mark.parametrize("spec", ["dwell_pair_1.yaml", "dwell_pair_3.yaml"])
def test_n0_one_gets_its_mdt_as_adt_certificate(spec: str) -> None:
    """Issue #19: with N0 = 1 an ADT signal has every dwell >= tau_a, so the certified MDT is the spec's ADT
    certificate; it is named with its N0, it is below the N0-uniform bound, its P passes G&C written here, and a
    hand-edited P fails certgen verify."""
    import json

    from certgen.certificate import Certificate
    from certgen.check.verify import verify_certificate

    loaded = load_spec(SPECS / spec)
    analysis = run_analysis(loaded, Options(points=500, compare=True))
    cert, d = analysis.certificate, analysis.certificate.dwell
    assert cert.N0 == 1 and d is not None and d.mdt is not None
    assert cert.tau_a_bound_n0 == d.mdt and cert.tau_a_bound is not None and d.mdt < cert.tau_a_bound
    assert f"with N0 = 1 (the spec's), every switching signal with average dwell time tau_a > {fmt_up(d.mdt)}" in (
        cert.guarantee)
    for blk in d.mdt_blocks:
        As, Js = _block(analysis.model, blk.states)
        assert _gc_margin_independent(As, Js, [np.asarray(P) for P in blk.P], blk.bound, blk.degree) > 0
    assert d.mdt == max(blk.bound for blk in d.mdt_blocks)
    # the certified MDT is above the destabilising signal found (the bracket holds)
    assert d.mdt_lower is not None and d.mdt >= d.mdt_lower.bound
    ok = verify_certificate(cert, loaded, analysis.model)
    assert not ok.failed, [c.line() for c in ok.failed]
    data = json.loads(cert.to_json())
    worst = max(range(len(d.mdt_blocks)), key=lambda k: d.mdt_blocks[k].bound)
    P0 = np.asarray(data["dwell"]["mdt_blocks"][worst]["P"][0])
    data["dwell"]["mdt_blocks"][worst]["P"][0] = (P0 * 0.2).tolist()  # shrunk by hand: the jump inequality breaks
    bad = verify_certificate(Certificate.model_validate(data), loaded, analysis.model)
    assert any("MDT certificate at the stored P" in c.name for c in bad.failed)


# --- mode-dependent ADT (docs/derivations.md §3) -------------------------------------------------------


def test_the_summary_prints_each_certified_threshold_at_or_above_the_proved_one(capsys: pytest.CaptureFixture[str]
                                                                              ) -> None:
    """The summary's tau_p, MDT and ADT are thresholds a signal must exceed: printed to 6 digits, each rounded up
    (round to nearest printed tau_high > 3.40259e-05 for a proved 3.4025924504811946e-05)."""
    import re

    import certgen
    from certgen.report.summary import print_summary

    cert = certgen.analyze(SPECS / "cascade_two_mode.yaml", points=500, compare=True)
    md, d = cert.mode_dependent_adt, cert.dwell
    assert md and d is not None and d.mdt is not None and d.adt is not None
    print_summary(cert)
    out = " ".join(capsys.readouterr().out.split())
    for name, v in md.items():
        shown = float(re.search(rf"tau_{name} > ([0-9.e+-]+)", out).group(1))  # type: ignore[union-attr]
        assert v <= shown <= v * (1 + 1e-5), (name, v, shown)
    shown_mdt = float(re.search(r"certified MDT ([0-9.e+-]+)", out).group(1))  # type: ignore[union-attr]
    shown_adt = float(re.search(r"\), ADT ([0-9.e+-]+)", out).group(1))  # type: ignore[union-attr]
    assert d.mdt <= shown_mdt <= d.mdt * (1 + 1e-5) and d.adt <= shown_adt <= d.adt * (1 + 1e-5)


def test_mode_dependent_adt_holds_along_exact_periodic_signals() -> None:
    """Each tau_p is at most the uniform bound, and a periodic signal whose dwell in mode p is just above tau_p
    contracts V over its period by at least prod_p mu_p e^(-a_p d_p) (recomputed with matrix exponentials and
    generalised eigenvalues from the certificate's M_p, independently of the certgen code that found tau_p)."""
    import certgen
    from certgen.model.core import build_model
    from tests.helpers import vp_matrix

    spec = SPECS / "cascade_three_mode.yaml"
    cert = certgen.analyze(spec, points=500, compare=False)
    md = cert.mode_dependent_adt
    assert md is not None and cert.tau_a_bound is not None
    assert all(v <= cert.tau_a_bound * (1 + 1e-12) for v in md.values())
    model = build_model(load_spec(spec).spec)
    names = [m.name for m in cert.modes]
    Ms = [vp_matrix(cert, i) for i in range(len(names))]
    mus = []
    for i, p in enumerate(names):
        # mu_p recomputed: the top generalised eigenvalue of (J' M_q J, M_p) over the switches out of p
        mu = max([1.0] + [float(sla.eigh(model.jumps[(p, q)].J.T @ Ms[j] @ model.jumps[(p, q)].J, Ms[i],
                                         eigvals_only=True)[-1]) for j, q in enumerate(names) if q != p])
        assert md[p] >= np.log(mu) / cert.modes[i].a_p * (1 - 1e-9)
        mus.append(mu)
    # the cycle 0 -> 1 -> ... -> 0 with dwell 1.01 tau_p in mode p: V_0 after one period <= factor * V_0 before
    Phi = np.eye(len(Ms[0]))
    factor = 1.0
    for i, p in enumerate(names):
        m = model.modes[i]
        flow = np.block([[m.A, m.B], [np.zeros((m.F.shape[0], m.A.shape[1])), m.F]])
        dwell = 1.01 * max(md[p], 1e-12)
        q = names[(i + 1) % len(names)]
        Phi = model.jumps[(p, q)].J @ sla.expm(flow * dwell) @ Phi
        factor *= mus[i] * np.exp(-cert.modes[i].a_p * dwell)
    growth = float(sla.eigh(Phi.T @ Ms[0] @ Phi, Ms[0], eigvals_only=True)[-1])
    assert factor < 1.0
    assert growth <= factor * (1 + 1e-9), (growth, factor)


@pytest.fixture(scope="module")
def two_mode_full(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    analysis = run_analysis(load_spec(SPECS / "cascade_two_mode.yaml"), Options(points=300, compare=True, full=True))
    path = tmp_path_factory.mktemp("full") / "c.json"
    path.write_text(analysis.certificate.model_dump_json(by_alias=True))
    return analysis, path


def test_full_search_gives_a_witness_per_n0_below_the_certified_bound(two_mode_full) -> None:  # type: ignore[no-untyped-def]
    from certgen.bounds.dwell import signal_adt

    analysis, _ = two_mode_full
    d = analysis.certificate.dwell
    assert d is not None and "4 switches" in d.search and "N0 = 2, 3, 4" in d.search
    assert [w.n0 for w in d.adt_lower_n0] == [2.0, 3.0, 4.0]
    for w in d.adt_lower_n0:
        assert _rho_of_signal(analysis.model, w.modes, w.dwells) > 1
        # a witness above the N0-uniform certificate would refute it
        assert d.adt is not None and w.bound <= d.adt
        assert w.bound == pytest.approx(signal_adt(w.dwells, w.n0), rel=1e-12)
    # a larger N0 admits more signals, so its best witness cannot be worse than a smaller N0's (up to the search)
    assert d.adt_lower_n0[-1].bound >= 0.99 * d.adt_lower_n0[0].bound


def test_the_default_says_the_full_search_was_skipped() -> None:
    cert = run_analysis(load_spec(SPECS / "cascade_two_mode.yaml"), Options(points=300, compare=True)).certificate
    assert cert.dwell is not None and cert.dwell.adt_lower_n0 == [] and "2 switches" in cert.dwell.search
    assert any("cycles of four switches" in s and "--full" in s for s in cert.skipped)


def test_verify_rejects_a_witness_that_does_not_destabilise(two_mode_full, tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json

    from certgen.check.verify import run_verify

    _, path = two_mode_full
    assert run_verify(path, SPECS / "cascade_two_mode.yaml")[0] == 0
    # ten times longer dwells (and the bound that goes with them): the loop decays over such a period, so only the
    # spectral radius can catch it
    for field, change in (("dwells", lambda w: {**w, "dwells": [10 * t for t in w["dwells"]],
                                                "bound": 10 * w["bound"]}),
                          ("bound", lambda w: {**w, "bound": 1.01 * w["bound"]})):
        data = json.loads(path.read_text())
        data["dwell"]["mdt_lower"] = change(data["dwell"]["mdt_lower"])
        bad = tmp_path / f"{field}.json"
        bad.write_text(json.dumps(data))
        code, out, _ = run_verify(bad, SPECS / "cascade_two_mode.yaml")
        assert code == 1, field
        assert any(line.startswith("failed") and "destabilising signal (MDT)" in line for line in out.splitlines())


def test_a_refused_proposed_tau_a_names_the_n0_1_claim_that_covers_it() -> None:
    """dwell_pair_1 (N0 = 1): tau_a = 3 lies between the certified MDT (2.708) and the N0-uniform bound (5.483). The
    proposed-tau_a check uses the latter, so the spec is refused, and the reason says that the separate minimum-dwell
    claim covers this tau_a (with its number); tau_a = 2, below the MDT, gets no such sentence."""
    loaded = load_spec(SPECS / "dwell_pair_1.yaml")
    cert = run_analysis(loaded, Options(points=500, compare=True, tau_a=3.0)).certificate
    assert cert.verdict == "not-certified" and cert.dwell is not None and cert.dwell.mdt is not None
    assert cert.dwell.mdt < 3.0 < (cert.tau_a_bound or 0.0)
    assert f"dwell.mdt = {fmt_up(cert.dwell.mdt)} is below it" in cert.reasons[-1]
    low = run_analysis(loaded, Options(points=500, compare=True, tau_a=2.0)).certificate
    assert low.verdict == "not-certified" and "dwell.mdt" not in low.reasons[-1]
