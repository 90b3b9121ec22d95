"""The result cache: the certificate of one spec file under one set of options, kept on disk and re-verified before
it is used again.

An analysis is a deterministic function of the spec file's bytes, its path (which the certificate records), the
:class:`certgen.pipeline.options.Options` that change the certificate, certgen's own source files and the versions
of the numerical libraries it calls. The key is the sha256 of all of them, so an edit to the spec (a comment
included), another option, another certgen or another solver version is a miss, and a hit is the certificate the
analysis would compute again, byte for byte. A hit is used only after :func:`certgen.check.verify.verify_certificate`
re-checks every claim it makes against the spec without a solver (as ``certgen verify`` does); a certificate whose
claims do not verify, or a file that does not parse, is dropped and the analysis runs.

The cache lives in a private directory (:func:`certgen.numeric.cachedir.private_cache_dir`, ``results``) and is
written atomically, so parallel ``validate`` jobs share it. ``CERTGEN_CACHE=0`` turns it off; the command line's
``--no-cache`` skips it for one run; library calls use it only with ``Options(cache=True)``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from functools import cache
from pathlib import Path

from certgen.certificate import Certificate
from certgen.pipeline.options import Options
from certgen.spec.load import LoadedSpec

#: ``CERTGEN_CACHE=0`` turns the result cache off (``make test`` does: its tests exercise the analysis itself)
CACHE_ENV = "CERTGEN_CACHE"
#: the libraries whose versions can change a certificate's numbers (solver iterates, parsing, serialisation)
LIBRARIES = ("numpy", "scipy", "cvxpy", "clarabel", "casadi", "sympy", "pydantic", "pydantic_core", "ruamel.yaml")
#: options that change where the work runs, not what it computes (the same bytes either way)
NOT_IN_KEY = ("parallel", "cache")


def enabled(options: Options) -> bool:
    """Whether this analysis may read and write the cache: asked for by ``options.cache`` and not turned off by
    :data:`CACHE_ENV`."""
    return options.cache and os.environ.get(CACHE_ENV, "") != "0"


@cache
def fingerprint() -> str:
    """sha256 of certgen's installed files (sources, templates) and of the versions of :data:`LIBRARIES`, Python and the
    machine: what an analysis runs besides its inputs. Once per process."""
    import platform
    import sys
    from importlib import metadata

    import certgen

    h = hashlib.sha256()
    root = Path(certgen.__file__).resolve().parent
    for path in sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    for lib in LIBRARIES:
        try:
            version = metadata.version(lib)
        except metadata.PackageNotFoundError:
            version = "absent"
        h.update(f"{lib}={version}\0".encode())
    h.update(f"{sys.version}\0{platform.machine()}\0".encode())
    return h.hexdigest()


def cache_key(loaded: LoadedSpec, options: Options) -> str:
    """The key of one analysis (module docstring): the fingerprint, the spec's path and bytes (``loaded.key`` adds a
    fixed point's parameter values), whether its parameter box was taken, and every option that changes the result."""
    opts = {f.name: getattr(options, f.name) for f in dataclasses.fields(options) if f.name not in NOT_IN_KEY}
    doc = {"fingerprint": fingerprint(), "file": loaded.file, "spec": loaded.key, "box": loaded.family is not None,
           "options": {k: (dataclasses.asdict(v) if dataclasses.is_dataclass(v) and not isinstance(v, type) else v)
                       for k, v in opts.items()}}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=repr).encode()).hexdigest()


def hit_note(verdict: str) -> str:
    """The line the command line prints (on stderr) when a certificate came from the cache; ``verdict`` is the verdict
    line of its re-verification."""
    from certgen.numeric.cachedir import private_cache_dir

    return (f"certificate from the result cache ({private_cache_dir('results')}), re-verified without a solver: "
            f"{verdict.removeprefix('verdict: ')}; --no-cache computes it again")


def _path(key: str) -> Path | None:
    from certgen.numeric.cachedir import private_cache_dir

    d = private_cache_dir("results")
    return None if d is None else Path(d) / f"{key}.json"


def load(key: str) -> Certificate | None:
    """The stored certificate of ``key``, or None (no entry, no cache directory, or a file that does not parse, which
    is removed)."""
    from pydantic import ValidationError

    path = _path(key)
    if path is None or not path.is_file():
        return None
    try:
        return Certificate.model_validate_json(path.read_bytes())
    except (OSError, ValueError, ValidationError):
        path.unlink(missing_ok=True)
        return None


def store(key: str, cert: Certificate) -> None:
    """Keep ``cert`` under ``key`` (atomically; a cache that cannot be written is skipped, not an error). The keys keep
    their order (unlike ``to_json``, which sorts them): a mapping such as ``mode_dependent_adt``'s is in mode order,
    and the summary prints it in that order."""
    from certgen.numeric.cachedir import write_atomically

    path = _path(key)
    if path is None:
        return
    text = json.dumps(cert.model_dump(mode="json", by_alias=True), allow_nan=False)
    try:
        write_atomically(str(path), text.encode("utf-8"))
    except OSError:
        pass


def drop(key: str) -> None:
    """Remove the entry of ``key`` (its claims did not verify)."""
    path = _path(key)
    if path is not None:
        path.unlink(missing_ok=True)
