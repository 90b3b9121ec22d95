"""Emit the certified event-trigger logic as small, dependency-free Python and C sources.

The snippets carry the exact coefficients of the certificate (repr precision) and state their
assumption: the event conditions are monitored continuously. With a sampled check interval h the
certificate no longer covers the implementation unless that case is derived separately.
"""

from __future__ import annotations

from certgen.certificate import Certificate

ASSUMPTION = ("The certificate assumes the event conditions are monitored continuously. If they are checked "
              "only every h seconds, the guarantee does NOT cover the implementation unless that case is derived.")
KEYS = ("beta_o", "rho_o", "gamma_o", "mu_o", "beta_c", "rho_c", "gamma_c", "mu_c")


def _regional(cert: Certificate) -> str:
    where = "Global certificate (no region declared)." if cert.region is None else cert.region.statement
    return where + box_statement(cert)


def box_statement(cert: Certificate) -> str:
    """For a certificate over a parameter box, what every emitted source says of the box and the observer."""
    where = ""
    if cert.parameter_box:
        box = cert.shown_box("r")
        # the snippet is what an implementer reads: the box and the observer assumption travel with it
        where += (f" For every parameter value in the box {box}, constant or varying in time, with the observer "
                  "running the plant's model at the same parameter value; not outside the box, nor with an observer "
                  "on fixed nominal matrices.")
    return where


def python_snippet(cert: Certificate) -> str:
    """A Python module with the filters, the event tests and the switch reset."""
    assert cert.sampling is not None
    rows = []
    for m in cert.sampling.modes:
        vals = ", ".join(f"{k}={getattr(m, k)!r}" for k in KEYS)
        rows.append(f"    {m.name!r}: dict({vals}),")
    eta0 = cert.sampling.modes[0].eta0_o
    return f'''"""Event-triggered sampling rule for {cert.spec.name!r} (certgen {cert.certgen_version}, spec sha256
{cert.spec.sha256}). Verdict: {cert.verdict}; certified for average dwell time tau_a > {cert.tau_a_bound!r}.
{_regional(cert)}
{ASSUMPTION}

eta_o' = -beta_o eta_o + rho_o |y|^2 + gamma_o |y - y_d|^2;    send y when |y - y_d| >= mu_o sqrt(eta_o)
eta_c' = -beta_c eta_c + rho_c |z|^2 / 4 + gamma_c |z - z_d|^2; send u when |z - z_d| >= mu_c sqrt(eta_c)
At a switch: resample both channels (y_d = y, z_d = z) and keep eta_o, eta_c.
"""

import math

MODES = {{
{chr(10).join(rows)}
}}


def _sq(v):
    return sum(c * c for c in v)


def _diff(a, b):
    return [p - q for p, q in zip(a, b)]


class Trigger:
    """Filter states and event tests; integrate the filters with your own solver or with ``advance``."""

    def __init__(self, mode, eta_o={eta0!r}, eta_c={eta0!r}):
        if eta_o <= 0 or eta_c <= 0:
            raise ValueError("filter states must start positive")
        self.mode, self.eta_o, self.eta_c = mode, float(eta_o), float(eta_c)

    def rates(self, y, y_d, z, z_d):
        """(eta_o', eta_c') for the current signals."""
        g = MODES[self.mode]
        deta_o = -g["beta_o"] * self.eta_o + g["rho_o"] * _sq(y) + g["gamma_o"] * _sq(_diff(y, y_d))
        deta_c = -g["beta_c"] * self.eta_c + g["rho_c"] * _sq(z) / 4 + g["gamma_c"] * _sq(_diff(z, z_d))
        return deta_o, deta_c

    def advance(self, dt, y, y_d, z, z_d):
        """One explicit Euler step of the filters (dt small against 1 / beta)."""
        deta_o, deta_c = self.rates(y, y_d, z, z_d)
        self.eta_o = max(self.eta_o + dt * deta_o, 0.0)
        self.eta_c = max(self.eta_c + dt * deta_c, 0.0)

    def events(self, y, y_d, z, z_d):
        """(send_y, send_u): which channel must transmit now."""
        g = MODES[self.mode]
        send_y = math.sqrt(_sq(_diff(y, y_d))) >= g["mu_o"] * math.sqrt(self.eta_o)
        send_u = math.sqrt(_sq(_diff(z, z_d))) >= g["mu_c"] * math.sqrt(self.eta_c)
        return send_y, send_u

    def switch(self, mode):
        """Change mode; the caller resamples both channels (y_d = y, z_d = z). Filters are kept."""
        if mode not in MODES:
            raise KeyError(mode)
        self.mode = mode
'''


def c_snippet(cert: Certificate) -> str:
    """A C99 translation unit with the same logic (no dependencies beyond math.h)."""
    assert cert.sampling is not None
    modes = cert.sampling.modes
    table = ",\n".join("    {" + ", ".join(f"{getattr(m, k)!r}" for k in KEYS) + "}  /* " + m.name + " */"
                       for m in modes)
    eta0 = modes[0].eta0_o
    return f"""/* Event-triggered sampling rule for "{cert.spec.name}" (certgen {cert.certgen_version}).
 * Spec sha256 {cert.spec.sha256}. Verdict: {cert.verdict}; certified for tau_a > {cert.tau_a_bound!r}.
 * {_regional(cert).replace("*/", "* /")}
 * {ASSUMPTION}
 * Modes are indexed in spec order: {", ".join(f"{i} = {m.name}" for i, m in enumerate(modes))}.
 */
#include <math.h>
#include <stddef.h>

typedef struct {{ double beta_o, rho_o, gamma_o, mu_o, beta_c, rho_c, gamma_c, mu_c; }} certgen_gains;

static const certgen_gains CERTGEN_MODES[{len(modes)}] = {{
{table}
}};

typedef struct {{ int mode; double eta_o, eta_c; }} certgen_trigger;

static void certgen_init(certgen_trigger *t, int mode) {{ t->mode = mode; t->eta_o = {eta0!r}; t->eta_c = {eta0!r}; }}

static double certgen_sq_diff(const double *a, const double *b, size_t n) {{
    double s = 0.0;
    for (size_t i = 0; i < n; ++i) {{ double d = a[i] - (b ? b[i] : 0.0); s += d * d; }}
    return s;
}}

/* filter rates; y, y_d have ny entries, z, z_d have nz entries */
static void certgen_rates(const certgen_trigger *t, const double *y, const double *y_d, size_t ny,
                          const double *z, const double *z_d, size_t nz, double *deta_o, double *deta_c) {{
    const certgen_gains *g = &CERTGEN_MODES[t->mode];
    *deta_o = -g->beta_o * t->eta_o + g->rho_o * certgen_sq_diff(y, NULL, ny)
              + g->gamma_o * certgen_sq_diff(y, y_d, ny);
    *deta_c = -g->beta_c * t->eta_c + g->rho_c * certgen_sq_diff(z, NULL, nz) / 4.0
              + g->gamma_c * certgen_sq_diff(z, z_d, nz);
}}

/* which channel must transmit now: bit 0 = output y, bit 1 = input u */
static int certgen_events(const certgen_trigger *t, const double *y, const double *y_d, size_t ny,
                          const double *z, const double *z_d, size_t nz) {{
    const certgen_gains *g = &CERTGEN_MODES[t->mode];
    int out = 0;
    if (sqrt(certgen_sq_diff(y, y_d, ny)) >= g->mu_o * sqrt(t->eta_o)) out |= 1;
    if (sqrt(certgen_sq_diff(z, z_d, nz)) >= g->mu_c * sqrt(t->eta_c)) out |= 2;
    return out;
}}

/* at a switch: change mode, resample both channels (caller: y_d = y, z_d = z); filters are kept */
static void certgen_switch(certgen_trigger *t, int mode) {{ t->mode = mode; }}
"""
