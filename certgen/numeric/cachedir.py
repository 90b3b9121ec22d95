"""Private on-disk cache directories (the grid checks' compiled kernels, the result cache of analyses).

A cached file is trusted like the installation (a kernel is code; a cached certificate is what certgen would print),
so a directory that someone else owns or can write is never used.
"""

from __future__ import annotations


def private_cache_dir(sub: str) -> str | None:
    """``~/.cache/certgen/<sub>`` (``$XDG_CACHE_HOME`` when set), else ``certgen-<uid>/<sub>`` under the system temp
    dir, created with mode 0700; None when neither is a directory this user owns and nobody else can write."""
    import os
    import stat
    import tempfile

    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    candidates = [os.path.join(xdg, "certgen", sub), os.path.join(tempfile.gettempdir(), f"certgen-{os.getuid()}", sub)]
    for d in candidates:
        try:
            os.makedirs(d, mode=0o700, exist_ok=True)
            st = os.stat(d)
        except OSError:
            continue
        if st.st_uid == os.getuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return d
    return None


def write_atomically(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory and a rename, so that a reader (another
    process of a parallel ``validate``) sees either the whole old file or the whole new one."""
    import os
    import tempfile

    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix=".tmp-")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
