"""The hostile-input harness (issue 29): a command given a file, folder or path a hostile user made must
exit 2 with one ``error:`` line and no traceback, and change nothing outside its output.

:func:`refuses` runs the CLI in process (``sightline.studies.cli.main``, as ``sightline ARGV`` would)
and checks all of that; :func:`digest` is the fingerprint of a victim folder (every entry's relative
path, kind, mode, link target and content), taken before and compared after.
"""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

import pytest

from sightline.studies.cli import main


def digest(root: Path) -> str:
    """SHA-256 over every entry under ``root`` (sorted relative paths; a symlink by its target, never
    followed; a file by its mode and bytes; a folder, a FIFO or a device by its mode). A missing
    ``root`` digests as such."""
    h = hashlib.sha256()
    if not os.path.lexists(root):
        return "missing"
    entries = [root, *sorted(root.rglob("*"))] if root.is_dir() and not root.is_symlink() else [root]
    for entry in entries:
        rel = entry.relative_to(root).as_posix() if entry != root else "."
        st = entry.lstat()
        h.update(rel.encode() + b"\0")
        if entry.is_symlink():
            h.update(b"L" + os.readlink(entry).encode())
        elif entry.is_dir():
            h.update(b"D" + oct(st.st_mode).encode())
        elif not stat.S_ISREG(st.st_mode):  # a FIFO or a device: by its mode (reading could block)
            h.update(b"S" + oct(st.st_mode).encode())
        else:
            h.update(b"F" + oct(st.st_mode).encode() + entry.read_bytes())
    return h.hexdigest()


def refuses(
    argv: list[str],
    capsys: pytest.CaptureFixture[str],
    *,
    victims: tuple[Path, ...] = (),
    contains: tuple[str, ...] = (),
) -> str:
    """Run ``sightline ARGV``; assert exit code 2, exactly one stderr line starting ``error: `` that holds
    every string of ``contains``, no ``Traceback`` anywhere, and every folder or file in ``victims``
    unchanged (:func:`digest`). Returns the error line."""
    before = [digest(v) for v in victims]
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    lines = [line for line in out.err.splitlines() if line.strip()]
    assert "Traceback" not in out.err + out.out, out.err
    assert code == 2, (code, out.err)
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: "), lines
    for text in contains:
        assert text in lines[0], (text, lines[0])
    after = [digest(v) for v in victims]
    for victim, b, a in zip(victims, before, after, strict=True):
        assert a == b, f"{victim} changed"
    return lines[0]
