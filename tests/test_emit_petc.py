"""The emitted fixed-rate (PETC) rule: Python and C take the same decisions, bit for bit, as an independent
reimplementation of the rule, on random, exact-threshold and degenerate inputs and through a recorded sequence
of ticks and switches; a flipped comparison is caught."""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from certgen.certificate import Certificate, FixedRateRule, RuleMode, Sampling, SpecRef
from certgen.report.emit_petc import petc_c, petc_python

RULE = FixedRateRule(
    kind="petc", h=0.05,
    modes=[RuleMode(name="cruise", sigma_o=0.1, sigma_c=0.25), RuleMode(name="dock", sigma_o=0.0, sigma_c=0.05)],
    tau_a_bound=1.75, decay_rate=0.3, jump_gain=2.5, tick_gain=1.0, min_inter_event=0.05, nodes=16,
    status="passed", lyapunov=[[[[1.0]]], [[[1.0]]]], multipliers=[[[0.0, 0.0]] * 4] * 2)
SHA = "0123456789abcdef" * 4


def make_cert(verdict: str = "certified", **extra: object) -> Certificate:
    """Only the fields the emitters read (no certificate JSON is stored under tests/assets)."""
    return Certificate.model_construct(spec=SpecRef(name="petc_test", path="specs/petc_test.yaml", sha256=SHA),
                                       certgen_version="9.9.9", verdict=verdict, **extra)


CERT = make_cert()
CMP = "e2 > s2 * v2"


# ---------------------------------------------------------------- independent reference

def ref_parts(v: list[float], v_d: list[float], s2: float) -> tuple[float, float]:
    """(e2, s2 * v2), sums taken left to right as the rule prescribes."""
    e2 = v2 = 0.0
    for a, b in zip(v, v_d, strict=True):
        e2 = e2 + (a - b) * (a - b)
        v2 = v2 + a * a
    return e2, s2 * v2


def ref_send(channel: int, mode: int, v: list[float], v_d: list[float]) -> bool:
    m = RULE.modes[mode]
    sigma = m.sigma_o if channel == 0 else m.sigma_c
    e2, rhs = ref_parts(v, v_d, sigma * sigma)
    return e2 > rhs


class RefLoop:
    def __init__(self, mode: int, y_d: list[float], z_d: list[float]) -> None:
        self.mode, self.y_d, self.z_d = mode, list(y_d), list(z_d)

    def tick(self, y: list[float], z: list[float]) -> tuple[bool, bool]:
        so, sc = ref_send(0, self.mode, y, self.y_d), ref_send(1, self.mode, z, self.z_d)
        if so:
            self.y_d = list(y)
        if sc:
            self.z_d = list(z)
        return so, sc

    def switch(self, mode: int, y: list[float], z: list[float]) -> None:
        self.mode, self.y_d, self.z_d = mode, list(y), list(z)


# ---------------------------------------------------------------- recorded inputs

Record = tuple[int, int, list[float], list[float]]  # channel (0 sensor, 1 controller), mode, v, v_d


def on_threshold(rng: np.random.Generator, channel: int, mode: int, want: int) -> list[Record]:
    """Inputs with e2 == s2 * v2 exactly: walk v_d[0] ulp by ulp around the threshold."""
    m = RULE.modes[mode]
    sigma = m.sigma_o if channel == 0 else m.sigma_c
    s2, out = sigma * sigma, []
    while len(out) < want:
        v = [float(c) for c in rng.uniform(-2.0, 2.0, size=int(rng.integers(1, 4)))]
        _, rhs = ref_parts(v, v, s2)
        c = v[0] - math.copysign(math.sqrt(rhs), v[0])
        for _ in range(40):
            c = math.nextafter(c, -math.inf)
        for _ in range(80):
            cand = [c, *v[1:]]
            if ref_parts(v, cand, s2)[0] == rhs:
                out.append((channel, mode, v, cand))
                break
            c = math.nextafter(c, math.inf)
    return out


def records() -> list[Record]:
    rng = np.random.default_rng(20240611)
    out: list[Record] = []
    # degenerate: y == y_d == 0 (first, for the negative control), y == y_d, y == 0, y_d == 0, one-ulp change
    for ch in (0, 1):
        for mode in (0, 1):
            out.append((ch, mode, [0.0, 0.0], [0.0, 0.0]))
            out.append((ch, mode, [0.3, -1.25, 7.0], [0.3, -1.25, 7.0]))
            out.append((ch, mode, [0.0, 0.0], [1e-3, 0.0]))
            out.append((ch, mode, [0.0], [0.0]))
            out.append((ch, mode, [1.5, -2.0], [0.0, 0.0]))
            out.append((ch, mode, [1.0, 2.0], [1.0, math.nextafter(2.0, 3.0)]))
    # exact thresholds: sigma_c = 0.25 is dyadic; the others are found by an ulp walk
    out.append((1, 0, [1.0], [0.75]))
    out.append((1, 0, [-4.0, 0.0], [-3.0, 0.0]))
    out += on_threshold(rng, 0, 0, 12) + on_threshold(rng, 1, 0, 6) + on_threshold(rng, 1, 1, 12)
    # random: differences of relative size around sigma (both outcomes), or tiny for sigma = 0
    while len(out) < 2000:
        ch, mode, n = int(rng.integers(0, 2)), int(rng.integers(0, 2)), int(rng.integers(1, 5))
        m = RULE.modes[mode]
        sigma = m.sigma_o if ch == 0 else m.sigma_c
        v = rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 3)
        rel = (sigma if sigma > 0 else 1e-6) * 10.0 ** rng.uniform(-0.5, 0.5)
        dv = rng.standard_normal(n)
        v_d = v + dv / np.linalg.norm(dv) * rel * np.linalg.norm(v)
        if rng.random() < 0.1:  # some components held exactly
            k = int(rng.integers(0, n))
            v_d[k] = v[k]
        out.append((ch, mode, [float(c) for c in v], [float(c) for c in v_d]))
    return out


RECORDS = records()
DECISIONS = [ref_send(*r) for r in RECORDS]


def on_the_line(ch: int, mode: int, v: list[float], v_d: list[float]) -> bool:
    sigma = (RULE.modes[mode].sigma_o, RULE.modes[mode].sigma_c)[ch]
    e2, rhs = ref_parts(v, v_d, sigma * sigma)
    return e2 == rhs


EXACT = [i for i, r in enumerate(RECORDS) if on_the_line(*r)]

NY, NZ = 2, 3


def sequence() -> tuple[int, list[float], list[float], list[tuple[int, int, list[float], list[float]]]]:
    """300 ticks with a switch before tick 100 and before tick 200: (mode0, y_d0, z_d0, ops)."""
    rng = np.random.default_rng(7)
    ops: list[tuple[int, int, list[float], list[float]]] = []
    for k in range(300):
        t = k * RULE.h
        y = np.array([math.exp(-0.2 * t) * math.cos(3 * t), math.exp(-0.2 * t) * math.sin(2 * t)])
        z = np.array([y[0] + 0.5 * y[1], -y[1], 0.2 * math.cos(t)])
        y += 1e-3 * rng.standard_normal(NY)
        z += 1e-3 * rng.standard_normal(NZ)
        if 40 <= k < 50:  # a held-still stretch: y == y_d, z == z_d after the first of these ticks
            y, z = np.array([0.25, -0.5]), np.array([0.0, 0.125, 1.0])
        if 250 <= k < 255:  # all zero
            y, z = np.zeros(NY), np.zeros(NZ)
        if k in (100, 200):
            ops.append((1, 1 if k == 100 else 0, [float(c) + 0.01 for c in y], [float(c) - 0.01 for c in z]))
        ops.append((0, -1, [float(c) for c in y], [float(c) for c in z]))
    return 0, [0.3, -0.1], [0.0, 0.5, 0.2], ops


SEQ = sequence()


# ---------------------------------------------------------------- helpers

def load_python(src: str) -> dict[str, object]:
    ns: dict[str, object] = {}
    exec(compile(src, "petc_rule.py", "exec"), ns)  # our own generated text
    return ns


@pytest.fixture(scope="module")
def cc() -> str:
    exe = shutil.which("cc") or shutil.which("gcc")
    if exe is None:
        pytest.skip("no C compiler")
    return exe


DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>

static char *certgen_next;
static double num(void) {
    char *end;
    double v = strtod(certgen_next, &end);
    if (end == certgen_next) { fprintf(stderr, "parse error\n"); exit(2); }
    certgen_next = end;
    return v;
}

static void dump(const certgen_rule *r) {
    size_t i;
    for (i = 0; i < r->ny; ++i) printf(" %.17g", r->y_d[i]);
    for (i = 0; i < r->nz; ++i) printf(" %.17g", r->z_d[i]);
    printf("\n");
}

int main(int argc, char **argv) {
    static char buf[1 << 22];
    FILE *f;
    size_t len, i, n, k, count;
    if (argc != 3 || (f = fopen(argv[2], "r")) == NULL) return 2;
    len = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[len] = '\0';
    certgen_next = buf;
    printf("H %.17g\n", CERTGEN_H);
    if (argv[1][0] == 'd') {  /* decisions: N, then channel mode n v[n] v_d[n] */
        count = (size_t)num();
        for (k = 0; k < count; ++k) {
            double v[16], v_d[16];
            int ch = (int)num(), mode = (int)num();
            n = (size_t)num();
            for (i = 0; i < n; ++i) v[i] = num();
            for (i = 0; i < n; ++i) v_d[i] = num();
            printf("%d\n", ch == 0 ? certgen_sensor_send(mode, v, v_d, n) : certgen_controller_send(mode, v, v_d, n));
        }
    } else {  /* sequence: ny nz mode y_d z_d M, then op [mode] y z */
        double y_d[16], z_d[16], y[16], z[16];
        size_t ny = (size_t)num(), nz = (size_t)num();
        int mode = (int)num();
        certgen_rule r;
        for (i = 0; i < ny; ++i) y_d[i] = num();
        for (i = 0; i < nz; ++i) z_d[i] = num();
        if (certgen_init(&r, mode, y_d, ny, z_d, nz) != 0) return 3;
        count = (size_t)num();
        for (k = 0; k < count; ++k) {
            int op = (int)num(), to = op == 1 ? (int)num() : -1;
            for (i = 0; i < ny; ++i) y[i] = num();
            for (i = 0; i < nz; ++i) z[i] = num();
            if (op == 1) printf("S %d", certgen_switch(&r, to, y, z));
            else printf("T %d", certgen_tick(&r, y, z));
            dump(&r);
        }
    }
    return 0;
}
"""


def build(cc: str, src: str, tmp_path: Path, name: str = "rule") -> Path:
    c = tmp_path / f"{name}.c"
    c.write_text(src + DRIVER)
    exe = tmp_path / name
    res = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", str(c), "-o",
                          str(exe)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return exe


def run(exe: Path, kind: str, text: str, tmp_path: Path) -> list[str]:
    inp = tmp_path / f"{kind}.txt"
    inp.write_text(text)
    out = subprocess.run([str(exe), kind, str(inp)], check=True, capture_output=True, text=True, timeout=30).stdout
    lines = out.splitlines()
    assert float(lines[0].split()[1]) == RULE.h
    return lines[1:]


def fmt(xs: list[float]) -> str:
    return " ".join(repr(x) for x in xs)


def decisions_text() -> str:
    return f"{len(RECORDS)}\n" + "".join(f"{ch} {mode} {len(v)} {fmt(v)} {fmt(v_d)}\n"
                                         for ch, mode, v, v_d in RECORDS)


def sequence_text() -> str:
    mode0, y_d0, z_d0, ops = SEQ
    body = "".join(f"{op} {'' if op == 0 else str(to) + ' '}{fmt(y)} {fmt(z)}\n" for op, to, y, z in ops)
    return f"{NY} {NZ} {mode0} {fmt(y_d0)} {fmt(z_d0)} {len(ops)}\n{body}"


def python_trace(ns: dict[str, object]) -> list[tuple[str, int, list[float]]]:
    mode0, y_d0, z_d0, ops = SEQ
    rule = ns["FixedRateRule"](mode0, y_d0, z_d0)  # type: ignore[operator]
    out = []
    for op, to, y, z in ops:
        if op == 1:
            rule.switch(to, y, z)
            out.append(("S", 0, rule.y_d + rule.z_d))
        else:
            so, sc = rule.tick(y, z)
            out.append(("T", int(so) | 2 * int(sc), rule.y_d + rule.z_d))
    return out


# ---------------------------------------------------------------- tests

def test_inputs_are_not_vacuous() -> None:
    assert len(RECORDS) == 2000
    assert 300 < sum(DECISIONS) < 1700
    assert len(EXACT) >= 32 and not any(DECISIONS[i] for i in EXACT)
    assert RECORDS[0] == (0, 0, [0.0, 0.0], [0.0, 0.0]) and not DECISIONS[0]


def test_python_header_and_constants() -> None:
    src = petc_python(CERT, RULE)
    ns = load_python(src)
    doc = " ".join(str(ns["__doc__"]).split())  # the header is wrapped
    for piece in ("'petc_test'", "9.9.9", SHA, "certified", "petc", f"h = {RULE.h!r} s",
                  f"tau_a > {RULE.tau_a_bound!r}", f"{RULE.min_inter_event!r} s", "covers exactly this rule",
                  "forces both transmissions", "NOT restarted"):
        assert piece in doc, piece
    assert ns["H"] == RULE.h
    assert ns["MODES"] == {m.name: (m.sigma_o * m.sigma_o, m.sigma_c * m.sigma_c) for m in RULE.modes}
    assert ns["NAMES"] == ("cruise", "dock")
    assert src.count(CMP) == 1


def test_python_decisions_match_reference() -> None:
    ns = load_python(petc_python(CERT, RULE))
    fns = (ns["sensor_send"], ns["controller_send"])
    got = [fns[ch](mode, v, v_d) for ch, mode, v, v_d in RECORDS]  # type: ignore[operator]
    assert got == DECISIONS
    with pytest.raises(ValueError):
        fns[0](2, [1.0], [0.0])  # type: ignore[operator]
    with pytest.raises(ValueError):
        fns[0](-1, [1.0], [0.0])  # type: ignore[operator]
    # the generated comparison is what decides: '>=' turns the zero and exact-threshold records around
    mutated = load_python(petc_python(CERT, RULE).replace(CMP, "e2 >= s2 * v2"))
    fm = (mutated["sensor_send"], mutated["controller_send"])
    flipped = {i for i, (ch, mode, v, v_d) in enumerate(RECORDS) if fm[ch](mode, v, v_d) != DECISIONS[i]}  # type: ignore[operator]
    assert 0 in flipped and set(EXACT) <= flipped


def test_python_class_follows_reference_loop() -> None:
    ns = load_python(petc_python(CERT, RULE))
    mode0, y_d0, z_d0, ops = SEQ
    ref = RefLoop(mode0, y_d0, z_d0)
    want = []
    for op, to, y, z in ops:
        if op == 1:
            ref.switch(to, y, z)
            want.append(("S", 0, ref.y_d + ref.z_d))
        else:
            so, sc = ref.tick(y, z)
            want.append(("T", int(so) | 2 * int(sc), ref.y_d + ref.z_d))
    got = python_trace(ns)
    assert got == want
    bits = [b for k, b, _ in got if k == "T"]
    assert len(bits) == 300 and {0, 1, 2, 3} <= set(bits)  # every combination occurs
    # in the held-still stretch only its first tick sends
    assert bits[41:50] == [0] * 9


def test_c_decisions_match_python(cc: str, tmp_path: Path) -> None:
    src = petc_c(CERT, RULE)
    includes = [line for line in src.splitlines() if line.startswith("#include")]
    assert includes == ["#include <stddef.h>"]
    assert f"static const double CERTGEN_H = {RULE.h!r};" in src
    assert src.count(CMP) == 1
    exe = build(cc, src, tmp_path)
    out = run(exe, "d", decisions_text(), tmp_path)
    assert out == [str(int(d)) for d in DECISIONS]


def test_c_tick_and_switch_match_python_class(cc: str, tmp_path: Path) -> None:
    exe = build(cc, petc_c(CERT, RULE), tmp_path)
    out = run(exe, "s", sequence_text(), tmp_path)
    want = python_trace(load_python(petc_python(CERT, RULE)))
    assert len(out) == len(want) == 302
    for line, (kind, bits, held) in zip(out, want, strict=True):
        parts = line.split()
        assert (parts[0], int(parts[1])) == (kind, bits)
        assert [float(p) for p in parts[2:]] == held  # exact: %.17g round-trips


def test_c_negative_control_flipped_comparison(cc: str, tmp_path: Path) -> None:
    src = petc_c(CERT, RULE)
    assert src.count(CMP) == 1
    exe = build(cc, src.replace(CMP, "e2 >= s2 * v2"), tmp_path, "flipped")
    out = run(exe, "d", decisions_text(), tmp_path)
    differ = {i for i, (line, d) in enumerate(zip(out, DECISIONS, strict=True)) if line != str(int(d))}
    assert 0 in differ  # y == y_d == 0: 0 > 0 is false, 0 >= 0 is true
    assert set(EXACT) <= differ


def test_hostile_mode_names_still_compile(cc: str, tmp_path: Path) -> None:
    names = ['a*/ /* b', 'q"""\\\n??/ end']
    rule = RULE.model_copy(update={"modes": [RuleMode(name=n, sigma_o=0.1, sigma_c=0.2) for n in names]})
    cert = make_cert()
    ns = load_python(petc_python(cert, rule))
    assert list(ns["MODES"]) == names  # type: ignore[call-overload]
    assert repr(names[1]) in str(ns["__doc__"])
    exe = build(cc, petc_c(cert, rule), tmp_path, "hostile")
    assert run(exe, "d", "1\n0 1 1 1.0 0.0\n", tmp_path) == ["1"]


def test_refuses_what_it_cannot_emit_faithfully() -> None:
    bad = [RULE.model_copy(update={"modes": [RuleMode(name="a", sigma_o=-0.1, sigma_c=0.0)]}),
           RULE.model_copy(update={"modes": [RuleMode(name="a", sigma_o=0.1, sigma_c=0.0)] * 2}),
           RULE.model_copy(update={"h": 0.0}),
           RULE.model_copy(update={"modes": [RuleMode(name="a", sigma_o=1e200, sigma_c=0.0)]})]
    for rule in bad:
        for emit in (petc_python, petc_c):
            with pytest.raises(ValueError):
                emit(CERT, rule)
    other = RULE.model_copy(update={"h": 0.1})
    cert = make_cert(sampling=Sampling.model_construct(rules=[RULE]))
    assert "CERTGEN_H" in petc_c(cert, RULE)
    for emit in (petc_python, petc_c):
        with pytest.raises(ValueError, match="not one of"):
            emit(cert, other)


def test_not_certified_is_said() -> None:
    doc = str(load_python(petc_python(make_cert("not-certified"), RULE))["__doc__"])
    assert "NOT COVERED" in doc and "covers exactly" not in doc
    assert "NOT COVERED" in petc_c(make_cert("not-certified"), RULE)
