"""Where numba caches the compiled kernels (``@njit(cache=KERNEL_CACHE)``): a per-user folder, or nowhere.

numba's own choices are the source's ``__pycache__`` and then ``~/.cache/numba``; in a read-only install
run without a writable home neither works, and numba raises while the kernel modules are imported, so
every command failed before it started. Unless the user set ``NUMBA_CACHE_DIR``, it is set here to
:func:`numba_cache_dir`, a per-user folder, before numba is imported (``sightline/__init__.py`` imports
this module first); where no such folder can be written the kernels are compiled in every process
instead (:data:`KERNEL_CACHE` is false). Setting that default is the only thing importing this module
does: it creates no folder (numba does, on the first compile). A shared temporary folder is never
used: numba's cache files are pickles, and another user could plant them there.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, MutableMapping
from pathlib import Path

CACHE_ENV = "NUMBA_CACHE_DIR"
SUBFOLDER = Path("sightline") / "numba"
"""The cache's place in the user's cache folder (``$XDG_CACHE_HOME`` or ``~/.cache``)."""


def _home(environ: Mapping[str, str]) -> str | None:
    """``$HOME``; where it is unset, the user's home in the password database (as ``~`` would be)."""
    if "HOME" in environ:
        return environ["HOME"]
    try:
        import pwd

        return pwd.getpwuid(os.getuid()).pw_dir
    except (ImportError, KeyError, OSError):
        return None


def _can_create(folder: Path) -> bool:
    """Whether ``folder`` is a folder this user can write or can be created: its nearest existing
    ancestor is a folder the user can write (looked at only; nothing is created)."""
    while not os.path.lexists(folder) and folder != folder.parent:
        folder = folder.parent
    return folder.is_dir() and os.access(folder, os.W_OK | os.X_OK)


def numba_cache_dir(environ: Mapping[str, str] = os.environ) -> Path | None:
    """The per-user folder for numba's cache: ``$XDG_CACHE_HOME/sightline/numba`` or
    ``~/.cache/sightline/numba`` (``~``: ``$HOME``, else the password database's home), the first
    that is absolute and can be written; None where neither can."""
    candidates = []
    xdg = environ.get("XDG_CACHE_HOME", "")
    if os.path.isabs(xdg):
        candidates.append(Path(xdg) / SUBFOLDER)
    home = _home(environ)
    if home and os.path.isabs(home):
        candidates.append(Path(home) / ".cache" / SUBFOLDER)
    return next((c for c in candidates if _can_create(c)), None)


def configure_numba_cache(environ: MutableMapping[str, str] = os.environ) -> bool:
    """Set ``NUMBA_CACHE_DIR`` in ``environ`` to :func:`numba_cache_dir` unless the user set it;
    returns whether the kernels may be cached (false: no writable folder, compile in every process).
    A numba imported already re-reads its configuration."""
    if environ.get(CACHE_ENV):
        return True
    folder = numba_cache_dir(environ)
    if folder is None:
        return False
    environ[CACHE_ENV] = str(folder)
    config = sys.modules.get("numba.core.config")
    if config is not None and environ is os.environ:
        config.reload_config()
    return True


KERNEL_CACHE: bool = configure_numba_cache()
"""``cache=`` of every ``@njit`` kernel: whether numba has a folder to cache it in."""
