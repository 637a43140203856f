"""Reading and validating a data folder (``runs.parquet``, ``frames.parquet``, ``meta.json``) and
fingerprinting it. The columns are :mod:`core.tables`' (the one data contract); the files are read by
:func:`core.tables.open_data_folder`.

**Frame period.** Every time-based figure (TTA, stabilization, the time-to-collision labels) is a
number of frames times :attr:`DataFolder.frame_dt_s`, the period of the data itself:

- :func:`load_data_folder`: ``meta.json``'s ``frame_dt_s``;
- :func:`validate_tables` (tables in memory): the ``frame_dt_s`` the caller passes, else the period
  the frames show (:func:`core.tables.infer_frame_dt_s`: median over tracks of Δ``time_s`` /
  Δ``frame``, whole microseconds). Frames that show a period other than the one passed, or frames
  that show none (no ``time_s``, no track with two frames) while none is passed, are a
  :class:`DataTableError`. A table without frames has period NaN (nothing to time).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from sightline.core import tables
from sightline.core.errors import DataError
from sightline.core.tables import DataMeta, infer_frame_dt_s, open_data_folder
from sightline.models.errors import DataTableError

RUNS_FILE = tables.RUNS_FILE
FRAMES_FILE = tables.FRAMES_FILE

RUNS_REQUIRED = tables.MODEL_RUNS_REQUIRED
RUNS_OPTIONAL = tables.MODEL_RUNS_OPTIONAL
FRAMES_REQUIRED = tables.MODEL_FRAMES_REQUIRED
FRAMES_OPTIONAL = tables.MODEL_FRAMES_OPTIONAL
FEATURE_COLUMNS = tables.FEATURE_COLUMNS
MODES = tables.MODES

FRAME_DT_TOLERANCE_S = 1e-6
"""How far the period the frames show may be from the one given (``meta.json`` or the caller)."""


@dataclass(frozen=True)
class DataFolder:
    """The validated tables of one data folder. ``runs`` holds only ``status == "ok"`` runs, ``frames``
    only their rows, sorted by (run_id, ego_id, target_id, frame). ``frame_dt_s``: the frame period
    (see the module docstring); ``meta``: the folder's ``meta.json`` (None for tables in memory)."""

    path: Path | None
    runs: pd.DataFrame
    frames: pd.DataFrame
    frame_dt_s: float
    meta: DataMeta | None = None


def frame_period(frames: pd.DataFrame, frame_dt_s: float | None, where: str = "data") -> float:
    """The frame period of ``frames`` by the rule of the module docstring."""
    shown = infer_frame_dt_s(frames)
    if frame_dt_s is not None:
        if not (frame_dt_s > 0 and math.isfinite(frame_dt_s)):
            raise DataTableError(
                f"{where}: frame period must be a positive number of seconds, got {frame_dt_s}"
            )
        if shown is not None and abs(shown - frame_dt_s) > FRAME_DT_TOLERANCE_S:
            raise DataTableError(
                f"{where}/frames.parquet: column 'time_s' shows {shown} s per frame, "
                f"not the frame period {frame_dt_s} s"
            )
        return float(frame_dt_s)
    if shown is None:
        if len(frames) == 0:
            return math.nan
        raise DataTableError(
            f"{where}/frames.parquet: cannot tell the frame period (needs column 'time_s' and a track of "
            "two frames or more); pass frame_dt_s"
        )
    return shown


def validate_tables(
    runs: pd.DataFrame, frames: pd.DataFrame, where: str = "data", frame_dt_s: float | None = None
) -> DataFolder:
    """Check columns and values, keep ok runs, sort frames; returns a :class:`DataFolder` whose frame
    period is ``frame_dt_s`` or, when None, the one the frames show (see the module docstring)."""
    for name, table, required in (("runs", runs, RUNS_REQUIRED), ("frames", frames, FRAMES_REQUIRED)):
        missing = [c for c in required if c not in table.columns]
        if missing:
            raise DataTableError(f"{where}/{name}.parquet: missing column {missing[0]!r}")
    if runs["run_id"].duplicated().any():
        raise DataTableError(f"{where}/runs.parquet: column 'run_id' has duplicates")
    _check_dtypes(runs, frames, where)
    bad_modes = set(frames["mode"].astype(str).unique()) - set(MODES)
    if bad_modes:
        raise DataTableError(f"{where}/frames.parquet: column 'mode' has unknown values {sorted(bad_modes)}")
    ok = runs[runs["status"].astype(str) == "ok"].copy()
    ok["collision"] = ok["collision"].astype(bool)
    ok["collision_frame"] = ok["collision_frame"].fillna(-1).astype(np.int64)
    unknown = set(frames["run_id"].unique()) - set(runs["run_id"].unique())
    if unknown:
        raise DataTableError(
            f"{where}/frames.parquet: column 'run_id' has ids not in runs.parquet (e.g. {min(unknown)})"
        )
    kept = frames[frames["run_id"].isin(ok["run_id"])].copy()
    kept["ego_id"] = kept["ego_id"].astype(str)
    kept["target_id"] = kept["target_id"].astype(str)
    kept["mode"] = kept["mode"].astype(str)
    kept["frame"] = kept["frame"].astype(np.int64)
    kept = kept.sort_values(["run_id", "ego_id", "target_id", "frame"], kind="stable").reset_index(drop=True)
    has_frames = ok["run_id"].isin(kept["run_id"].unique())
    ok = ok[has_frames].sort_values("run_id").reset_index(drop=True)
    if ok.empty:
        raise DataTableError(
            f"{where}/runs.parquet: no completed run with frames ({len(runs)} runs, "
            f"{int((runs['status'].astype(str) == 'ok').sum())} with status ok)"
        )
    return DataFolder(path=None, runs=ok, frames=kept, frame_dt_s=frame_period(kept, frame_dt_s, where))


def _check_dtypes(runs: pd.DataFrame, frames: pd.DataFrame, where: str) -> None:
    """Types and values the models rely on: every column the models read has its
    :data:`core.tables.COLUMN_TYPES` type (boolean ``collision``, whole-number ids and frames, text ids
    and modes, numeric features without ``inf``; the V2V intent TTC may be ``inf``), and one row per
    (run, frame, ego, target). Each failure names file and column."""
    try:
        tables.check_columns(runs, f"{where}/runs.parquet", (*RUNS_REQUIRED, *RUNS_OPTIONAL))
        tables.check_columns(frames, f"{where}/frames.parquet", (*FRAMES_REQUIRED, *FRAMES_OPTIONAL))
    except DataError as exc:
        raise DataTableError(str(exc)) from None
    if frames.duplicated(["run_id", "frame", "ego_id", "target_id"]).any():
        raise DataTableError(
            f"{where}/frames.parquet: duplicate rows for one (run_id, frame, ego_id, target_id)"
        )


def load_data_folder(path: str | Path) -> DataFolder:
    """Read (:func:`core.tables.open_data_folder`) and validate ``path/runs.parquet``,
    ``path/frames.parquet`` and ``path/meta.json``; the frame period is ``meta.json``'s.

    Raises :class:`DataTableError` naming the folder, file or column at fault.
    """
    folder = Path(path)
    try:
        files = open_data_folder(folder, RUNS_REQUIRED, FRAMES_REQUIRED, RUNS_OPTIONAL, FRAMES_OPTIONAL)
    except DataError as exc:
        raise DataTableError(str(exc)) from None
    data = validate_tables(files.runs, files.frames, where=str(folder), frame_dt_s=files.frame_dt_s)
    return DataFolder(folder, data.runs, data.frames, data.frame_dt_s, files.meta)


def fingerprint(runs: pd.DataFrame, frames: pd.DataFrame) -> str:
    """SHA-256 of the content of the columns the models read (row order as given), hex."""
    digest = hashlib.sha256()
    for table, cols in ((runs, RUNS_REQUIRED), (frames, FRAMES_REQUIRED + FRAMES_OPTIONAL)):
        present = [c for c in cols if c in table.columns]
        digest.update(",".join(present).encode())
        hashed = pd.util.hash_pandas_object(table[present], index=False).to_numpy()
        digest.update(hashed.tobytes())
    return digest.hexdigest()


def sumo_version(data: DataFolder) -> str | None:
    """The SUMO version recorded in the folder's ``meta.json`` or ``runs.parquet``, if any."""
    versions = data.meta.versions if data.meta is not None else {}
    for key in ("eclipse-sumo", "libsumo", "sumo"):
        if isinstance(versions.get(key), str):
            return str(versions[key])
    if "sumo_version" in data.runs.columns and len(data.runs):
        return str(data.runs["sumo_version"].iloc[0])
    return None
