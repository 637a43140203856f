"""The one writer: every file Sightline writes is written atomically, here.

A write goes to a temporary file in a private temporary folder (:func:`tempfile.mkdtemp`, mode 0o700)
in the destination's folder, created exclusively (``O_EXCL``) and under the destination's own name (torch
records its file's name in the archive, so ``model.pt`` stays byte-identical; writers that pick their
format from the suffix, ``savefig``, ``cv2.VideoWriter``, ``cv2.imwrite``, Pillow, still do). It is
flushed and fsynced, gets the mode a plain ``open(path, "w")`` gives a new file
(:func:`core.outputs.file_mode`), and takes the destination's place with :func:`os.replace`; then the
folder is fsynced so the rename outlives a crash. Readers see the old file or the new one, never a
partial one; a failure leaves the old file as it was and no temporary file or folder.

:func:`atomic_write_bytes` and :func:`atomic_write_text` write what is in memory; :func:`atomic_path`
yields the temporary path to a writer that needs a path of its own (pyarrow, pandas, matplotlib, torch,
OpenCV, Pillow, an external binary). Nothing else in the package writes a file (``tests/test_writing.py``
scans the sources).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from sightline.core.outputs import file_mode

TEMP_SUFFIX = ".tmp"
"""The end of every temporary folder's name: ``.{name}.{random}.tmp`` in the destination's folder."""


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable; skipped where folders cannot be opened or synced."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A new empty temporary file named like ``path``, in a private folder beside it (``path``'s folder
    is created if needed), to write ``path``'s new content to. When the block ends normally the file is
    fsynced, given :func:`core.outputs.file_mode` and renamed onto ``path``; when it raises, the file
    is removed and ``path`` is left as it was. The private folder goes either way."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=TEMP_SUFFIX))
    try:
        tmp = folder / dest.name
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
        yield tmp
        _fsync_file(tmp)
        os.chmod(tmp, file_mode())
        os.replace(tmp, dest)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    _fsync_folder(dest.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically, encoded with ``encoding`` (no newline translation)."""
    atomic_write_bytes(path, text.encode(encoding))
