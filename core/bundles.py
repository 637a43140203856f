"""Folders as values: the files a task on another machine reads, and those it wrote, sent as bytes.

A :data:`Files` value is a set of regular files as ``(relative path, bytes)`` pairs, in path order. A
study on a Ray cluster whose nodes do not share its folder reads what a task needs into one
(:func:`read_folder`), Ray carries it to the node, the task writes it into a private temporary folder
(:func:`write_files`), works there, and sends back what it created or changed
(:func:`changed_files`), which the study's process writes into its folder, completion markers last.
Every path is checked to stay inside the folder it is written to (:func:`core.outputs.contained`).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from sightline.core.outputs import contained
from sightline.core.writing import TEMP_SUFFIX, atomic_write_bytes

Files = tuple[tuple[str, bytes], ...]
"""Regular files as ``(path relative to a folder, content)``, in path order."""


def _is_temporary(name: str) -> bool:
    """A writer's private temporary folder (:mod:`core.writing`, a model folder's staging)."""
    return name.startswith(".") and (name.endswith(TEMP_SUFFIX) or name.endswith(".partial"))


def read_folder(root: Path, folder: Path, recursive: bool = True) -> Files:
    """Every regular file in ``folder`` (with ``recursive``, below it too), as paths relative to
    ``root``; links are not followed and writers' temporary folders are left out. A folder that does
    not exist gives no files."""
    root = Path(root)
    found: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames[:] = sorted(d for d in dirnames if recursive and not _is_temporary(d))
        for name in filenames:
            path = Path(dirpath) / name
            if path.is_file() and not path.is_symlink():
                found.append(path)
    return read_files(root, found)


def read_files(root: Path, paths: Iterable[Path]) -> Files:
    """The files ``paths`` (each inside ``root``) as paths relative to ``root``, in path order."""
    rows = [(Path(p).relative_to(root).as_posix(), Path(p).read_bytes()) for p in paths]
    return tuple(sorted(rows))


def files_digest(files: Files) -> str:
    """A hash of the paths and contents of ``files``: equal values give equal digests."""
    digest = hashlib.sha256()
    for rel, data in files:
        digest.update(f"{rel}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


def write_files(root: Path, files: Files, last: Sequence[str] = ()) -> None:
    """Write ``files`` below ``root``, each atomically (:func:`core.writing.atomic_write_bytes`); files
    named in ``last`` (a folder's completion markers) after all others, in that order. A path that
    would lead outside ``root`` is an :class:`~core.outputs.OutputError`, before anything is written."""
    targets = [(contained(root, rel), data) for rel, data in files]
    rank = {name: i + 1 for i, name in enumerate(last)}
    for path, data in sorted(targets, key=lambda t: (rank.get(t[0].name, 0), str(t[0]))):
        atomic_write_bytes(path, data)


def file_digests(files: Files) -> dict[str, str]:
    """``{relative path: sha256 of its content}`` of ``files``."""
    return {rel: hashlib.sha256(data).hexdigest() for rel, data in files}


def changed_files(root: Path, before: Mapping[str, str]) -> Files:
    """The files below ``root`` that are not in ``before`` (:func:`file_digests` of what was written
    there) or whose content differs from it."""
    return tuple(
        (rel, data)
        for rel, data in read_folder(root, root)
        if before.get(rel) != hashlib.sha256(data).hexdigest()
    )
