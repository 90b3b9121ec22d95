"""Flows between samples at compiled speed: s(dt) from s(0) for the loops the simulated comparisons integrate.

The simulated comparisons (the h* estimate of a nonlinear mode, the fixed-rate rule over the standard scenario, the
simulated periodic lower bound) integrate the same few right-hand sides over thousands of short segments. A Python
right-hand side under ``scipy.integrate.solve_ivp`` spends most of that time in per-step Python overhead, so here:

* a linear right-hand side is propagated exactly, ``s(dt) = e^{M dt} s(0)`` with ``M`` the (augmented) system
  matrix, one matrix exponential per distinct ``dt`` (a simulation uses one or two: the period, a remainder);
* a nonlinear one is integrated by CVODES through casadi (BDF with a Newton iteration on the exact Jacobian of
  the casadi expression, at the caller's relative and absolute tolerances), the time rescaled to [0, 1] so that
  one integrator serves every ``dt``. The integrator is built on first use, so a model that never simulates
  pays nothing.

Nothing here is used by a certificate's LMIs: these flows produce evidence (estimates and lower bounds) only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla

from certgen.model.nonlinear import CascadeExprs, SymbolicMode, casadi_vector
from certgen.numeric import Array

#: distinct steps whose matrix exponential is kept (a simulation uses the period, a switch's remainder, ...)
_EXPM_KEEP = 64


class LinearFlow:
    """s(dt) = e^{M dt} s(0) for s' = M s, the exponentials cached per ``dt``."""

    def __init__(self, M: Array) -> None:
        self.M = np.array(M, dtype=float)
        self._cache: dict[float, Array] = {}

    def __call__(self, s0: Array, dt: float, rtol: float = 0.0, atol: float = 0.0) -> Array:
        """The state after ``dt`` (``rtol``, ``atol`` are accepted for a common signature: this is exact)."""
        if dt == 0.0:
            return np.array(s0, dtype=float)
        E = self._cache.get(dt)
        if E is None:
            if len(self._cache) >= _EXPM_KEEP:
                self._cache.clear()
            E = self._cache[dt] = sla.expm(self.M * dt)
        return np.asarray(E @ np.asarray(s0, dtype=float), dtype=float)


class OdeFlow:
    """s(dt) for s' = f(s, p) by CVODES, ``f`` given as a builder of its casadi expression.

    Parameters
    ----------
    build : callable
        ``build(s, p)`` returns the right-hand side as a casadi SX column for SX symbols ``s`` (the state)
        and ``p`` (the constant parameters).
    n_s, n_p : int
        Dimensions of the state and of the parameters.
    """

    def __init__(self, build: Callable[[Any, Any], Any], n_s: int, n_p: int = 0) -> None:
        self._build = build
        self.n_s, self.n_p = n_s, n_p
        self._integrators: dict[tuple[float, float], Any] = {}

    def _integrator(self, rtol: float, atol: float) -> Any:
        key = (rtol, atol)
        if key not in self._integrators:
            import casadi as ca

            s = ca.SX.sym("s", self.n_s)
            p = ca.SX.sym("p", self.n_p)
            dt = ca.SX.sym("dt")
            # time rescaled to [0, 1]: one integrator for every segment length
            ode = dt * self._build(s, p)
            self._integrators[key] = ca.integrator(
                "flow", "cvodes", {"x": s, "p": ca.vertcat(p, dt), "ode": ode}, 0.0, 1.0,
                {"reltol": rtol, "abstol": atol, "max_num_steps": 200000})
        return self._integrators[key]

    def __call__(self, s0: Array, dt: float, p: Sequence[float] | Array = (), rtol: float = 1e-9,
                 atol: float = 1e-12) -> Array:
        """The state after ``dt`` at parameters ``p``.

        Raises
        ------
        ArithmeticError
            When CVODES fails (a finite-time escape, too many steps): the caller's simulation cannot go on.
        """
        if dt == 0.0:
            return np.array(s0, dtype=float)
        F = self._integrator(rtol, atol)
        par = np.concatenate([np.asarray(p, dtype=float).ravel(), [dt]])
        try:
            out = F(x0=np.asarray(s0, dtype=float), p=par)
        except RuntimeError as exc:  # casadi reports an integrator failure as RuntimeError
            raise ArithmeticError(f"CVODES: {exc}") from None
        return np.asarray(out["xf"], dtype=float).ravel()


def held_map(sym: SymbolicMode, x: Any, z: Any, ud: Any, yd: Any) -> Any:
    """casadi (x', z') = (f(x, u_d), f_o(z, u_d, y_d)) of a mode given by expressions, u_d and y_d held."""
    import casadi as ca

    n, nu, ny = sym.n, sym.nu, sym.ny
    env_f = {**dict(zip(sym.xs, [x[i] for i in range(n)], strict=True)),
             **dict(zip(sym.us, [ud[i] for i in range(nu)], strict=True))}
    env_o = {**dict(zip(sym.zs, [z[i] for i in range(n)], strict=True)),
             **dict(zip(sym.us, [ud[i] for i in range(nu)], strict=True)),
             **dict(zip(sym.ys, [yd[i] for i in range(ny)], strict=True))}
    return ca.vertcat(casadi_vector(sym.f, env_f), casadi_vector(sym.fo, env_o))


class HeldFlow:
    """One sampled mode between samples with the held values constant: s = (x, z), parameters (u_d, y_d),
    x' = f(x, u_d), z' = f_o(z, u_d, y_d). Exact for a linear mode, CVODES otherwise."""

    def __init__(self, n: int, nu: int, ny: int, linear: tuple[Array, Array, Array, Array] | None = None,
                 symbolic: Any = None) -> None:
        self.n, self.nu, self.ny = n, nu, ny
        self._lin: LinearFlow | None = None
        self._ode: OdeFlow | None = None
        if linear is not None:
            A, B, C, L = linear
            m = 2 * n + nu + ny
            M = np.zeros((m, m))
            M[:n, :n], M[:n, 2 * n:2 * n + nu] = A, B
            M[n:2 * n, n:2 * n], M[n:2 * n, 2 * n:2 * n + nu] = A - L @ C, B
            M[n:2 * n, 2 * n + nu:] = L
            self._lin = LinearFlow(M)
        elif symbolic is not None:
            sym = symbolic

            def build(s: Any, p: Any) -> Any:
                return held_map(sym, s[:n], s[n:], p[:nu], p[nu:])

            self._ode = OdeFlow(build, 2 * n, nu + ny)
        else:
            raise ValueError("HeldFlow needs the matrices or the expressions")

    def __call__(self, s: Array, ud: Array, yd: Array, dt: float, rtol: float = 1e-9,
                 atol: float = 1e-12) -> Array:
        """(x, z) after ``dt`` with ``u_d``, ``y_d`` held."""
        if self._lin is not None:
            full = np.concatenate([np.asarray(s, dtype=float), np.asarray(ud, dtype=float).ravel(),
                                   np.asarray(yd, dtype=float).ravel()])
            return self._lin(full, dt)[:2 * self.n]
        assert self._ode is not None
        return self._ode(s, dt, np.concatenate([np.asarray(ud, dtype=float).ravel(),
                                                np.asarray(yd, dtype=float).ravel()]), rtol, atol)


def loop_flow(sym: SymbolicMode) -> OdeFlow:
    """The casadi form of x' = f(x, k(x + e)), e' = f_o(x + e, k(x + e), h(x)) - x' (the loop with exact
    sampling, d = 0), from the mode's parsed expressions."""
    def build(s: Any, _p: Any) -> Any:
        import casadi as ca

        n, nu = sym.n, sym.nu
        x, e = [s[i] for i in range(n)], [s[n + i] for i in range(n)]
        z = [x[i] + e[i] for i in range(n)]
        u_v = casadi_vector(sym.k, dict(zip(sym.zs, z, strict=True)))
        u = [u_v[i] for i in range(nu)]
        xdot = casadi_vector(sym.f, {**dict(zip(sym.xs, x, strict=True)), **dict(zip(sym.us, u, strict=True))})
        y_v = casadi_vector(sym.h, dict(zip(sym.xs, x, strict=True)))
        y = [y_v[i] for i in range(sym.ny)]
        zdot = casadi_vector(sym.fo, {**dict(zip(sym.zs, z, strict=True)), **dict(zip(sym.us, u, strict=True)),
                                      **dict(zip(sym.ys, y, strict=True))})
        return ca.vertcat(xdot, zdot - xdot)

    return OdeFlow(build, 2 * sym.n)


def cascade_flow(ex: CascadeExprs) -> OdeFlow:
    """The casadi form of x' = f_c(x, e), e' = f_o(e, 0)."""
    def build(s: Any, _p: Any) -> Any:
        import casadi as ca

        nc = len(ex.xs)
        x = [s[i] for i in range(nc)]
        e = [s[nc + i] for i in range(len(ex.es))]
        fc = casadi_vector(ex.f_c, {**dict(zip(ex.xs, x, strict=True)), **dict(zip(ex.es, e, strict=True))})
        fo = casadi_vector(ex.f_o, {**dict(zip(ex.es, e, strict=True)), **{d: 0.0 for d in ex.ds}})
        return ca.vertcat(fc, fo)

    return OdeFlow(build, len(ex.xs) + len(ex.es))


__all__ = ["HeldFlow", "LinearFlow", "OdeFlow", "cascade_flow", "held_map", "loop_flow"]
