"""certgen: certificates for cascade switched systems and event-triggered sampled-data control.

The library API lives in :mod:`certgen.pipeline.cascade` (``analyze``); the command line in :mod:`certgen.cli.app`
is a thin layer over it. Implements Zhang & Tanwani, *ISS Lyapunov functions for cascade switched
systems and sampled-data control*, Automatica 105 (2019), with the errata listed in
``docs/derivations.md``.
"""

__version__ = "0.1.0"
