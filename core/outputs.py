"""Where commands may write: names that are names, output paths checked before any work.

Every command that writes checks its output first (:func:`check_output_dir`, :func:`check_output_file`),
before any work: an existing folder with files or an existing file is an error unless the user asked to
replace it (``--force``); a file where a folder is expected (or the reverse), a device or pipe, and a
location the user cannot write are errors; a symlink there (dangling or not) is an error unless
``--force``, and is then replaced, never followed. Paths are looked at with ``lstat``: a link is seen as
a link. Derived paths (a dataset folder under a study folder, a build under a network
folder) go through :func:`contained`, so no name can lead outside its root.
"""

from __future__ import annotations

import os
import re
import stat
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


def _link_refusal(path: Path, what: str) -> OutputError:
    """The one-line refusal of a symlink at an output path (its target named, never followed)."""
    target = os.readlink(path)
    dangling = "" if os.path.exists(path) else "dangling "
    return OutputError(f"{what} {path}: is a {dangling}symlink to {target} (use --force to replace it)")


def _kind(mode: int) -> str:
    """What a path that is neither a file, a folder nor a link is, in words."""
    if stat.S_ISFIFO(mode):
        return "a named pipe"
    return "a socket" if stat.S_ISSOCK(mode) else "a device"


def _check_parents(path: Path, what: str) -> None:
    """The nearest existing folder above ``path`` is a folder the user can write (the folders between
    it and ``path`` are created); a dangling link or a file on the way is refused."""
    parent = path.parent
    while not os.path.lexists(parent) and parent != parent.parent:
        parent = parent.parent
    if os.path.islink(parent) and not os.path.exists(parent):
        raise OutputError(f"{what} {path}: {parent} is a dangling symlink, expected a folder")
    if not parent.is_dir():
        raise OutputError(f"{what} {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {path}: {parent} is not writable")


def _lstat(path: Path, what: str) -> os.stat_result | None:
    """``path``'s own ``lstat`` (a link as a link), None where nothing is there."""
    try:
        return os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        _check_parents(path, what)
        raise OutputError(f"{what} {path}: cannot be read ({exc.strerror})") from None


def check_output_dir(path: Path, force: bool, what: str = "--out", *, keep_files: bool = False) -> Path:
    """An output folder, checked before any work: new, empty, or (``force``) one whose files may be
    replaced; ``keep_files``: one that may hold files (a study folder to resume, the folder networks
    are imported into), whose own rules decide. A file there is refused, and so is a folder the user
    cannot write. A symlink there (dangling or not) is refused unless ``force``; with ``force`` the
    link itself is removed here, so the folder the command then creates replaces it and nothing is
    written where it pointed."""
    path = Path(path)
    _check_parents(path, what)
    st = _lstat(path, what)
    if st is None:
        return path
    if stat.S_ISLNK(st.st_mode):
        if not force:
            raise _link_refusal(path, what)
        try:
            os.unlink(path)
        except OSError as exc:
            raise OutputError(f"{what} {path}: the symlink cannot be removed ({exc.strerror})") from None
        return path
    if not stat.S_ISDIR(st.st_mode):
        found = "a file" if stat.S_ISREG(st.st_mode) else _kind(st.st_mode)
        raise OutputError(f"{what} {path}: is {found}, not a folder")
    if not keep_files and not force:
        try:
            holds_files = any(path.iterdir())
        except OSError as exc:
            raise OutputError(f"{what} {path}: cannot be read ({exc.strerror})") from None
        if holds_files:
            raise OutputError(f"{what} {path}: exists and holds files (use --force to replace them)")
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {path}: is not writable")
    return path


def check_output_file(path: Path, force: bool, what: str = "--out") -> Path:
    """An output file, checked before any work: new, or (``force``) an existing file to replace. A
    folder, a device, a pipe or a socket there is refused, and so is a folder the user cannot write.
    A symlink there (dangling or not) is refused unless ``force``; with ``force`` it stays until the
    one writer (:mod:`core.writing`) renames the new file onto it, replacing the link itself: what it
    points to is never written."""
    path = Path(path)
    st = _lstat(path, what)
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{what} {path}: is a folder, expected a file name")
    _check_parents(path, what)
    if st is None:
        return path
    if stat.S_ISLNK(st.st_mode):
        if not force:
            raise _link_refusal(path, what)
        return path
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(f"{what} {path}: is {_kind(st.st_mode)}, expected a file name")
    if not force:
        raise OutputError(f"{what} {path}: already exists (use --force to replace it)")
    if not os.access(path, os.W_OK):
        raise OutputError(f"{what} {path}: is not writable")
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
