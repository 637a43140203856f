"""Parquet tables of a simulate call, written atomically (:mod:`core.writing`).

``DIR/runs.parquet`` and ``DIR/frames.parquet`` (columns: :mod:`core.tables`) plus ``DIR/meta.json``
(:class:`core.tables.DataMeta`, written by :func:`core.tables.write_meta`) so a data folder describes
itself. :func:`core.tables.open_data_folder` reads them back.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sightline.core.tables import (
    FRAMES_FILE,
    GT_FRAME_COLUMNS,
    META_FILE,
    RUN_COLUMNS,
    RUN_KEY_COLUMNS,
    RUNS_FILE,
    DataMeta,
    frame_layout,
    write_meta,
)
from sightline.core.writing import atomic_path, atomic_write_text

__all__ = ["frames_frame", "runs_frame", "write_json", "write_parquet"]


def _ordered(df: pd.DataFrame, first: Sequence[str]) -> pd.DataFrame:
    head = [c for c in first if c in df.columns]
    return df[head + [c for c in df.columns if c not in head]]


def runs_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """``runs.parquet`` contents from run rows, columns in :data:`core.tables.RUN_COLUMNS` order (any
    others after them), sorted by run id."""
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=list(RUN_KEY_COLUMNS))
    df["collision_frame"] = df["collision_frame"].astype("int64")
    df["n_frames"] = df["n_frames"].astype("int64")
    return _ordered(df.sort_values("run_id", kind="stable").reset_index(drop=True), RUN_COLUMNS)


def frames_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """``frames.parquet`` contents from frame rows, sorted by (run, frame, ego, target), columns in the
    order of their :data:`core.tables.FRAME_LAYOUTS` layout (:func:`core.tables.frame_layout`)."""
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=list(GT_FRAME_COLUMNS))
    df = df.sort_values(["run_id", "frame", "ego_id", "target_id"], kind="stable").reset_index(drop=True)
    return _ordered(df, frame_layout(list(df.columns)))


def write_parquet(df: pd.DataFrame, path: Path) -> None:
    """Atomically write a DataFrame as Parquet (pyarrow)."""
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, engine="pyarrow", index=False)


def write_json(obj: Any, path: Path) -> None:
    """Atomically write pretty JSON."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")


def write_data_folder(folder: Path, runs: pd.DataFrame, frames: pd.DataFrame, meta: DataMeta) -> None:
    """A data folder (:func:`core.tables.open_data_folder` reads it): ``runs.parquet``,
    ``frames.parquet`` and ``meta.json``, each written atomically; the one writer of ``simulate``'s
    output, :func:`sightline.simulate`'s and a study's consolidated variant folders. ``meta.json``
    goes first and comes back last, so a folder being rewritten (``--force``) and left half done (an
    interrupt, a full disk) never reads as complete with old and new tables mixed."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / META_FILE).unlink(missing_ok=True)
    write_parquet(runs, folder / RUNS_FILE)
    write_parquet(frames, folder / FRAMES_FILE)
    write_meta(meta, folder)
