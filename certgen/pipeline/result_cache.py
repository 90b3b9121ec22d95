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
import math
import os
from functools import cache
from pathlib import Path

from certgen.certificate import Certificate
from certgen.model.core import Model
from certgen.pipeline.options import Options
from certgen.spec.load import LoadedSpec

#: ``CERTGEN_CACHE=0`` turns the result cache off (``make test`` does: its tests exercise the analysis itself)
CACHE_ENV = "CERTGEN_CACHE"
#: the libraries whose versions can change a certificate's numbers (solver iterates, parsing, serialisation)
LIBRARIES = ("numpy", "scipy", "cvxpy", "clarabel", "casadi", "sympy", "pydantic", "pydantic_core", "ruamel.yaml")
#: options that change where the work runs, not what it computes (the same bytes either way)
NOT_IN_KEY = ("parallel", "cache")


#: entries kept (those used last: a hit touches its entry); an entry larger than MAX_BYTES is not read
MAX_ENTRIES = 1000
MAX_BYTES = 64 << 20


def allowed() -> bool:
    """Whether :data:`CACHE_ENV` and the installation allow the cache here (the command decides once and passes
    ``Options.cache`` down, so that ``validate``'s remote workers follow the command's environment): not turned off,
    and certgen's files were found to fingerprint."""
    return os.environ.get(CACHE_ENV, "") != "0" and bool(fingerprint())


def enabled(options: Options) -> bool:
    """Whether this analysis may read and write the cache: asked for by ``options.cache`` and :func:`allowed`."""
    return options.cache and allowed()


@cache
def fingerprint() -> str:
    """sha256 of certgen's installed files (sources, templates), its version and the versions of :data:`LIBRARIES`,
    Python and the machine: what an analysis runs besides its inputs; "" (no cache) when no source file is found (an
    installation that is not plain files). Once per process."""
    import platform
    import sys
    from importlib import metadata

    import certgen

    h = hashlib.sha256(f"certgen={certgen.__version__}\0".encode())
    root = Path(certgen.__file__).resolve().parent
    files = sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts)
    if not any(p.suffix == ".py" for p in files):
        return ""
    for path in files:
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
    fixed point's parameter values), the parsed spec in its own order (a spec given as a dict hashes its data with
    sorted keys, and the order of its mappings reaches the certificate), whether its parameter box was taken, and every
    option that changes the result."""
    opts = {f.name: getattr(options, f.name) for f in dataclasses.fields(options) if f.name not in NOT_IN_KEY}
    parsed = hashlib.sha256(json.dumps(loaded.spec.model_dump(mode="json"), default=repr).encode()).hexdigest()
    doc = {"fingerprint": fingerprint(), "file": loaded.file, "spec": loaded.key, "parsed": parsed,
           "box": loaded.family is not None,
           "options": {k: (dataclasses.asdict(v) if dataclasses.is_dataclass(v) and not isinstance(v, type) else v)
                       for k, v in opts.items()}}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=repr).encode()).hexdigest()


def belongs(cert: Certificate, loaded: LoadedSpec, model: Model) -> bool:
    """Whether a stored ``cert`` is one of ``loaded``'s file (path and sha256), box and modes (``certgen verify``'s
    input checks)."""
    from certgen.check.verify import provenance_mismatch, shape_mismatch

    return (cert.spec.path == loaded.file and provenance_mismatch(cert, loaded, "(stored)", loaded.file) is None
            and shape_mismatch(cert, model) is None)


def reverify(cert: Certificate, loaded: LoadedSpec, model: Model) -> str | None:
    """The verdict line of ``cert``'s re-verification when a stored certificate may stand for a computed one, else
    None: it is certified, :func:`belongs` to ``loaded``, and every claim
    :func:`certgen.check.verify.verify_certificate` re-checks passes again, without a solver (an exception in the
    verifier counts as a failure). Used by the result cache and by ``certgen sweep``'s point cache."""
    from certgen.check.verify import verify_certificate

    try:
        if cert.verdict != "certified" or not belongs(cert, loaded, model):
            return None
        check = verify_certificate(cert, loaded, model)
    except Exception:  # noqa: BLE001 - a stored certificate the verifier cannot read is recomputed, never used
        return None
    return None if check.failed else check.verdict()


def note(verdict: str, rejected: bool) -> str:
    """The line the command line prints on stderr about the cache, or "" (a plain miss, or no cache): ``verdict`` is
    the verdict line of a hit's re-verification (:attr:`certgen.pipeline.api.Analysis.cached`), ``rejected`` that a
    stored entry did not re-verify and the certificate was computed again."""
    if verdict:
        return hit_note(verdict)
    return ("the result cache held an entry for this spec and these options that did not re-verify (or did not parse): "
            "the certificate was computed again and the entry replaced") if rejected else ""


def hit_note(verdict: str) -> str:
    """The line the command line prints (on stderr) when a certificate came from the cache; ``verdict`` is the verdict
    line of its re-verification."""
    from certgen.numeric.cachedir import private_cache_dir

    return (f"certificate from the result cache ({private_cache_dir('results')}); its claims re-verified without a "
            f"solver: {verdict.removeprefix('verdict: ')}; its evidence and text are those of the run that computed "
            "it; --no-cache computes it again")


def _path(key: str) -> Path | None:
    from certgen.numeric.cachedir import private_cache_dir

    d = private_cache_dir("results")
    return None if d is None else Path(d) / f"{key}.json"


def load(key: str) -> tuple[Certificate | None, bool]:
    """(the stored certificate of ``key`` or None, whether there was an entry): None for no entry or no cache
    directory, and for an entry that is too large or does not parse, which is removed."""
    from pydantic import ValidationError

    path = _path(key)
    try:
        if path is None or not path.is_file():
            return None, False
        if path.stat().st_size > MAX_BYTES:
            return None, True
        return Certificate.model_validate_json(path.read_bytes()), True
    except (OSError, ValueError, ValidationError):
        _unlink(path)
        return None, True


def store(key: str, cert: Certificate) -> None:
    """Keep ``cert`` under ``key`` (atomically; a cache that cannot be written is skipped, not an error). The keys keep
    their order (unlike ``to_json``, which sorts them): a mapping such as ``mode_dependent_adt``'s is in mode order,
    and the summary prints it in that order."""
    from certgen.numeric.cachedir import write_atomically

    path = _path(key)
    if path is None:
        return
    try:
        text = json.dumps(cert.model_dump(mode="json", by_alias=True), allow_nan=False)
        write_atomically(str(path), text.encode("utf-8"))
        _prune(path)
    except (OSError, ValueError):
        pass


def touch(key: str) -> None:
    """Mark the entry of ``key`` used (its modification time), so that pruning keeps the entries used last."""
    path = _path(key)
    if path is not None:
        try:
            os.utime(path)
        except OSError:
            pass


def drop(key: str) -> None:
    """Remove the entry of ``key`` (its claims did not verify)."""
    _unlink(_path(key))


def _unlink(path: Path | None) -> None:
    # an entry that cannot be removed (a read-only file system) is left: it is never used unverified
    if path is not None:
        try:
            path.unlink(missing_ok=True)
        except OSError:
            pass


def _prune(keep: Path) -> None:
    """Keep the MAX_ENTRIES entries used last (``keep``, just written, among them), and remove temporary files a killed
    writer left (older than an hour); a file another process removes meanwhile is skipped."""
    import time

    def mtime(p: Path) -> float:
        try:
            return p.stat().st_mtime
        except OSError:
            return -math.inf

    entries = sorted((p for p in keep.parent.glob("*.json") if p != keep), key=mtime, reverse=True)
    for old in entries[MAX_ENTRIES - 1:]:
        _unlink(old)
    for tmp in keep.parent.glob(".tmp-*"):
        if mtime(tmp) < time.time() - 3600:
            _unlink(tmp)
