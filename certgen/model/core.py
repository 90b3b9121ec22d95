"""Model stage: per-mode linear data, the cascade form of each mode, and the jump maps at switches.

For a sampled-output-feedback mode (plant x' = A x + B u_d, y = C x, observer
z' = A z + B u_d + L (y_d - C z), u = -K z) with e = z - x, d_y = y_d - y and d_z = z_d - z:

    e' = (A - L C) e + L d_y                       (the paper's F_p e + G_p d with d = d_y)
    x' = (A - B K) x - B K e - B K d_z

(derivation: docs/derivations.md, section "Sampled-data model").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from certgen.errors import SpecError
from certgen.model.flows import HeldFlow
from certgen.model.nonlinear import CascadeExprs, Enclosure, SymbolicMode
from certgen.model.region import Region
from certgen.numeric import Array
from certgen.spec.parameters import Family
from certgen.spec.schema import CascadeMode as CascadeModeSpec
from certgen.spec.schema import CascadeSpec, Given, JumpMap, SampledSpec, Spec
from certgen.spec.schema import SampledMode as SampledModeSpec


def _arr(m: list[list[float]]) -> Array:
    a = np.array(m, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class CascadeMode:
    """x' = A x + B e, e' = F e + G d (eq. casclinearsys).

    For a nonlinear mode A, B, F, G are the centres of the Jacobian enclosures (display only) and the
    ``*_set`` tuples hold the vertices of the polytopic differential inclusion that the LMIs and the
    ISS constants use (certgen.model.nonlinear).
    """

    name: str
    A: Array
    B: Array
    F: Array
    G: Array
    given: Given | None = None
    A_set: tuple[Array, ...] | None = None
    B_set: tuple[Array, ...] | None = None
    F_set: tuple[Array, ...] | None = None
    G_set: tuple[Array, ...] | None = None
    exprs: CascadeExprs | None = None  # a cascade mode given by expressions
    #: a mode over a parameter box: (A, B, F, G) at sampled parameter points (the true matrices there)
    samples: tuple[tuple[Array, Array, Array, Array], ...] | None = None
    #: when the sets are correlated, the (A, B, F, G) combinations that cover the mode (a sampled family's members:
    #: each one's A - BK, -BK, A - LC, L); None: every combination of the sets (:meth:`combinations`)
    joint: tuple[tuple[Array, Array, Array, Array], ...] | None = None

    @property
    def nonlinear(self) -> bool:
        """True when the mode's matrices are enclosures (an LDI), not the dynamics themselves."""
        return self.A_set is not None

    def vertices(self, which: str) -> tuple[Array, ...]:
        """The vertex set of ``A``, ``B``, ``F`` or ``G`` (a singleton for linear modes)."""
        got: tuple[Array, ...] | None = getattr(self, f"{which}_set")
        return got if got is not None else (getattr(self, which),)

    def combinations(self) -> list[tuple[Array, Array, Array, Array]]:
        """The (A, B, F, G) vertex combinations whose hull covers the mode: ``joint`` when given, else every
        combination of the four sets (sound for independent sets, and looser than ``joint`` for correlated ones,
        where it pairs one member's A with another's B)."""
        import itertools

        if self.joint is not None:
            return list(self.joint)
        return list(itertools.product(self.vertices("A"), self.vertices("B"), self.vertices("F"), self.vertices("G")))


@dataclass(frozen=True)
class SampledMode:
    """Plant, observer gain and controller gain of one sampled-output-feedback mode."""

    name: str
    linear: LinearLoop | None  # the matrices of a linear mode; None for a mode given by expressions
    C: Array  # the output matrix, or for a nonlinear mode the centre of the enclosure of dh/dx
    cascade: CascadeMode
    B_z: Array  # gain of the input sampling error d_z in x'
    given: Given | None = None
    functions: SampledFunctions | None = None  # nonlinear modes: their own maps (else linear)
    h_gain: float = 0.0  # |h(x)| <= h_gain |x| (assumption A2 with alpha_h(s) = h_gain s)
    symbolic: SymbolicMode | None = None  # nonlinear modes: the parsed expressions
    B_z_set: tuple[Array, ...] | None = None
    reasons: tuple[str, ...] = ()  # why the cascade form (L4)-(L5) fails, if it does
    enclosure: Enclosure | None = None  # nonlinear modes: the Jacobian enclosures
    #: a linear mode over a parameter box (docs/derivations.md §11): ``linear`` is None, so that no formula for
    #: one linear loop meets it unawares; ``members`` are the loops at every combination of the vertices of A and
    #: of B (their hull holds the loop at every parameter value in the box, and every flow-set and Lyapunov
    #: condition is affine in (A, B)), ``samples`` the loops at the family's sampled parameter points and
    #: ``nominal`` the loop at the spec's values (simulation)
    members: tuple[LinearLoop, ...] | None = None
    samples: tuple[LinearLoop, ...] | None = None
    nominal: LinearLoop | None = None
    #: the members' (A, B) as exact rationals (the family's exact vertices; the spec's floats where a matrix is
    #: fixed), in the order of ``members``; None when an entry is not multi-affine (then nothing is proved exactly)
    exact_members: tuple[tuple[list[list[Fraction]], list[list[Fraction]]], ...] | None = None

    @property
    def nonlinear(self) -> bool:
        return self.symbolic is not None

    @property
    def family(self) -> bool:
        """True for a linear mode over a parameter box (its loops are ``members``, not one ``linear``)."""
        return self.members is not None

    def loops(self) -> tuple[LinearLoop, ...]:
        """The linear loops every matrix condition is imposed on: the family's members, or the one loop."""
        return self.members if self.members is not None else (self._lin(),)

    def _lin(self) -> LinearLoop:
        if self.linear is None:
            # a linear-only formula must not meet a mode given by expressions (it used to get NaN matrices), nor a
            # family's mode, whose matrices are its members'
            raise LinearOnlyError(f"mode '{self.name}' " + ("ranges over a parameter box; it has one A, B per member"
                                                             if self.members is not None else "is given by "
                                                             "expressions") + "; it has no matrices A, B, L, K")
        return self.linear

    @property
    def A(self) -> Array:
        """Plant matrix (linear modes only; raises LinearOnlyError otherwise)."""
        return self._lin().A

    @property
    def B(self) -> Array:
        """Input matrix (linear modes only)."""
        return self._lin().B

    @property
    def L(self) -> Array:
        """Observer gain (linear modes only)."""
        return self._lin().L

    @property
    def K(self) -> Array:
        """Controller gain, u = -K z (linear modes only)."""
        return self._lin().K


class LinearOnlyError(TypeError):
    """A formula for linear modes was applied to a mode given by expressions (an internal error, exit 3)."""


@dataclass(frozen=True)
class LinearLoop:
    """The matrices of a linear sampled-output-feedback mode: x' = A x + B u, y = C x, L, u = -K z."""

    A: Array
    B: Array
    C: Array
    L: Array
    K: Array


@dataclass(frozen=True)
class Jump:
    """[x+; e+] = J [x; e] + E d at one switch."""

    J: Array
    E: Array

    @property
    def identity(self) -> bool:
        return bool(np.array_equal(self.J, np.eye(self.J.shape[0])) and not np.any(self.E))


@dataclass(frozen=True)
class Model:
    """Everything later stages need, in numbers."""

    kind: str
    name: str
    n_c: int
    n_o: int
    n_d: int
    modes: tuple[CascadeMode, ...]
    sampled: tuple[SampledMode, ...] = ()
    jumps: dict[tuple[str, str], Jump] = field(default_factory=dict)
    region: Region | None = None  # when the spec declares one (regional certificate)

    @property
    def coords(self) -> list[str]:
        """Names of the state coordinates a region may bound (x, e; for the sampled kind also dy, dz)."""
        out = [f"x{i + 1}" for i in range(self.n_c)] + [f"e{i + 1}" for i in range(self.n_o)]
        if self.kind != "cascade":
            out += [f"dy{i + 1}" for i in range(self.n_d)] + [f"dz{i + 1}" for i in range(self.n_c)]
        return out

    @property
    def mode_names(self) -> list[str]:
        return [m.name for m in self.modes]

    @property
    def sampled_family(self) -> bool:
        """True when a sampled loop's mode ranges over a parameter box (:attr:`SampledMode.members`)."""
        return any(sm.family for sm in self.sampled)

    @property
    def jumps_identity(self) -> bool:
        return all(j.identity for j in self.jumps.values())

    @property
    def jumps_carry_d(self) -> bool:
        return any(bool(np.any(j.E)) for j in self.jumps.values())


def build_model(spec: Spec, family: Family | None = None) -> Model:
    """Turn a validated spec into numeric per-mode data (shapes were checked by the spec stage).

    With ``family`` (a spec over a parameter box, certgen.spec.parameters) a mode whose matrices depend
    on the ranged parameters becomes a polytopic inclusion: its ``*_set`` are the family's vertex matrices
    (every LMI and ISS constant is taken at every vertex, as for a nonlinear mode's enclosure) and ``samples``
    the matrices at sampled parameter points, where the grid checks evaluate the claims; a sampled loop's mode
    also lists its ``members``, the loops at the vertex pairs (A, B) (:func:`_family_mode`)."""
    if isinstance(spec, CascadeSpec):
        return _cascade(spec, family)
    return _sampled(spec, family)


def _centre(vs: tuple[Array, ...]) -> Array:
    c = np.asarray(np.mean(np.stack(vs), axis=0), dtype=float)
    c.setflags(write=False)
    return c


def _cascade_matrix_mode(m: CascadeModeSpec, index: int, family: Family | None) -> CascadeMode:
    # check_shapes (spec stage): a matrix mode has all four matrices
    assert m.A is not None and m.B is not None and m.F is not None and m.G is not None
    nominal = {"A": _arr(m.A), "B": _arr(m.B), "F": _arr(m.F), "G": _arr(m.G)}
    paths = {k: f"modes[{index}].{k}" for k in "ABFG"}
    if family is None or not any(p in family.vertices for p in paths.values()):
        return CascadeMode(m.name, nominal["A"], nominal["B"], nominal["F"], nominal["G"], m.given)
    # every set is given (a singleton where the matrix is fixed): a mode with any set is an inclusion throughout
    sets = {k: tuple(_arr(v) for v in family.vertices[p]) if p in family.vertices else (nominal[k],)
            for k, p in paths.items()}
    samples = tuple(tuple(_arr(s[paths[k]]) if paths[k] in s else nominal[k] for k in "ABFG")
                    for s in family.samples)
    return CascadeMode(m.name, nominal["A"], nominal["B"], nominal["F"], nominal["G"], m.given,
                       sets["A"], sets["B"], sets["F"], sets["G"], samples=samples)  # type: ignore[arg-type]


def _cascade_expr_mode(m: CascadeModeSpec, index: int, nc: int, no: int, nd: int,
                       region: Region | None = None) -> CascadeMode:
    from certgen.model import nonlinear as nl

    cx = nl.cascade_exprs(m, index, nc, no, nd, region)
    sets = nl.enclose_cascade(cx, m.name, region)
    return CascadeMode(m.name, _centre(sets["A"]), _centre(sets["B"]), _centre(sets["F"]),
                       _centre(sets["G"]), m.given, sets["A"], sets["B"], sets["F"], sets["G"], cx)


def _cascade(spec: CascadeSpec, family: Family | None = None) -> Model:
    from certgen.model.region import region_from_spec
    from certgen.spec.load import cascade_dims

    nc, no, nd = cascade_dims(spec)
    region = region_from_spec(spec, [f"x{i + 1}" for i in range(nc)] + [f"e{i + 1}" for i in range(no)])
    modes = tuple(
        _cascade_matrix_mode(m, i, family) if m.A is not None
        else _cascade_expr_mode(m, i, nc, no, nd, region)
        for i, m in enumerate(spec.modes)
    )
    default: JumpMap | None = None
    pairs: dict[tuple[str | None, str | None], JumpMap] = {}
    for jm in spec.jumps or []:
        if jm.from_ is None:
            default = jm
        else:
            pairs[(jm.from_, jm.to)] = jm
    jumps: dict[tuple[str, str], Jump] = {}
    for p in modes:
        for q in modes:
            if p.name == q.name:
                continue
            jmap = pairs.get((p.name, q.name), default)
            J = np.eye(nc + no)
            E = np.zeros((nc + no, nd))
            if jmap is not None:
                if jmap.J_c is not None:
                    J[:nc, :] = np.array(jmap.J_c, dtype=float)
                if jmap.J_o is not None:
                    J[nc:, nc:] = np.array(jmap.J_o, dtype=float)
                if jmap.J_d is not None:
                    E[nc:, :] = np.array(jmap.J_d, dtype=float)
            J.setflags(write=False)
            E.setflags(write=False)
            jumps[(p.name, q.name)] = Jump(J, E)
    return Model("cascade", spec.name, nc, no, nd, modes, (), jumps, region)


def _is_linear(m: SampledModeSpec) -> bool:
    return m.plant.A is not None and m.observer.L is not None and m.controller.K is not None


def _nonlinear_mode(m: SampledModeSpec, index: int, region: Region | None = None) -> SampledMode:
    from certgen.model import nonlinear as nl

    sym = nl.symbolic_mode(m, index)
    if region is None:
        # with a region the derived enclosures over it are what counts (enclose_mode names what is unbounded)
        nl.check_lipschitz(m, index, sym)
    try:
        enc = nl.enclose_mode(sym, region)
    except SpecError as exc:
        raise SpecError(f"modes[{index}]", exc.message) from None

    casc = CascadeMode(sym.name, _centre(enc.A_c), _centre(enc.B), _centre(enc.A_o), _centre(enc.G),
                       m.given, enc.A_c, enc.B, enc.A_o, enc.G)
    fns = SampledFunctions(
        f=nl.numpy_function(sym.f, sym.xs + sym.us),
        h=nl.numpy_function(sym.h, sym.xs),
        fo=nl.numpy_function(sym.fo, sym.zs + sym.us + sym.ys),
        k=nl.numpy_function(sym.k, sym.zs),
        held=HeldFlow(sym.n, sym.nu, sym.ny, symbolic=sym),
    )
    h_gain = max(float(np.linalg.norm(H, 2)) for H in enc.H)
    zero = np.zeros((sym.n, sym.n))
    return SampledMode(sym.name, None, _centre(enc.H), casc, _centre(enc.B) + zero,
                       m.given, fns, h_gain, sym, enc.B, enc.reasons, enc)


def _family_mode(name: str, index: int, loop: LinearLoop, family: Family, given: Given | None) -> SampledMode:
    """A linear sampled mode over a parameter box: the loops at the vertex combinations of A and B, their cascade
    matrices as vertex sets (the observer copies the plant, so e' = (A - L C) e + L d_y stays a cascade for every
    member), and the loops at the family's sample points."""
    paths = {k: f"modes[{index}].plant.{k}" for k in "AB"}

    def loop_at(A: Array, B: Array) -> LinearLoop:
        return LinearLoop(A, B, loop.C, loop.L, loop.K)

    A_v = tuple(_arr(v) for v in family.vertices[paths["A"]]) if paths["A"] in family.vertices else (loop.A,)
    B_v = tuple(_arr(v) for v in family.vertices[paths["B"]]) if paths["B"] in family.vertices else (loop.B,)
    members = tuple(loop_at(A, B) for A in A_v for B in B_v)
    samples = tuple(loop_at(_arr(s[paths["A"]]) if paths["A"] in s else loop.A,
                            _arr(s[paths["B"]]) if paths["B"] in s else loop.B) for s in family.samples)

    def parts(lp: LinearLoop) -> tuple[Array, Array, Array, Array]:
        BK = lp.B @ lp.K
        return _arr((lp.A - BK).tolist()), _arr((-BK).tolist()), _arr((lp.A - lp.L @ lp.C).tolist()), lp.L

    def exact(k: str, fixed: Array) -> tuple[list[list[Fraction]], ...] | None:
        if paths[k] not in family.vertices:
            return ([[Fraction(float(v)) for v in row] for row in fixed.tolist()],)
        return family.exact_vertices.get(paths[k])

    eA, eB = exact("A", loop.A), exact("B", loop.B)
    exact_members = None if eA is None or eB is None else tuple((a, b) for a in eA for b in eB)
    nominal = parts(loop)
    A_c = tuple(parts(lp)[0] for lp in members)
    B_c = tuple(_arr((-B @ loop.K).tolist()) for B in B_v)
    F = tuple(_arr((A - loop.L @ loop.C).tolist()) for A in A_v)
    casc = CascadeMode(name, *nominal, given, A_c, B_c, F, (loop.L,), samples=tuple(parts(lp) for lp in samples),
                       joint=tuple(parts(lp) for lp in members))
    return SampledMode(name, None, loop.C, casc, nominal[1], given, h_gain=float(np.linalg.norm(loop.C, 2)),
                       B_z_set=B_c, members=members, samples=samples, nominal=loop, exact_members=exact_members)


def _linear_mode(name: str, lp: LinearLoop, given: Given | None) -> SampledMode:
    """A linear sampled mode: its cascade x' = (A - BK) x - BK (e + d_z), e' = (A - LC) e + L d_y."""
    BK = lp.B @ lp.K
    casc = CascadeMode(name, _arr((lp.A - BK).tolist()), _arr((-BK).tolist()), _arr((lp.A - lp.L @ lp.C).tolist()),
                       lp.L, given)
    return SampledMode(name, lp, lp.C, casc, _arr((-BK).tolist()), given, h_gain=float(np.linalg.norm(lp.C, 2)))


def nominal_model(model: Model) -> Model:
    """The model at the spec's parameter values: every mode over a parameter box replaced by its loop there (the
    model the spec at fixed values builds), for simulations and other evidence; ``model`` itself otherwise."""
    from dataclasses import replace

    if not model.sampled_family:
        return model
    sampled = tuple(_linear_mode(sm.name, sm.nominal, sm.given) if sm.nominal is not None else sm
                    for sm in model.sampled)
    return replace(model, modes=tuple(sm.cascade for sm in sampled), sampled=sampled)


def _sampled(spec: SampledSpec, family: Family | None = None) -> Model:
    from certgen.model.region import region_from_spec
    from certgen.spec.load import sampled_dims

    n0, _, ny0 = sampled_dims(spec)
    region = region_from_spec(spec, [f"x{i + 1}" for i in range(n0)] + [f"e{i + 1}" for i in range(n0)]
                              + [f"dy{i + 1}" for i in range(ny0)] + [f"dz{i + 1}" for i in range(n0)],
                              disturbance=False)
    if family is not None and region is not None:
        raise SpecError("region", "a regional certificate over a parameter box is not implemented for a sampled "
                        "loop; drop the region or the ranges (or sweep the values: certgen sweep)")
    sampled = []
    for index, m in enumerate(spec.modes):
        if not _is_linear(m):
            if family is not None and any(p.startswith(f"modes[{index}].") for p in family.vertices):
                # the expressions (plant.f, observer.f, controller.k) are built from the spec's values, so the box's
                # vertices would never reach this mode: a certificate "over the box" would be one of the nominal
                # loop (and an observer.f with fixed matrices is not a cascade over the box at all)
                raise SpecError(f"modes[{index}]", "a mode over a parameter box must be written in matrices: plant A, "
                                "B, C, observer L and controller K (here an expression replaces one of them); write "
                                "it in matrices, drop the ranges, or sweep the values (certgen sweep)")
            sampled.append(_nonlinear_mode(m, index, region))
            continue
        # check_shapes (spec stage): a matrix plant has all of A, B, C
        assert m.plant.A is not None and m.plant.B is not None and m.plant.C is not None
        assert m.observer.L is not None and m.controller.K is not None  # _is_linear
        A, B, C = _arr(m.plant.A), _arr(m.plant.B), _arr(m.plant.C)
        L, K = _arr(m.observer.L), _arr(m.controller.K)
        if family is not None and any(f"modes[{index}].plant.{k}" in family.vertices for k in "AB"):
            sampled.append(_family_mode(m.name, index, LinearLoop(A, B, C, L, K), family, m.given))
            continue
        sampled.append(_linear_mode(m.name, LinearLoop(A, B, C, L, K), m.given))
    n = sampled[0].cascade.A.shape[0]
    ny = sampled[0].C.shape[0]
    jumps: dict[tuple[str, str], Jump] = {}
    for p in sampled:
        for q in sampled:
            if p.name != q.name:
                # G_sw keeps x and z, hence e; it resamples both channels (d_y = d_z = 0 after it).
                jumps[(p.name, q.name)] = Jump(_arr(np.eye(2 * n).tolist()), _arr(np.zeros((2 * n, ny)).tolist()))
    return Model("sampled-output-feedback", spec.name, n, n, ny, tuple(s.cascade for s in sampled),
                 tuple(sampled), jumps, region)


@dataclass(frozen=True)
class SampledFunctions:
    """Numeric right-hand sides of one sampled-output-feedback mode (numpy in, numpy out).

    f(x, u) is the plant, h(x) its output, fo(z, u, y) the observer driven by the *sampled* output,
    k(z) the controller. Simulation and checks call these, so that nonlinear modes slot in.
    """

    f: Callable[[Array, Array], Array]
    h: Callable[[Array], Array]
    fo: Callable[[Array, Array, Array], Array]
    k: Callable[[Array], Array]
    #: the mode between samples, held values constant (exact for linear modes, CVODES otherwise)
    held: HeldFlow | None = None


def sampled_functions(sm: SampledMode) -> SampledFunctions:
    """The mode's plant, output, observer and controller maps (linear modes: from A, B, C, L, K)."""
    if sm.functions is not None:
        return sm.functions
    A, B, C, L, K = sm.A, sm.B, sm.C, sm.L, sm.K
    return SampledFunctions(
        f=lambda x, u: A @ x + B @ u,
        h=lambda x: C @ x,
        fo=lambda z, u, y: A @ z + B @ u + L @ (y - C @ z),
        k=lambda z: -K @ z,
        held=HeldFlow(A.shape[0], B.shape[1], C.shape[0], linear=(A, B, C, L)),
    )
