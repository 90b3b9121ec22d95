"""Spec stage: YAML with line numbers, pydantic schema, shape checks, whitelist expression parser."""

from certgen.spec.load import LoadedSpec, load_spec, validate_data
from certgen.spec.schema import CascadeSpec, SampledSpec, Spec, spec_json_schema

__all__ = ["LoadedSpec", "load_spec", "validate_data", "CascadeSpec", "SampledSpec", "Spec", "spec_json_schema"]
