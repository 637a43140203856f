"""A study's tasks on nodes that do not share its folder: inputs and results travel through the executor.

The phases after the simulation (consolidating a training set, the cross-validation folds, the final
fits, the cell evaluations, the check of a given model) are functions of paths in the study folder.
Where the executor's workers see this machine's files (:attr:`studies.executors.Executor.shares_files`)
they get those paths. On a cluster they get the same call through :class:`FolderShare`: each path
inside the study folder becomes a :class:`Staged` marker, the folders the call reads travel as bytes
(:mod:`core.bundles`; each put on the executor once, :meth:`~studies.executors.Executor.share`, and
shared by every call that reads it), and :func:`run_staged` on the worker writes them into a private
temporary folder, runs the function there and sends back the files it created or changed. The
study's process writes those into its folder (:func:`core.bundles.write_files`), completion markers
last (:data:`COMMIT_LAST`), as each call finishes: a node that dies mid-call loses nothing that was
written, and its call runs again elsewhere (the executor's retries) or on ``--resume``.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sightline.core.bundles import Files, changed_files, file_digests, read_folder, write_files
from sightline.studies.executors import Executor

COMMIT_LAST = ("meta.json", "cell.json")
"""Files written after all others a call sent back: a model folder counts as trained once its
``meta.json`` is there (:func:`studies.runner._cached_models`), a cell as evaluated once its
``cell.json`` is."""


@dataclass(frozen=True)
class Staged:
    """A path in a staged call's arguments: ``rel`` inside the temporary folder of mount ``mount``
    (0: the study folder's stand-in, whose changes come back; others: folders outside it)."""

    mount: int
    rel: str = ""


def _resolve(value: Any, folders: Sequence[Path]) -> Any:
    if isinstance(value, Staged):
        return str(folders[value.mount] / value.rel) if value.rel else str(folders[value.mount])
    if isinstance(value, tuple):
        return tuple(_resolve(v, folders) for v in value)
    if isinstance(value, list):
        return [_resolve(v, folders) for v in value]
    if isinstance(value, dict):
        return {k: _resolve(v, folders) for k, v in value.items()}
    return value


def run_staged(
    fn: Callable[..., Any], args: tuple[Any, ...], mounts: tuple[int, ...], *bundles: Files
) -> tuple[Any, Files]:
    """On the worker: write each of ``bundles`` into the temporary folder of its mount (``mounts``,
    one per bundle), call ``fn`` with ``args`` whose :class:`Staged` markers name those folders, and
    return its result with the files it created or changed in mount 0. The folders are removed
    however the call ends."""
    folders = [Path(tempfile.mkdtemp(prefix="sightline-stage-")) for _ in range(max(mounts, default=0) + 1)]
    try:
        before: dict[str, str] = {}
        for mount, files in zip(mounts, bundles, strict=True):
            write_files(folders[mount], files)
            if mount == 0:
                before.update(file_digests(files))
        result = fn(*_resolve(args, folders))
        return result, changed_files(folders[0], before)
    finally:
        for folder in folders:
            shutil.rmtree(folder, ignore_errors=True)


@dataclass(frozen=True)
class Mounted:
    """A folder's files as the executor holds them (``ref``: :meth:`Executor.share`'s value) and the
    mount they go to."""

    mount: int
    ref: Any


class FolderShare:
    """The study's side of staged calls on ``executor``: :meth:`staged` names a path inside ``root``
    (mount 0) or one of the folders ``outside`` it that calls read (a given model folder; mounts 1,
    2, ...), :meth:`folder` puts a folder's files on the executor, :meth:`run_calls` runs the calls
    and writes what they sent back into ``root``."""

    def __init__(self, root: Path, executor: Executor, outside: Sequence[Path] = ()) -> None:
        self.root = Path(root).absolute()
        self.executor = executor
        self.outside = [Path(p).absolute() for p in outside]
        self._kept: dict[tuple[Path, bool], Mounted] = {}

    def _mount(self, path: Path) -> tuple[int, Path]:
        """(mount, the folder it stands for) of ``path``; a path in neither is a ``ValueError``."""
        path = Path(path).absolute()
        for i, outside in enumerate(self.outside):
            if path == outside or outside in path.parents:
                return i + 1, outside
        if path == self.root or self.root in path.parents:
            return 0, self.root
        raise ValueError(f"{path}: neither in the study folder nor a folder the calls read")

    def staged(self, path: Path | str) -> Staged:
        """``path`` (in the study folder or in a folder of :attr:`outside`) as a call's argument."""
        mount, base = self._mount(Path(path))
        rel = Path(path).absolute().relative_to(base).as_posix()
        return Staged(mount, "" if rel == "." else rel)

    def folder(self, path: Path, recursive: bool = True, keep: bool = True) -> Mounted:
        """The files of ``path`` (a folder in the study folder or of :attr:`outside`; with
        ``recursive``, its subfolders too) on the executor: read and put once while ``keep``, for
        every later call that reads it, else for one call."""
        key = (Path(path).absolute(), recursive)
        if key in self._kept:
            return self._kept[key]
        mount, base = self._mount(key[0])
        mounted = Mounted(mount, self.executor.share(read_folder(base, key[0], recursive)))
        if keep:
            self._kept[key] = mounted
        return mounted

    def run_calls(
        self,
        fn: Callable[..., Any],
        calls: Sequence[tuple[Any, ...]],
        reads: Sequence[Sequence[Mounted]],
        on_done: Callable[[int], None] | None = None,
    ) -> list[Any]:
        """``[fn(*args) for args in calls]`` on the executor (paths as :meth:`staged` markers), call
        ``i`` given the folders ``reads[i]``; what each call wrote is written into the study folder
        as it finishes, then ``on_done(i)``."""
        staged = [
            (fn, args, tuple(m.mount for m in read), *(m.ref for m in read))
            for args, read in zip(calls, reads, strict=True)
        ]
        values: list[Any] = [None] * len(staged)

        def commit(i: int, result: tuple[Any, Files]) -> None:
            values[i], files = result
            write_files(self.root, files, last=COMMIT_LAST)

        self.executor.run_calls(run_staged, staged, on_done=on_done, on_result=commit)
        return values
