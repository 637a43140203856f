"""A finished study folder, read through one typed object: :class:`StudyResults`.

The report, the Answer, the Python API (:func:`sightline.load_results`) and the per-run tables all read
a study folder here, so none of them parses kinds or variants out of folder names: the cells come from
``manifest.json``, a cell's perception variants are the :class:`~studies.schema.Twin` folders that hold
scores, the model kinds are the study's ``model.kinds``, and a model folder's kind, variant and training
set come from its own ``config.json`` and ``metrics.json`` (:func:`read_cv_table`).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from sightline.core.errors import DataError
from sightline.core.tables import FRAMES_FILE, META_FILE, RUNS_FILE, SCORES_FILE, RunKind, read_meta
from sightline.studies.schema import ModelVariant, Twin, model_variant_of
from sightline.studies.storage import StudyDir, read_json_object

SUMMARY_FILE = "summary.csv"


@dataclass(frozen=True)
class CellInfo:
    """One evaluated cell of a study: its id (the folder name under ``cells/``), network, swept values
    and the perception variants on disk (``main`` first, then the twins that hold scores)."""

    id: str
    network: str
    values: dict[str, Any]
    variants: tuple[Twin, ...]
    frame_dt_s: float
    """The cell's frame period (its ``meta.json``; the twins share it), seconds; NaN without one."""

    def value_text(self, keys: list[str]) -> str:
        """``penetration=1`` for the swept ``keys`` (last dotted part), or ``""`` without any."""
        return ", ".join(f"{k.split('.')[-1]}={self.values[k]}" for k in keys if k in self.values)


@dataclass(frozen=True)
class CVTable:
    """One cross-validated model folder, as its own files describe it (:func:`read_cv_table`)."""

    name: str
    """The folder's name (shown in the per-fold tables' captions; never parsed)."""
    source: str
    """The training set it was fitted on (:func:`trained_on`)."""
    kind: str
    """The model kind: ``config.json``'s ``model.name``."""
    variant: ModelVariant
    """The training variant (:func:`model_variant`)."""
    table: pd.DataFrame
    """Its ``cv_table.csv``."""
    folder: Path


def trained_on(folder: Path) -> str:
    """The training set a study's model folder was fitted on, as the runner records it in
    ``metrics.json`` (``train_<network>`` for ``retrain: per_network``, ``train_<cell id>`` for
    ``per_cell``), without the ``train_`` prefix; ``""`` when the folder does not say."""
    path = folder / "metrics.json"
    name = json.loads(path.read_text()).get("trained_on", "") if path.is_file() else ""
    return str(name).removeprefix("train_")


def _model_config(folder: Path) -> dict[str, Any]:
    """A model folder's ``config.json`` (its :class:`models.config.TrainConfig`, as JSON); a missing or
    broken file is a one-line :class:`DataError` naming it."""
    path = folder / "config.json"
    try:
        config = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not a readable model config ({' '.join(str(exc).split())[:200]})") from None
    model = config.get("model") if isinstance(config, dict) else None
    if not isinstance(model, dict) or not isinstance(model.get("name"), str):
        raise DataError(f"{path}: no model.name (not a model folder's config)")
    return config


def model_variant(folder: Path, config: dict[str, Any]) -> ModelVariant:
    """The training variant of a study's model folder: ``metrics.json``'s ``variant`` as the runner
    records it (:func:`studies.runner.final_step`), else (folders written before it did) the one its
    ``config.json`` (``config``) was trained as (:func:`studies.schema.model_variant_of`:
    ``data.features: gt`` is the oracle, ``data.v2v_ttc`` intent)."""
    path = folder / "metrics.json"
    recorded = json.loads(path.read_text()).get("variant") if path.is_file() else None
    if recorded in tuple(ModelVariant):
        return ModelVariant(recorded)
    return model_variant_of(config)


def read_cv_table(folder: Path) -> CVTable:
    """One cross-validated model folder: kind, variant and training set from its own files
    (``config.json``, ``metrics.json``), not from its name."""
    config = _model_config(folder)
    return CVTable(
        name=folder.name,
        source=trained_on(folder),
        kind=str(config["model"]["name"]),
        variant=model_variant(folder, config),
        table=pd.read_csv(folder / "cv_table.csv"),
        folder=folder,
    )


def read_cv_tables(models_dir: Path) -> list[CVTable]:
    """Every cross-validated model folder under ``models_dir`` (:func:`read_cv_table`), sorted by folder
    name; hidden folders (a save that a killed study left half done,
    :func:`models.artifact.save_model_folder`) are not model folders."""
    found = sorted(models_dir.glob("*/cv_table.csv"))
    return [read_cv_table(path.parent) for path in found if not path.parent.name.startswith(".")]


SUMMARY_TEXT_COLUMNS = ("cell", "network", "model")
"""The ``summary.csv`` columns that hold text; every other one but the swept keys holds numbers."""


def read_summary(path: Path, sweep_keys: Sequence[str] = ()) -> pd.DataFrame:
    """``summary.csv``; a missing, unreadable or foreign file is a one-line :class:`DataError`, and so is
    a column other than :data:`SUMMARY_TEXT_COLUMNS` and the ``sweep_keys`` (whose values may be
    anything a sweep sets) that does not hold numbers (missing values allowed)."""
    if not path.is_file():
        raise DataError(f"{path}: not found (the study has not finished; run `study run --resume`)")
    try:
        summary = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as exc:
        raise DataError(f"{path}: not a readable CSV table ({' '.join(str(exc).split())[:200]})") from None
    missing = [c for c in ("cell", "network") if c not in summary.columns]
    if missing:
        raise DataError(f"{path}: missing column {missing[0]!r} (not a study summary)")
    for column in summary.columns:
        values = summary[column]
        if column in (*SUMMARY_TEXT_COLUMNS, *sweep_keys) or values.isna().all():
            continue
        if pd.api.types.is_bool_dtype(values) or not pd.api.types.is_numeric_dtype(values):
            numbers = pd.to_numeric(values.astype(object), errors="coerce")
            bad = values[numbers.isna() & values.notna()]
            first = bad.iloc[0] if len(bad) else values.dropna().iloc[0]
            raise DataError(f"{path}: column {column!r} must hold numbers, got {first!r}")
    return summary


def run_outcomes(per_run: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """A cell's per-run model outcomes (``per_run_<kind>.parquet``: ``run_id, collision, alarm, tta_s``
    and, where recorded, ``score``, ``f_first`` and ``threshold``) with each run's ``encounter`` and
    ``near_miss`` (``runs.parquet``); runs that failed are not in ``per_run``."""
    wanted = ("run_id", "collision", "alarm", "tta_s", "score", "f_first", "threshold")
    keep = [c for c in wanted if c in per_run.columns]
    cols = ["run_id", *(c for c in ("encounter", "kind") if c in runs.columns)]
    out = per_run[keep].merge(runs[cols], on="run_id", how="left")
    if "encounter" not in out.columns:
        out["encounter"] = "unknown"
    out["encounter"] = out["encounter"].fillna("unknown").astype(str)
    out["near_miss"] = out["kind"].eq(RunKind.NEAR_MISS) if "kind" in out.columns else False
    return out.drop(columns=["kind"], errors="ignore")


class StudyResults:
    """A finished study folder (``sightline study run`` or :meth:`Study.run`), read lazily.

    Every table is a pandas DataFrame whose rows carry the ``cell`` they belong to:
    ``summary`` (``summary.csv``, one row per cell), ``runs`` (every cell's ``runs.parquet``),
    ``frames`` (every cell's ``frames.parquet``; large), ``outcomes`` (per run and model: the
    run-level warning, time to accident and label, ``per_run_<kind>.parquet``), ``scores`` (per frame
    and model) and ``cells`` (the cells' ids, networks and swept values); ``manifest`` is the resolved
    study, seeds and versions (``manifest.json``) as a dict. Typed views for code: :attr:`done_cells`
    (:class:`CellInfo`), :meth:`outcomes_of`, :meth:`scores_of`, :attr:`cv_tables`."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.store = StudyDir(self.folder)
        self.manifest: dict[str, Any] = self.store.read_manifest()

    def __repr__(self) -> str:
        return f"StudyResults({str(self.folder)!r}, cells={len(self.cell_ids)})"

    @property
    def study(self) -> dict[str, Any]:
        """The resolved study file (``manifest["study"]``)."""
        return dict(self.manifest["study"])

    @property
    def seed(self) -> int:
        return int(self.manifest["seed"])

    @property
    def sweep_keys(self) -> list[str]:
        """The swept keys, in the sweep's order."""
        return [str(k) for k in self.manifest.get("sweep_keys", [])]

    @property
    def model_kinds(self) -> list[str]:
        """The study's model kinds; the first is the one the tables and figures show."""
        return [str(k) for k in (self.study.get("model") or {}).get("kinds") or ["lstm"]]

    @property
    def n_boot(self) -> int:
        """The bootstrap resamples of every CI the report computes (``evaluation.bootstrap``)."""
        return int((self.study.get("evaluation") or {}).get("bootstrap", 200))

    @property
    def cell_ids(self) -> list[str]:
        """The cells' ids, in sweep order."""
        return [str(c["id"]) for c in self.manifest["cells"]]

    @functools.cached_property
    def done_cells(self) -> list[CellInfo]:
        """The cells whose evaluation finished (``cell.json``), in sweep order, with their variants."""
        out = []
        for c in self.manifest["cells"]:
            cid = str(c["id"])
            folder = self.store.dataset_dir(cid)
            if not self.store.cell_done(cid) or not (folder / RUNS_FILE).is_file():
                continue
            variants = tuple(
                t for t in Twin if (self.store.variant_dir(cid, t) / SCORES_FILE).is_file() or t == Twin.MAIN
            )
            out.append(
                CellInfo(
                    id=cid,
                    network=str(c["network"]),
                    values=dict(c.get("values", {})),
                    variants=variants,
                    frame_dt_s=read_meta(folder).frame_dt_s if (folder / META_FILE).is_file() else math.nan,
                )
            )
        return out

    def cell(self, cell_id: str) -> CellInfo:
        """The done cell ``cell_id``; an unknown id is a :class:`DataError` listing the valid ones."""
        for c in self.done_cells:
            if c.id == cell_id:
                return c
        raise DataError(f"{cell_id}: not a finished cell of {self.folder} ({', '.join(self.cell_ids)})")

    @functools.cache  # noqa: B019 - one reader per folder; the cache lives as long as it does
    def runs_of(self, cell_id: str) -> pd.DataFrame:
        """A cell's ``runs.parquet`` (shared by its twins: the same runs)."""
        return pd.read_parquet(self.store.dataset_dir(cell_id) / RUNS_FILE)

    @functools.cache  # noqa: B019
    def outcomes_of(self, cell_id: str, variant: str, kind: str) -> pd.DataFrame | None:
        """Per-run outcomes of model ``kind`` on one perception ``variant`` of a cell
        (:func:`run_outcomes`), or None where that variant or kind was not evaluated."""
        path = self.store.variant_dir(cell_id, variant) / f"per_run_{kind}.parquet"
        if not path.is_file():
            return None
        return run_outcomes(pd.read_parquet(path), self.runs_of(cell_id))

    def scores_of(self, cell_id: str, variant: str, kind: str | None = None) -> pd.DataFrame | None:
        """The streamed per-frame scores of one variant of a cell (``scores.parquet``; only model
        ``kind``'s rows when given), or None where there are none."""
        path = self.store.variant_dir(cell_id, variant) / SCORES_FILE
        if not path.is_file():
            return None
        scores = pd.read_parquet(path)
        return scores[scores["model"] == kind] if kind is not None else scores

    def scores_of_run(self, cell_id: str, variant: str, kind: str, run_id: int) -> pd.DataFrame | None:
        """:meth:`scores_of` of one run only (read with a filter, not the whole table)."""
        path = self.store.variant_dir(cell_id, variant) / SCORES_FILE
        if not path.is_file():
            return None
        return pd.read_parquet(path, filters=[("model", "==", kind), ("run_id", "==", int(run_id))])

    def curves_of(self, cell_id: str, variant: str, kind: str, runs: pd.DataFrame) -> pd.DataFrame | None:
        """:func:`models.metrics.run_curves` of :meth:`scores_of` (model ``kind``, at the cell's
        :meth:`min_prefix`) over ``runs``, read piece by piece (whole runs at a time,
        :func:`models.pieces.parquet_pieces`): the same table, without holding every frame's scores;
        None where there are none."""
        from sightline.models.metrics import run_curves
        from sightline.models.pieces import parquet_pieces

        path = self.store.variant_dir(cell_id, variant) / SCORES_FILE
        if not path.is_file():
            return None
        min_prefix = self.min_prefix(cell_id, kind)
        columns = ["model", "run_id", "frame", "probability", "step"]
        parts = [
            run_curves(piece, runs, min_prefix)
            for piece in parquet_pieces(path, columns, where=lambda t: t[t["model"] == kind])
        ]
        empty = run_curves(pd.DataFrame(columns=columns), runs, min_prefix)
        return pd.concat(parts, ignore_index=True) if parts else empty

    @functools.cache  # noqa: B019
    def model_config(self, cell_id: str, kind: str) -> dict[str, Any]:
        """The training config (``config.json``) of the model that scored a cell as ``kind``, from the
        model folder its ``cell.json`` names; ``{}`` where it names none."""
        path = self.model_folder(cell_id, kind)
        return _model_config(path) if path is not None and (path / "config.json").is_file() else {}

    def model_folder(self, cell_id: str, kind: str) -> Path | None:
        """The model folder that scored a cell as ``kind`` (its ``cell.json`` names it), or None."""
        entry = (self.store.read_cell(cell_id).get("models") or {}).get(kind) or {}
        folder = entry.get("model_folder")
        if not isinstance(folder, str):
            return None
        return Path(folder) if Path(folder).is_absolute() else self.folder / folder

    def fit_info(self, cell_id: str, kind: str) -> dict[str, Any]:
        """The ``fit_info`` the model folder's ``meta.json`` records (its held-out operating point,
        where it chose one: ``operating_threshold``, ``operating_detection_rate``, ...); ``{}`` if none."""
        folder = self.model_folder(cell_id, kind)
        path = folder / "meta.json" if folder is not None else None
        if path is None or not path.is_file():
            return {}
        meta = read_json_object(path, ())
        info = meta.get("fit_info")
        return dict(info) if isinstance(info, dict) else {}

    def min_prefix(self, cell_id: str, kind: str) -> int:
        """The shortest track prefix the metrics count for a cell's model (``data.min_prefix``)."""
        from sightline.models.config import DataConfig

        default = int(DataConfig.model_fields["min_prefix"].default)
        return int((self.model_config(cell_id, kind).get("data") or {}).get("min_prefix", default))

    @functools.cached_property
    def cv_tables(self) -> list[CVTable]:
        """The study's cross-validated model folders (:func:`read_cv_tables`)."""
        return read_cv_tables(self.folder / "models")

    @functools.cached_property
    def cells(self) -> pd.DataFrame:
        """One row per cell: ``cell``, ``network`` and each swept key's value."""
        return pd.DataFrame(
            [
                {"cell": c["id"], "network": c["network"], **c.get("values", {})}
                for c in self.manifest["cells"]
            ]
        )

    @functools.cached_property
    def summary(self) -> pd.DataFrame:
        """``summary.csv``: one row per cell (metrics with their CIs, warning time, sensing shares)."""
        return read_summary(self.folder / SUMMARY_FILE, self.sweep_keys)

    def _per_cell(self, name: str) -> pd.DataFrame:
        parts = []
        for cell in self.cell_ids:
            path = self.store.dataset_dir(cell) / name
            if path.is_file():
                parts.append(pd.read_parquet(path).assign(cell=cell))
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["cell"])

    @functools.cached_property
    def runs(self) -> pd.DataFrame:
        """Every cell's runs (:data:`core.tables.RUN_COLUMNS` plus ``cell``)."""
        return self._per_cell(RUNS_FILE)

    @functools.cached_property
    def frames(self) -> pd.DataFrame:
        """Every cell's frame rows (:data:`core.tables.FRAME_LAYOUTS` plus ``cell``)."""
        return self._per_cell(FRAMES_FILE)

    @functools.cached_property
    def scores(self) -> pd.DataFrame:
        """Every cell's streamed scores (``model``, keys, ``probability``, ``mode``, ``cell``)."""
        return self._per_cell(SCORES_FILE)

    @functools.cached_property
    def outcomes(self) -> pd.DataFrame:
        """Per run and model: the run-level outcome at the study's threshold (``per_run_<kind>.parquet``
        of each cell; ``model`` and ``cell`` columns)."""
        parts = []
        for cell in self.cell_ids:
            folder = self.store.dataset_dir(cell)
            for path in sorted(folder.glob("per_run_*.parquet")):
                parts.append(pd.read_parquet(path).assign(cell=cell))
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["model", "cell"])


def load_results(folder: str | Path) -> StudyResults:
    """The results of the study in ``folder``; a folder without ``manifest.json`` is a one-line
    :class:`~sightline.core.errors.DataError`."""
    return StudyResults(Path(folder))
