"""The one data contract: the columns of the tables every package writes or reads, the ``meta.json``
schema, and the one reader of a data folder.

A **data folder** (written by ``sightline simulate``; a study writes one per cell, twin and training
set) holds ``runs.parquet`` (:data:`RUN_COLUMNS`), ``frames.parquet`` (one of :data:`FRAME_LAYOUTS`)
and ``meta.json`` (:class:`DataMeta`). ``scores.parquet`` holds :data:`SCORE_COLUMNS`. Writers build
their rows from these names and emit them in this order; readers ask for these names. Nothing else
restates them.

Time: a run's frame period is ``meta.json``'s ``frame_dt_s`` (SUMO's step, whole milliseconds, times
the substeps: 27 ms x 5 = 0.135 s with the defaults). Every time-based figure (TTA, stabilization,
time-to-collision labels, warning time lost, the report's time axis) is frames times that period;
:func:`infer_frame_dt_s` recovers it from a frames table's ``time_s`` where no ``meta.json`` comes
with the tables.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow as pa
from pydantic import Field, ValidationError

from sightline.core.config import FrozenModel, format_validation_error
from sightline.core.errors import DataError
from sightline.core.writing import atomic_write_text

if TYPE_CHECKING:
    import pandas as pd

RUNS_FILE = "runs.parquet"
FRAMES_FILE = "frames.parquet"
SCORES_FILE = "scores.parquet"
META_FILE = "meta.json"

# ---------------------------------------------------------------- vocabularies
# Each value set a table column holds is defined once, here, as a StrEnum (its members are plain ``str``
# subclasses: they compare, hash and serialize as their values); the tuples beside them hold the plain
# values in the enum's order, so what a writer copies out of them is a ``str`` and nothing else.


class RunKind(StrEnum):
    """Values of the runs table's ``kind`` (and ``planned_kind``) column: what a run's outcome was."""

    SAFE = "safe"
    NEAR_MISS = "near_miss"
    COLLISION = "collision"


RUN_KINDS: tuple[str, ...] = tuple(k.value for k in RunKind)
"""The run labels, :class:`RunKind`'s values in order."""


class EncounterKind(StrEnum):
    """Values of the runs table's ``encounter`` column: how the two vehicles' lane paths meet
    (``cosim.paths.conflicting_pairs``; ``following``: they share their first lane)."""

    CROSSING = "crossing"
    MERGING = "merging"
    FOLLOWING = "following"


ENCOUNTER_KINDS: tuple[str, ...] = tuple(k.value for k in EncounterKind)
"""The encounter kinds, :class:`EncounterKind`'s values in order (``scenario.encounters`` draws from them)."""


class Mode(StrEnum):
    """Values of the fused ``mode`` column: onboard sensing, a V2V message, nothing."""

    EGO = "ego"
    COOP = "coop"
    NONE = "none"


class CamStatus(StrEnum):
    """Values of ``cam_status`` (see :data:`CAM_STATUSES` for what each means)."""

    DETECTED = "detected"
    OUT_OF_RANGE = "out_of_range"
    OUT_OF_FOV = "out_of_fov"
    OCCLUDED_BUILDING = "occluded_building"
    OCCLUDED_VEHICLE = "occluded_vehicle"
    TOO_SMALL = "too_small"
    MISSED = "missed"


class LidarStatus(StrEnum):
    """Values of ``lidar_status`` (see :data:`LIDAR_STATUSES` for what each means)."""

    DETECTED = "detected"
    OUT_OF_RANGE = "out_of_range"
    OCCLUDED_BUILDING = "occluded_building"
    OCCLUDED_VEHICLE = "occluded_vehicle"
    TOO_FEW_POINTS = "too_few_points"


# ---------------------------------------------------------------- runs.parquet

VEHICLE_IDS = ("v0", "v1")
"""The two vehicles of a run (``cosim.scenario`` names them ``v0``, ``v1``)."""

RUN_KEY_COLUMNS = (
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
"""Columns every run row has, failed runs included (``kind`` in :data:`RUN_KINDS` {safe, near_miss,
collision}; ``collision_frame`` -1 if none; ``status`` "ok" or the error)."""

VEHICLE_RUN_FIELDS = (
    "route",
    "depart_pos_m",
    "v_init_mps",
    "v_max_mps",
    "a_mu_mps2",
    "sigma_a_mps2",
    "brake_time_s",
    "brake_decel_mps2",
)
"""Per-vehicle plan fields; the column is ``<vehicle id>_<field>`` (``v0_route``)."""

RUN_PLAN_COLUMNS = (
    "planned_kind",
    "route_pair",
    "encounter",
    *(f"{vid}_{name}" for vid in VEHICLE_IDS for name in VEHICLE_RUN_FIELDS),
)
"""The sampled plan of a run (missing when planning failed; ``planned_kind`` in :data:`RUN_KINDS`,
``encounter`` in :data:`ENCOUNTER_KINDS`)."""

RUN_SCENE_COLUMNS = ("parked_vehicles", "waiting_vehicles", "blocked_resamples")
"""Only with ``scenario.parked`` on: the run's parked and waiting vehicles (``cosim.parked``) and how
many planned encounters they blocked before this one (each planned again)."""

RUN_SENSING_COLUMNS = ("occlusion_enabled", *(f"{vid}_v2v_equipped" for vid in VEHICLE_IDS))
"""Sensing flags, only in runs with sensed frames: buildings on, each vehicle's own V2V equipment."""

RUN_OUTCOME_COLUMNS = (
    "sumo_collision",
    "geom_collision",
    "min_gap_m",
    "duration_s",
    "min_ttc_s",
    "pet_s",
    "max_drac_mps2",
)
"""The two collision checks, the smallest box gap, the simulated time, and the SSM measures
(``cosim.conflicts``: minimum TTC, PET, maximum DRAC over every SUMO step; NaN where none applies)."""

RUN_COLUMNS = (
    RUN_KEY_COLUMNS + RUN_PLAN_COLUMNS + RUN_SCENE_COLUMNS + RUN_SENSING_COLUMNS + RUN_OUTCOME_COLUMNS
)
"""``runs.parquet``, in column order (a run row holds the ones that apply to it, in this order)."""

# ---------------------------------------------------------------- frames.parquet

FRAME_KEY_COLUMNS = ("run_id", "frame", "time_s", "ego_id", "target_id")
"""One row per (run, sensor frame, ego, target) ordered pair."""

POSE_COLUMNS = (
    "ego_x_m",
    "ego_y_m",
    "ego_heading_rad",
    "ego_speed_mps",
    "tgt_x_m",
    "tgt_y_m",
    "tgt_heading_rad",
    "tgt_speed_mps",
)
"""True body-centre poses of ego and target (ARCHITECTURE.md, "Frames, time and units")."""

GT_GEOMETRY_COLUMNS = ("gt_d_m", "gt_theta_rad")
"""Eq. 7 on the true centres."""

GT_MOTION_COLUMNS = ("gt_psi_rad", "gt_v_mps")
"""The relative motion (psi, v) on the true centres; NaN on a track's first frame."""

GT_CONFLICT_COLUMNS = ("gt_ttc_s", "gt_drac_mps2")
"""The SSM TTC and DRAC of the pair at the frame (``cosim.conflicts``; NaN where none applies), the
same for both egos."""

GT_BASE_COLUMNS = FRAME_KEY_COLUMNS + POSE_COLUMNS + GT_GEOMETRY_COLUMNS
"""What readers of ground truth need (data written before the conflict columns has these)."""

GT_FRAME_COLUMNS = GT_BASE_COLUMNS + GT_CONFLICT_COLUMNS
"""A ground-truth-only frame (``simulate --no-sensors``); the first columns of every layout."""

GT_ROW_KEYS = GT_FRAME_COLUMNS[1:]
"""Keys of one ground-truth row as ``cosim.runner`` builds it (the run adds ``run_id``)."""

FEATURE_COLUMNS = ("d_m", "theta_rad", "psi_rad", "v_mps")
"""The fused features, eq. (11); NaN when ``mode == "none"``."""

MODES: tuple[str, ...] = tuple(m.value for m in Mode)
"""Values of the ``mode`` column (:class:`Mode`): onboard sensing, a V2V message, nothing."""

FUSED_COLUMNS = ("mode", *FEATURE_COLUMNS)

SENSOR_COLUMNS = (
    "cam_detected",
    "cam_status",
    "cam_index",
    "cam_x1_px",
    "cam_y1_px",
    "cam_x2_px",
    "cam_y2_px",
    "cam_d_m",
    "cam_theta_rad",
    "lidar_points",
    "lidar_status",
    "lidar_d_m",
    "lidar_theta_rad",
    "associated",
    "v2v_equipped",
    "v2v_received",
    "v2v_age_s",
    "coop_d_m",
    "coop_theta_rad",
    "coop_psi_rad",
    "coop_v_mps",
)
"""What the sensor pipeline observes per pair (``v2v_equipped``: the target's flag, the sender;
``cam_status`` / ``lidar_status``: :data:`CAM_STATUSES` / :data:`LIDAR_STATUSES`; ``cam_index``: the rig
camera the detection comes from, -1 without one)."""

CAM_STATUSES: tuple[str, ...] = tuple(s.value for s in CamStatus)
"""Values of ``cam_status`` (:class:`CamStatus`): why the camera rig did or did not report the target
this frame. The reasons follow the detection chain, and a frame gets the first one that stops it (the
best camera of the rig decides): no facing point of the target within ``max_range_m`` (``out_of_range``),
none of those in a camera's field of view (``out_of_fov``), too little of it visible past the buildings
(``occluded_building``) or past the buildings and other vehicles (``occluded_vehicle``), a visible target
whose box is too short for the detector (``too_small``), and a visible, large enough target the noisy
detector did not report (``missed``)."""

LIDAR_STATUSES: tuple[str, ...] = tuple(s.value for s in LidarStatus)
"""Values of ``lidar_status`` (:class:`LidarStatus`): the LiDAR's counterpart of :data:`CAM_STATUSES`
(360 deg, so no field of view), from the noise-free scan geometry (:func:`sensors.lidar.target_status`):
``detected`` when at least ``association.min_fit_points`` rays reach the target, else the first reason of
range, buildings in the way, vehicles in the way, or a target in sight that too few rays hit."""

STATUS_COLUMNS = ("cam_status", "lidar_status")
"""The two sensing-status columns (:data:`CAM_STATUSES`, :data:`LIDAR_STATUSES`)."""

PIPELINE_ROW_KEYS = (
    "ego_id",
    "target_id",
    *SENSOR_COLUMNS,
    *FUSED_COLUMNS,
    *GT_GEOMETRY_COLUMNS,
    *GT_MOTION_COLUMNS,
)
"""Keys of one ``sensors.pipeline.SensorPipeline.on_frame`` row, in order."""

LOS_COLUMNS = (*GT_MOTION_COLUMNS, *FEATURE_COLUMNS, "mode", "v2v_age_s", "cam_status")
"""Columns the study's ``los`` perception adds to the ground-truth rows, in order; its ``cam_status``
takes only ``detected``, ``out_of_range`` and ``occluded_building`` of :data:`CAM_STATUSES` (an ideal
line-of-sight sensor: no field of view, no other-vehicle occlusion, no detector)."""

INTENT_COLUMNS = ("v2v_ttc_s",)
"""What the ego computes from the target's last V2V message when broadcasts carry the sender's route
(intent sharing, beyond the paper's kinematic messages): the SSM TTC along both routes with both speeds
held constant (``cosim.conflicts.constant_speed_ttc``); ``inf`` where the message predicts no
collision, NaN without a usable message. Added by ``cosim.runner`` to the pipeline's rows; models
read it only with ``data.v2v_ttc``."""

FRAME_LAYOUTS: dict[str, tuple[str, ...]] = {
    "ground_truth": GT_FRAME_COLUMNS,
    "pipeline": GT_FRAME_COLUMNS + SENSOR_COLUMNS + FUSED_COLUMNS + GT_MOTION_COLUMNS + INTENT_COLUMNS,
    "los": GT_FRAME_COLUMNS + LOS_COLUMNS,
}
"""``frames.parquet`` by perception, in column order: the ground-truth rows, then what the pipeline
(``simulate``) or the ``los`` perception (studies) adds."""


def frame_layout(columns: Sequence[str]) -> tuple[str, ...]:
    """The layout of :data:`FRAME_LAYOUTS` holding exactly ``columns``, else :data:`GT_FRAME_COLUMNS`
    (which the writer then puts first)."""
    names = set(columns)
    for layout in FRAME_LAYOUTS.values():
        if set(layout) == names:
            return layout
    return GT_FRAME_COLUMNS


# ---------------------------------------------------------------- what the models read

MODEL_RUNS_REQUIRED = ("run_id", "collision", "collision_frame", "status")
MODEL_RUNS_OPTIONAL = ("kind", "n_frames", "occlusion_enabled", "network", "seed", "sumo_version")
MODEL_FRAMES_REQUIRED = ("run_id", "frame", "ego_id", "target_id", *FUSED_COLUMNS, "gt_d_m")
MODEL_FRAMES_OPTIONAL = (
    "time_s",
    "v2v_age_s",
    "ego_speed_mps",
    "gt_theta_rad",
    *GT_MOTION_COLUMNS,
    *INTENT_COLUMNS,
)
"""Columns ``models`` reads (required ones must be there; optional ones are read when present)."""

# ---------------------------------------------------------------- scores.parquet

SCORE_KEY_COLUMNS = ("run_id", "frame", "ego_id", "target_id")
SCORE_COLUMNS = (*SCORE_KEY_COLUMNS, "probability", "mode")
"""``scores.parquet`` of ``sightline score``: the collision probability of every frame of a track."""

TRACK_SCORE_COLUMNS = (*SCORE_COLUMNS, "step")
"""In-memory scores of whole tracks (``step``: 1-based prefix length); a study's ``scores.parquet``
holds these after a ``model`` column."""

# ---------------------------------------------------------------- column types


@dataclass(frozen=True)
class ColumnType:
    """What one column must hold: ``kind`` ``"int"`` (whole numbers; ``nullable``: also a float column
    of whole numbers and NaN), ``"float"`` (numbers, whole or not; NaN allowed), ``"bool"`` (true/false;
    ``nullable``: also missing values) or ``"str"`` (text; missing values allowed). ``finite``: no
    ``inf``; ``min`` / ``max``: the range of the present values. A column without any value present
    (an empty table, a plan column where every run failed) has nothing to check."""

    kind: str
    finite: bool = False
    min: float | None = None
    max: float | None = None
    nullable: bool = False


_ID = ColumnType("int", min=0)
_TEXT = ColumnType("str")
_NUMBER = ColumnType("float")
_FINITE = ColumnType("float", finite=True)
_FLAG = ColumnType("bool", nullable=True)

COLUMN_TYPES: dict[str, ColumnType] = {
    "run_id": _ID,
    "seed": ColumnType("int", min=0),
    "network": _TEXT,
    "kind": _TEXT,
    "collision": ColumnType("bool"),
    "collision_time_s": _NUMBER,
    "collision_frame": ColumnType("int", min=-1, nullable=True),
    "n_frames": ColumnType("int", min=0),
    "status": _TEXT,
    **dict.fromkeys(("planned_kind", "route_pair", "encounter", *(f"{v}_route" for v in VEHICLE_IDS)), _TEXT),
    **{f"{v}_{f}": _NUMBER for v in VEHICLE_IDS for f in VEHICLE_RUN_FIELDS if f != "route"},
    **dict.fromkeys((*RUN_SENSING_COLUMNS, "sumo_collision", "geom_collision"), _FLAG),
    **dict.fromkeys(RUN_SCENE_COLUMNS, ColumnType("int", min=0, nullable=True)),
    "min_gap_m": _NUMBER,
    "duration_s": ColumnType("float", finite=True, min=0),
    "min_ttc_s": _NUMBER,
    "pet_s": _NUMBER,
    "max_drac_mps2": _NUMBER,
    "sumo_version": _TEXT,
    "frame": ColumnType("int", min=0),
    "time_s": ColumnType("float", finite=True, min=0),
    "ego_id": _TEXT,
    "target_id": _TEXT,
    **dict.fromkeys((*POSE_COLUMNS, *GT_GEOMETRY_COLUMNS, *GT_MOTION_COLUMNS, *FEATURE_COLUMNS), _FINITE),
    "gt_ttc_s": _NUMBER,
    "gt_drac_mps2": _NUMBER,
    "mode": _TEXT,
    "v2v_age_s": ColumnType("float", finite=True, min=0),
    "v2v_ttc_s": _NUMBER,
    "probability": _NUMBER,
    "step": ColumnType("int", min=1),
}
"""The type of every column of the contract that a reader relies on (:func:`check_columns`); the V2V
intent TTC may be ``inf`` (:data:`INTENT_COLUMNS`), the features and poses may not."""

_KIND_TEXT = {"int": "hold whole numbers", "float": "hold numbers", "bool": "be boolean", "str": "hold text"}


def _kind_ok(values: pd.Series, spec: ColumnType) -> bool:
    """Whether ``values`` are of ``spec``'s kind, or hold no value at all (an empty table, a plan
    column of failed runs only). The dtype checks come first: they decide almost every column at no
    cost, and the scan for missing values runs only where they fail."""
    return _typed_ok(values, spec) or bool(values.isna().all())


def _typed_ok(values: pd.Series, spec: ColumnType) -> bool:
    import numpy as np
    import pandas as pd

    types = pd.api.types
    if spec.kind == "bool":
        if types.is_bool_dtype(values):
            return True
        mixed = values.dtype == object and types.infer_dtype(values, skipna=True) == "boolean"
        return spec.nullable and mixed
    if types.is_bool_dtype(values):
        return False
    if spec.kind == "int":
        if types.is_integer_dtype(values):
            return True
        if not (spec.nullable and types.is_float_dtype(values)):
            return False
        v = values.to_numpy(dtype=np.float64)
        v = v[~np.isnan(v)]
        return bool(np.all(np.isfinite(v) & (v == np.round(v))))
    if spec.kind == "float":
        return types.is_float_dtype(values) or types.is_integer_dtype(values)
    if isinstance(values.dtype, pd.CategoricalDtype):
        return types.infer_dtype(values.cat.categories, skipna=True) in ("string", "empty")
    if types.is_string_dtype(values.dtype) and values.dtype != object:
        return True
    return values.dtype == object and types.infer_dtype(values, skipna=True) in ("string", "empty")


def check_columns(table: pd.DataFrame, where: str, columns: Sequence[str] | None = None) -> None:
    """Check the ``columns`` of ``table`` (default: every one) that :data:`COLUMN_TYPES` knows: the kind
    of values, no ``inf`` where they must be finite, the range. A failure is a one-line
    :class:`~core.errors.DataError` naming ``where`` (the file), the column and what was expected."""
    import numpy as np
    import pandas as pd

    series = {} if table.columns.has_duplicates else dict(table.items())  # one lookup per column
    for name in table.columns if columns is None else columns:
        spec = COLUMN_TYPES.get(str(name))
        if spec is None or name not in table.columns:
            continue
        values = series[name] if series else table[name]
        if isinstance(values, pd.DataFrame):
            raise DataError(f"{where}: column {name!r} appears more than once")
        if not _kind_ok(values, spec):
            raise DataError(
                f"{where}: column {name!r} must {_KIND_TEXT[spec.kind]}, got {values.dtype}"
                + (" values" if values.dtype == object else "")
            )
        if spec.kind not in ("int", "float") or len(values) == 0:
            continue
        v = values.to_numpy(dtype=np.float64, na_value=np.nan)
        if spec.finite and np.isinf(v).any():
            raise DataError(f"{where}: column {name!r} has infinite values")
        with np.errstate(invalid="ignore"):
            if spec.min is not None and (v < spec.min).any():
                bound = "negative values" if spec.min == 0 else f"values below {spec.min:g}"
                raise DataError(f"{where}: column {name!r} has {bound} (expected >= {spec.min:g})")
            if spec.max is not None and (v > spec.max).any():
                raise DataError(f"{where}: column {name!r} has values above {spec.max:g}")


# ---------------------------------------------------------------- meta.json


class DataMeta(FrozenModel):
    """``meta.json``: what a data folder is (one writer, :func:`write_meta`; one reader,
    :func:`read_meta`)."""

    network: str
    """Network name."""
    network_folder: str
    """The network's source folder (what ``export-sumo`` and ``render`` load again); "" if none."""
    runs: int = Field(ge=0)
    """Runs simulated (failed ones included)."""
    seed: int
    """The simulate seed."""
    sensing: bool
    """Whether the sensor pipeline ran (the frames hold its columns)."""
    sumo_step_s: float = Field(gt=0)
    """SUMO's step: the frame period / substeps rounded to whole milliseconds."""
    frame_dt_s: float = Field(gt=0)
    """The frame period: ``sumo_step_s * substeps``; every time-based metric uses it."""
    config: dict[str, Any]
    """The resolved simulate config (``cosim.config.SimulateConfig``, JSON)."""
    versions: dict[str, str]
    """Versions of the packages that shape results."""


def write_meta(meta: DataMeta, folder: Path) -> Path:
    """Write ``folder/meta.json`` atomically (pretty JSON, sorted keys); returns its path."""
    path = Path(folder) / META_FILE
    text = json.dumps(meta.model_dump(mode="json"), indent=2, sort_keys=True) + "\n"
    atomic_write_text(path, text)
    return path


def read_meta(folder: Path) -> DataMeta:
    """``folder/meta.json`` validated; a missing, unreadable or malformed file is a one-line
    :class:`~core.errors.DataError` naming it."""
    path = Path(folder) / META_FILE
    if not path.is_file():
        raise DataError(f"{path}: not found (expected a folder written by `sightline simulate`)")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not valid JSON ({' '.join(str(exc).split())})") from None
    try:
        return DataMeta.model_validate(data)
    except ValidationError as exc:
        raise DataError(format_validation_error(exc, str(path))) from None


# ---------------------------------------------------------------- the one reader


def read_table(
    path: Path, required: Sequence[str] = (), optional: Sequence[str] | None = None
) -> pd.DataFrame:
    """Read one Parquet table: all columns (``optional`` None) or ``required`` plus the ``optional``
    ones present. A missing or unreadable file, a missing column or a column whose values are not of its
    type (:func:`check_columns`) is a one-line :class:`~core.errors.DataError` naming the file."""
    import pandas as pd
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: not found (expected a folder written by `sightline simulate`)")
    try:
        names = list(pq.read_schema(path).names)
    except Exception as exc:
        raise DataError(f"{path}: not a readable Parquet file ({type(exc).__name__})") from None
    missing = [c for c in required if c not in names]
    if missing:
        s = "s" if len(missing) > 1 else ""
        raise DataError(f"{path}: missing column{s} {', '.join(repr(c) for c in missing)}")
    columns = None if optional is None else [*required, *(c for c in optional if c in names)]
    try:
        table = pd.read_parquet(path, columns=columns)
    except Exception as exc:
        raise DataError(f"{path}: not a readable Parquet file ({type(exc).__name__})") from None
    check_columns(table, str(path))
    return table


@dataclass(frozen=True)
class DataFolderFiles:
    """The raw tables of one data folder and its validated ``meta.json`` (see :func:`open_data_folder`)."""

    path: Path
    runs: pd.DataFrame
    frames: pd.DataFrame
    meta: DataMeta

    @property
    def frame_dt_s(self) -> float:
        """The frame period of the folder's runs (``meta.json``)."""
        return self.meta.frame_dt_s


def open_data_folder(
    path: str | Path,
    runs_required: Sequence[str] = (),
    frames_required: Sequence[str] = (),
    runs_optional: Sequence[str] | None = None,
    frames_optional: Sequence[str] | None = None,
) -> DataFolderFiles:
    """Read ``runs.parquet``, ``frames.parquet`` and ``meta.json`` of the folder ``path``.

    Each table: every column (``*_optional`` None) or the required ones plus the optional ones present
    (:func:`read_table`). A missing folder or file, an unreadable Parquet file, a missing column and a
    missing or malformed ``meta.json`` are one-line :class:`~core.errors.DataError` naming the file.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise DataError(f"{folder}: data folder not found")
    runs = read_table(folder / RUNS_FILE, runs_required, runs_optional)
    frames = read_table(folder / FRAMES_FILE, frames_required, frames_optional)
    return DataFolderFiles(folder, runs, frames, read_meta(folder))


def infer_frame_dt_s(frames: pd.DataFrame) -> float | None:
    """The frame period a frames table shows: the median over its (run, ego, target) tracks with two
    frames or more of ``(time_s[last] - time_s[first]) / (frame[last] - frame[first])``, rounded to
    whole microseconds; None without ``time_s`` or without such a track."""
    import numpy as np

    if "time_s" not in frames.columns or len(frames) == 0:
        return None
    g = frames.groupby(["run_id", "ego_id", "target_id"], sort=False)
    span_f = (g["frame"].max() - g["frame"].min()).to_numpy(dtype=np.float64)
    span_t = (g["time_s"].max() - g["time_s"].min()).to_numpy(dtype=np.float64)
    ok = span_f > 0
    if not ok.any():
        return None
    value = float(np.median(span_t[ok] / span_f[ok]))
    return round(value, 6) if math.isfinite(value) and value > 0 else None


@dataclass(frozen=True)
class RowBatch:
    """Run and frame rows as they cross a process boundary (a pool worker's or a Ray task's result):
    two Arrow tables, not lists of dicts. Columns are the union of the rows' keys in first-seen order
    (a failed run's row lacks the plan columns); reading back, a null value is an absent key again, as
    the row had it. NaN and inf stay floats."""

    runs: pa.Table
    frames: pa.Table

    @staticmethod
    def _table(rows: Sequence[dict[str, Any]]) -> pa.Table:
        keys = list(dict.fromkeys(k for row in rows for k in row))
        return pa.table({k: [row.get(k) for row in rows] for k in keys})

    @classmethod
    def from_rows(cls, runs: Sequence[dict[str, Any]], frames: Sequence[dict[str, Any]]) -> RowBatch:
        return cls(cls._table(runs), cls._table(frames))

    @staticmethod
    def _rows(table: pa.Table) -> list[dict[str, Any]]:
        return [{k: v for k, v in row.items() if v is not None} for row in table.to_pylist()]

    def run_rows(self) -> list[dict[str, Any]]:
        return self._rows(self.runs)

    def frame_rows(self) -> list[dict[str, Any]]:
        return self._rows(self.frames)
