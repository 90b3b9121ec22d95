"""The emitted event-trigger snippets: dependency-free, same numbers as the certificate, and they run."""

from __future__ import annotations

import importlib.util
import math
import shutil
import subprocess

import pytest

from certgen.pipeline import Options, analyze
from certgen.report.emit import c_snippet, python_snippet
from tests.helpers import SPECS


@pytest.fixture(scope="module")
def cert():
    return analyze(SPECS / "sampled_double_integrator.yaml", Options(points=1000))


def test_python_snippet_matches_certificate_and_fires_events(cert, tmp_path):
    path = tmp_path / "trigger.py"
    path.write_text(python_snippet(cert))
    spec = importlib.util.spec_from_file_location("trigger", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for m in cert.sampling.modes:
        for k in ("beta_o", "rho_o", "gamma_o", "mu_o", "beta_c", "rho_c", "gamma_c", "mu_c"):
            assert mod.MODES[m.name][k] == getattr(m, k)  # exact: repr round-trips
    t = mod.Trigger(cert.sampling.modes[0].name, eta_o=4.0, eta_c=4.0)
    g = cert.sampling.modes[0]
    # just inside and just outside the output threshold mu_o sqrt(eta_o) = 2 mu_o
    assert t.events([0.0], [2 * g.mu_o * (1 - 1e-9)], [0.0, 0.0], [0.0, 0.0]) == (False, False)
    assert t.events([0.0], [2 * g.mu_o * (1 + 1e-9)], [0.0, 0.0], [0.0, 0.0]) == (True, False)
    deta_o, _ = t.rates([1.0], [1.0], [0.0, 0.0], [0.0, 0.0])
    assert math.isclose(deta_o, -g.beta_o * 4.0 + g.rho_o, rel_tol=1e-15)
    with pytest.raises(ValueError):
        mod.Trigger(g.name, eta_o=0.0)


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_c_snippet_compiles_and_agrees(cert, tmp_path):
    src = tmp_path / "trigger.c"
    g = cert.sampling.modes[0]
    main = f"""
#include <stdio.h>
int main(void) {{
    certgen_trigger t; certgen_init(&t, 0); t.eta_o = 4.0; t.eta_c = 4.0;
    double y[1] = {{0.0}}, yin[1] = {{2 * {g.mu_o!r} * (1 - 1e-9)}}, yout[1] = {{2 * {g.mu_o!r} * (1 + 1e-9)}};
    double z[2] = {{0.0, 0.0}};
    printf("%d %d\\n", certgen_events(&t, y, yin, 1, z, z, 2), certgen_events(&t, y, yout, 1, z, z, 2));
    return 0;
}}
"""
    src.write_text(c_snippet(cert) + main)
    exe = tmp_path / "trigger"
    cc = shutil.which("cc") or shutil.which("gcc")
    subprocess.run([cc, "-std=c99", "-Wall", "-Werror", "-Wno-unused-function", str(src), "-o", str(exe), "-lm"],
                   check=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
    assert out == ["0", "1"]
