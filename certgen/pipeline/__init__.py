"""Orchestration only: builds the Model once and hands typed results from stage to stage.

The public entry points are :func:`analyze` (a path) and :func:`analyze_loaded` (a loaded spec), with
:class:`Options`.
"""

from certgen.pipeline.api import Analysis, analyze, analyze_loaded, run_analysis
from certgen.pipeline.options import Options

__all__ = ["Analysis", "Options", "analyze", "analyze_loaded", "run_analysis"]
