"""Markdown and LaTeX reports: the numbers parsed back out of each report equal the certificate's.

Every check parses the rendered text (tables, headline, math) and compares with the Certificate or
its JSON: full-precision values exactly (repr round-trips), rounded displays after rounding the JSON
value to the displayed 6 significant digits. The LaTeX is compiled with pdflatex and its log is
searched for overfull boxes (text running into the margin).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
from functools import cache
from pathlib import Path

import pytest

from certgen.certificate import Certificate, SpecRef
from certgen.pipeline import Options, analyze
from certgen.report import write_reports
from certgen.report.render import render
from tests.helpers import SPECS

SHIPPED = sorted(SPECS.glob("*.yaml"))
DIGITS = 6

#: display symbols of the per-mode table and the JSON keys they stand for (paper notation)
MODE_SYMBOLS = {
    "a_{o,p}": "a_o", r"\gamma_{o,p}": "gamma_o", "a_{c,p}": "a_c", r"\gamma_{c,p}": "gamma_c",
    r"\gamma_{c,d,p}": "gamma_c_d", r"\bar\nu_p": "nu_bar", r"\nu_p": "weight", "a_p": "a_p", r"\gamma_p": "gamma_p",
}
HYBRID_SYMBOLS = {
    r"\chi_{\mathrm{exact}}": "chi_exact", r"\chi_{\mathrm{defchibar}}": "chi_defchibar",
    r"\chi_{\mathrm{chiSamp}}": "chi_defchibar", r"\bar\chi": "chi_bar", r"\rho": "rho", r"\varepsilon": "epsilon",
    "a": "a", r"\tau_a^*": "tau_a_bound", r"\tau_a": "tau_a", "N_0": "N0",
    r"\tau_{a,\mathrm{per}}": "tau_a_periodic_lower",
}

LOW_TAU = """\
certgen: 1
name: low-tau
kind: cascade
dwell: {N0: 2, tau_a: 1.0e-12}
modes:
  - name: fast
    A: [[-1.0, 0.0], [0.0, -2.0]]
    B: [[1.0], [0.5]]
    F: [[-1.0]]
    G: [[1.0]]
  - name: slow_osc
    A: [[0.0, 1.0], [-2.0, -0.8]]
    B: [[0.0], [1.0]]
    F: [[-2.0]]
    G: [[0.5]]
"""

NOT_HURWITZ = """\
certgen: 1
name: not_hurwitz
kind: cascade
modes:
  - name: good
    A: [[-1.0, 0.0], [0.0, -2.0]]
    B: [[1.0], [0.0]]
    F: [[-1.0]]
    G: [[1.0]]
  - name: bad_mode
    A: [[0.5, 0.0], [0.0, -1.0]]
    B: [[1.0], [0.0]]
    F: [[-1.0]]
    G: [[1.0]]
"""


@cache
def certificate(path: Path) -> Certificate:
    return analyze(path, Options(points=1000))


def rounded(v: float) -> float:
    return float(f"{v:.{DIGITS}g}")


def same_up(got: float | None, want: float | None) -> bool:
    """A certified upper bound is displayed rounded up (certgen.numeric.fmt_up): ``got`` is ``want`` rounded up to
    the displayed digits, so never below it."""
    from certgen.numeric import fmt_up

    if want is None or got is None:
        return got is want
    return got >= want * (1 - 1e-12) and got == pytest.approx(float(fmt_up(want, DIGITS)), rel=1e-12)


#: the report's tables print a certified threshold or gain rounded up and a certified rate rounded down
#: (certgen.report.view.directed); the other numbers to nearest
UP = {"tau_a_bound", "tau_a_bound_n0", "corollary1_tau_a_bound", "chi_bar", "chi_exact", "chi_defchibar", "chi",
      "chi_chisamp", "rho", "zeta_star", "gamma_o", "gamma_c", "gamma_c_d", "gamma_p", "nu_bar"}
DOWN = {"a", "a_p", "a_o", "a_c", "c0", "c0_p", "tau_a_periodic_lower"}


def shown(key: str, v: float) -> float:
    """``v`` as the tables print it, by its key's direction; an up one is never below ``v``, a down one never above."""
    from certgen.numeric import fmt_down, fmt_up

    if not math.isfinite(v):
        return v
    out = float(fmt_up(v, DIGITS)) if key in UP else float(fmt_down(v, DIGITS)) if key in DOWN else rounded(v)
    assert (out >= v) if key in UP else (out <= v) if key in DOWN else True
    return out


def same_dir(key: str, got: float | None, want: float | None) -> bool:
    """:func:`same` with the key's direction (:func:`shown`)."""
    if want is None or got is None:
        return got is want
    return got == pytest.approx(shown(key, want), rel=1e-12)


def same(got: float | None, want: float | None) -> bool:
    """``got`` (parsed from a rounded display) equals ``want`` rounded to the displayed digits; the
    relative 1e-12 only absorbs the mantissa * 10**exponent reconstruction of LaTeX numbers."""
    if want is None or got is None:
        return got is want
    return got == pytest.approx(rounded(want), rel=1e-12)


# --- parsing --------------------------------------------------------------------------------------


def md_unescape(s: str) -> str:
    return re.sub(r"\\([!-/:-@\[-`{-~])", r"\1", s)


def tex_unescape(s: str) -> str:
    s = s.replace(r"\allowbreak{}", "")
    for a, b in ((r"\textbackslash{}", "\x00"), (r"\textgreater{}", ">"), (r"\textless{}", "<"),
                 (r"\textbar{}", "|"), (r"\textasciicircum{}", "^"), (r"\textasciitilde{}", "~"),
                 (r"\textquotedbl{}", '"')):
        s = s.replace(a, b)
    s = re.sub(r"\\([_{}$&#%])", r"\1", s)
    return s.replace("\x00", "\\")


def md_cells(line: str) -> list[str]:
    """Cells of a Markdown table row, split at unescaped pipes (GitHub's rule)."""
    inner = line.strip()
    assert inner.startswith("|") and inner.endswith("|"), line
    return [c.strip() for c in re.split(r"(?<!\\)\|", inner[1:-1])]


def md_section(text: str, heading: str) -> str:
    """The text under ``heading`` up to the next heading of the same or a higher level."""
    start = text.index(heading + "\n")
    rest = text[start + len(heading) + 1 :]
    level = len(heading) - len(heading.lstrip("#"))
    m = re.search(rf"^#{{1,{level}}} ", rest, re.M)
    return rest[: m.start()] if m else rest


def md_tables(section: str) -> list[list[list[str]]]:
    tables, cur = [], []
    for line in section.splitlines():
        if line.startswith("|"):
            cur.append(md_cells(line))
        elif cur:
            tables.append(cur)
            cur = []
    if cur:
        tables.append(cur)
    return tables


def code(cell: str) -> str:
    m = re.fullmatch(r"`(.*)`", cell)
    assert m, cell
    return m.group(1).replace(r"\|", "|")


def md_number(cell: str) -> float | None:
    return None if cell == "n/a" else float(cell)


def tex_number(cell: str) -> float | None:
    cell = cell.strip()
    if cell == "n/a":
        return None
    m = re.fullmatch(r"\$(-?[0-9.]+)(?: \\cdot 10\^\{(-?\d+)\})?\$", cell)
    assert m, cell
    return float(m.group(1)) * 10.0 ** int(m.group(2) or 0)


def tex_rows(text: str, start: str, stop: str = r"\end{") -> list[list[str]]:
    """Rows of the first tabular/longtable after ``start``, split at unescaped ``&``."""
    body = text[text.index(start) :]
    body = body[body.index(r"\midrule") + len(r"\midrule") :]
    body = body[: body.index(r"\bottomrule")]
    rows = []
    for line in body.replace(r"\endhead", "").splitlines():
        line = line.strip()
        if not line.endswith(r"\\"):
            continue
        rows.append([c.strip() for c in re.split(r"(?<!\\)&", line[:-2])])
    return rows


def md_full(text: str) -> dict[tuple[str, str], float | None]:
    rows = md_tables(md_section(text, "## Constants at full precision"))[0]
    assert rows[0] == ["key", "where", "value"]
    out = {}
    for key, where, value in rows[2:]:
        v = code(value)
        out[(code(key), code(where))] = None if v == "null" else float(v)
    return out


def tex_full(text: str) -> dict[tuple[str, str], float | None]:
    out = {}
    for row in tex_rows(text, r"\section{Constants at full precision}"):
        key, where, value = (tex_unescape(re.fullmatch(r"\\texttt\{(.*)\}", c).group(1)) for c in row)  # type: ignore[union-attr]
        out[(key, where)] = None if value == "null" else float(value)
    return out


def json_scalars(cert: Certificate) -> dict[tuple[str, str], float | None]:
    """The certificate JSON's scalars by (key, scope), found by walking the JSON (not the view model)."""
    data = json.loads(cert.to_json())

    def scal(d: dict[str, object], where: str) -> dict[tuple[str, str], float | None]:
        return {(k, where): v for k, v in d.items()  # type: ignore[misc]
                if v is None or (isinstance(v, int | float) and not isinstance(v, bool))}

    out = scal(data, "global")
    for m in data["modes"]:
        out |= scal(m, m["name"])
    for p in data["pairs"]:
        out |= scal(p, f"{p['source']}->{p['target']}")
    for i, b in enumerate(data.get("bounds") or []):
        out |= scal(b, f"bounds[{i}]")
    if data.get("sampling"):
        out |= scal(data["sampling"], "sampling")
        for m in data["sampling"]["modes"]:
            out |= scal(m, f"sampling:{m['name']}")
    if data.get("region"):
        out |= scal(data["region"], "region")
    return out


def assert_full_table_matches(table: dict[tuple[str, str], float | None], cert: Certificate) -> None:
    ref = json_scalars(cert)
    numbers = {k: v for k, v in ref.items() if v is not None}
    missing = set(numbers) - set(table)
    assert not missing, f"JSON numbers absent from the report: {sorted(missing)}"
    for k, v in table.items():
        assert k in ref, f"report row {k} is not a scalar of the JSON"
        assert v == ref[k], f"{k}: report {v!r} != JSON {ref[k]!r}"  # exact: repr round-trips


# --- every shipped spec ---------------------------------------------------------------------------


@pytest.mark.parametrize("spec", SHIPPED, ids=lambda p: p.stem)
def test_markdown_numbers_equal_the_json(spec: Path) -> None:
    cert = certificate(spec)
    md = render(cert, "md")
    lines = md.splitlines()
    assert md_unescape(lines[0]) == f"# Certificate: {cert.spec.name}"
    verdict = "certified" if cert.verdict == "certified" else "not certified"
    assert lines[2].startswith(f"**Verdict: {verdict}.**")
    head = "\n".join(lines[:4 + len(cert.reasons) * 2])
    m = re.search(r"Certified ADT bound: \$\\tau_a > ([^$]+)\$", head)
    if cert.tau_a_bound is None:
        assert "Certified ADT bound: none" in head
    else:
        assert m and same_up(tex_number(f"${m.group(1)}$"), cert.tau_a_bound)
    assert_full_table_matches(md_full(md), cert)

    per_mode = md_tables(md_section(md, "### Per-mode constants"))
    seen = 0
    for table in per_mode:
        if table[0][0] != "constant" or table[0][1] == "formula":
            continue
        names = [code(c) for c in table[0][1:]]
        by_name = {m.name: m for m in cert.modes}
        for row in table[2:]:
            key = MODE_SYMBOLS[row[0].strip("$")]
            for name, cell in zip(names, row[1:], strict=True):
                want = getattr(by_name[name], key)
                assert md_number(cell) == (None if want is None else shown(key, want)), (name, key)
                seen += 1
    assert seen >= 8 * len(cert.modes)

    hybrid = md_tables(md_section(md, "### Hybrid-level constants"))[0]
    for row in hybrid[2:]:
        key = HYBRID_SYMBOLS[row[0].strip("$")]
        want = getattr(cert, key)
        assert md_number(row[1]) == (None if want is None else shown(key, want)), key

    checks = md_tables(md_section(md, "## Checks"))[0]
    assert len(checks) - 2 == len(cert.checks)
    for row, c in zip(checks[2:], cert.checks, strict=True):
        assert code(row[0]) == " ".join(c.name.split())
        assert row[2] == c.method and row[3].strip("*") == c.status
        assert md_number(row[4]) == (None if c.worst_margin is None else rounded(c.worst_margin))
        assert int(row[5]) == c.points


@pytest.mark.parametrize("spec", SHIPPED, ids=lambda p: p.stem)
def test_latex_numbers_equal_the_json(spec: Path) -> None:
    cert = certificate(spec)
    tex = render(cert, "tex")
    body = tex[tex.index(r"\begin{document}") :].splitlines()
    first = "\n".join(body[:8 + 2 * len(cert.reasons)])
    verdict = "certified" if cert.verdict == "certified" else "not certified"
    assert rf"\textbf{{Verdict: {verdict}.}}" in first
    if cert.tau_a_bound is not None:
        m = re.search(r"Certified ADT bound: \$\\tau_a > ([^$]+)\$", first)
        assert m and same_up(tex_number(f"${m.group(1)}$"), cert.tau_a_bound)
    assert_full_table_matches(tex_full(tex), cert)

    rows = tex_rows(tex, r"\subsection*{Per-mode constants}")
    names = [m.name for m in cert.modes][:4]  # the first column group
    by_name = {m.name: m for m in cert.modes}
    assert rows, "per-mode table empty"
    for row in rows:
        key = MODE_SYMBOLS[row[0].strip("$")]
        for name, cell in zip(names, row[1:], strict=True):
            want = getattr(by_name[name], key)
            assert same_dir(key, tex_number(cell), want), (name, key)

    for row in tex_rows(tex, r"\subsection*{Hybrid-level constants}"):
        key = HYBRID_SYMBOLS[row[0].strip("$")]
        want = getattr(cert, key)
        assert same_dir(key, tex_number(row[1]), want), key


@pytest.mark.parametrize("spec", SHIPPED, ids=lambda p: p.stem)
def test_reported_bound_follows_from_reported_constants(spec: Path) -> None:
    """tau_a* recomputed from the a and chi_bar (or zeta* and lambda) printed in the report."""
    cert = certificate(spec)
    full = md_full(render(cert, "md"))
    bound = full[("tau_a_bound", "global")]
    assert bound is not None
    if cert.sampling is not None:
        want = full[("zeta_star", "sampling")] / full[("lambda", "sampling")]  # type: ignore[operator]
    else:
        # Corollary 1 / Theorem 1 with psi(s) = a s; with jumps carrying d the (1 + epsilon) is inside chi_bar
        a, chi = full[("a", "global")], full[("chi_bar", "global")]
        want = max(0.0, math.log(chi) / a) if chi > 1 else 0.0  # type: ignore[operator]
        if cert.region is not None and cert.region.disturbance > 0:
            # the regional claim (docs/derivations.md §9): the flow term chi^N0 gamma d^2 against a c*
            gamma = max(full[("gamma_p", m.name)] for m in cert.modes)  # type: ignore[type-var]
            d, c = full[("disturbance", "region")], full[("level", "region")]
            want /= 1 - max(chi, 1.0) ** full[("N0", "global")] * gamma * d**2 / (a * c)  # type: ignore[operator]
    assert bound == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("spec", SHIPPED, ids=lambda p: p.stem)
def test_markdown_is_github_safe(spec: Path) -> None:
    """Each table row has as many cells as its header; no raw HTML outside code and math."""
    md = render(certificate(spec), "md")
    for table in md_tables(md):
        assert all(len(r) == len(table[0]) for r in table), table[0]
        assert all(set(c) <= set("-: ") for c in table[1])
    prose = re.sub(r"```.*?```", "", md, flags=re.S)
    prose = re.sub(r"(?<!\\)`.*?(?<!\\)`", "", prose)
    prose = re.sub(r"(?<!\\)\$.*?(?<!\\)\$", "", prose)
    assert not re.search(r"(?<!\\)[<>]", prose)


@pytest.mark.parametrize("spec", SHIPPED, ids=lambda p: p.stem)
def test_sections_in_order(spec: Path) -> None:
    cert = certificate(spec)
    md = render(cert, "md")
    order = ["**Verdict", "## System", "## Assumptions and theorem", "## Constants", "## Lyapunov functions",
             "## Checks", "## Provenance", "## Constants at full precision"]
    if cert.sampling is not None:
        order.insert(5, "## Event-triggered sampling rule")
    else:
        assert "Event-triggered sampling rule" not in md
    pos = [md.index(s) for s in order]
    assert pos == sorted(pos)
    labels = ["A2", "L3", "L4", "L5", "D1", "D2", "D3"] if cert.sampling is not None else ["L1", "L2", "L3", "A1"]
    for label in labels:
        assert f"**({label})**" in md_section(md, "## Assumptions and theorem")
    assert md_unescape(cert.theorem) in md_unescape(md)
    if cert.chi_pair:
        assert f"`{'->'.join(cert.chi_pair)}`" in md
    if cert.a_mode:
        assert f"set by the mode `{cert.a_mode}`" in md
    assert cert.spec.sha256 in md
    for pkg, ver in cert.solver.items():
        assert f"| `{pkg}` | `{ver}` |" in md


@pytest.mark.parametrize("spec", [s for s in SHIPPED if "sampled" in s.read_text()], ids=lambda p: p.stem)
def test_sampling_section_shows_the_rule(spec: Path) -> None:
    cert = certificate(spec)
    assert cert.sampling is not None
    md = render(cert, "md")
    sec = md_section(md, "## Event-triggered sampling rule")
    for m in cert.sampling.modes:
        mode = md_section(sec, f"### Mode `{m.name}`")
        m_o = re.search(r"\\lvert y - y_d\\rvert \\ge ([-0-9.]+(?: \\cdot 10\^\{-?\d+\})?) \\sqrt\{\\eta_o\}", mode)
        m_c = re.search(r"\\lvert z - z_d\\rvert \\ge ([-0-9.]+(?: \\cdot 10\^\{-?\d+\})?) \\sqrt\{\\eta_c\}", mode)
        assert m_o and m_c
        assert same(tex_number(f"${m_o.group(1)}$"), m.mu_o)
        assert same(tex_number(f"${m_c.group(1)}$"), m.mu_c)
        beta = re.search(r"\\dot\\eta_o = -([-0-9.]+(?: \\cdot 10\^\{-?\d+\})?)\\, \\eta_o", mode)
        assert beta and same(tex_number(f"${beta.group(1)}$"), m.beta_o)
    assert cert.sampling.event_rule.splitlines()[0] in sec
    rows = {r[0].strip("$"): r for r in md_tables(sec)[0][2:]}
    assert md_number(rows[r"\zeta^*"][1]) == shown("zeta_star", cert.sampling.zeta_star)
    assert md_number(rows["c_0"][1]) == shown("c0", cert.sampling.c0)
    assert md_number(rows[r"\lambda"][1]) == rounded(cert.sampling.lambda_)
    assert r"\section{Event-triggered sampling rule}" in render(cert, "tex")


# --- not certified --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def failing(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Certificate]:
    """Not-certified certificates of specs written to a temporary folder (analysed once per module)."""
    out = {}
    for key, text in (("tau_a-below-bound", LOW_TAU), ("not-hurwitz", NOT_HURWITZ)):
        path = tmp_path_factory.mktemp("specs") / f"{key}.yaml"
        path.write_text(text, encoding="utf-8")
        out[key] = analyze(path, Options(points=1000))
    return out


@pytest.mark.parametrize("key", ["tau_a-below-bound", "not-hurwitz"])
def test_not_certified_report_starts_with_its_reasons(key: str, failing: dict[str, Certificate]) -> None:
    cert = failing[key]
    text = NOT_HURWITZ if key == "not-hurwitz" else LOW_TAU
    if key == "tau_a-below-bound":
        # tau_a = 1e-12 lies below any positive bound; the bound is positive because chi_bar > 1
        assert cert.tau_a_bound is not None and cert.tau_a_bound > 1e-12
    assert cert.verdict == "not-certified" and cert.reasons
    md = render(cert, "md").splitlines()
    assert md[2] == "**Verdict: not certified.** Reasons:"
    items = md[4 : 4 + len(cert.reasons)]
    assert [md_unescape(i.removeprefix("1. ")) for i in items] == [" ".join(r.split()) for r in cert.reasons]
    assert md[5 + len(cert.reasons)].startswith("Certified ADT bound:")
    tex = render(cert, "tex")
    body = tex[tex.index(r"\begin{document}") :].splitlines()
    k = body.index(r"\textbf{Verdict: not certified.} Reasons:")
    assert k <= 6 and body[k + 1] == r"\begin{enumerate}"
    got = [tex_unescape(line.removeprefix(r"\item ")) for line in body[k + 2 : k + 2 + len(cert.reasons)]]
    assert got == [" ".join(r.split()) for r in cert.reasons]
    assert_full_table_matches(md_full("\n".join(md)), cert)
    if "bad_mode" in text:
        assert "### Mode `bad_mode` (no certificate: see the reasons)" in md


# --- escaping, robustness -------------------------------------------------------------------------

HOSTILE = r"mode 'x|y' has $\input{/etc/passwd}$ <script>alert(1)</script> 50% & #1 ~^_ \\ `tick` *em*"


def test_hostile_text_is_escaped(tmp_path: Path) -> None:
    cert = certificate(SPECS / "cascade_two_mode.yaml")
    bad = cert.model_copy(update={"verdict": "not-certified", "reasons": [HOSTILE]})
    md = render(bad, "md")
    reason = md.splitlines()[4]
    assert md_unescape(reason.removeprefix("1. ")) == " ".join(HOSTILE.split())
    assert "<script>" not in md and "\\<script\\>" in md
    tex = render(bad, "tex")
    assert r"\input{" not in tex
    item = next(line for line in tex.splitlines() if line.startswith(r"\item mode"))
    assert tex_unescape(item.removeprefix(r"\item ")) == " ".join(HOSTILE.split())


def test_missing_spec_file_still_renders() -> None:
    cert = certificate(SPECS / "cascade_two_mode.yaml")
    moved = cert.model_copy(update={"spec": SpecRef(name=cert.spec.name, path="/nonexistent/spec.yaml",
                                                    sha256=cert.spec.sha256)})
    md = render(moved, "md")
    assert "could not be read" in md and "system matrices are omitted" in md
    assert_full_table_matches(md_full(md), moved)


def test_unknown_format_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown report format"):
        render(certificate(SPECS / "cascade_two_mode.yaml"), "html")


def test_write_reports_writes_all_formats(tmp_path: Path) -> None:
    cert = certificate(SPECS / "cascade_two_mode.yaml")
    paths = write_reports(cert, tmp_path, ["json", "md", "tex"])
    # one stem for every file: the spec's name with "-" as "_" (cascade-two-mode -> cascade_two_mode.json)
    assert "-" in cert.spec.name
    assert [p.name for p in paths] == [f"{cert.spec.name.replace('-', '_')}.{f}" for f in ("json", "md", "tex")]
    assert_full_table_matches(md_full(paths[1].read_text(encoding="utf-8")), cert)
    assert json.loads(paths[0].read_text())["tau_a_bound"] == cert.tau_a_bound


# --- pdflatex -------------------------------------------------------------------------------------


TEX_PACKAGES = ("lmodern.sty", "geometry.sty", "booktabs.sty", "longtable.sty", "graphicx.sty", "amsmath.sty")


def compile_tex(tex: str, where: Path) -> str:
    if shutil.which("pdflatex") is None:
        pytest.skip("pdflatex is not installed (apt-get install texlive-latex-base texlive-latex-recommended)")
    missing = [p for p in TEX_PACKAGES if shutil.which("kpsewhich") and subprocess.run(
        ["kpsewhich", p], capture_output=True, text=True, check=False).returncode != 0]
    if missing:
        # CI installs them (.ci/run); a developer's partial TeX gets a reason instead of a failure
        if os.environ.get("CI"):
            pytest.fail(f"LaTeX packages missing in CI: {missing}")
        pytest.skip(f"LaTeX packages missing: {missing} (apt-get install texlive-latex-recommended lmodern)")
    src = where / "report.tex"
    src.write_text(tex, encoding="utf-8")
    res = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", src.name], cwd=where,
                         capture_output=True, text=True, timeout=120)
    log = (where / "report.log").read_text(encoding="latin-1")
    assert res.returncode == 0, log[-3000:]
    assert (where / "report.pdf").stat().st_size > 1000
    return log


def overfull(log: str, tolerance_pt: float = 1.0) -> list[str]:
    return [m.group(0) for m in re.finditer(r"Overfull \\hbox \(([0-9.]+)pt too wide\).*", log)
            if float(m.group(1)) > tolerance_pt]


@pytest.mark.parametrize("spec", SHIPPED, ids=lambda p: p.stem)
def test_latex_compiles_without_overfull_lines(spec: Path, tmp_path: Path) -> None:
    log = compile_tex(render(certificate(spec), "tex"), tmp_path)
    assert not overfull(log), overfull(log)


def test_latex_of_failures_and_hostile_text_compiles(tmp_path: Path, failing: dict[str, Certificate]) -> None:
    cert = failing["not-hurwitz"]
    failed = cert.model_copy(update={"reasons": [*cert.reasons, HOSTILE]})
    log = compile_tex(render(failed, "tex"), tmp_path)
    assert not overfull(log), overfull(log)


def test_sampled_report_without_a_bound() -> None:
    """zeta* is null when c0 <= 0: the report says so, and the null round-trips through the table."""
    cert = certificate(SPECS / "sampled_double_integrator.yaml")
    assert cert.sampling is not None
    sampling = cert.sampling.model_copy(update={"zeta_star": None, "c0": 0.0})
    broken = cert.model_copy(update={"sampling": sampling, "tau_a_bound": None, "verdict": "not-certified",
                                     "reasons": ["no ADT bound: the flow-set decrease rate is not positive"]})
    md = render(broken, "md")
    assert "Certified ADT bound: none" in "\n".join(md.splitlines()[:8])
    assert "no finite $\\zeta^*$" in md_section(md, "## Event-triggered sampling rule")
    table = md_full(md)
    assert table[("zeta_star", "sampling")] is None and table[("tau_a_bound", "global")] is None
    assert_full_table_matches(table, broken)


@pytest.mark.parametrize("spec", SHIPPED, ids=lambda p: p.stem)
def test_shipped_defaults_carry_no_flag(spec: Path) -> None:
    """Issue #15/#17: a shipped default never carries a practically empty claim (certgen.pipeline.flags)."""
    cert = certificate(spec)
    assert cert.flags == [], cert.flags
