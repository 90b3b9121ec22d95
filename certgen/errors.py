"""The one error tree of certgen; the CLI maps it onto exit codes.

::

    CertgenError
    ├── SpecError(CertgenError, ValueError)         exit 2: the spec is malformed (file, YAML path, expected)
    └── NumericalError(CertgenError, RuntimeError)  exit 3: a solver or numerical stage failed

A system that merely cannot be certified is not an error: it yields a Certificate whose verdict is
``not-certified`` (exit 1). Any other exception is an internal error (exit 3, "internal error").
:class:`ExitCode` names the codes and :func:`classify` is the one mapping from an exception to a code
and a message, used by every command.
"""

from __future__ import annotations

import enum
import os


class ExitCode(enum.IntEnum):
    """The exit codes of every command (DESIGN.md)."""

    OK = 0
    NOT_CERTIFIED = 1
    SPEC = 2
    FAILURE = 3

    @property
    def severity(self) -> int:
        """Rank for ``validate``: the worst outcome wins, 2 over 3 over 1 over 0."""
        return {ExitCode.SPEC: 3, ExitCode.FAILURE: 2, ExitCode.NOT_CERTIFIED: 1, ExitCode.OK: 0}[self]

    @property
    def outcome(self) -> str:
        """The word ``validate`` prints for the code."""
        return {ExitCode.OK: "certified", ExitCode.NOT_CERTIFIED: "not-certified", ExitCode.SPEC: "spec-error",
                ExitCode.FAILURE: "failure"}[self]


class CertgenError(Exception):
    """Root of all errors certgen raises on purpose."""


class SpecError(CertgenError, ValueError):
    """A spec that does not follow the format.

    Parameters
    ----------
    path:
        YAML path of the offending node, e.g. ``modes[1].plant.A``; empty for the whole document.
    message:
        What was expected and what was found.
    file:
        The spec file, when known.
    line:
        1-based line of the node in the file, when known.
    """

    def __init__(self, path: str, message: str, file: str | None = None, line: int | None = None) -> None:
        self.path = path
        self.message = message
        self.file = file
        self.line = line
        super().__init__(self.render())

    def render(self) -> str:
        where = self.file or "<spec>"
        if self.line is not None:
            where += f":{self.line}"
        return f"{where}: {self.path or '<document>'}: {self.message}"

    def located(self, file: str | None, line: int | None) -> SpecError:
        """A copy that carries the file and line (kept when already set)."""
        return SpecError(self.path, self.message, self.file or file, self.line if self.line else line)


class NumericalError(CertgenError, RuntimeError):
    """A numerical stage failed (solver error, inaccurate final solve, failed verification)."""


def classify(exc: Exception, where: str, spec_label: str = "spec error") -> tuple[ExitCode, str]:
    """The exit code and the one-line message for an exception that ends a command.

    ``where`` names the spec (or the option) the command was working on. A :class:`SpecError` is exit 2
    (``spec_label``: ``spec error`` for a spec, ``bad input`` for command-line options); a
    :class:`NumericalError` is exit 3 ("numerical failure"); anything else is exit 3 ("internal error"),
    re-raised when ``CERTGEN_DEBUG`` is set so that a developer sees the traceback.
    """
    if isinstance(exc, SpecError):
        return ExitCode.SPEC, f"{spec_label}: {exc.render()}"
    if isinstance(exc, NumericalError):
        return ExitCode.FAILURE, f"numerical failure: {where}: {exc}"
    if os.environ.get("CERTGEN_DEBUG"):
        raise exc
    return ExitCode.FAILURE, f"internal error: {where}: {type(exc).__name__}: {exc}"
