"""The study folder, written atomically so a killed study can ``--resume``.

Layout::

    DIR/manifest.json                       resolved study, cells, seeds, versions, git revision
    DIR/cells/<cell>/chunks/<variant>-<k>.{frames,runs}.parquet   one chunk of runs (frames first)
    DIR/cells/<cell>/{runs,frames,scores}.parquet, meta.json       consolidated main variant
    DIR/cells/<cell>/twins/<variant>/{runs,frames,scores}.parquet, meta.json  reference / ego-only twins
    DIR/cells/<cell>/cell.json              the cell's evaluation (written last: the cell is done)
    DIR/train/<dataset>/...                 training runs, same layout
    DIR/models/<kind>-<fingerprint>/        trained model folders (cache key: data + config)
    DIR/summary.csv                         one row per cell
    DIR/answer.csv                          the paired effect of each change, per encounter (studies.answer)
    DIR/runs_long.parquet                   one row per (cell, twin, model, run) (studies.runs_table)
    DIR/views/                              what `sightline render` / `export-sumo` of a run write there
    DIR/report.{md,html}, figures/          the report, the Answer first

Every file, one line each: :data:`studies.outputs.STUDY_OUTPUTS`. A chunk counts as done when its
``runs`` file exists; the frames file is written before it, so a kill
-9 loses at most the chunks in flight and never duplicates a run (chunk ``k`` always holds run ids
``k*chunk_runs ..``). A consolidated variant folder is a data folder like a ``simulate`` output
(:mod:`core.tables`: the same columns and a ``meta.json`` with its frame period).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shlex
import shutil
import stat
import subprocess
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sightline.core.outputs import OutputError, contained, file_mode
from sightline.core.tables import FRAME_KEY_COLUMNS, RUN_KEY_COLUMNS, DataMeta, read_table
from sightline.core.writing import atomic_write_text
from sightline.cosim.errors import ConfigError, DataError
from sightline.cosim.storage import frames_frame, runs_frame, write_data_folder, write_json, write_parquet


def git_revision() -> str | None:
    """``git rev-parse HEAD`` of the source tree (with ``+dirty``), or None outside a checkout."""
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return rev + ("+dirty" if dirty else "")


LOCK_FILE = ".lock"
REPORT_FILE = "report.html"


def _open_lock(path: Path) -> int:
    """A descriptor of the lock file ``path``: created new (``O_EXCL``) or, where it exists, opened
    without following a link (``O_NOFOLLOW``); anything but a plain file there is a one-line
    :class:`~core.outputs.OutputError`. Nothing is ever written to it."""
    flags = os.O_RDWR | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    try:
        try:
            fd = os.open(path, flags | os.O_CREAT | os.O_EXCL, file_mode())
        except FileExistsError:
            fd = os.open(path, flags)
    except OSError as exc:
        what = "is a symlink" if exc.errno == errno.ELOOP else f"cannot be opened ({exc.strerror})"
        raise OutputError(f"{path}: {what}, expected the study folder's lock file") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise OutputError(f"{path}: is not a file, expected the study folder's lock file")
    return fd


class StudyFinished(Exception):  # noqa: N818 (not an error: there is nothing left to do)
    """``--resume`` of a study that already finished: nothing to do, nothing written. ``report`` is its
    report (None if it was run without one)."""

    def __init__(self, message: str, report: Path | None) -> None:
        super().__init__(message)
        self.report = report


def _command(source: str | None, root: Path, flag: str = "") -> str:
    """A ``sightline study run`` command line for ``source`` (the study file as the user named it)."""
    parts = ["sightline", "study", "run", shlex.quote(source) if source else "STUDY.yaml"]
    parts += ["--out", shlex.quote(str(root))] + ([flag] if flag else [])
    return "`" + " ".join(parts) + "`"


def free_folder(root: Path, name: str) -> Path:
    """A folder beside ``root`` that does not exist yet, for a suggested ``--out``: ``name`` (the
    study's), else ``<root>-2``, ``<root>-3``, ..."""
    candidates = [root.parent / name] + [root.parent / f"{root.name}-{i}" for i in range(2, 1000)]
    return next((c for c in candidates if c != root and not c.exists()), root.parent / f"{root.name}-new")


def read_json_object(path: Path, required: Sequence[str]) -> dict[str, Any]:
    """A JSON object from ``path`` with the ``required`` keys; anything else is a one-line
    :class:`DataError` naming the file."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataError(f"{path}: not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not valid JSON ({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise DataError(f"{path}: expected a JSON object, got {type(data).__name__}")
    missing = [k for k in required if k not in data]
    if missing:
        raise DataError(f"{path}: missing key {missing[0]!r}")
    return data


class StudyDir:
    """Paths and atomic reads/writes of one study folder."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    @property
    def manifest_path(self) -> Path:
        return self.root / "manifest.json"

    def dataset_dir(self, dataset: str) -> Path:
        """``cells/<id>`` for cells, ``train/<id>`` for training sets (ids starting with ``train_``); an id
        that would lead outside the study folder is an :class:`~core.outputs.OutputError`."""
        sub = "train" if dataset.startswith("train_") else "cells"
        contained(self.root / sub, dataset)
        return self.root / sub / dataset

    def variant_dir(self, dataset: str, variant: str) -> Path:
        base = self.dataset_dir(dataset)
        return base if variant == "main" else base / "twins" / variant

    def chunk_paths(self, dataset: str, variant: str, chunk: int) -> tuple[Path, Path]:
        folder = self.dataset_dir(dataset) / "chunks"
        return (
            folder / f"{variant}-{chunk:05d}.frames.parquet",
            folder / f"{variant}-{chunk:05d}.runs.parquet",
        )

    def chunk_done(self, dataset: str, variants: tuple[str, ...], chunk: int) -> bool:
        return all(self.chunk_paths(dataset, v, chunk)[1].is_file() for v in variants)

    def write_chunk(
        self, dataset: str, variant: str, chunk: int, runs: list[dict[str, Any]], frames: list[dict[str, Any]]
    ) -> None:
        """Frames first, then runs (the commit marker)."""
        fpath, rpath = self.chunk_paths(dataset, variant, chunk)
        write_parquet(frames_frame(frames), fpath)
        write_parquet(runs_frame(runs), rpath)

    def read_chunk(
        self, dataset: str, variant: str, chunk: int, run_ids: Sequence[int] | None = None
    ) -> tuple[pd.DataFrame, pd.DataFrame]:
        """The ``(runs, frames)`` of one done chunk, as this study wrote it: readable Parquet files with
        the key columns, each column of its type (:func:`core.tables.read_table`), the frames' runs
        among the chunk's and, with ``run_ids``, exactly those runs. Anything else (a truncated or
        foreign file) is a one-line :class:`DataError` naming the file."""
        fpath, rpath = self.chunk_paths(dataset, variant, chunk)
        hint = "delete it to simulate the chunk again, or start the study again with --force"
        try:
            runs = read_table(rpath, RUN_KEY_COLUMNS)
            frames = read_table(fpath, FRAME_KEY_COLUMNS)
        except DataError as exc:
            raise DataError(f"{exc} (a study chunk; {hint})") from None
        ids = set(runs["run_id"].tolist())
        if run_ids is not None and ids != set(run_ids):
            raise DataError(f"{rpath}: holds other runs than this study's chunk {chunk} ({hint})")
        if not set(frames["run_id"].unique().tolist()) <= ids:
            raise DataError(f"{fpath}: holds frames of runs its chunk does not have ({hint})")
        return runs, frames

    def consolidate(
        self, dataset: str, variant: str, n_chunks: int, meta: DataMeta
    ) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Concatenate the chunks into ``runs.parquet`` / ``frames.parquet`` of the variant folder and
        write its ``meta.json`` (``meta``: what the variant's runs are, its frame period included)."""
        runs, frames = [], []
        for k in range(n_chunks):
            rpath = self.chunk_paths(dataset, variant, k)[1]
            if not rpath.is_file():
                raise DataError(f"{rpath}: chunk missing (the study did not finish; use --resume)")
            chunk_runs, chunk_frames = self.read_chunk(dataset, variant, k)
            runs.append(chunk_runs)
            frames.append(chunk_frames)
        runs_df = (
            pd.concat(runs, ignore_index=True).sort_values("run_id", kind="stable").reset_index(drop=True)
        )
        frames_df = pd.concat([f for f in frames if len(f)] or frames[:1], ignore_index=True)
        if len(frames_df):
            frames_df = frames_df.sort_values(["run_id", "frame", "ego_id", "target_id"], kind="stable")
            frames_df = frames_df.reset_index(drop=True)
        if runs_df["run_id"].duplicated().any():
            raise DataError(f"{self.dataset_dir(dataset)}: duplicated run ids across chunks")
        write_data_folder(self.variant_dir(dataset, variant), runs_df, frames_df, meta)
        return runs_df, frames_df

    def consolidate_streamed(
        self, dataset: str, variant: str, n_chunks: int, meta: DataMeta, each: Any = None
    ) -> pd.DataFrame:
        """:meth:`consolidate` one chunk at a time, for sets too large to hold whole: the frames go to
        ``frames.parquet`` chunk by chunk (one row group each, in chunk order: chunk ``k`` holds run ids
        ``k*chunk_runs ..``, so the file is in (run, frame, ego, target) order as :meth:`consolidate`
        sorts it), only the runs table is kept. ``each(runs, frames)`` (if given) sees every chunk as
        it passes. Returns the runs table."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from sightline.core.tables import write_meta
        from sightline.core.writing import atomic_path

        paths = []
        for k in range(n_chunks):
            fpath, rpath = self.chunk_paths(dataset, variant, k)
            if not rpath.is_file():
                raise DataError(f"{rpath}: chunk missing (the study did not finish; use --resume)")
            paths.append(fpath)
        schema = pa.unify_schemas(
            [pq.read_schema(p).remove_metadata() for p in paths], promote_options="permissive"
        )
        folder = self.variant_dir(dataset, variant)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "meta.json").unlink(missing_ok=True)
        runs: list[pd.DataFrame] = []
        last_id = None
        with atomic_path(folder / "frames.parquet") as tmp, pq.ParquetWriter(tmp, schema) as writer:
            for k in range(n_chunks):
                chunk_runs, chunk_frames = self.read_chunk(dataset, variant, k)
                if len(chunk_runs) and last_id is not None and int(chunk_runs["run_id"].min()) <= last_id:
                    raise DataError(f"{self.dataset_dir(dataset)}: duplicated run ids across chunks")
                last_id = int(chunk_runs["run_id"].max()) if len(chunk_runs) else last_id
                if each is not None:
                    each(chunk_runs, chunk_frames)
                table = pa.Table.from_pandas(chunk_frames, preserve_index=False).replace_schema_metadata(None)
                writer.write_table(table.select(schema.names).cast(schema))
                runs.append(chunk_runs)
        runs_df = pd.concat(runs, ignore_index=True).sort_values("run_id", kind="stable")
        runs_df = runs_df.reset_index(drop=True)
        write_parquet(runs_df, folder / "runs.parquet")
        write_meta(meta, folder)
        return runs_df

    def cell_done(self, cell_id: str) -> bool:
        return (self.dataset_dir(cell_id) / "cell.json").is_file()

    def read_cell(self, cell_id: str) -> dict[str, Any]:
        return read_json_object(self.dataset_dir(cell_id) / "cell.json", ("id",))

    def write_cell(self, cell_id: str, result: dict[str, Any]) -> None:
        write_json(result, self.dataset_dir(cell_id) / "cell.json")

    def write_manifest(self, manifest: dict[str, Any]) -> None:
        """Create the folder and write ``manifest`` (the one :meth:`check` returned)."""
        self.root.mkdir(parents=True, exist_ok=True)
        write_json(manifest, self.manifest_path)

    def report_path(self) -> Path | None:
        path = self.root / REPORT_FILE
        return path if path.is_file() else None

    def check(
        self, manifest: dict[str, Any], resume: bool, force: bool = False, source: str | None = None
    ) -> dict[str, Any]:
        """Refuse (:class:`ConfigError`, with a command that works) a folder that holds another study
        (unless ``force``), or this one without ``resume`` or ``force``, or files but no study; raise
        :class:`StudyFinished` for ``resume`` of this study once it finished. Writes nothing.
        ``source``: the study file as the user named it, for the suggested commands. Returns the
        manifest to write (a resumed study keeps its start time)."""
        if not self.manifest_path.is_file():
            if self.root.exists() and any(p.name != LOCK_FILE for p in self.root.iterdir()):
                raise ConfigError(
                    f"{self.root}: folder is not empty and holds no manifest.json (not a study folder; "
                    "--force replaces only a study); choose a new folder: "
                    + _command(source, free_folder(self.root, manifest["study"]["name"]))
                )
            return manifest
        old = read_json_object(self.manifest_path, ())
        if force:
            return manifest
        name = str((old.get("study") or {}).get("name"))
        new_folder = _command(source, free_folder(self.root, manifest["study"]["name"]))
        if old.get("study_digest") != manifest["study_digest"]:
            other = old.get("source")
            resume_other = (
                f"continue that one: {_command(str(other), self.root, '--resume')}; " if other else ""
            )
            raise ConfigError(
                f"{self.root}: holds a different study ({name!r} with other settings); {resume_other}"
                f"run this one in a new folder: {new_folder}; or replace that one: "
                + _command(source, self.root, "--force")
            )
        report = self.report_path()
        where = f"report: {report}" if report else f"no report; write it with `sightline report {self.root}`"
        if old.get("finished_utc"):
            if resume:
                raise StudyFinished(
                    f"study {name!r} is already finished ({where}); use --force to run it again", report
                )
            raise ConfigError(
                f"{self.root}: already holds this study, finished ({where}); run it again: "
                f"{_command(source, self.root, '--force')}, or in a new folder: {new_folder}"
            )
        if not resume:
            cells = [str(c.get("id")) for c in old.get("cells", []) if isinstance(c, dict)]
            done = sum(self.cell_done(c) for c in cells)
            raise ConfigError(
                f"{self.root}: already holds this study, unfinished ({done} of {len(cells)} cells "
                f"evaluated); continue it: {_command(source, self.root, '--resume')} (or start it again "
                "with --force)"
            )
        return {**manifest, "started_utc": old.get("started_utc", manifest.get("started_utc"))}

    def clear(self) -> None:
        """Remove everything in the study folder but its lock (``--force``: the study starts again)."""
        for path in self.root.iterdir():
            if path.name == LOCK_FILE:
                continue
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()

    def read_manifest(self) -> dict[str, Any]:
        if not self.manifest_path.is_file():
            raise DataError(
                f"{self.manifest_path}: not found (expected a folder written by `sightline study run`)"
            )
        return read_json_object(self.manifest_path, ("study", "cells", "seed"))

    @property
    def lock_path(self) -> Path:
        return self.root / LOCK_FILE

    def check_lock(self, force: bool = False) -> None:
        """Refuse (:class:`~core.outputs.OutputError`) a ``.lock`` that is not a plain file: a planted
        symlink (unless ``force``: :meth:`locked` then replaces it), a folder, a pipe. Writes nothing."""
        try:
            st = os.lstat(self.lock_path)
        except (FileNotFoundError, NotADirectoryError):
            return
        if stat.S_ISLNK(st.st_mode):
            if not force:
                raise OutputError(
                    f"{self.lock_path}: is a symlink to {os.readlink(self.lock_path)}, expected the study "
                    "folder's lock file (use --force to replace it)"
                )
        elif not stat.S_ISREG(st.st_mode):
            raise OutputError(f"{self.lock_path}: is not a file, expected the study folder's lock file")

    @contextlib.contextmanager
    def locked(self, force: bool = False) -> Iterator[None]:
        """Hold ``.lock`` in the study folder (an advisory ``flock``) while one process writes it; a
        second ``study run`` on the same folder stops at once with a one-line error. The kernel drops
        the lock when the holder exits, however it exits. The lock file is opened ``O_NOFOLLOW`` (and
        created ``O_EXCL`` when new), so a symlink planted there is refused (:meth:`check_lock`; with
        ``force`` the link is removed first), never followed."""
        self.check_lock(force)
        self.root.mkdir(parents=True, exist_ok=True)
        if force and os.path.islink(self.lock_path):
            os.unlink(self.lock_path)
        fd = _open_lock(self.lock_path)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise ConfigError(f"{self.root}: another `study run` is writing this folder") from None
            try:
                yield
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def write_summary(self, df: pd.DataFrame) -> Path:
        path = self.root / "summary.csv"
        atomic_write_text(path, df.to_csv(index=False))
        return path
