"""Stage announcements of one analysis, for a progress display (issue #16).

The pipeline calls :func:`stage` as it enters each costly step; nothing happens unless a caller installed a
reporter with :func:`reporting`. ``certgen analyze`` installs one that shows a rich status line on a terminal
(stderr is a TTY) and none otherwise, so logs and pipes get exactly the summary they always got.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from contextvars import ContextVar

Reporter = Callable[[str], None]

_REPORTER: ContextVar[Reporter | None] = ContextVar("certgen_progress", default=None)


def stage(what: str) -> None:
    """Announce the step the analysis is entering (a short phrase, e.g. ``"dwell-time brackets"``)."""
    reporter = _REPORTER.get()
    if reporter is not None:
        reporter(what)


@contextlib.contextmanager
def reporting(reporter: Reporter) -> Iterator[None]:
    """Send the stage announcements of the analyses run inside the block to ``reporter``."""
    token = _REPORTER.set(reporter)
    try:
        yield
    finally:
        _REPORTER.reset(token)
