"""The one error tree of certgen; the CLI maps it onto exit codes.

::

    CertgenError
    ├── SpecError(CertgenError, ValueError)         exit 2: the spec is malformed (file, YAML path, expected)
    └── NumericalError(CertgenError, RuntimeError)  exit 3: a solver or numerical stage failed

A system that merely cannot be certified is not an error: it yields a Certificate whose verdict is
``not-certified`` (exit 1). Any other exception is an internal error (exit 3, "internal error").
"""

from __future__ import annotations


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
