"""Exact flows of a linear sampled-output-feedback mode, and event times by root finding on their closed form.

Between two jumps of the hybrid loop (docs/derivations.md §4) a linear mode (x' = A x + B u, y = C x,
z' = A z + B u + L (y_d - C z), u = -K z_d) with x_d, z_d held is the linear autonomous system

    w = (x, z, x_d, z_d),   w' = M w,   M = [[A, 0, 0, -B K], [0, A - L C, L C, -B K], [0, 0, 0, 0], [0, 0, 0, 0]],

and each filter is driven by a quadratic form of w: eta' = -beta eta + w^T Q w (Q_o = rho_o C_x^T C_x +
gamma_o D_o^T D_o, Q_c = rho_c I_z / 4 + gamma_c D_c^T D_c with d_o = D_o w = C (x - x_d), d_c = D_c w = z - z_d).
So w(t0 + s) = exp(M s) w(t0) and eta(t0 + s) = exp(-beta s) eta(t0) + int_0^s exp(-beta (s - r)) q(r) dr are
entire functions of s, and so are the trigger functions

    g_o(s) = |d_o(s)|^2 - mu_o^2 eta_o(s),   g_c(s) = |d_c(s)|^2 - mu_c^2 eta_c(s).

:class:`LinearFlow` evaluates them through their Taylor series in s, whose coefficients are exact linear
(w: M^k / k!) and quadratic (d^2, q: sums of products of those) maps of the state at t0, precomputed per mode.
The step h is bounded so that the series converge to below rounding: every coefficient sequence above is
dominated by K rho^k / k! with rho = 2 |M|_2 + max(beta_o, beta_c) (products of two exp(M s) factors, then the
convolution with exp(-beta s)), and the order N is the least with (rho h)^(N+1) / (N+1)! e^(rho h) <= 1e-17.
On [0, h] the degree-N polynomials are then the exact solution and triggers to within rounding.

Events (no crossing is missed): on one step [0, h], with g(0) < 0, write the trigger polynomial as P(h t) =
sum_j b_j B_j(t) in the Bernstein basis of [0, 1] (b_0 = P(0), b_N = P(h)). Then

1. a crossing is excluded when max_j b_j < 0: the Bernstein coefficients bound P on [0, h] from above
   (B_j >= 0, sum_j B_j = 1), whatever the step length;
2. otherwise Descartes' rule of signs for the interval bounds the number of roots of P in (0, h) by the sign
   changes V of (b_0, ..., b_N). If V = 1 there is exactly one root in (0, h] when P(h) >= 0 and none when
   P(h) < 0; it is located by Newton kept inside that bracket (to 4 eps);
3. if V >= 2 all real roots of P in (0, h] are computed (companion matrix) and the first at which P changes
   sign from - to + is polished on a bracket around it. A tangency (a double root that does not change sign
   within rounding) is not a crossing, as in the RK45 path.

So every crossing in the step is seen, however short the step and however the trigger turns back inside it
(a sign test at the step's ends would miss a crossing out and back in), and the earliest one is taken;
with two channels, the second is searched only on [0, first root] (by step 2's test at that point).
"""

from __future__ import annotations

import math

import numpy as np

from certgen.certificate import SamplingMode
from certgen.numeric import Array

#: truncation error target of the Taylor series, relative to their majorant
_TAIL = 1e-17
#: rho h of the longest step: the series need N of about 17 at this value
_RHO_H = 0.5


def _brent_poly(c: list[float], a: float, b: float, fa: float, fb: float, tol: float) -> float:
    """The root of the polynomial sum c_k s^k in the bracket [a, b] (fa < 0 <= fb) to ``tol``: Newton from the
    secant point, kept inside the bracket (a bisection step whenever Newton would leave it or stalls)."""
    s = a - fa * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
    for _ in range(100):
        p, dp = 0.0, 0.0
        for ck in reversed(c):
            dp = dp * s + p
            p = p * s + ck
        if p < 0:
            a = s
        else:
            b = s
        if b - a <= tol:
            break
        nxt = s - p / dp if dp != 0 else 0.5 * (a + b)
        if not a < nxt < b:
            nxt = 0.5 * (a + b)
        if abs(nxt - s) <= 0.5 * tol:
            return nxt  # Newton has converged
        s = nxt
    return b


def _horner(c: list[float], s: float) -> float:
    acc = 0.0
    for ck in reversed(c):
        acc = acc * s + ck
    return acc


class LinearFlow:
    """Precomputed Taylor maps of one linear mode (see the module docstring).

    Coordinates v = (x - x_d, z - z_d, x_d, z_d): the sampling errors are coordinates, so that g(0) = |d|^2 -
    mu^2 eta is computed without cancellation (|d| is ~1e-3 |x| here). Everything a step needs is linear in
    u = (v (x) v, eta_o, eta_c), so one matrix-vector product gives it.
    """

    def __init__(self, A: Array, B: Array, C: Array, L: Array, K: Array, g: SamplingMode, max_step: float) -> None:
        n, ny = A.shape[0], C.shape[0]
        BK = B @ K
        Z, Id = np.zeros((n, n)), np.eye(n)
        Mw = np.block([[A, Z, Z, -BK], [Z, A - L @ C, L @ C, -BK], [Z, Z, Z, Z], [Z, Z, Z, Z]])
        P = np.block([[Id, Z, -Id, Z], [Z, Id, Z, -Id], [Z, Z, Id, Z], [Z, Z, Z, Id]])
        M = P @ Mw @ np.linalg.inv(P)
        beta = (g.beta_o, g.beta_c)
        rho = 2 * float(np.linalg.norm(M, 2)) + max(abs(beta[0]), abs(beta[1]))
        h_max = min(max_step, _RHO_H / rho) if rho > 0 else max_step
        x = rho * h_max
        order, term = 0, 1.0  # least N with x^(N+1) / (N+1)! e^x <= _TAIL
        while term * x / (order + 1) * math.exp(x) > _TAIL and order < 60:
            order += 1
            term *= x / order
        N, N1, m = order, order + 1, 4 * n
        W = np.empty((N1, m, m))
        W[0] = np.eye(m)
        for k in range(1, N1):
            W[k] = M @ W[k - 1] / k
        Zy = np.zeros((ny, n))
        Do, Dc = np.hstack([C, Zy, Zy, Zy]), np.hstack([Z, Id, Z, Z])
        Cx, Iz = np.hstack([C, Zy, C, Zy]), np.hstack([Z, Id, Z, Id])  # y = C x, z
        forms = (Do.T @ Do, Dc.T @ Dc, g.rho_o * Cx.T @ Cx + g.gamma_o * Do.T @ Do,
                 g.rho_c / 4 * Iz.T @ Iz + g.gamma_c * Dc.T @ Dc)
        # Taylor coefficients of v^T exp(M^T s) F exp(M s) v, as rows acting on v (x) v: (4, N1, m * m)
        quad = np.zeros((4, N1, m, m))
        for f, F in enumerate(forms):
            FW = np.einsum("ij,kjl->kil", F, W)
            for k in range(N1):
                for i in range(k + 1):
                    quad[f, k] += W[i].T @ FW[k - i]
        quad = 0.5 * (quad + quad.transpose(0, 1, 3, 2))
        qrows = quad.reshape(4, N1, m * m)
        # eta coefficients: e_0 = eta(0), e_{k+1} = (-beta e_k + q_k) / (k + 1): linear in (eta(0), q_0..q_{N-1})
        big = np.zeros((4 * N1, m * m + 2))  # rows: triggers o, c, then eta_o, eta_c coefficients
        for ch in range(2):
            E = np.zeros((N1, N1))
            E[0, 0] = 1.0
            for k in range(N):
                E[k + 1] = -beta[ch] * E[k] / (k + 1)
                E[k + 1, k + 1] += 1.0 / (k + 1)
            erows = np.zeros((N1, m * m + 2))
            erows[:, m * m + ch] = E[:, 0]
            erows[:, :m * m] = E[:, 1:] @ qrows[2 + ch, :N]
            mu2 = (g.mu_o, g.mu_c)[ch] ** 2
            trows = -mu2 * erows
            trows[:, :m * m] += qrows[ch]
            big[ch * N1:(ch + 1) * N1] = trows
            big[(2 + ch) * N1:(3 + ch) * N1] = erows
        # Bernstein coefficients of sum_k a_k t^k on [0, 1]: b_j = sum_{k<=j} C(j, k) / C(N, k) a_k
        self.bernstein = np.array([[math.comb(j, k) / math.comb(N, k) if k <= j else 0.0 for k in range(N1)]
                                   for j in range(N1)])
        self.n, self.order, self.h_max, self.W, self.big = n, N, h_max, W, big
        self.W2 = W.reshape(N1 * m, m)
        # the common full step h_max: Bernstein coefficients of both triggers on [0, h_max] and the end state
        self.full = self._at(h_max)

    def _at(self, h: float) -> tuple[Array, Array]:
        """For a step of length h: rows of u giving (Bernstein coefficients of both triggers on [0, h] (2 N1),
        eta_o(h), eta_c(h)), and the matrix exp(M h) on v."""
        N1 = self.order + 1
        hp = h ** np.arange(N1)
        trig = self.big[:2 * N1].reshape(2, N1, -1) * hp[None, :, None]
        bern = np.einsum("jk,ckr->cjr", self.bernstein, trig).reshape(2 * N1, -1)
        eta = np.einsum("k,ckr->cr", hp, self.big[2 * N1:].reshape(2, N1, -1))
        return np.vstack([bern, eta]), np.einsum("k,kij->ij", hp, self.W)

    def step(self, v: Array, eta: Array, h: float, events: bool,
             tol: float) -> tuple[float, list[int], Array, Array]:
        """One step of at most h from (v, eta): (its length, the channels whose trigger crosses zero upwards
        at its end, v and eta there). The step ends at the earliest crossing in (0, h], if any (module
        docstring, steps 1-3)."""
        N1 = self.order + 1
        u = np.concatenate((np.outer(v, v).ravel(), eta))
        rows, Phi = self.full if h == self.h_max else self._at(h)
        r = rows @ u
        if events:
            bern = r[:2 * N1].reshape(2, N1)
            cand = [ch for ch in (0, 1) if bern[ch, 0] < 0 <= bern[ch].max()]
            if cand:
                s, who = self._first_crossing(u, bern, cand, h, tol)
                if who:
                    sp = s ** np.arange(N1)
                    ec = self.big[2 * N1:].reshape(2, N1, -1) @ u
                    v_s = sp @ (self.W2 @ v).reshape(N1, -1)
                    return s, who, v_s, ec @ sp
        return h, [], Phi @ v, r[2 * N1:]

    def _first_crossing(self, u: Array, bern: Array, cand: list[int], h: float,
                        tol: float) -> tuple[float, list[int]]:
        N1 = self.order + 1
        power = (self.big[:2 * N1] @ u).reshape(2, N1) * (h ** np.arange(N1))  # P(h t), t in [0, 1]
        best, who = 1.0, []
        found = False
        for ch in cand:
            b = bern[ch]
            c = power[ch].tolist()
            changes = int(np.count_nonzero(np.signbit(b[1:]) != np.signbit(b[:-1])))
            if changes <= 1:  # step 2: at most one root in [0, 1]; in [0, best] iff P(best) >= 0
                fb = float(b[-1]) if best == 1.0 else _horner(c, best)
                if fb < 0:
                    continue
                r = _brent_poly(c, 0.0, best, c[0], fb, tol / h)
            else:  # step 3
                r_ = _first_root(c, power[ch], best, tol / h)
                if r_ is None:
                    continue
                r = r_
            if found and r >= best - tol / h:
                who.append(ch)
                best = min(best, r)
            else:
                best, who, found = r, [ch], True
        return best * h, who


def _first_root(c: list[float], g: Array, end: float, tol: float) -> float | None:
    """The first upward crossing in (0, end] of the polynomial with coefficients ``c`` (= g), c[0] < 0."""
    gt = np.trim_zeros(g, "b")
    roots = np.roots(gt[::-1]) if gt.size > 1 else np.array([])
    real = sorted(float(r.real) for r in roots if abs(r.imag) <= 1e-9 * max(1.0, abs(r)) and 0 < r.real <= end)
    # test points between consecutive roots, and the end: the first at which P >= 0 closes the bracket
    nexts = [*real[1:], end] if real else []
    tests = [0.5 * (r + nxt) for r, nxt in zip(real, nexts, strict=True)] + [end]
    a, fa = 0.0, c[0]
    for b in tests:
        fb = _horner(c, b)
        if fb >= 0:
            return _brent_poly(c, a, b, fa, fb, tol)
        a, fa = b, fb
    return None
