"""Private on-disk cache directories (the grid checks' compiled kernels, the result cache of analyses).

A cached file is trusted like the installation (a kernel is code; a cached certificate is what certgen would print),
so a directory that someone else owns or can write is never used.
"""

from __future__ import annotations


def private_cache_dir(sub: str) -> str | None:
    """``~/.cache/certgen/<sub>`` (``$XDG_CACHE_HOME`` when set to an absolute path), else ``certgen-<uid>/<sub>``
    under the system temp dir; None when neither is private. Each directory from ``certgen`` (or ``certgen-<uid>``)
    down to ``<sub>`` must be a real directory (no symlink) owned by this user; one that its group or others may
    write (``makedirs`` gives the parents it creates the umask's mode, 0775 under umask 002) is set to 0700 first, so
    that no other user can put a file there or swap a directory of the chain."""
    import os
    import tempfile

    xdg = os.environ.get("XDG_CACHE_HOME", "")
    if not os.path.isabs(xdg):  # the XDG rules: a relative value is ignored
        xdg = os.path.join(os.path.expanduser("~"), ".cache")
    for top in (os.path.join(xdg, "certgen"), os.path.join(tempfile.gettempdir(), f"certgen-{os.getuid()}")):
        d = os.path.join(top, sub)
        try:
            os.makedirs(d, mode=0o700, exist_ok=True)
            if _private_chain(d, top):
                return d
        except OSError:
            continue
    return None


def _private_chain(d: str, top: str) -> bool:
    import os
    import stat

    path, top = os.path.abspath(d), os.path.abspath(top)
    while True:
        st = os.lstat(path)
        if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
            return False
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            os.chmod(path, 0o700)
            if os.lstat(path).st_mode & (stat.S_IWGRP | stat.S_IWOTH):
                return False
        if path == top or os.path.dirname(path) == path:
            return True
        path = os.path.dirname(path)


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
