"""Where commands may write: names that are names, output paths checked before any work.

Every command that writes checks its output first (:func:`check_output_dir`, :func:`check_output_file`):
an existing folder with files or an existing file is an error unless the user asked to replace it
(``--force``), a file where a folder is expected (or the reverse) is an error, and so is a location the
user cannot write. Derived paths (a dataset folder under a study folder, a build under a network
folder) go through :func:`contained`, so no name can lead outside its root.
"""

from __future__ import annotations

import os
import re
from functools import lru_cache
from pathlib import Path

from sightline.core.errors import SightlineError

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")
"""A name used in file names (networks, studies): a letter or digit first, then letters, digits, ``_``,
``.`` or ``-``; no ``/``, so never a path."""


class OutputError(SightlineError):
    """An output path that cannot or may not be written (exists, not writable, outside its root)."""


def check_name(value: str, what: str) -> str:
    """``value`` if it is a name (:data:`NAME_PATTERN`), else an :class:`OutputError` naming ``what``."""
    if not NAME_PATTERN.match(value) or value in (".", ".."):
        raise OutputError(
            f"{what} {value!r}: expected a name (a letter or digit, then letters, digits, '_', '.' or "
            "'-'; at most 128 characters), not a path"
        )
    return value


def _writable_parent(path: Path, what: str) -> None:
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{what} {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {path}: {parent} is not writable")


def check_output_dir(path: Path, force: bool, what: str = "--out") -> Path:
    """An output folder: new, empty, or (``force``) one whose files may be replaced."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise OutputError(f"{what} {path}: exists and is not a folder")
        if any(path.iterdir()) and not force:
            raise OutputError(f"{what} {path}: exists and holds files (use --force to replace them)")
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputError(f"{what} {path}: not writable")
        return path
    _writable_parent(path, what)
    return path


def check_output_file(path: Path, force: bool, what: str = "--out") -> Path:
    """An output file: new, or (``force``) an existing file to replace; never a folder."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{what} {path}: is a folder, expected a file name")
    if path.exists():
        if not force:
            raise OutputError(f"{what} {path}: exists (use --force to replace it)")
        if not os.access(path, os.W_OK):
            raise OutputError(f"{what} {path}: not writable")
        return path
    _writable_parent(path, what)
    return path


def contained(root: Path, *parts: str) -> Path:
    """``root / parts`` resolved, refused (:class:`OutputError`) unless it lies inside ``root``."""
    base = Path(root).resolve()
    path = base.joinpath(*parts).resolve()
    if path != base and base not in path.parents:
        raise OutputError(f"{'/'.join(parts)}: leads outside {base}")
    return path


@lru_cache(maxsize=1)
def _umask() -> int:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # no /proc: read it the portable way (and put it back at once)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a plain ``open(path, "w")`` would give a new file: 0o666 less the user's umask
    (temporary files start at 0o600; atomic writers chmod them to this before the rename)."""
    return 0o666 & ~_umask()


def folder_mode() -> int:
    """The mode a plain ``mkdir`` would give a new folder: 0o777 less the user's umask (for folders made
    with :func:`tempfile.mkdtemp`, which starts at 0o700, before they are renamed into place)."""
    return 0o777 & ~_umask()
