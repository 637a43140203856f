"""Every number leads to its runs: one long per-run table of a finished study, the runs behind its
extremes, and the commands that show a run.

``runs_long.parquet`` (:func:`runs_long`) holds one row per (cell, perception variant, model kind,
run) over every cell of the study: what the run was (encounter, label), what the model made of it
(first warning, TTA, detected or missed, false alarm; the study's threshold, as the cell's
``per_run_<kind>.parquet`` has it), when the sensors first saw the other vehicle, and the same run's
warning in the cell's other variants with its warning time lost (WTL) and the time V2V recovered, so
a reader filters one table instead of joining a dozen. The Answer's and the per-encounter tables'
numbers are run-level means and shares of these columns (``tests/test_runs_table.py`` recomputes
them).

Columns, in order: :data:`RUNS_LONG_ID_COLUMNS`, then one column per swept key (its value in the
cell; the key as ``summary.csv`` names it), then :data:`RUNS_LONG_COLUMNS`. Times are in seconds:
``*_first_sight_s``, ``first_warning_s`` and ``collision_time_s`` on the run's clock (the sim time of
the frame, as ``frames.parquet``'s ``time_s``), ``tta_s`` and the warnings before the impact
(eq. 15: frames times the frame period).

:func:`extreme_runs` picks, per cell, variant, model and encounter kind, the runs worth looking at
(:class:`Extreme`); :func:`run_commands` gives the ``sightline render``, ``export-sumo`` and
``replay`` command lines that show one, writing under ``DIR/views/``.
"""

from __future__ import annotations

import json
import math
import shlex
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sightline.core.errors import DataError
from sightline.core.tables import (
    FRAMES_FILE,
    RUNS_FILE,
    SCORES_FILE,
    CamStatus,
    LidarStatus,
    RunKind,
    read_table,
)
from sightline.models.metrics import warning_time_lost
from sightline.studies.schema import Twin
from sightline.studies.storage import StudyDir

RUNS_LONG_FILE = "runs_long.parquet"
"""The long per-run table at the study folder's root."""

VIEWS_DIR = "views"
"""Where the commands of :func:`run_commands` write, under the study folder."""

RUNS_LONG_ID_COLUMNS = ("run_key", "cell", "network")
"""``run_key``: ``<cell>/<variant>/<model>/<run_id>``, unique in the study; the cell and its network."""

TWIN_WARNING_COLUMNS: dict[str, str] = {t.value: f"{t.value}_warning_s" for t in Twin}
"""Perception variant -> the column holding the same run's ``warning_s`` in that variant."""

OWN_WTL_COLUMNS = ("wtl_s", "wtl_ego_only_s", "recovered_s")
"""The per-run warning-time-lost columns, named for the cell (:func:`own_wtl`)."""

RUNS_LONG_COLUMNS = (
    "variant",
    "model",
    "run_id",
    "seed",
    "encounter",
    "label",
    "collision",
    "collision_time_s",
    "first_warning_frame",
    "first_warning_s",
    "tta_s",
    "warning_s",
    "alarm",
    "score",
    "threshold",
    "detected",
    "false_alarm",
    "cam_first_sight_s",
    "lidar_first_sight_s",
    *TWIN_WARNING_COLUMNS.values(),
    *OWN_WTL_COLUMNS,
)
"""After the id and sweep columns: ``variant`` (:class:`studies.schema.Twin`: ``main`` the cell itself,
``reference`` without buildings and V2V, ``ego_only`` with buildings, without V2V); ``model`` (the
model kind); ``run_id`` (the run's id in its data folder, ``cells/<cell>[/twins/<variant>]``) and
``seed`` (the study's; run ``i`` draws from ``SeedSequence(seed, spawn_key=(i,))``); ``encounter``
(:class:`core.tables.EncounterKind`); ``label`` (:class:`core.tables.RunKind`: collision, near_miss,
safe); ``collision`` and ``collision_time_s`` (NaN without); ``first_warning_frame`` (the first frame
whose risk reached the threshold, -1 if none) and ``first_warning_s`` (its time, NaN if none);
``tta_s`` (eq. 15, collision runs warned before the impact, else NaN); ``warning_s`` (the Answer's
warning: ``tta_s`` with a missed collision counted as 0; NaN for a run without a collision);
``alarm`` (any warning); ``score`` (the run's highest risk: it is warned iff that reaches
``threshold``, the operating point it was scored at); ``detected`` (collision runs: warned before the
impact; null otherwise);
``false_alarm`` (runs without a collision: warned; null for collision runs); ``cam_first_sight_s`` /
``lidar_first_sight_s`` (the first frame in which either vehicle's camera / LiDAR detected the other,
``cam_status`` / ``lidar_status`` ``detected``; NaN if never or if the frames have no such column);
``<variant>_warning_s`` (this run's ``warning_s`` in each variant of the cell, NaN where the cell has
no such variant); ``wtl_s`` (the cell's own perception's warning time lost to the buildings),
``wtl_ego_only_s`` (the ego-only twin's), ``recovered_s`` (what V2V recovers):
:func:`models.metrics.warning_time_lost` of the sides :func:`wtl_sides` picks, named by
:func:`own_wtl`, collision runs of cells with a reference twin; NaN otherwise. The three last groups
are the same on every variant's row of a run."""

_RUN_COLUMNS = ("run_id", "seed", "kind", "collision", "collision_time_s")
_PER_RUN_COLUMNS = ("run_id", "collision", "f_first", "tta_s", "alarm")


def _model_kinds(manifest: Mapping[str, Any]) -> list[str]:
    return [str(k) for k in ((manifest["study"].get("model") or {}).get("kinds") or ())]


def _sweep_values(values: list[Any]) -> list[Any]:
    """A swept key's values as one Parquet column: scalars of one type as they are, anything else
    (lists, mixed types) as JSON text."""
    kinds = {type(v) for v in values}
    if kinds <= {int, float}:
        return [float(v) for v in values] if kinds == {int, float} else values
    if len(kinds) == 1 and kinds <= {bool, str}:
        return values
    return [json.dumps(v, sort_keys=True) for v in values]


def _first_sight(frames: pd.DataFrame) -> pd.DataFrame:
    """Per run (index ``run_id``): ``cam_first_sight_s`` and ``lidar_first_sight_s``, the earliest
    ``time_s`` of a frame row whose status is ``detected`` (NaN if none or without the column)."""
    out = pd.DataFrame(index=pd.Index(frames["run_id"].unique(), name="run_id"))
    for column, status, name in (
        ("cam_status", CamStatus.DETECTED, "cam_first_sight_s"),
        ("lidar_status", LidarStatus.DETECTED, "lidar_first_sight_s"),
    ):
        if column in frames.columns:
            seen = frames[frames[column].astype("string") == status.value]
            out[name] = seen.groupby("run_id")["time_s"].min().reindex(out.index).astype(np.float64)
        else:
            out[name] = math.nan
    return out


def _frame_facts(path: Path, per_runs: Any) -> tuple[pd.Series, pd.DataFrame]:
    """From ``frames.parquet`` at ``path``, read piece by piece (whole runs,
    :func:`models.pieces.parquet_pieces`): the ``time_s`` of each (run, frame) some per-run table of
    ``per_runs`` warns first at (``f_first``), and :func:`_first_sight` per run; what reading the whole
    table gives, holding one piece of it."""
    import pyarrow.parquet as pq

    from sightline.models.pieces import parquet_pieces

    key = ("run_id", "frame", "time_s")
    try:
        present = set(pq.read_schema(path).names) if path.is_file() else set()
    except Exception:
        present = set()
    if not set(key) <= present:
        read_table(path, key, ())  # its one-line refusal of a missing or unreadable file or column
    columns = ["run_id", "frame", "time_s", *(c for c in ("cam_status", "lidar_status") if c in present)]
    wanted = pd.MultiIndex.from_frame(
        pd.concat(
            [t[["run_id", "f_first"]] for t in per_runs] or [pd.DataFrame(columns=["run_id", "f_first"])]
        )
        .astype(np.int64)
        .drop_duplicates()
    )
    times, sights = [], []
    for piece in parquet_pieces(path, columns):
        ft = piece.groupby(["run_id", "frame"])["time_s"].first()
        times.append(ft[ft.index.isin(wanted)])
        sights.append(_first_sight(piece))
    frame_time = pd.concat(times) if times else pd.Series(dtype=np.float64)
    sight = pd.concat(sights) if sights else _first_sight(pd.DataFrame(columns=columns))
    return frame_time, sight


def _variant_rows(folder: Path, kinds: list[str]) -> dict[str, pd.DataFrame]:
    """Model kind -> the variant's per-run rows (:data:`RUNS_LONG_COLUMNS` up to ``lidar_first_sight_s``
    but ``variant``) for every kind with a ``per_run_<kind>.parquet`` in ``folder``."""
    runs = read_table(folder / RUNS_FILE, _RUN_COLUMNS, ("encounter",)).set_index("run_id")
    tables = {
        kind: read_table(folder / f"per_run_{kind}.parquet", _PER_RUN_COLUMNS, ("score", "threshold"))
        for kind in kinds
        if (folder / f"per_run_{kind}.parquet").is_file()
    }
    frame_time, sight = _frame_facts(folder / FRAMES_FILE, tables.values())
    out: dict[str, pd.DataFrame] = {}
    for kind, per_run in tables.items():
        ids = per_run["run_id"]
        run = runs.reindex(ids)
        collision = per_run["collision"].astype(bool).to_numpy()
        alarm = per_run["alarm"].astype(bool).to_numpy()
        tta = per_run["tta_s"].astype(np.float64).to_numpy()
        first = per_run["f_first"].astype(np.int64).to_numpy()
        at = pd.MultiIndex.from_arrays([ids.to_numpy(), first])
        first_s = np.where(first >= 0, frame_time.reindex(at).to_numpy(dtype=np.float64), math.nan)
        encounter = run["encounter"] if "encounter" in run.columns else pd.Series("unknown", index=run.index)
        detected = pd.array(alarm, dtype="boolean")
        detected[~collision] = pd.NA
        false_alarm = pd.array(alarm, dtype="boolean")
        false_alarm[collision] = pd.NA
        out[kind] = pd.DataFrame(
            {
                "model": kind,
                "run_id": ids.to_numpy(),
                "seed": run["seed"].to_numpy(),
                "encounter": encounter.fillna("unknown").astype(str).to_numpy(),
                "label": run["kind"].astype(str).to_numpy(),
                "collision": collision,
                "collision_time_s": run["collision_time_s"].astype(np.float64).to_numpy(),
                "first_warning_frame": first,
                "first_warning_s": first_s,
                "tta_s": tta,
                "warning_s": np.where(collision, np.maximum(np.nan_to_num(tta, nan=0.0), 0.0), math.nan),
                "alarm": alarm,
                "score": per_run["score"].to_numpy(np.float64) if "score" in per_run else math.nan,
                "threshold": per_run["threshold"].to_numpy(np.float64)
                if "threshold" in per_run
                else math.nan,
                "detected": detected,
                "false_alarm": false_alarm,
                "cam_first_sight_s": sight["cam_first_sight_s"].reindex(ids).to_numpy(dtype=np.float64),
                "lidar_first_sight_s": sight["lidar_first_sight_s"].reindex(ids).to_numpy(dtype=np.float64),
            }
        )
    return out


def wtl_sides(
    per_variant: Mapping[str, pd.DataFrame],
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame | None] | None:
    """The per-run tables the warning time lost compares (:func:`models.metrics.warning_time_lost`'s
    ``reference, occluded, v2v``), from a cell's per-run tables by perception variant
    (:class:`studies.schema.Twin`): the no-buildings reference twin against the occluded ego-only twin
    where there is one (then the main variant is the cooperative one), else against the main variant;
    None without a reference twin. The cell's evaluation (``cell.json``, ``summary.csv``) and this
    table both take their sides from here."""
    if Twin.REFERENCE not in per_variant:
        return None
    if Twin.EGO_ONLY in per_variant:
        return per_variant[Twin.REFERENCE], per_variant[Twin.EGO_ONLY], per_variant[Twin.MAIN]
    return per_variant[Twin.REFERENCE], per_variant[Twin.MAIN], None


def own_wtl(values: Mapping[str, Any], has_v2v: bool) -> dict[str, Any]:
    """``values`` (:func:`models.metrics.warning_time_lost`'s columns or their summary keys, with
    ``_lo``/``_hi`` suffixes) named for the cell: ``wtl_s`` is the loss of the cell's own perception
    (the V2V one where the cell has an ego-only twin, ``wtl_v2v_s`` of the metric) and ``wtl_ego_only_s``
    the ego-only twin's; unchanged without V2V (the cell's own perception is then the occluded one)."""
    if not has_v2v:
        return dict(values)
    own = (("wtl_v2v_s", "wtl_s"), ("wtl_s", "wtl_ego_only_s"))
    return {
        next((new + k[len(old) :] for old, new in own if k == old or k.startswith(old + "_")), k): v
        for k, v in values.items()
    }


def _twin_values(per_variant: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Per run (index ``run_id``): each variant's ``warning_s`` and the WTL columns of one cell and
    model."""
    out = pd.DataFrame(index=pd.Index(sorted({i for t in per_variant.values() for i in t["run_id"]})))
    for variant, column in TWIN_WARNING_COLUMNS.items():
        rows = per_variant.get(variant)
        out[column] = (
            rows.set_index("run_id")["warning_s"].reindex(out.index) if rows is not None else math.nan
        )
    sides = wtl_sides({v: t[["run_id", "collision", "tta_s"]] for v, t in per_variant.items()})
    table = pd.DataFrame()
    if sides is not None:
        lost = warning_time_lost(*sides).set_index("run_id")
        table = pd.DataFrame(own_wtl({str(k): v for k, v in lost.items()}, has_v2v=sides[2] is not None))
    for column in OWN_WTL_COLUMNS:
        out[column] = table[column].reindex(out.index) if column in table.columns else math.nan
    return out.astype(np.float64)


def runs_long(store: StudyDir, manifest: Mapping[str, Any]) -> pd.DataFrame:
    """The long per-run table of the study folder ``store`` (``manifest``: its ``manifest.json``):
    one row per (cell, perception variant, model kind, run) of every cell, variant and model with a
    per-run table, in cell, variant (:class:`studies.schema.Twin`), model and run order. A run that
    failed has no model outcome and no row. A swept key named like one of the table's own columns is
    a one-line :class:`~core.errors.DataError`."""
    keys = [str(k) for k in manifest.get("sweep_keys", [])]
    clash = sorted(set(keys) & {*RUNS_LONG_ID_COLUMNS, *RUNS_LONG_COLUMNS})
    if clash:
        raise DataError(f"{store.manifest_path}: swept key {clash[0]!r} is also a column of {RUNS_LONG_FILE}")
    kinds = _model_kinds(manifest)
    parts: list[pd.DataFrame] = []
    cells = []
    for cell in manifest["cells"]:
        per_kind: dict[str, dict[str, pd.DataFrame]] = {}
        for variant in Twin:
            folder = store.variant_dir(cell["id"], variant)
            if not (folder / RUNS_FILE).is_file():
                continue
            for kind, rows in _variant_rows(folder, kinds).items():
                per_kind.setdefault(kind, {})[variant.value] = rows
        for kind, per_variant in per_kind.items():
            twins = _twin_values(per_variant)
            for name, variant_rows in per_variant.items():
                rows = variant_rows.assign(variant=name).join(twins, on="run_id")
                rows.insert(0, "run_key", [f"{cell['id']}/{name}/{kind}/{i}" for i in rows["run_id"]])
                rows.insert(1, "cell", cell["id"])
                rows.insert(2, "network", cell["network"])
                parts.append(rows)
                cells.append(cell)
    columns = [*RUNS_LONG_ID_COLUMNS, *keys, *RUNS_LONG_COLUMNS]
    if not parts:
        return pd.DataFrame(columns=columns)
    table = pd.concat(parts, ignore_index=True)
    lengths = [len(p) for p in parts]
    for key in keys:
        values = [c.get("values", {}).get(key) for c, n in zip(cells, lengths, strict=True) for _ in range(n)]
        table[key] = _sweep_values(values)
    return table[columns]


def write_runs_long(store: StudyDir, manifest: Mapping[str, Any]) -> Path:
    """Write :func:`runs_long` as ``DIR/runs_long.parquet``; returns its path."""
    from sightline.cosim.storage import write_parquet

    path = store.root / RUNS_LONG_FILE
    write_parquet(runs_long(store, manifest), path)
    return path


# ---------------------------------------------------------------- the runs behind the extremes


class Extreme(StrEnum):
    """Why :func:`extreme_runs` picked a run (values of its ``extreme`` column)."""

    LATEST_DETECTED = "latest_detected"
    """The detected collision with the shortest TTA: the warning that came last."""
    TYPICAL_DETECTED = "typical_detected"
    """The detected collision whose TTA is nearest the median TTA of the detected ones."""
    MISSED = "missed"
    """A missed collision: the one the same run's no-buildings twin warned earliest of."""
    WORST_FALSE_ALARM = "worst_false_alarm"
    """A warned run without a collision: safe runs before near misses, then the earliest warning."""
    LARGEST_WTL = "largest_wtl"
    """The collision run that lost the most warning to the buildings (``wtl_s`` > 0), on the
    occluded variant's row (``ego_only`` where the cell has it, else ``main``)."""
    LARGEST_RECOVERED = "largest_recovered"
    """The collision run whose warning V2V recovered most (``recovered_s`` > 0), on the main row of a
    cell with an ``ego_only`` twin."""


EXTREME_GROUP = ("cell", "variant", "model", "encounter")
""":func:`extreme_runs` picks once per group of these columns."""


def _pick(rows: pd.DataFrame, extreme: Extreme) -> pd.DataFrame:
    """At most one row of ``rows`` (one group of :data:`EXTREME_GROUP`) for ``extreme``; ties go to
    the lowest run id."""
    detected = rows["detected"].fillna(False).astype(bool)
    if extreme is Extreme.LATEST_DETECTED:
        pool, order, ascending = rows[detected], ["tta_s"], [True]
    elif extreme is Extreme.TYPICAL_DETECTED:
        pool = rows[detected]
        pool = pool.assign(_d=(pool["tta_s"] - pool["tta_s"].median()).abs())
        order, ascending = ["_d"], [True]
    elif extreme is Extreme.MISSED:
        pool = rows[rows["collision"].astype(bool) & ~detected]
        order, ascending = [TWIN_WARNING_COLUMNS[Twin.REFERENCE]], [False]
    elif extreme is Extreme.WORST_FALSE_ALARM:
        pool = rows[rows["false_alarm"].fillna(False).astype(bool)]
        pool = pool.assign(_near=pool["label"] == RunKind.NEAR_MISS)
        order, ascending = ["_near", "first_warning_frame"], [True, True]
    elif extreme is Extreme.LARGEST_WTL:
        ego = rows["wtl_ego_only_s"] if "wtl_ego_only_s" in rows.columns else rows["wtl_s"] * math.nan
        lost = ego.where(ego.notna(), rows["wtl_s"])
        pool, order, ascending = rows.assign(_lost=lost)[lost > 0], ["_lost"], [False]
    else:
        pool, order, ascending = rows[rows["recovered_s"] > 0], ["recovered_s"], [False]
    if len(pool) == 0:
        return pool.iloc[:0][rows.columns]
    pool = pool.sort_values(
        [*order, "run_id"], ascending=[*ascending, True], kind="stable", na_position="last"
    )
    return pool.iloc[:1][rows.columns].assign(extreme=extreme.value)


def extreme_runs(long: pd.DataFrame) -> pd.DataFrame:
    """The runs behind the extremes of a :func:`runs_long` table: per group of :data:`EXTREME_GROUP`
    (in the table's order) at most one row for each :class:`Extreme` that applies there, with an
    ``extreme`` column first; ``largest_wtl`` only on the occluded variant of a cell with a reference
    twin, ``largest_recovered`` only on the main variant of a cell with an ego-only twin. Each row is
    the table's row, so :func:`run_commands` shows it."""
    variants: dict[Any, set[str]] = {
        key: set(g) for key, g in long.groupby(["cell", "model"], sort=False)["variant"]
    }
    picked: list[pd.DataFrame] = []
    for (cell, variant, model, _), rows in long.groupby(list(EXTREME_GROUP), sort=False):
        has = variants[(cell, model)]
        wanted = [
            Extreme.LATEST_DETECTED,
            Extreme.TYPICAL_DETECTED,
            Extreme.MISSED,
            Extreme.WORST_FALSE_ALARM,
        ]
        occluded = Twin.EGO_ONLY if Twin.EGO_ONLY in has else Twin.MAIN
        if Twin.REFERENCE in has and variant == occluded:
            wanted.append(Extreme.LARGEST_WTL)
        if Twin.EGO_ONLY in has and variant == Twin.MAIN:
            wanted.append(Extreme.LARGEST_RECOVERED)
        picked += [_pick(rows, e) for e in wanted]
    columns = ["extreme", *long.columns]
    picked = [p for p in picked if len(p)]
    return pd.concat(picked, ignore_index=True)[columns] if picked else pd.DataFrame(columns=columns)


# ---------------------------------------------------------------- the commands that show a run


@dataclass(frozen=True)
class RunCommands:
    """The shell command lines that show one run: a video of it (``render``), the SUMO scenario
    (``export_sumo``) and SUMO's own replay of that scenario (``replay``, after ``export_sumo``)."""

    render: str
    export_sumo: str
    replay: str

    def lines(self) -> tuple[str, str, str]:
        """The three lines in the order to run them."""
        return (self.render, self.export_sumo, self.replay)


def run_commands(
    root: str | Path,
    row: pd.Series | Mapping[str, Any],
    ego: str = "v0",
    program: str = "sightline",
    min_prefix: int | None = None,
) -> RunCommands:
    """The commands that show the run of ``row`` (a :func:`runs_long` row: ``cell``, ``variant``,
    ``run_id``, ``model``, ``threshold``) of the study folder ``root``: ``render`` draws ``ego``'s
    sensors at the run's key frames over the model's risk trace at the run's threshold (and
    ``min_prefix``, the model's ``data.min_prefix``, where given) into
    ``DIR/views/<cell>/<variant>/run-<id>.png``, ``export-sumo`` writes the scenario to
    ``run-<id>-sumo/`` beside it and ``replay`` runs it in SUMO with its outputs in ``run-<id>-replay/``.
    Paths as ``root`` spells them (an absolute ``root`` gives commands that run from anywhere); each
    refuses to replace what an earlier run of it wrote (add ``--force``)."""
    store = StudyDir(Path(root))
    cell, variant, run_id = str(row["cell"]), str(row["variant"]), int(row["run_id"])
    data = store.variant_dir(cell, variant)
    views = store.root / VIEWS_DIR / cell / variant
    stem = f"run-{run_id:05d}"
    scenario = views / f"{stem}-sumo"
    render = [program, "render", str(data), "--run-id", str(run_id), "--ego", ego]
    if "model" in row:  # a runs_long row was scored: its variant folder holds the scores
        render += ["--scores", str(data / SCORES_FILE), "--scores-model", str(row["model"])]
        threshold = row.get("threshold")
        if threshold is not None and math.isfinite(float(threshold)):
            render += ["--threshold", f"{float(threshold):.6g}"]
        if min_prefix is not None:
            render += ["--min-prefix", str(int(min_prefix))]
    return RunCommands(
        render=shlex.join([*render, "--out", str(views / f"{stem}.png")]),
        export_sumo=shlex.join(
            [program, "export-sumo", str(data), "--run-id", str(run_id), "--out", str(scenario)]
        ),
        replay=shlex.join([program, "replay", str(scenario), "--out", str(views / f"{stem}-replay")]),
    )
