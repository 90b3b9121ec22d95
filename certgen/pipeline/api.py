"""The library API: ``analyze(path)`` runs every stage and returns a Certificate.

spec -> model -> design -> bounds -> checks -> Certificate. The CLI and the tests call this module; nothing here
prints.
"""

from __future__ import annotations

from pathlib import Path

from certgen.certificate import Certificate
from certgen.errors import SpecError
from certgen.pipeline.options import Options
from certgen.spec.load import LoadedSpec, load_spec


def analyze(path: str | Path, options: Options | None = None) -> Certificate:
    """Load ``path`` and certify it. Raises SpecError (exit 2) or NumericalError (exit 3)."""
    return analyze_loaded(load_spec(path), options or Options())


def analyze_loaded(loaded: LoadedSpec, options: Options) -> Certificate:
    """Run the stages on a loaded spec; spec errors found past loading get the file and line too."""
    from certgen.spec.schema import CascadeSpec

    try:
        if isinstance(loaded.spec, CascadeSpec):
            from certgen.pipeline.cascade import analyze_cascade

            return analyze_cascade(loaded, options)
        from certgen.pipeline.sampled import analyze_sampled

        return analyze_sampled(loaded, options)
    except SpecError as exc:
        raise exc.located(loaded.file, loaded.yaml.line(exc.path)) from None
