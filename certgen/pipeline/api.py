"""The library API: ``analyze(path)`` runs every stage and returns a Certificate.

spec -> model -> design -> bounds -> checks -> Certificate. The spec is read once and the Model built once per
analysis (:func:`run_analysis`); every later stage, the reports and the simulation take them from the
:class:`Analysis`. The CLI and the tests call this module; nothing here prints.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from certgen.certificate import Certificate
from certgen.errors import SpecError
from certgen.model.core import Model, build_model
from certgen.pipeline.options import Options
from certgen.spec.load import LoadedSpec, load_spec
from certgen.spec.schema import Spec


@dataclass(frozen=True)
class Analysis:
    """One analysis: the loaded spec, the Model built from it, and the certificate."""

    loaded: LoadedSpec
    model: Model
    certificate: Certificate


def run_analysis(loaded: LoadedSpec, options: Options) -> Analysis:
    """Build the Model of ``loaded`` once and certify it; spec errors found past loading get the file and line.

    Raises SpecError (exit 2) or NumericalError (exit 3); a system that cannot be certified is a
    certificate with verdict ``not-certified``.
    """
    from certgen.spec.schema import CascadeSpec

    try:
        model = build_model(loaded.spec)
        if isinstance(loaded.spec, CascadeSpec):
            from certgen.pipeline.cascade import analyze_cascade

            return Analysis(loaded, model, analyze_cascade(loaded, model, options))
        from certgen.pipeline.sampled import analyze_sampled

        return Analysis(loaded, model, analyze_sampled(loaded, model, options))
    except SpecError as exc:
        raise exc.located(loaded.file, loaded.yaml.line(exc.path)) from None


def analyze(path: str | Path, options: Options | None = None) -> Certificate:
    """Load ``path`` and certify it. Raises SpecError (exit 2) or NumericalError (exit 3)."""
    return run_analysis(load_spec(path), options or Options()).certificate


def analyze_loaded(loaded: LoadedSpec, options: Options) -> Certificate:
    """Certify a loaded spec (see :func:`run_analysis`)."""
    return run_analysis(loaded, options).certificate


def analyze_source(source: str | Path | Mapping[str, Any] | Spec, options: Options | None = None) -> Analysis:
    """Analyze a spec given as a path, as Python data (the YAML document as a dict, numpy arrays allowed) or as
    a :class:`certgen.spec.schema.Spec`."""
    from certgen.spec.load import load_data

    loaded = load_spec(source) if isinstance(source, str | Path) else load_data(source)
    return run_analysis(loaded, options or Options())
