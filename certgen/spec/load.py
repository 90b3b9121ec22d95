"""Load a spec file: YAML -> plain data -> pydantic model -> shape checks, every error with its path."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from certgen.errors import SpecError
from certgen.spec.parameters import Family, family, parameter_values, substitute, with_values
from certgen.spec.schema import KINDS, CascadeSpec, SampledSpec, Spec
from certgen.spec.yamlload import MAX_BYTES, LoadedYaml, join_path, load_yaml


@dataclass(frozen=True)
class LoadedSpec:
    """A validated spec with its provenance."""

    spec: Spec
    file: str
    sha256: str
    yaml: LoadedYaml
    #: the parameter box when parameters have ranges (a certificate over the box: certgen.spec.parameters)
    family: Family | None = None
    #: one point of the family (load_spec_at): the parameters at fixed values, any range ignored
    fixed_point: bool = False

    @property
    def key(self) -> str:
        """A memo key for what was analysed: the file's sha256, with the parameter values of a fixed point (the
        points of a sweep share the file)."""
        if not self.fixed_point or not self.spec.parameters:
            return self.sha256
        return self.sha256 + ";" + ",".join(f"{n}={p.value!r}" for n, p in sorted(self.spec.parameters.items()))


def _loc_to_path(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        # an unknown key is the last part of the loc and is untrusted text: join_path quotes it
        out = join_path(out, part if isinstance(part, int) else {"from_": "from", "lambda_": "lambda"}.get(
            str(part), str(part)))
    return out


def _short(value: Any) -> str:
    shown = repr(value)
    return shown if len(shown) <= 60 else shown[:57] + "..."


#: at most this many of pydantic's errors are listed in one message
MAX_ERRORS = 5


def _explain(err: dict[str, Any], suggestion: str | None = None) -> str:
    kind = err.get("type", "")
    shown = _short(err.get("input"))
    if kind == "extra_forbidden":
        hint = f"; did you mean {suggestion!r}?" if suggestion else ""
        return f"unknown key (not part of the spec format){hint}"
    if kind == "missing":
        return "required key is missing"
    return f"{err.get('msg', 'invalid value')}; got {shown}"


def _typo_suggestions(errors: list[dict[str, Any]]) -> dict[int, str]:
    """For each unknown key, the missing sibling key it most likely misspells (``obsever`` -> ``observer``)."""
    import difflib

    out: dict[int, str] = {}
    for i, err in enumerate(errors):
        if err.get("type") != "extra_forbidden":
            continue
        loc = tuple(err["loc"])
        missing = [str(e["loc"][-1]) for e in errors
                   if e.get("type") == "missing" and tuple(e["loc"][:-1]) == loc[:-1]]
        close = difflib.get_close_matches(str(loc[-1]), missing, n=1, cutoff=0.6)
        if close:
            out[i] = close[0]
    return out


def validate_data(data: Any, file: str, yaml: LoadedYaml | None = None) -> Spec:
    """Validate plain data against the spec format and check all shapes."""
    from pydantic import ValidationError

    def line(path: str) -> int | None:
        return yaml.line(path) if yaml is not None else None

    if not isinstance(data, dict):
        raise SpecError("", f"expected a mapping at the top level, got {type(data).__name__}", file, 1)
    version = data.get("certgen")
    # type() and not ==: True == 1 and 1.0 == 1, but neither is format version 1
    if type(version) is not int or version != 1:
        shown = "nothing" if version is None else _short(version)
        raise SpecError("certgen", f"expected format version 'certgen: 1', got {shown}", file, line("certgen"))
    kind = data.get("kind")
    # isinstance first: a list or mapping here is unhashable and would crash the lookup
    if not isinstance(kind, str) or kind not in KINDS:
        raise SpecError("kind", f"expected one of {sorted(KINDS)}, got {_short(kind)}", file, line("kind"))
    try:
        # parameters first: matrix entries that are expressions of them become numbers before validation
        data = substitute(data, parameter_values(data))
    except SpecError as exc:
        raise exc.located(file, line(exc.path)) from None
    try:
        spec = KINDS[kind].model_validate(data)
    except ValidationError as exc:
        errors: list[dict[str, Any]] = [dict(e) for e in exc.errors()]
        typos = _typo_suggestions(errors)
        # a misspelt key shows up twice (unknown key, missing key); lead with the unknown one and its suggestion
        order = sorted(range(len(errors)), key=lambda i: (i not in typos, i))
        dropped = {j for i, s in typos.items() for j, e in enumerate(errors)
                   if e.get("type") == "missing" and tuple(e["loc"][:-1]) == tuple(errors[i]["loc"][:-1])
                   and str(e["loc"][-1]) == s}
        listed = [i for i in order if i not in dropped]
        first = listed[0]
        path = _loc_to_path(tuple(errors[first]["loc"]))
        others = [f"{_loc_to_path(tuple(errors[i]['loc']))}: {_explain(errors[i], typos.get(i))}"
                  for i in listed[1:MAX_ERRORS]]
        rest = len(listed) - max(len(others) + 1, 1)
        more = ("; also " + "; ".join(others) if others else "") + (f" (and {rest} more)" if rest > 0 else "")
        raise SpecError(path, _explain(errors[first], typos.get(first)) + more, file, line(path)) from None
    try:
        if isinstance(spec, CascadeSpec):
            spec = plain_modes(spec)
        check_shapes(spec)
    except SpecError as exc:
        raise exc.located(file, line(exc.path)) from None
    return spec


def load_spec(path: str | Path, with_family: bool = True) -> LoadedSpec:
    """Read and validate a spec file.

    Raises
    ------
    SpecError
        With file, line and YAML path, for anything that is not a valid spec.
    """
    p = Path(path)
    file = str(path)
    try:
        if p.is_dir():
            raise SpecError("", "is a directory, expected a spec file", file)
        size = p.stat().st_size
        if size > MAX_BYTES:
            raise SpecError("", f"spec is {size} bytes; at most {MAX_BYTES} allowed", file)
        raw = p.read_bytes()
    except OSError as exc:
        raise SpecError("", f"cannot read spec: {exc.strerror}", file) from exc
    return _from_bytes(raw, file, with_family)


def _from_bytes(raw: bytes, file: str, with_family: bool) -> LoadedSpec:
    """A spec file's bytes, decoded, parsed and validated (the sha256 is that of the bytes)."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError("", f"spec is not UTF-8 text (byte {exc.start})", file) from exc
    yaml = load_yaml(text, file)
    spec = validate_data(yaml.data, file, yaml)
    return LoadedSpec(spec=spec, file=file, sha256=hashlib.sha256(raw).hexdigest(), yaml=yaml,
                      family=_family(yaml.data, file, yaml) if with_family else None)


def _family(data: Any, file: str, yaml: LoadedYaml | None) -> Family | None:
    """The spec's parameter box, located errors (validate_data has checked the parameters block)."""
    if not isinstance(data, dict) or not data.get("parameters"):
        return None
    try:
        return family(data, parameter_values(data))
    except SpecError as exc:
        raise exc.located(file, yaml.line(exc.path) if yaml is not None else None) from None


# --- shapes ---------------------------------------------------------------------------------------


def _shape(m: list[list[float]], path: str) -> tuple[int, int]:
    cols = len(m[0])
    for i, row in enumerate(m):
        if len(row) != cols:
            shown = "[" + ", ".join(f"{v:g}" for v in row) + "]"
            raise SpecError(path, f"row {i} has {len(row)} entries but row 0 has {cols}; rows must be equal (row {i} "
                            f"reads {shown}; a missing comma, as in [1.0 -0.2], also makes one entry: 1.0 - 0.2)")
    return len(m), cols


def expect_shape(m: list[list[float]], path: str, rows: int | None, cols: int | None, what: str) -> tuple[int, int]:
    """Check the shape of a matrix given as rows; ``None`` leaves a dimension free."""
    r, c = _shape(m, path)
    if (rows is not None and r != rows) or (cols is not None and c != cols):
        want = f"({rows if rows is not None else '*'}, {cols if cols is not None else '*'})"
        raise SpecError(path, f"has shape ({r}, {c}); expected {want} ({what})")
    return r, c


def _is_plain(m: Any) -> bool:
    return m.A is not None and all(getattr(m, k) is None for k in ("B", "F", "G", "f_c", "f_o"))


def plain_modes(spec: CascadeSpec) -> CascadeSpec:
    """A cascade spec whose modes give ``A`` alone (x' = A_p x), completed with a decoupled error stage.

    The stage is e' = -f e + d with n_o = n_d = 1, B = 0 and f = 2 max(1, max_p |A_p|_2) (docs/derivations.md
    §10): x never sees e, so every claim about (x, e) holds for x' = A_p x, and the
    stage's decay rate (near 2f) is twice the largest rate any quadratic V of the x-block can have
    (A'P + PA <= -aP forces a <= -2 Re(lambda) <= 2|A|_2), so it does not limit the bound.
    Jump maps ``J`` (x+ = J x) become J_c = [J 0]. A spec mixing plain and cascade modes is rejected.
    """
    import numpy as np

    plain = [_is_plain(m) for m in spec.modes]
    if not any(plain):
        for j, jm in enumerate(spec.jumps or []):
            if jm.J is not None:
                raise SpecError(f"jumps[{j}].J", "J is for plain switched linear modes (A only); a cascade "
                                "mode's jump is J_c, J_o, J_d")
        return spec
    if not all(plain):
        i = plain.index(False)
        raise SpecError(f"modes[{i}]", f"mode {spec.modes[i].name!r} is a cascade mode but modes[{plain.index(True)}] "
                        "gives A alone (a plain switched linear mode): give every mode A alone, or every mode "
                        "A, B, F, G")
    n = _shape(spec.modes[0].A, "modes[0].A")[0]  # type: ignore[arg-type]
    for i, m in enumerate(spec.modes):
        expect_shape(m.A, f"modes[{i}].A", n, n, f"square n x n with n = {n}")  # type: ignore[arg-type]
    f = 2.0 * max([1.0] + [float(np.linalg.norm(np.asarray(m.A, dtype=float), 2)) for m in spec.modes])
    modes = [m.model_copy(update={"B": [[0.0]] * n, "F": [[-f]], "G": [[1.0]]}) for m in spec.modes]
    jumps = None
    if spec.jumps is not None:
        jumps = []
        for j, jm in enumerate(spec.jumps):
            if jm.J_c is not None or jm.J_o is not None or jm.J_d is not None:
                raise SpecError(f"jumps[{j}]", "plain switched linear modes take J (x+ = J x), not J_c, J_o, J_d")
            if jm.J is None:
                raise SpecError(f"jumps[{j}].J", "required key is missing (x+ = J x, n x n)")
            expect_shape(jm.J, f"jumps[{j}].J", n, n, f"n x n = {n} x {n}")
            jumps.append(jm.model_copy(update={"J": None, "J_c": [list(r) + [0.0] for r in jm.J]}))
    return spec.model_copy(update={"modes": modes, "jumps": jumps})


def plain_stage(loaded: LoadedSpec) -> float | None:
    """The rate f of the stage :func:`plain_modes` added, when the spec's modes gave ``A`` alone; else None."""
    if not isinstance(loaded.spec, CascadeSpec) or not isinstance(loaded.yaml.data, Mapping):
        return None
    raw = loaded.yaml.data.get("modes")
    if not isinstance(raw, list) or not raw or not all(isinstance(m, Mapping) and "A" in m and not
                                                     {"B", "F", "G", "f_c", "f_o"} & set(m) for m in raw):
        return None
    F = loaded.spec.modes[0].F
    return None if F is None else -float(F[0][0])


def check_shapes(spec: Spec) -> None:
    """All matrices conform and every mode has the same dimensions; mode names are unique."""
    names = [m.name for m in spec.modes]
    for i, n in enumerate(names):
        if names.index(n) != i:
            raise SpecError(f"modes[{i}].name", f"duplicate mode name {n!r}")
    if isinstance(spec, CascadeSpec):
        _check_cascade(spec)
    else:
        _check_sampled(spec)


def cascade_dims(spec: CascadeSpec) -> tuple[int, int, int]:
    """(n_c, n_o, n_d) from the first mode (matrix or expression form), with the form checked."""
    m = spec.modes[0]
    _cascade_form(m, "modes[0]")
    if m.A is not None:
        assert m.F is not None and m.G is not None  # _cascade_form: the matrix form has all four
        return (_shape(m.A, "modes[0].A")[0], _shape(m.F, "modes[0].F")[0], _shape(m.G, "modes[0].G")[1])
    assert m.f_c is not None and m.f_o is not None  # _cascade_form: the expression form has both
    nd = m.n_d
    if nd is None:
        gs = [q.G for q in spec.modes if q.G is not None]
        nd = _shape(gs[0], "modes[?].G")[1] if gs else 1
    return len(m.f_c), len(m.f_o), nd


def _cascade_form(m: Any, p: str) -> bool:
    """True for matrix form; checks that exactly one complete form is given."""
    mats = [m.A is not None, m.B is not None, m.F is not None, m.G is not None]
    exprs = [m.f_c is not None, m.f_o is not None]
    if any(mats) and any(exprs):
        raise SpecError(p, "give either matrices A, B, F, G or expressions f_c, f_o, not both")
    if any(mats) and not all(mats):
        missing = next(k for k, have in zip("ABFG", mats, strict=True) if not have)
        raise SpecError(f"{p}.{missing}", "required key is missing (the matrix form needs all of A, B, F, G)")
    if not any(mats) and not all(exprs):
        raise SpecError(p, "expected matrices A, B, F, G or expressions f_c (in x, e) and f_o (in e, d)")
    if all(mats) and m.n_d is not None:
        raise SpecError(f"{p}.n_d", "n_d is for expression modes (matrix modes take it from G)")
    return all(mats)


#: what the dimension names of a cascade's shape errors stand for (a newcomer's trial: they were never defined)
DIMS_LEGEND = "n_c = dim x, n_o = dim e, n_d = dim d, which all modes share"


def _check_cascade(spec: CascadeSpec) -> None:
    nc, no, nd = cascade_dims(spec)
    xs = [f"x{i + 1}" for i in range(nc)]
    es = [f"e{i + 1}" for i in range(no)]
    ds = [f"d{i + 1}" for i in range(nd)]
    for i, m in enumerate(spec.modes):
        p = f"modes[{i}]"
        if _cascade_form(m, p):
            assert m.A is not None and m.B is not None and m.F is not None and m.G is not None
            expect_shape(m.A, f"{p}.A", nc, nc, f"square n_c x n_c with n_c = {nc}; {DIMS_LEGEND}")
            expect_shape(m.B, f"{p}.B", nc, no, f"n_c x n_o = {nc} x {no}; {DIMS_LEGEND}")
            expect_shape(m.F, f"{p}.F", no, no, f"square n_o x n_o with n_o = {no}; {DIMS_LEGEND}")
            expect_shape(m.G, f"{p}.G", no, nd, f"n_o x n_d = {no} x {nd}; {DIMS_LEGEND}")
        else:
            assert m.f_c is not None and m.f_o is not None
            if len(m.f_c) != nc or len(m.f_o) != no or (m.n_d or nd) != nd:
                raise SpecError(p, f"has (n_c, n_o, n_d) = {(len(m.f_c), len(m.f_o), m.n_d or nd)}; the modes "
                                f"share {(nc, no, nd)} ({DIMS_LEGEND})")
            _parse_all(m.f_c, f"{p}.f_c", xs + es)
            _parse_all(m.f_o, f"{p}.f_o", es + ds)
        if m.given is not None:
            _check_given(m.given, f"{p}.given", nc, no)
    names = {m.name for m in spec.modes}
    seen: set[tuple[str | None, str | None]] = set()
    for j, jm in enumerate(spec.jumps or []):
        p = f"jumps[{j}]"
        for key, val in (("from", jm.from_), ("to", jm.to)):
            if val is not None and val not in names:
                raise SpecError(f"{p}.{key}", f"unknown mode {val!r}; modes are {sorted(names)}")
        if jm.from_ is not None and jm.from_ == jm.to:
            raise SpecError(p, "a jump map needs two different modes (no jump happens without a switch)")
        if (jm.from_ is None) != (jm.to is None):
            raise SpecError(p, "give both 'from' and 'to', or neither (a map for all switches)")
        key2 = (jm.from_, jm.to)
        if key2 in seen:
            raise SpecError(p, f"a second jump map for the same switch {key2}")
        seen.add(key2)
        if jm.J_c is not None:
            expect_shape(jm.J_c, f"{p}.J_c", nc, nc + no, f"n_c x (n_c + n_o) = {nc} x {nc + no}; {DIMS_LEGEND}")
        if jm.J_o is not None:
            expect_shape(jm.J_o, f"{p}.J_o", no, no, f"n_o x n_o = {no} x {no}; {DIMS_LEGEND}")
        if jm.J_d is not None:
            expect_shape(jm.J_d, f"{p}.J_d", no, nd, f"n_o x n_d = {no} x {nd}; {DIMS_LEGEND}")


def _sampled_dims(m: Any, p: str) -> tuple[int, int, int]:
    """(n, n_u, n_y) of one mode from whichever form each part uses; checks the forms are not mixed."""
    pl, ob, co = m.plant, m.observer, m.controller
    mats = [pl.A is not None, pl.B is not None, pl.C is not None]
    exprs = [pl.f is not None, pl.h is not None]
    if any(mats) and any(exprs):
        raise SpecError(f"{p}.plant", "give either matrices A, B, C or expressions f, h, not both")
    if any(mats) and not all(mats):
        missing = next(k for k, have in zip("ABC", mats, strict=True) if not have)
        raise SpecError(f"{p}.plant.{missing}", "required key is missing (the matrix form needs all of A, B, C)")
    if not any(mats) and not all(exprs):
        raise SpecError(f"{p}.plant", "expected matrices A, B, C or expressions f (in x, u) and h (in x)")
    if (ob.L is None) == (ob.f is None):
        raise SpecError(f"{p}.observer", "give exactly one of L (matrix) or f (expressions in z, u, y)")
    if (co.K is None) == (co.k is None):
        raise SpecError(f"{p}.controller", "give exactly one of K (matrix, u = -K z) or k (expressions in z)")
    if ob.L is not None and not all(mats):
        raise SpecError(f"{p}.observer.L", "the matrix observer z' = A z + B u + L (y - C z) needs plant "
                        "matrices A, B, C; with plant expressions give observer.f")
    if all(mats):
        n = _shape(pl.A, f"{p}.plant.A")[0]
        nu = _shape(pl.B, f"{p}.plant.B")[1]
        ny = _shape(pl.C, f"{p}.plant.C")[0]
    else:
        n, ny = len(pl.f), len(pl.h)
        nu = _shape(co.K, f"{p}.controller.K")[0] if co.K is not None else len(co.k)
    return n, nu, ny


def sampled_dims(spec: SampledSpec) -> tuple[int, int, int]:
    """(n, n_u, n_y) shared by the modes of a sampled spec (from modes[0], its forms checked)."""
    return _sampled_dims(spec.modes[0], "modes[0]")


def _check_sampled(spec: SampledSpec) -> None:

    n, nu, ny = _sampled_dims(spec.modes[0], "modes[0]")
    xs = [f"x{i + 1}" for i in range(n)]
    zs = [f"z{i + 1}" for i in range(n)]
    us = [f"u{i + 1}" for i in range(nu)]
    ys = [f"y{i + 1}" for i in range(ny)]
    for i, m in enumerate(spec.modes):
        p = f"modes[{i}]"
        dims = _sampled_dims(m, p)
        if dims != (n, nu, ny):
            raise SpecError(p, f"has dimensions (n, n_u, n_y) = {dims}; modes[0] has {(n, nu, ny)} "
                            "(all modes share them)")
        pl, ob, co = m.plant, m.observer, m.controller
        if pl.A is not None:
            # _sampled_dims: the plant uses one complete form, and so do the observer and controller
            assert pl.B is not None and pl.C is not None
            expect_shape(pl.A, f"{p}.plant.A", n, n, f"square n x n with n = {n}")
            expect_shape(pl.B, f"{p}.plant.B", n, nu, f"n x n_u = {n} x {nu}")
            expect_shape(pl.C, f"{p}.plant.C", ny, n, f"n_y x n = {ny} x {n}")
        else:
            assert pl.f is not None and pl.h is not None
            _parse_all(pl.f, f"{p}.plant.f", xs + us)
            _parse_all(pl.h, f"{p}.plant.h", xs)
        if ob.L is not None:
            expect_shape(ob.L, f"{p}.observer.L", n, ny, f"n x n_y = {n} x {ny}")
        else:
            assert ob.f is not None
            _parse_all(ob.f, f"{p}.observer.f", zs + us + ys, ("n", n))
        if co.K is not None:
            expect_shape(co.K, f"{p}.controller.K", nu, n, f"n_u x n = {nu} x {n}")
        else:
            assert co.k is not None
            _parse_all(co.k, f"{p}.controller.k", zs, ("n_u", nu))
        if m.given is not None:
            _check_given(m.given, f"{p}.given", n, n, "e = z - x (observer error)")


def _parse_all(exprs: list[str], path: str, names: list[str], length: tuple[str, int] | None = None) -> None:
    """Parse every expression of a list (the whitelist parser is the only door), checking its length."""
    from certgen.spec.expr import make_symbols, parse_expression

    if length is not None and len(exprs) != length[1]:
        raise SpecError(path, f"has {len(exprs)} entries; expected {length[0]} = {length[1]}")
    symbols = make_symbols(names)
    for j, t in enumerate(exprs):
        parse_expression(t, f"{path}[{j}]", symbols)


def _check_given(g: Any, p: str, nc: int, no: int, e: str = "e") -> None:
    """Shapes of given P_o, P_c; ``e`` names the observer-side state in the message (a sampled loop's e = z - x)."""
    if g.P_o is not None:
        expect_shape(g.P_o, f"{p}.P_o", no, no, f"square {no} x {no}: V_o = e'P_o e, with {e} of dimension {no}")
    if g.P_c is not None:
        expect_shape(g.P_c, f"{p}.P_c", nc, nc, f"square {nc} x {nc}: V_c = x'P_c x, with x of dimension {nc}")


__all__ = ["LoadedSpec", "load_spec", "plain_modes", "plain_stage", "validate_data", "check_shapes", "expect_shape",
           "SampledSpec"]


def _plain(value: Any) -> Any:
    """Mappings, sequences and numpy arrays as the plain lists, dicts and floats a YAML file would give."""
    if hasattr(value, "tolist") and callable(value.tolist):  # numpy arrays and scalars
        return _plain(value.tolist())
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def spec_bytes_at(raw: bytes, file: str, values: Mapping[str, float]) -> LoadedSpec:
    """:func:`load_spec_at` from the spec file's bytes (a worker without the file): the same spec, sha256 and
    errors."""
    if len(raw) > MAX_BYTES:
        raise SpecError("", f"spec is {len(raw)} bytes; at most {MAX_BYTES} allowed", file)
    return _at(_from_bytes(raw, file, with_family=False), values)


def _at(loaded: LoadedSpec, values: Mapping[str, float]) -> LoadedSpec:
    if not values:
        return loaded
    try:
        data = with_values(loaded.yaml.data, values)
    except SpecError as exc:
        raise exc.located(loaded.file, loaded.yaml.line(exc.path)) from None
    spec = validate_data(data, loaded.file, loaded.yaml)
    return LoadedSpec(spec=spec, file=loaded.file, sha256=loaded.sha256, yaml=loaded.yaml, fixed_point=True)


def spec_at(loaded: LoadedSpec, values: Mapping[str, float]) -> LoadedSpec:
    """One point of a loaded family: the spec validated with the parameters set to ``values`` (every range
    dropped), same file and sha256 (:func:`load_spec_at` without reading the file again)."""
    return _at(loaded, values)


def load_spec_at(path: str | Path, values: Mapping[str, float]) -> LoadedSpec:
    """:func:`load_spec` with the parameters set to ``values`` (a sweep point, or the values a certificate
    records): same file, same sha256 (that of the file), the spec validated at those values, every range
    dropped (one point of the family)."""
    return _at(load_spec(path, with_family=False), values)


def load_data(data: Mapping[str, Any] | Spec, name: str = "<dict>") -> LoadedSpec:
    """A spec given as Python data (the YAML document as a dict, numpy arrays allowed) or as a validated Spec.

    The same validation as :func:`load_spec`; errors name ``name`` instead of a file and carry no line. The
    sha256 is that of the canonical JSON of the data.
    """
    import json

    from pydantic import BaseModel

    plain = data.model_dump(mode="json", by_alias=True, exclude_unset=True) if isinstance(data, BaseModel) \
        else _plain(data)
    raw = json.dumps(plain, sort_keys=True, separators=(",", ":")).encode()
    spec = validate_data(plain, name)
    return LoadedSpec(spec=spec, file=name, sha256=hashlib.sha256(raw).hexdigest(), yaml=LoadedYaml(plain, {}),
                      family=_family(plain, name, None))
