"""Reading and validating a data folder (``runs.parquet``, ``frames.parquet``) and fingerprinting it."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from models.errors import DataTableError

RUNS_FILE = "runs.parquet"
FRAMES_FILE = "frames.parquet"

RUNS_REQUIRED = ("run_id", "collision", "collision_frame", "status")
RUNS_OPTIONAL = ("kind", "n_frames", "occlusion_enabled", "network", "seed", "sumo_version")
FRAMES_REQUIRED = (
    "run_id",
    "frame",
    "ego_id",
    "target_id",
    "mode",
    "d_m",
    "theta_rad",
    "psi_rad",
    "v_mps",
    "gt_d_m",
)
FRAMES_OPTIONAL = ("time_s", "v2v_age_s")
FEATURE_COLUMNS = ("d_m", "theta_rad", "psi_rad", "v_mps")
MODES = ("ego", "coop", "none")


@dataclass(frozen=True)
class DataFolder:
    """The validated tables of one data folder. ``runs`` holds only ``status == "ok"`` runs, ``frames``
    only their rows, sorted by (run_id, ego_id, target_id, frame)."""

    path: Path | None
    runs: pd.DataFrame
    frames: pd.DataFrame
    metadata: dict[str, object]


def _columns(path: Path) -> list[str]:
    import pyarrow.parquet as pq

    try:
        return list(pq.read_schema(path).names)
    except Exception as exc:
        raise DataTableError(f"{path}: not a readable parquet file ({exc})") from exc


def _read(path: Path, required: tuple[str, ...], optional: tuple[str, ...]) -> pd.DataFrame:
    if not path.is_file():
        raise DataTableError(f"{path}: file not found")
    names = _columns(path)
    missing = [c for c in required if c not in names]
    if missing:
        raise DataTableError(f"{path}: missing column {missing[0]!r}")
    wanted = list(required) + [c for c in optional if c in names]
    try:
        return pd.read_parquet(path, columns=wanted)
    except Exception as exc:
        raise DataTableError(f"{path}: cannot read ({exc})") from exc


def validate_tables(runs: pd.DataFrame, frames: pd.DataFrame, where: str = "data") -> DataFolder:
    """Check columns and values, keep ok runs, sort frames; returns a :class:`DataFolder`."""
    for name, table, required in (("runs", runs, RUNS_REQUIRED), ("frames", frames, FRAMES_REQUIRED)):
        missing = [c for c in required if c not in table.columns]
        if missing:
            raise DataTableError(f"{where}/{name}.parquet: missing column {missing[0]!r}")
    if runs["run_id"].duplicated().any():
        raise DataTableError(f"{where}/runs.parquet: column 'run_id' has duplicates")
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
    return DataFolder(path=None, runs=ok, frames=kept, metadata={})


def load_data_folder(path: str | Path) -> DataFolder:
    """Read and validate ``path/runs.parquet`` and ``path/frames.parquet``.

    Raises :class:`DataTableError` naming the folder, file or column at fault. ``metadata`` is the
    content of ``path/meta.json`` (or ``metadata.json``) when present (e.g. the SUMO version), else ``{}``.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise DataTableError(f"{folder}: data folder not found")
    runs = _read(folder / RUNS_FILE, RUNS_REQUIRED, RUNS_OPTIONAL)
    frames = _read(folder / FRAMES_FILE, FRAMES_REQUIRED, FRAMES_OPTIONAL)
    data = validate_tables(runs, frames, where=str(folder))
    metadata: dict[str, object] = {}
    for name in ("meta.json", "metadata.json"):
        meta_path = folder / name
        if meta_path.is_file():
            try:
                loaded = json.loads(meta_path.read_text())
            except (OSError, json.JSONDecodeError):
                continue
            if isinstance(loaded, dict):
                metadata = loaded
                break
    return DataFolder(path=folder, runs=data.runs, frames=data.frames, metadata=metadata)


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
    """The SUMO version recorded in the folder's metadata or ``runs.parquet``, if any."""
    for key in ("sumo_version", "sumo"):
        value = data.metadata.get(key)
        if isinstance(value, str):
            return value
    versions = data.metadata.get("versions")
    if isinstance(versions, dict):
        for key in ("eclipse-sumo", "libsumo", "sumo"):
            if isinstance(versions.get(key), str):
                return str(versions[key])
    if "sumo_version" in data.runs.columns and len(data.runs):
        return str(data.runs["sumo_version"].iloc[0])
    return None
