"""The spec format (version 1) as pydantic models: unknown keys are errors, numbers must be finite.

Shapes are checked after validation by :func:`certgen.spec.load.check_shapes`, so that the message
can name the YAML path and the dimension it expected (n_c, n_o, n_d, ...).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

#: design.bound_factor's default: a sampled loop's default design may give up this many times the smallest bound
#: (with the D1-D3 threshold floor) for the largest event thresholds; on the Section 5 loops that buys 10-50x
#: fewer events (README, "Which design is the default")
BOUND_FACTOR = 3.0

Number = Annotated[float, Field(allow_inf_nan=False)]
Matrix = Annotated[list[Annotated[list[Number], Field(min_length=1, max_length=200)]],
                   Field(min_length=1, max_length=200)]
ExprList = Annotated[list[Annotated[str, Field(max_length=4000)]], Field(min_length=1, max_length=200)]
Name = Annotated[str, Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_-]{0,63}$")]

Objective = Literal["lyapunov", "max-decay", "min-bound"]


class _Base(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, populate_by_name=True)


class Dwell(_Base):
    """ADT data: a proposed tau_a to certify, and the chatter bound N0 of eq. (defADT)."""

    tau_a: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    N0: Annotated[float, Field(ge=1, allow_inf_nan=False)] = 1.0


class Units(_Base):
    """The unit of time the spec's matrices are written in (printed beside every bound; nothing is converted)."""

    time: Annotated[str, Field(pattern=r"^[A-Za-z]{1,8}$")]


class CascadeDesign(_Base):
    epsilon: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = Field(
        None, description="Theorem 1's epsilon; required when a jump map carries d (J_d != 0)"
    )
    objective: Objective = "min-bound"


class SampledDesign(_Base):
    lambda_: Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)] = Field(
        0.5, alias="lambda", description="lambda of D2-D3 and Theorem 2, in (0, 1)"
    )
    objective: Objective = "min-bound"
    threshold_floor: Literal["max", "d1-d3", "none"] = Field(
        "max", description="min-bound only: raise the relative event thresholds to the largest uniform value whose "
        "bound stays within bound_factor x the smallest bound with the d1-d3 floor, or below dwell.tau_a when "
        "given (max, the default: the rule that sends least for a bound you accept); floor them at those of the "
        "D1-D3 design (d1-d3: the smallest bound with that floor, about 10^2-10^3 times more events); or none (the "
        "smallest bound, with far finer thresholds: many more events still)")
    bound_factor: Annotated[float, Field(ge=1, le=1e3, allow_inf_nan=False)] = Field(
        BOUND_FACTOR, description="threshold_floor: max without dwell.tau_a: how many times the smallest bound the "
        "design may give up for communication")


class Given(_Base):
    """Matrices and gains to verify instead of design (any subset; the rest is designed)."""

    P_o: Matrix | None = None
    P_c: Matrix | None = None
    weight: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    beta_o: Number | None = None
    rho_o: Number | None = None
    gamma_o: Number | None = None
    mu_o: Number | None = None
    beta_c: Number | None = None
    rho_c: Number | None = None
    gamma_c: Number | None = None
    mu_c: Number | None = None


class JumpMap(_Base):
    """x+ = J_c [x; e], e+ = J_o e + J_d d at a switch from ``from`` to ``to`` (all switches if absent).

    For plain switched linear modes (``A`` only), ``J`` gives x+ = J x instead.
    """

    from_: Name | None = Field(None, alias="from")
    to: Name | None = None
    J: Matrix | None = None
    J_c: Matrix | None = None
    J_o: Matrix | None = None
    J_d: Matrix | None = None


class CascadeMode(_Base):
    """Either matrices (x' = A x + B e, e' = F e + G d), expressions f_c (in x, e) and f_o (in e, d), or ``A``
    alone: a plain switched linear mode x' = A x (every mode of the spec then gives ``A`` alone)."""

    name: Name
    A: Matrix | None = None
    B: Matrix | None = None
    F: Matrix | None = None
    G: Matrix | None = None
    f_c: ExprList | None = None
    f_o: ExprList | None = None
    n_d: Annotated[int, Field(ge=1, le=200)] | None = Field(
        None, description="dimension of d for an expression mode (default: that of the matrix modes, else 1)")
    given: Given | None = None


class Plant(_Base):
    """Either matrices (x' = A x + B u_d, y = C x) or expressions f (in x, u) and h (in x)."""

    A: Matrix | None = None
    B: Matrix | None = None
    C: Matrix | None = None
    f: ExprList | None = None
    h: ExprList | None = None


class Observer(_Base):
    """Either the gain L (z' = A z + B u_d + L (y_d - C z)) or expressions f (in z, u, y; y means y_d)."""

    L: Matrix | None = None
    f: ExprList | None = None


class Controller(_Base):
    """Either the gain K (u = -K z) or expressions k (in z)."""

    K: Matrix | None = None
    k: ExprList | None = None


class SampledMode(_Base):
    """Plant x' = A x + B u_d, y = C x; observer z' = A z + B u_d + L (y_d - C z); u = -K z."""

    name: Name
    plant: Plant
    observer: Observer
    controller: Controller
    given: Given | None = None


Bounds = Annotated[list[Number], Field(min_length=2, max_length=2)]


class Region(_Base):
    """A declared region for a regional certificate (issue 5): a box on state coordinates.

    Keys of ``box`` are coordinate names (cascade: x1.., e1..; sampled: x1.., e1.. for z - x, dy1.. for
    y_d - y, dz1.. for z_d - z), values ``[lo, hi]`` with lo < 0 < hi; coordinates not named are
    unbounded. ``disturbance`` bounds sup_t |d(t)| (Euclidean norm; cascade kind only).
    """

    box: Annotated[dict[Annotated[str, Field(pattern=r"^(x|e|dy|dz)[1-9][0-9]{0,2}$")], Bounds],
                   Field(min_length=1, max_length=200)]
    disturbance: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0


class Parameter(_Base):
    """A named parameter (certgen.spec.parameters): its value and, optionally, a range (the spec is then
    certified over the box of ranges; ``certgen sweep`` maps values one by one)."""

    value: Number
    range: Annotated[list[Number], Field(min_length=2, max_length=2)] | None = None
    unit: Annotated[str, Field(pattern=r"^[A-Za-z0-9/*^. -]{1,16}$")] | None = None


Parameters = Annotated[dict[Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9]{0,31}$")], Parameter],
                       Field(min_length=1, max_length=32)]


class CascadeSpec(_Base):
    certgen: Literal[1]
    name: Name
    kind: Literal["cascade"]
    description: Annotated[str, Field(max_length=4000)] | None = None
    units: Units | None = None
    parameters: Parameters | None = None
    dwell: Dwell = Dwell()
    design: CascadeDesign = CascadeDesign()
    modes: Annotated[list[CascadeMode], Field(min_length=1, max_length=64)]
    jumps: Annotated[list[JumpMap], Field(max_length=4096)] | None = None
    region: Region | None = None


class SampledSpec(_Base):
    certgen: Literal[1]
    name: Name
    kind: Literal["sampled-output-feedback"]
    description: Annotated[str, Field(max_length=4000)] | None = None
    units: Units | None = None
    parameters: Parameters | None = None
    dwell: Dwell = Dwell()
    design: SampledDesign = SampledDesign()
    modes: Annotated[list[SampledMode], Field(min_length=1, max_length=64)]
    region: Region | None = None


Spec = CascadeSpec | SampledSpec
KINDS: dict[str, type[CascadeSpec] | type[SampledSpec]] = {
    "cascade": CascadeSpec,
    "sampled-output-feedback": SampledSpec,
}


def spec_json_schema() -> dict[str, object]:
    """JSON Schema of the spec format (both kinds), for editors and CI."""
    from pydantic import TypeAdapter

    schema = TypeAdapter(Annotated[Spec, Field(discriminator="kind")]).json_schema(by_alias=True)
    _matrix_entries_may_be_expressions(schema)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "certgen spec, format version 1"
    return schema


def _matrix_entries_may_be_expressions(node: object) -> None:
    """In the JSON Schema, a matrix entry is a number or an expression string (of the spec's parameters and
    pi, evaluated before validation: certgen.spec.parameters), in place."""
    if isinstance(node, dict):
        items = node.get("items")
        if (node.get("type") == "array" and isinstance(items, dict) and items.get("type") == "array"
                and isinstance(items.get("items"), dict) and items["items"].get("type") == "number"):
            items["items"] = {"anyOf": [{"type": "number"}, {"type": "string", "maxLength": 4000}]}
        for v in node.values():
            _matrix_entries_may_be_expressions(v)
    elif isinstance(node, list):
        for v in node:
            _matrix_entries_may_be_expressions(v)
