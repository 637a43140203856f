"""Parquet tables of a simulate call, written atomically (temporary file, then rename).

``DIR/runs.parquet`` and ``DIR/frames.parquet`` (columns in ARCHITECTURE.md) plus ``DIR/meta.json``
(network, seed, resolved config, versions) so a data folder describes itself.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from cosim.errors import DataError

RUN_COLUMNS = (
    "run_id",
    "seed",
    "network",
    "kind",
    "collision",
    "collision_time_s",
    "collision_frame",
    "n_frames",
    "status",
)
FRAME_COLUMNS = (
    "run_id",
    "frame",
    "time_s",
    "ego_id",
    "target_id",
    "ego_x_m",
    "ego_y_m",
    "ego_heading_rad",
    "ego_speed_mps",
    "tgt_x_m",
    "tgt_y_m",
    "tgt_heading_rad",
    "tgt_speed_mps",
    "gt_d_m",
    "gt_theta_rad",
)


def _ordered(df: pd.DataFrame, first: Sequence[str]) -> pd.DataFrame:
    head = [c for c in first if c in df.columns]
    return df[head + [c for c in df.columns if c not in head]]


def runs_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """``runs.parquet`` contents from run rows, key columns first, sorted by run id."""
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=list(RUN_COLUMNS))
    df["collision_frame"] = df["collision_frame"].astype("int64")
    df["n_frames"] = df["n_frames"].astype("int64")
    return _ordered(df.sort_values("run_id", kind="stable").reset_index(drop=True), RUN_COLUMNS)


def frames_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """``frames.parquet`` contents from frame rows, key columns first."""
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=list(FRAME_COLUMNS))
    df = df.sort_values(["run_id", "frame", "ego_id", "target_id"], kind="stable").reset_index(drop=True)
    return _ordered(df, FRAME_COLUMNS)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so readers see the old file or the new one, never a partial one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_parquet(df: pd.DataFrame, path: Path) -> None:
    """Atomically write a DataFrame as Parquet (pyarrow)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        df.to_parquet(tmp, engine="pyarrow", index=False)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(obj: Any, path: Path) -> None:
    """Atomically write pretty JSON."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n").encode())


def read_table(folder: Path, name: str, required: Sequence[str] = ()) -> pd.DataFrame:
    """Read ``folder/name.parquet``; errors name the file and the missing columns."""
    path = Path(folder) / f"{name}.parquet"
    if not path.is_file():
        raise DataError(f"{path}: not found (expected a folder written by `sightline simulate`)")
    try:
        df = pd.read_parquet(path)
    except Exception as exc:
        raise DataError(f"{path}: not a readable Parquet file ({type(exc).__name__})") from None
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise DataError(f"{path}: missing columns {', '.join(missing)}")
    return df
