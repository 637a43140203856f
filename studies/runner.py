"""``sightline study run``: expand the sweep, simulate every chunk on an executor, train (cached),
stream-score every frame, evaluate each cell, write ``summary.csv`` and the report.

Phases: (1) every chunk of every dataset (cells and training sets) that is not on disk yet goes to the
executor; each finished chunk is written at once (frames, then runs). (2) Chunks are consolidated per
dataset and variant. (3) Models are trained as ``model.retrain`` says, cached in ``DIR/models`` by
the training data's fingerprint and the training config. (4) Each cell not yet evaluated is scored
and evaluated; ``cell.json`` marks it done. ``--resume`` skips whatever is already on disk.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as dt
import hashlib
import logging
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import pandas as pd

from sightline.core.outputs import check_output_dir
from sightline.core.tables import FRAMES_FILE, RUNS_FILE, SCORES_FILE, DataMeta
from sightline.core.writing import atomic_write_text
from sightline.studies import progress
from sightline.studies.executors import Executor, SimTask, executor_factory, make_executor, warm_models
from sightline.studies.phases import PhaseClock, live_session
from sightline.studies.progress import Reporter, Tracker
from sightline.studies.remote import FolderShare, Mounted
from sightline.studies.schema import (
    TRAIN_RUN_ID_BASE,
    Cell,
    CellConfig,
    ModelVariant,
    StudySpec,
    Twin,
    network_key,
)
from sightline.studies.storage import StudyDir

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Dataset:
    """A set of runs to simulate: an evaluation cell or a training set."""

    id: str
    network: str
    configs: Mapping[str, CellConfig]
    """Each perception variant's config (:class:`studies.schema.Twin`), ``main`` first."""
    run_ids: tuple[int, ...]
    perception: str

    @property
    def config(self) -> CellConfig:
        return self.configs[Twin.MAIN]

    @property
    def variants(self) -> tuple[str, ...]:
        return tuple(self.configs)


def plan_datasets(study: StudySpec, cells: list[Cell]) -> tuple[list[Dataset], dict[str, str]]:
    """(datasets to simulate, cell id -> training dataset id or "" for a loaded model)."""
    from sightline.cosim.perception import resolve_perception

    datasets: list[Dataset] = []
    train_of: dict[str, str] = {}
    train_ids = tuple(TRAIN_RUN_ID_BASE + j for j in range(study.base.model.train_runs))
    for cell in cells:
        cfg = cell.config
        datasets.append(
            Dataset(
                cell.id,
                cell.network,
                cell.variants,
                tuple(range(study.runs)),
                resolve_perception(cfg.perception),
            )
        )
        retrain = cfg.model.retrain
        if retrain == "none":
            train_of[cell.id] = ""
            continue
        if retrain == "per_network":
            base = study.base.training_config()
            tid = f"train_{network_key(cell.network)}"
            if all(d.id != tid for d in datasets):
                datasets.append(
                    Dataset(
                        tid, cell.network, {Twin.MAIN: base}, train_ids, resolve_perception(base.perception)
                    )
                )
        else:
            tid = f"train_{cell.id}"
            ids = tuple(TRAIN_RUN_ID_BASE + j for j in range(cfg.model.train_runs))
            tcfg = cfg.training_config()
            datasets.append(
                Dataset(tid, cell.network, {Twin.MAIN: tcfg}, ids, resolve_perception(tcfg.perception))
            )
        train_of[cell.id] = tid
    return datasets, train_of


def chunk_starts(ds: Dataset, chunk_runs: int) -> range:
    """Index in ``ds.run_ids`` where each of the dataset's chunks starts (chunk k holds ``chunk_runs``
    runs from there): the one split that the simulation tasks and the consolidation both follow."""
    return range(0, len(ds.run_ids), chunk_runs)


def chunk_tasks(study: StudySpec, ds: Dataset, chunk_runs: int) -> list[SimTask]:
    ids = ds.run_ids
    return [
        SimTask(ds.id, k, ds.network, ds.configs, study.seed, ids[lo : lo + chunk_runs], ds.perception)
        for k, lo in enumerate(chunk_starts(ds, chunk_runs))
    ]


def study_digest(study: StudySpec, chunk_runs: int) -> str:
    """What a study folder's runs depend on: the study and its chunk size (``--resume`` needs the same)."""
    return hashlib.sha256((study.digest() + f"/chunk{chunk_runs}").encode()).hexdigest()


def build_manifest(
    study: StudySpec, cells: list[Cell], datasets: list[Dataset], chunk_runs: int
) -> dict[str, Any]:
    """Resolved study, cells, seeds/run ids, perception, versions (SUMO included) and git revision."""
    from sightline.cosim.session import sumo_version
    from sightline.cosim.simulate_job import package_versions
    from sightline.studies.storage import git_revision

    versions: dict[str, Any] = dict(package_versions())
    try:
        versions["sumo"] = sumo_version()
    except Exception as exc:  # version lookup only; the study itself will report SUMO problems
        versions["sumo"] = f"unknown ({type(exc).__name__})"
    return {
        "study": study.model_dump(mode="json"),
        "study_digest": study_digest(study, chunk_runs),
        "chunk_runs": chunk_runs,
        "seed": study.seed,
        "cells": [{"id": c.id, "index": c.index, "network": c.network, "values": c.values} for c in cells],
        "sweep_keys": study.sweep.keys,
        "datasets": [
            {
                "id": d.id,
                "network": d.network,
                "runs": len(d.run_ids),
                "first_run_id": d.run_ids[0] if d.run_ids else 0,
                "variants": list(d.variants),
                "perception": d.perception,
            }
            for d in datasets
        ],
        "versions": versions,
        "git_revision": git_revision(),
        "started_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    }


def simulate_all(
    store: StudyDir,
    tasks: list[SimTask],
    executor: Executor,
    n_cells: int,
    total_runs: int,
    reporter: Reporter | None = None,
) -> tuple[int, int, dict[str, float]]:
    """Run the tasks not on disk yet on ``executor``; each chunk is written as it finishes (by the
    task itself where the executor shares this file system, else here); ``reporter`` shows runs
    (stored ones included), the cells whose runs are all simulated and the ETA. Returns the runs
    simulated (every perception variant of a run counts: a twin is a run of its own cell, sensed and
    written like one), the SUMO drives behind them (a run and its twins share one) and the tasks' CPU
    seconds by part (:data:`studies.executors.CPU_PARTS`; chunks written here count as writing)."""
    todo = [t for t in tasks if not store.chunk_done(t.dataset, tuple(t.configs), t.chunk)]
    if executor.shares_files:  # the workers write their chunks: no frame table crosses processes
        todo = [dataclasses.replace(t, out_root=str(store.root)) for t in todo]
    left: dict[str, int] = {}
    for t in todo:
        left[t.dataset] = left.get(t.dataset, 0) + 1
    cell_ids = {t.dataset for t in tasks if not t.dataset.startswith("train_")}
    done_runs = total_runs - sum(len(t.run_ids) for t in todo)
    cells_done = len(cell_ids - set(left)) + max(0, n_cells - len(cell_ids))  # evaluated cells: none to run
    index = {(t.dataset, t.chunk): i for i, t in enumerate(todo)}
    reporter = reporter or Reporter("off")
    weights = [len(t.run_ids) for t in todo]
    parts: dict[str, float] = {}
    with reporter.track("simulate", "runs", weights, "units", done_runs, total_runs) as bar:
        bar.note(f"cells {cells_done}/{n_cells} simulated")
        for task, result in executor.map(todo, then=warm_models):
            for name, cpu_s in getattr(result, "cpu_parts", {}).items():
                parts[name] = parts.get(name, 0.0) + cpu_s
            cpu0 = time.process_time()
            for variant, batch in result.items():
                store.write_chunk(task.dataset, variant, task.chunk, batch.run_rows(), batch.frame_rows())
            if result:
                parts["writing"] = parts.get("writing", 0.0) + time.process_time() - cpu0
            left[task.dataset] -= 1
            if left[task.dataset] == 0 and task.dataset in cell_ids:
                cells_done += 1
            bar.finish(index[(task.dataset, task.chunk)], f"cells {cells_done}/{n_cells} simulated")
    return sum(len(t.run_ids) * len(t.configs) for t in todo), sum(weights), parts


def dataset_meta(study: StudySpec, ds: Dataset, variant: str) -> DataMeta:
    """The ``meta.json`` (:class:`core.tables.DataMeta`) of a consolidated variant folder of ``ds``: its
    network, run count, seed, simulate config and frame period, as ``simulate`` writes them."""
    from sightline.cosim.networks import resolve_network
    from sightline.cosim.simulate_job import data_meta

    config = ds.configs[variant].simulate_config()
    return data_meta(
        resolve_network(ds.network), config, len(ds.run_ids), study.seed, ds.perception == "pipeline"
    )


def _validated(runs: pd.DataFrame, frames: pd.DataFrame, where: str, frame_dt_s: float) -> Any:
    from sightline.models.tables import validate_tables

    return validate_tables(runs, frames, where=where, frame_dt_s=frame_dt_s)


_TRAIN_DATA: dict[tuple[str, float], Any] = {}


def consolidate_step(root: str, study: StudySpec, ds: Dataset, meta: DataMeta | None = None) -> str:
    """One task: consolidate the training set ``ds``'s chunks into its folder (main variant), check the
    tables and return their :func:`models.tables.fingerprint` (the model cache's key), so the study's
    process never holds the training frames. ``meta``: the folder's ``meta.json`` as the study's
    process made it (:func:`dataset_meta`; None: made here, where the network's folder is)."""
    from sightline.models.pieces import stream_above_runs
    from sightline.models.streamed import data_fingerprint, folder_runs
    from sightline.models.tables import fingerprint

    store = StudyDir(Path(root))
    n_chunks = len(chunk_starts(ds, study.execution.chunk_runs))
    meta = meta or dataset_meta(study, ds, Twin.MAIN)
    if len(ds.run_ids) > stream_above_runs():  # chunk by chunk, never the whole set in memory
        store.consolidate_streamed(ds.id, Twin.MAIN, n_chunks, meta)
        folder = store.variant_dir(ds.id, Twin.MAIN)
        return data_fingerprint(folder, folder_runs(folder)[0])
    runs, frames = store.consolidate(ds.id, Twin.MAIN, n_chunks, meta)
    data = _validated(runs, frames, str(store.dataset_dir(ds.id)), meta.frame_dt_s)
    return fingerprint(data.runs, data.frames)


def _train_data(data_dir: str, mtime_ns: int) -> Any:
    """The consolidated training folder ``data_dir`` (:func:`models.tables.load_data_folder`), read
    once per process while its ``runs.parquet`` keeps ``mtime_ns``."""
    from sightline.models.tables import load_data_folder

    key = (data_dir, float(mtime_ns))
    if key not in _TRAIN_DATA:
        _TRAIN_DATA.clear()
        _TRAIN_DATA[key] = load_data_folder(data_dir)
    return _TRAIN_DATA[key]


_PREPARED: dict[tuple[str, float, str], Any] = {}


def _prepared(data_dir: str, mtime_ns: int, config: Any) -> Any:
    """The (tracks, windows) of the training folder ``data_dir`` under ``config.data``
    (:func:`models.evaluation.prepare`), built once per process and data config while the folder is
    :func:`_train_data`'s: every fold and final fit of every kind with the same data config shares
    them (a study's kinds do; its oracle and intent variants each have their own)."""
    from sightline.models.evaluation import prepare

    key = (data_dir, float(mtime_ns), config.data.model_dump_json())
    if key not in _PREPARED:
        if any(k[:2] != key[:2] for k in _PREPARED):
            _PREPARED.clear()
        _PREPARED[key] = prepare(_train_data(data_dir, mtime_ns), config)
    return _PREPARED[key]


def _epochs(config: Any) -> int:
    """The epochs a fit with ``config`` (a TrainConfig) runs at most: its progress units."""
    return int(config.train.epochs)


def _epoch_reporter(key: progress.Key | None, config: Any, what: str) -> Any:
    """The epoch callback of a fit (:func:`models.training.fit_net`'s ``progress``) that reports
    ``what`` and the epoch under ``key`` (:func:`studies.progress.emit`)."""

    def report(epoch: int, loss: float) -> None:
        progress.emit(key, epoch + 1, f"{what} epoch {epoch + 1}/{_epochs(config)}")

    return report


def train_step(data_dir: str, mtime_ns: int, config: Any, fold: int, key: progress.Key | None = None) -> Any:
    """One cross-validation task: fold ``fold`` (:func:`models.evaluation.cv_fold`) of the consolidated
    training folder ``data_dir`` (read by path, :func:`_train_data`). Every fit seeds itself, so the
    result is the same in any process and any order. ``config`` is the validated
    :class:`models.config.TrainConfig` (passed as the object, never re-validated); each epoch is
    reported under ``key``."""
    from sightline.models.evaluation import cv_fold

    what = f"{config.model.name} fold {fold + 1}/{config.eval.folds}"
    data, prepared = _train_data(data_dir, mtime_ns), _prepared(data_dir, mtime_ns, config)
    return cv_fold(data, config, fold, prepared, progress=_epoch_reporter(key, config, what))


def final_step(
    data_dir: str,
    mtime_ns: int,
    config: Any,
    cv: tuple[Any, list[Any]] | None,
    folder: str,
    dataset_id: str,
    variant: str = ModelVariant.PERCEIVED,
    key: progress.Key | None = None,
) -> str:
    """One final fit: train on ``data_dir`` with ``config`` (a TrainConfig;
    :func:`models.evaluation.fit_final`, which with ``eval.operating_point: held_out`` also chooses the
    model's threshold on the training runs the fit held out, with ``cv`` on the folds' test runs), attach the
    cross-validation (``cv``: the config the folds ran with and :func:`train_step`'s fold results,
    assembled by :func:`models.evaluation.assemble_cv`) and write the model folder
    (:func:`models.artifact.save_model_folder`) where the task runs: the study's process never loads
    the model. ``metrics.json`` records the training set (``trained_on``) and the training ``variant``
    (:class:`studies.schema.ModelVariant`), which the report reads back; each epoch is reported under
    ``key``. Returns ``folder``."""
    from sightline.models.artifact import save_model_folder
    from sightline.models.evaluation import assemble_cv, fit_final
    from sightline.models.pieces import stream_above_runs
    from sightline.models.streamed import fit_final_streamed, streams

    what = config.model.name if variant == ModelVariant.PERCEIVED else f"{config.model.name} {variant}"
    if cv is None and streams(config) and _run_count(data_dir) > stream_above_runs():  # from the tables
        model = fit_final_streamed(Path(data_dir), config, progress=_epoch_reporter(key, config, what))
        model.metrics["trained_on"] = dataset_id
        model.metrics["variant"] = ModelVariant(variant).value
        save_model_folder(model, None, folder)
        return folder
    data = _train_data(data_dir, mtime_ns)
    result = None if cv is None else assemble_cv(data, cv[0], cv[1])
    cv_per_run = None if result is None else result.per_run
    model = fit_final(
        data,
        config,
        progress=_epoch_reporter(key, config, what),
        cv_per_run=cv_per_run,
        prepared=_prepared(data_dir, mtime_ns, config),
    )
    if result is not None:
        model.metrics = result.to_json()
    model.metrics["trained_on"] = dataset_id
    model.metrics["variant"] = ModelVariant(variant).value
    save_model_folder(model, result, folder)
    return folder


def _run_count(data_dir: str) -> int:
    """The rows of ``data_dir/runs.parquet`` (its metadata; the table is not read)."""
    import pyarrow.parquet as pq

    return int(pq.ParquetFile(Path(data_dir) / RUNS_FILE).metadata.num_rows)


class TrainingSet(NamedTuple):
    """The consolidated training set a study's models are fitted on."""

    dataset_id: str
    data_dir: str
    """Its main variant's folder (``runs.parquet``, ``frames.parquet``)."""
    fingerprint: str
    """:func:`models.tables.fingerprint` of its tables: with the training config, the model cache's key."""


def train_all_cached(
    store: StudyDir,
    section: Any,
    train_set: TrainingSet,
    jobs: Sequence[tuple[str, str]],
    clock: PhaseClock,
    executor: Executor,
    reporter: Reporter | None = None,
    share: FolderShare | None = None,
) -> dict[tuple[str, str], Path]:
    """Train every ``(kind, variant)`` of ``jobs`` (:data:`studies.schema.MODEL_VARIANTS`) on
    ``train_set`` not cached in ``DIR/models`` yet (key: its fingerprint + the training config,
    :func:`_model_folder`): every cross-validation fold of every job as one batch of tasks on
    ``executor`` (phase cross-validate; with one worker they run here), then every final fit, which
    writes its model folder, as another (phase train); ``reporter`` shows folds and fits with their
    epochs. ``share``: where the executor's nodes do not share the study folder, the calls are staged
    through it (the training folder is sent once to all). Returns each job's model folder."""
    reporter = reporter or Reporter("off")
    out, todo = _cached_models(store, section, train_set.fingerprint, jobs)
    if not todo:
        return out
    dataset_id, data_dir = train_set.dataset_id, train_set.data_dir
    at = _path_arg(share)
    reads = None if share is None else [share.folder(Path(data_dir), recursive=False)]
    n_folds = section.cv_folds if section.cv_folds > 0 else 0
    mtime = (Path(data_dir) / RUNS_FILE).stat().st_mtime_ns
    names = ", ".join(k if v == ModelVariant.PERCEIVED else f"{k} {v}" for k, v, _, _ in todo)
    cv_cfgs = [
        cfg.model_copy(update={"eval": cfg.eval.model_copy(update={"folds": n_folds})})
        for _, _, cfg, _ in todo
    ]
    folds: list[Any] = []
    if n_folds:
        with clock.phase("cross-validate", f"{names} on {dataset_id}: {len(todo) * n_folds} folds"):
            pairs = [(c, k) for c in cv_cfgs for k in range(n_folds)]
            with reporter.track("cross-validate", "folds", [_epochs(c) for c, _ in pairs]) as bar:
                items = [(at(data_dir), mtime, c, k, bar.key(i)) for i, (c, k) in enumerate(pairs)]
                folds = _run_phase(executor, clock, "cross-validate", train_step, items, bar, share, reads)
    epochs = [_epochs(cfg) for _, _, cfg, _ in todo]
    with clock.phase("train", f"{names} on {dataset_id}"), reporter.track("train", "models", epochs) as bar:
        finals = [
            (
                at(data_dir),
                mtime,
                cfg,
                (cv_cfgs[i], folds[i * n_folds : (i + 1) * n_folds]) if n_folds else None,
                at(folder),
                dataset_id,
                variant,
                bar.key(i),
            )
            for i, (_, variant, cfg, folder) in enumerate(todo)
        ]
        _run_phase(executor, clock, "train", final_step, finals, bar, share, reads)
    out.update({(kind, variant): folder for kind, variant, _, folder in todo})
    return out


def _cached_models(
    store: StudyDir, section: Any, data_fp: str, jobs: Sequence[tuple[str, str]]
) -> tuple[dict[tuple[str, str], Path], list[tuple[str, str, Any, Path]]]:
    """Split ``jobs`` into those whose model folder (:func:`_model_folder`) is complete, as
    ``{(kind, variant): folder}``, and those still to train, as ``(kind, variant, train config,
    folder)`` in the order of ``jobs``."""
    cached: dict[tuple[str, str], Path] = {}
    todo = []
    for kind, variant in jobs:
        cfg = section.train_config(kind, variant)
        folder = _model_folder(store, kind, variant, data_fp, cfg)
        if (folder / "meta.json").is_file():  # the model folder's own (models.artifact.FILES)
            cached[(kind, variant)] = folder
        else:
            todo.append((kind, variant, cfg, folder))
    return cached, todo


def _path_arg(share: FolderShare | None) -> Any:
    """How a call names a path in the study folder: as a string where the executor shares this file
    system, else as :meth:`studies.remote.FolderShare.staged` marks it."""
    return str if share is None else share.staged


def _calls(
    executor: Executor,
    share: FolderShare | None,
    fn: Any,
    items: Sequence[tuple[Any, ...]],
    reads: Sequence[Sequence[Mounted]] | None = None,
    on_done: Any = None,
) -> list[Any]:
    """``fn(*args)`` for every ``args`` of ``items`` on ``executor``, in order: by path, or staged
    through ``share``, call ``i`` given the folders ``reads[i]``."""
    if share is None:
        return executor.run_calls(fn, items, on_done=on_done)
    assert reads is not None  # the callers stage a call's folders with its arguments
    return share.run_calls(fn, items, reads, on_done=on_done)


def _run_phase(
    executor: Executor,
    clock: PhaseClock,
    phase: str,
    fn: Any,
    items: list[tuple[Any, ...]],
    bar: Tracker | None = None,
    share: FolderShare | None = None,
    reads: Sequence[Mounted] | None = None,
) -> list[Any]:
    """``fn(*args)`` for every ``args`` of ``items`` on ``executor`` (:func:`_calls`, each call given
    the folders ``reads``), in order; the tasks' CPU seconds go to ``phase`` of ``clock``; each
    finished task counts on ``bar``."""
    per_call = None if reads is None else [reads] * len(items)
    done = _calls(executor, share, fn, items, per_call, bar.finish if bar is not None else None)
    clock.add_cpu(phase, executor.take_cpu_s())
    clock.add_work(phase, len(items), {"cross-validate": "folds", "train": "models"}.get(phase, "tasks"))
    return done


OPERATING_KEYS = ("operating_rule", "target_detection", "cost_ratio", "false_alarm_on")
"""Training-config keys (``eval``) that enter a model folder's key only when set away from their
default, so the model folders cached before they existed keep their keys."""

LATER_TRAIN_KEYS = ("batching",)
"""The same for ``train`` keys."""


def _model_folder(store: StudyDir, kind: str, variant: str, data_fp: str, cfg: Any) -> Path:
    """``DIR/models/<kind>[-<variant>]-<key>`` (no variant part for ``perceived``): key = the data's
    fingerprint + the training config (:data:`OPERATING_KEYS` and :data:`LATER_TRAIN_KEYS` only where
    set)."""
    exclude = {
        section: {k for k in keys if getattr(part, k) == type(part).model_fields[k].default}
        for section, part, keys in (
            ("eval", cfg.eval, OPERATING_KEYS),
            ("train", cfg.train, LATER_TRAIN_KEYS),
        )
    }
    key = hashlib.sha256((data_fp + cfg.model_dump_json(exclude=exclude)).encode()).hexdigest()[:16]
    tag = "" if variant == ModelVariant.PERCEIVED else f"-{variant}"
    return store.root / "models" / f"{kind}{tag}-{key}"


def evaluate_cell(
    store: StudyDir,
    study: StudySpec,
    cell: Cell,
    ds: Dataset,
    models: dict[str, tuple[Any, Path]],
    clock: PhaseClock | None = None,
    scored: Any = None,
    metas: dict[str, DataMeta] | None = None,
) -> dict[str, Any]:
    """Score every variant with every model (streaming), compute the cell's metrics, write cell.json.
    ``scored(note)`` (if given) after each variant scored with a model: the cell's progress.
    ``metas``: each variant's ``meta.json`` as the study's process made it (None: made here).

    In order: consolidate each variant's chunks (phase consolidate), count the main variant's runs
    (:func:`_run_counts`) and sensing shares (:func:`_sensing_shares`), then per model score every
    variant and write its tables (:func:`_score_model`) and, with twins, the warning time lost
    (:func:`_warning_time_lost`). ``cell.json`` is written last, so a cell that has one is complete."""
    from sightline.models.pieces import stream_above_runs

    n_chunks = len(chunk_starts(ds, study.execution.chunk_runs))
    result: dict[str, Any] = {"id": cell.id, "network": cell.network, "values": cell.values, "models": {}}
    clock = clock or PhaseClock()
    metas = metas or {v: dataset_meta(study, ds, v) for v in ds.variants}
    if len(ds.run_ids) > stream_above_runs():
        result.update(_evaluate_streamed(store, study, cell.id, ds, n_chunks, models, clock, scored, metas))
        store.write_cell(cell.id, result)
        return result
    with clock.phase("consolidate", cell.id):
        tables = {v: store.consolidate(cell.id, v, n_chunks, metas[v]) for v in ds.variants}
    data = _CellTables(store, cell.id, tables, metas)
    result.update(_run_counts(tables[Twin.MAIN][0]))
    result["sensing"] = _sensing_shares(tables, study.evaluation.bootstrap, study.seed)
    for kind, (model, folder) in models.items():
        result["models"][kind], per_variant = _score_model(data, study, kind, model, folder, clock, scored)
        if Twin.REFERENCE in per_variant:
            result["models"][kind]["wtl"] = _warning_time_lost(per_variant)
    store.write_cell(cell.id, result)
    return result


def _evaluate_streamed(
    store: StudyDir,
    study: StudySpec,
    cell_id: str,
    ds: Dataset,
    n_chunks: int,
    models: dict[str, tuple[Any, Path]],
    clock: PhaseClock,
    scored: Any,
    metas: dict[str, DataMeta],
) -> dict[str, Any]:
    """:func:`evaluate_cell`'s result but ``id``/``network``/``values`` for a cell of more runs than
    :func:`models.streamed.stream_above_runs`, one piece of runs at a time: each variant consolidated
    chunk by chunk (:meth:`StudyDir.consolidate_streamed`) with its sensing counts and V2V channel rows
    taken per chunk, then per model the variant's pieces (:func:`models.streamed.run_pieces`) scored,
    their scores appended to ``scores.parquet`` and their prefix samples and per-run rows kept (the
    per-run tables, and one row per supervised prefix: run id, label, probability). The metrics come
    from those as in memory (:func:`studies.evaluate.cell_metrics_of`); only the scores differ, by the
    float rounding of batching a piece's tracks rather than the cell's. ``scores.parquet`` holds this
    evaluation's models only."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from sightline.core.writing import atomic_path
    from sightline.cosim.storage import write_parquet
    from sightline.models.streamed import run_pieces
    from sightline.studies.evaluate import (
        RELIABILITY_FILE,
        add_counts,
        cell_metrics_of,
        channel_runs,
        channel_stats_of,
        prefix_samples,
        run_table,
        status_counts,
        status_shares_of,
        stream_scores,
    )

    runs_of: dict[str, pd.DataFrame] = {}
    counts: dict[str, dict[str, dict[str, int]]] = {}
    channel: list[pd.DataFrame] = []
    with clock.phase("consolidate", cell_id):
        for v in ds.variants:
            counts[v] = {}

            def each(runs: pd.DataFrame, frames: pd.DataFrame, v: str = v) -> None:
                add_counts(counts[v], status_counts(runs, frames))
                if v == Twin.MAIN:
                    channel.append(channel_runs(runs, frames))

            runs_of[v] = store.consolidate_streamed(cell_id, v, n_chunks, metas[v], each)
    out: dict[str, Any] = {**_run_counts(runs_of[Twin.MAIN]), "models": {}}
    shares = {
        key: value
        for v in ds.variants
        if v in (Twin.MAIN, Twin.EGO_ONLY)
        for key, value in status_shares_of(counts[v], "" if v == Twin.MAIN else f"{v}_").items()
    }
    per_run_channel = pd.concat([c for c in channel if len(c)] or channel[:1], ignore_index=True)
    has_channel = _has_channel_columns(store.variant_dir(cell_id, Twin.MAIN))
    sensing = channel_stats_of(per_run_channel, study.evaluation.bootstrap, study.seed) if has_channel else {}
    out["sensing"] = {**shares, **sensing}
    writers: dict[str, Any] = {}
    with contextlib.ExitStack() as stack:
        for kind, (model, folder) in models.items():
            cfg = model.config
            thr = study.evaluation.threshold or model.threshold
            per_variant: dict[str, pd.DataFrame] = {}
            for v in ds.variants:
                vdir = store.variant_dir(cell_id, v)
                samples, per_run = [], []
                with clock.phase("score", f"{kind} on {cell_id}/{v}"):
                    for piece in run_pieces(vdir, runs_of[v], metas[v].frame_dt_s):
                        scores = stream_scores(model, piece.frames)
                        scores.insert(0, "model", kind)
                        table = pa.Table.from_pandas(scores, preserve_index=False).replace_schema_metadata(
                            None
                        )
                        if v not in writers:
                            tmp = stack.enter_context(atomic_path(vdir / SCORES_FILE))
                            writers[v] = stack.enter_context(pq.ParquetWriter(tmp, table.schema))
                        writers[v].write_table(table.cast(writers[v].schema))
                        if v == Twin.MAIN:
                            samples.append(prefix_samples(piece, scores, cfg))
                        per_run.append(run_table(piece, scores, cfg, thr))
                if scored is not None:
                    scored(f"{kind} scored {cell_id}/{v}")
                per_variant[v] = pd.concat(per_run, ignore_index=True)
                if v == Twin.MAIN:
                    metrics, _, reliability = cell_metrics_of(
                        pd.concat(samples, ignore_index=True),
                        per_variant[v],
                        thr,
                        study.evaluation.bootstrap,
                        study.seed,
                    )
                    atomic_write_text(
                        vdir / RELIABILITY_FILE.format(kind=kind), reliability.to_csv(index=False)
                    )
                    out["models"][kind] = {
                        "metrics": metrics,
                        "model_folder": shown_folder(folder, store.root),
                    }
            for v, table in per_variant.items():
                write_parquet(
                    table.assign(model=kind, threshold=float(thr)),
                    store.variant_dir(cell_id, v) / f"per_run_{kind}.parquet",
                )
            if Twin.REFERENCE in per_variant:
                out["models"][kind]["wtl"] = _warning_time_lost(per_variant)
    return out


def _has_channel_columns(folder: Path) -> bool:
    """Whether ``folder/frames.parquet`` has the V2V channel's columns (:func:`studies.evaluate.channel_stats`
    gives no keys without them)."""
    import pyarrow.parquet as pq

    from sightline.studies.evaluate import CHANNEL_FRAME_COLUMNS

    return set(CHANNEL_FRAME_COLUMNS) <= set(pq.read_schema(folder / FRAMES_FILE).names)


@dataclass(frozen=True)
class _CellTables:
    """One cell's consolidated tables, ``(runs, frames)`` per variant in the dataset's variant order,
    with each variant's :class:`core.tables.DataMeta` (its frame period) and the study folder they live
    in: what :func:`_score_model` reads for every model."""

    store: StudyDir
    cell_id: str
    tables: dict[str, tuple[pd.DataFrame, pd.DataFrame]]
    metas: dict[str, DataMeta]

    def variant_dir(self, variant: str) -> Path:
        return self.store.variant_dir(self.cell_id, variant)


def _run_counts(runs_main: pd.DataFrame) -> dict[str, Any]:
    """cell.json's run counts from the main variant's runs table: ``runs``, ``runs_ok``,
    ``runs_failed``, the ``collision_share`` of the ok runs (NaN without any) and their ``kinds``
    (run kind -> count)."""
    ok = runs_main[runs_main["status"] == "ok"]
    return {
        "runs": len(runs_main),
        "runs_ok": len(ok),
        "runs_failed": int(len(runs_main) - len(ok)),
        "collision_share": float(ok["collision"].mean()) if len(ok) else float("nan"),
        "kinds": {k: int(v) for k, v in ok["kind"].value_counts().items()} if len(ok) else {},
    }


def _sensing_shares(
    tables: dict[str, tuple[pd.DataFrame, pd.DataFrame]], n_boot: int, seed: int
) -> dict[str, Any]:
    """cell.json's ``sensing``: the sensor status shares (:func:`studies.evaluate.status_shares`, model
    independent) of the main variant, then of the ego-only twin with its keys prefixed ``ego_only_``,
    then the main variant's V2V channel (:func:`studies.evaluate.channel_stats`, ``n_boot`` resamples
    seeded by ``seed``)."""
    from sightline.studies.evaluate import channel_stats, status_shares

    shares = {
        key: value
        for variant in tables
        if variant in (Twin.MAIN, Twin.EGO_ONLY)
        for key, value in status_shares(
            *tables[variant], prefix="" if variant == Twin.MAIN else f"{variant}_"
        ).items()
    }
    return {**shares, **channel_stats(*tables[Twin.MAIN], n_boot, seed)}


def _score_model(
    data: _CellTables,
    study: StudySpec,
    kind: str,
    model: Any,
    folder: Path,
    clock: PhaseClock,
    scored: Any = None,
) -> tuple[dict[str, Any], dict[str, pd.DataFrame]]:
    """Score every variant of a cell with one model (``kind``, loaded from ``folder``): stream the
    scores (phase score) into the variant's ``scores.parquet``, build each variant's per-run table and
    write it as ``per_run_<kind>.parquet``. On the main variant also compute the cell's metrics with
    bootstrap CIs (:func:`studies.evaluate.cell_metrics`).

    Returns cell.json's entry for the model (``metrics``, ``model_folder``) and the per-run tables by
    variant, which the warning time lost compares."""
    from sightline.cosim.storage import write_parquet
    from sightline.studies.evaluate import RELIABILITY_FILE, cell_metrics, run_table, stream_scores

    cfg = model.config
    thr = study.evaluation.threshold or model.threshold
    entry: dict[str, Any] = {}
    per_variant: dict[str, pd.DataFrame] = {}
    for variant, (runs, frames) in data.tables.items():
        where = str(data.variant_dir(variant))
        validated = _validated(runs, frames, where, data.metas[variant].frame_dt_s)
        with clock.phase("score", f"{kind} on {data.cell_id}/{variant}"):
            scores = stream_scores(model, validated.frames)
        if scored is not None:
            scored(f"{kind} scored {data.cell_id}/{variant}")
        scores.insert(0, "model", kind)
        _append_scores(data.variant_dir(variant) / SCORES_FILE, scores, kind)
        if variant == Twin.MAIN:
            metrics, per_run, reliability = cell_metrics(
                validated, scores, cfg, thr, study.evaluation.bootstrap, study.seed
            )
            atomic_write_text(
                data.variant_dir(variant) / RELIABILITY_FILE.format(kind=kind),
                reliability.to_csv(index=False),
            )
            per_variant[Twin.MAIN] = per_run
            entry = {"metrics": metrics, "model_folder": shown_folder(folder, data.store.root)}
        else:
            per_variant[variant] = run_table(validated, scores, cfg, thr)
    for variant, per_run in per_variant.items():
        write_parquet(
            per_run.assign(model=kind, threshold=float(thr)),
            data.variant_dir(variant) / f"per_run_{kind}.parquet",
        )
    return entry, per_variant


def _warning_time_lost(per_variant: dict[str, pd.DataFrame]) -> Any:
    """The model's warning time lost (:func:`models.metrics.warning_time_summary`) from its per-run
        tables (the sides :func:`studies.runs_table.wtl_sides` picks), named by
        :func:`studies.runs_table.own_wtl`: ``wtl_s`` the cell's own loss to the buildings,
    ``wtl_ego_only_s`` the ego-only twin's, ``recovered_s`` the warning V2V recovers."""
    from sightline.models.metrics import warning_time_summary
    from sightline.studies.runs_table import own_wtl, wtl_sides

    sides = wtl_sides(per_variant)
    if sides is None:
        return {}
    wtl, _ = warning_time_summary(*sides)
    return own_wtl(wtl, has_v2v=sides[2] is not None)


def shown_folder(folder: Path, root: Path) -> str:
    """A model folder as ``cell.json`` records it: relative to the study folder ``root`` if inside it."""
    return str(folder.relative_to(root) if folder.is_relative_to(root) else folder)


def evaluate_step(
    root: str,
    study: StudySpec,
    cell: Cell,
    ds: Dataset,
    model_folders: dict[str, str],
    key: progress.Key | None = None,
    metas: dict[str, DataMeta] | None = None,
    shown: dict[str, str] | None = None,
) -> tuple[dict[str, list[float]], int]:
    """One evaluation task: consolidate the cell's chunks, score every variant with every model (read
    from its folder) on one torch thread, compute the metrics and write the cell's files, ``cell.json``
    last (:func:`evaluate_cell`); each variant scored is reported under ``key``. ``metas``: the
    variants' ``meta.json`` (:func:`evaluate_cell`); ``shown``: each model folder as ``cell.json``
    records it (:func:`shown_folder`) where the task reads a copy. Returns this task's phase totals
    (:attr:`studies.phases.PhaseClock.totals`) and the pid of the process that ran it."""
    from sightline.models.artifact import load_model
    from sightline.models.training import torch_threads

    shown = shown or {}
    models = {
        kind: (load_model(Path(folder)), Path(shown.get(kind, folder)))
        for kind, folder in model_folders.items()
    }
    clock = PhaseClock()
    count = [0]

    def scored(note: str) -> None:
        count[0] += 1
        progress.emit(key, count[0], note)

    with torch_threads(1), clock.phase("evaluate"):
        evaluate_cell(StudyDir(Path(root)), study, cell, ds, models, clock, scored, metas)
    return clock.totals, os.getpid()


def _append_scores(path: Path, scores: pd.DataFrame, kind: str) -> None:
    """Keep one ``scores.parquet`` per variant holding every model's rows (``model`` column)."""
    from sightline.cosim.storage import write_parquet

    if path.is_file():
        old = pd.read_parquet(path)
        scores = pd.concat([old[old["model"] != kind], scores], ignore_index=True)
    write_parquet(scores, path)


def summary_frame(study: StudySpec, results: list[dict[str, Any]], kinds: tuple[str, ...]) -> pd.DataFrame:
    """One row per cell: sweep values, counts, collision share, primary-model metrics with CI bounds,
    WTL; other models' metrics prefixed by their kind; then the sensing status shares (cell.json's
    ``sensing``: ``cam_share_*``, ``lidar_share_*``, ``ego_only_*``, the V2V channel's ``v2v_*``) where
    the frames have them."""
    rows = []
    for res in results:
        row: dict[str, Any] = {"cell": res["id"], "network": res["network"]}
        row.update(res["values"])
        row.update(
            {
                "runs": res["runs"],
                "runs_ok": res["runs_ok"],
                "runs_failed": res["runs_failed"],
                "collision_share": res["collision_share"],
            }
        )
        for i, kind in enumerate(kinds):
            m = res["models"].get(kind, {})
            prefix = "" if i == 0 else f"{kind}_"
            for key, value in {**m.get("metrics", {}), **m.get("wtl", {})}.items():
                row[prefix + key] = value
        row["model"] = kinds[0]
        row.update(res.get("sensing", {}))  # cam_share_*, lidar_share_*, v2v_* (absent without the columns)
        rows.append(row)
    return pd.DataFrame(rows)


def check_cell_networks(cells: Sequence[Cell]) -> dict[Any, Any]:
    """Every cell's network has lane-path pairs of the encounter kinds the cell asks for
    (:func:`cosim.runner.check_encounters`): one clear error before anything is simulated. Returns
    the pairs derived (:func:`cosim.runner.derived_pairs`), for the local workers."""
    from sightline.cosim.networks import load_network, resolve_network
    from sightline.cosim.runner import check_encounters, derived_pairs, network_pairs

    networks: dict[str, Any] = {}
    for cell in cells:
        src = resolve_network(cell.network)
        if cell.network not in networks:
            networks[cell.network] = load_network(src)
        pairs = network_pairs(networks[cell.network], cell.config.scenario.vehicle.width_m)
        check_encounters(src, pairs, cell.config.scenario.encounters)
    return derived_pairs()


def study_source(file: str | Path) -> str:
    """What the manifest records as a study's ``source``: a study file's absolute path, a shipped
    study's name (``quickstart``) as given; the folder's refusals suggest commands with it."""
    path = Path(file)
    return str(path.resolve()) if path.is_file() else str(file)


def check_chunks(store: StudyDir, study: StudySpec, datasets: list[Dataset]) -> None:
    """What ``--resume`` continues from: every chunk on disk that a dataset still to consolidate counts
    as done must be what this study wrote (:meth:`StudyDir.read_chunk`: readable, its key columns typed,
    its own runs); a truncated or foreign chunk is a one-line :class:`DataError` naming it, before any
    worker starts."""
    size = study.execution.chunk_runs
    for ds in datasets:
        if store.cell_done(ds.id):
            continue
        for k, lo in enumerate(chunk_starts(ds, size)):
            for variant in ds.variants:
                if store.chunk_paths(ds.id, variant, k)[1].is_file():
                    store.read_chunk(ds.id, variant, k, ds.run_ids[lo : lo + size])


def run_study(
    study: StudySpec,
    out: Path | None = None,
    executor: str | None = None,
    workers: int | None = None,
    address: str | None = None,
    resume: bool = False,
    report: bool = True,
    show_progress: bool = True,
    *,
    force: bool = False,
    source: str | None = None,
    started: float | None = None,
) -> Path:
    """Run a study end to end; returns the study folder. Command-line values override ``execution``.

    Every check of the input (study, executor name, output folder, networks) comes before any worker
    starts. One executor then serves every phase (simulation chunks, folds, final fits, cell
    evaluations); its workers start, and import what they need, while this process writes the
    manifest. ``resume`` continues the study in ``out`` (one already finished raises
    :class:`studies.storage.StudyFinished` and writes nothing); ``force`` first removes the study
    folder's contents and runs it anew. ``source``: the study file as the user named it (the
    refusals suggest commands with it; the manifest records :func:`study_source`). ``started``: when
    the session began (``time.perf_counter``; default now), the origin of the wall time the
    manifest and the report's time table give. ``show_progress``: a bar on a terminal, lines
    otherwise (:mod:`studies.progress`)."""
    from sightline.core.errors import ConfigError

    started = time.perf_counter() if started is None else started
    if force and resume:
        raise ConfigError(
            "--force and --resume: choose one (--resume continues the study in --out, --force starts "
            "it again)"
        )
    from sightline.models.pieces import stream_above_runs

    stream_above_runs()  # a bad SIGHTLINE_STREAM_ABOVE_RUNS is refused before any work
    ex = study.execution
    executor = executor or ex.executor
    workers = workers or ex.workers
    address = address if address is not None else ex.address
    root = out or Path("studies_out") / study.name
    check_output_dir(root, force, keep_files=True)  # a file, a symlink, an unwritable place: refused here
    store = StudyDir(root)
    store.check_lock(force)
    # the folder's refusals first, before the networks load (checked again once the folder is locked)
    store.check(
        {"study": {"name": study.name}, "study_digest": study_digest(study, ex.chunk_runs)},
        resume,
        force,
        source,
    )
    cells = list(study.cells)
    datasets, train_of = plan_datasets(study, cells)
    executor_factory(executor)  # an unknown name fails here, before anything is simulated
    manifest = build_manifest(study, cells, datasets, ex.chunk_runs)
    if source is not None:
        manifest["source"] = study_source(source)
    pairs = check_cell_networks(cells)
    with store.locked(force):  # one writer per study folder
        manifest = store.check(manifest, resume, force, source)  # the refusals, before any worker starts
        if force:
            store.clear()
        elif resume:
            check_chunks(store, study, datasets)
        pool = make_executor(executor, workers, address, ex.retries)
        reporter = Reporter(progress.choose_mode(show_progress))
        try:
            with progress.listening(reporter):
                pool.warm(pairs)
                manifest["session_id"] = f"{os.getpid()}-{time.time_ns()}"
                store.write_manifest(manifest)
                clock = PhaseClock(reporter.message, started=started)
                _session(store, study, cells, datasets, train_of, pool, executor, clock, reporter, report)
            pool.close()
        except BaseException:
            pool.close(abort=True)  # Ctrl-C, SIGTERM or an error: stop the workers now
            raise
        finally:
            reporter.close()
    return root


def _session(
    store: StudyDir,
    study: StudySpec,
    cells: list[Cell],
    datasets: list[Dataset],
    train_of: dict[str, str],
    pool: Executor,
    executor: str,
    clock: PhaseClock,
    reporter: Reporter,
    report: bool,
) -> None:
    """The phases, the summary, the report and the manifest's record of the session: its phase times
    and wall time (:meth:`PhaseClock.snapshot`), as the report's time table shows them
    (:func:`studies.phases.live_session`), then ``finished_utc``, which marks the study finished."""
    from sightline.cosim.storage import write_json

    results = _run_phases(store, study, cells, datasets, train_of, pool, executor, clock, reporter)
    store.write_summary(summary_frame(study, results, study.base.model.kinds))
    manifest = store.read_manifest()
    manifest.update(clock.snapshot())
    write_json(manifest, store.manifest_path)
    shown = None
    if report:
        from sightline.studies.report import write_report

        def now() -> dict[str, Any]:
            return clock.snapshot({"report": pool.peek_cpu_s()})

        with clock.phase("report"), live_session(manifest["session_id"], now) as rendered:
            write_report(store.root, pool if pool.shares_files else None)  # figures as tasks
            shown = rendered()
        clock.add_cpu("report", pool.take_cpu_s())
    manifest.update(shown or clock.snapshot())
    manifest["finished_utc"] = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    write_json(manifest, store.manifest_path)


def _run_phases(
    store: StudyDir,
    study: StudySpec,
    cells: list[Cell],
    datasets: list[Dataset],
    train_of: dict[str, str],
    pool: Executor,
    executor: str,
    clock: PhaseClock,
    reporter: Reporter,
) -> list[dict[str, Any]]:
    """Simulate what is not on disk, train (cached), evaluate the cells not done, all on ``pool``
    (the executor named ``executor``), each phase shown by ``reporter``; returns every cell's stored
    result, in cell order."""
    ex = study.execution
    pending = [d for d in datasets if not (d.id in train_of and store.cell_done(d.id))]
    needed_train = {train_of[c.id] for c in cells if not store.cell_done(c.id)}
    pending = [d for d in pending if not d.id.startswith("train_") or d.id in needed_train]
    tasks = [t for d in pending for t in chunk_tasks(study, d, ex.chunk_runs)]
    total_runs = sum(len(t.run_ids) for t in tasks)
    with clock.phase("simulate", f"{total_runs} runs in {len(tasks)} chunks on {executor}"):
        simulated, drives, cpu_parts = simulate_all(store, tasks, pool, len(cells), total_runs, reporter)
    clock.add_cpu("simulate", pool.take_cpu_s())
    clock.add_work("simulate", simulated, "runs", cpu_parts, drives)
    by_id = {d.id: d for d in datasets}
    given = [c.config.model.path for c in cells if c.config.model.path is not None]
    share = None if pool.shares_files else FolderShare(store.root, pool, outside=given)
    trained: dict[str, dict[str, Path]] = {}
    todo: list[tuple[Cell, str]] = []
    for cell in cells:
        if store.cell_done(cell.id):
            continue
        tid = train_of[cell.id]
        key = f"{tid}/{cell.config.model.model_dump_json()}"
        if key not in trained:
            trained[key] = _models_for(store, study, cell, by_id.get(tid), clock, pool, reporter, share)
        todo.append((cell, key))
    at = _path_arg(share)
    calls = [
        (at(store.root), study, cell, by_id[cell.id], {k: at(f) for k, f in trained[key].items()})
        for cell, key in todo
    ]
    if calls:
        weights = [len(c[4]) * len(c[3].variants) for c in calls]  # one unit per variant scored
        with (
            clock.batch("evaluate", f"{len(calls)} cells") as batch,
            reporter.track("evaluate", "cells", weights) as bar,
        ):
            keyed = [
                (*c, bar.key(i), *_staged_extras(share, study, c[3], trained[key], store.root))
                for i, (c, (_, key)) in enumerate(zip(calls, todo, strict=True))
            ]
            reads = None
            if share is not None:
                reads = [
                    [share.folder(store.dataset_dir(cell.id), keep=False)]
                    + [share.folder(f) for f in trained[key].values()]
                    for cell, key in todo
                ]
            batch.extend(_calls(pool, share, evaluate_step, keyed, reads, on_done=bar.finish))
        pool.take_cpu_s()  # counted per phase by the batch
        clock.add_work("evaluate", len(calls), "cells")
    return [store.read_cell(cell.id) for cell in cells]  # the stored form: a resumed summary is identical


def _staged_extras(
    share: FolderShare | None, study: StudySpec, ds: Dataset, folders: dict[str, Path], root: Path
) -> tuple[Any, ...]:
    """An evaluation call's last arguments where it is staged: the variants' ``meta.json`` (made here,
    where the network's folder is) and the model folders as ``cell.json`` records them."""
    if share is None:
        return ()
    metas = {v: dataset_meta(study, ds, v) for v in ds.variants}
    return metas, {kind: shown_folder(Path(f), root) for kind, f in folders.items()}


def check_model_step(folder: str) -> str:
    """One task: load the model folder ``folder`` (:func:`models.artifact.load_model`) and return its
    kind, so that a broken folder fails with its one-line error in a worker, not in the study's
    process (which then never loads torch)."""
    from sightline.models.artifact import load_model

    return str(load_model(folder).config.model.name)


def _models_for(
    store: StudyDir,
    study: StudySpec,
    cell: Cell,
    ds: Dataset | None,
    clock: PhaseClock,
    executor: Executor,
    reporter: Reporter | None = None,
    share: FolderShare | None = None,
) -> dict[str, Path]:
    """Each model kind's folder for ``cell``: trained on ``ds`` (cached, :func:`train_all_cached`) or,
    without a training set (``retrain: none``), the given model, loaded once by a task
    (:func:`check_model_step`) so that a broken folder fails with its one-line error before any cell
    is scored. ``share``: stage the calls through it (:func:`_calls`)."""
    section = cell.config.model
    at = _path_arg(share)
    if ds is None:
        assert section.path is not None  # guaranteed by the schema (retrain: none needs a path)
        reads = None if share is None else [[share.folder(section.path)]]
        _calls(executor, share, check_model_step, [(at(section.path),)], reads)
        clock.add_cpu("evaluate", executor.take_cpu_s())
        return {section.kinds[0]: section.path}
    with clock.phase("consolidate", ds.id):
        args: tuple[Any, ...] = (at(store.root), study, ds)
        reads = None
        if share is not None:  # the folder's meta.json is made here, where the network's folder is
            args += (dataset_meta(study, ds, Twin.MAIN),)
            reads = [[share.folder(store.dataset_dir(ds.id) / "chunks", keep=False)]]
        fp = _calls(executor, share, consolidate_step, [args], reads)[0]
        clock.add_cpu("consolidate", executor.take_cpu_s())
    # the oracle and intent rows are Table I only (cv_table.csv): cells are scored with the perceiving models
    jobs = [(kind, variant) for variant in section.variants() for kind in section.kinds]
    folder = str(store.variant_dir(ds.id, Twin.MAIN))
    train_set = TrainingSet(ds.id, folder, fp)
    done = train_all_cached(store, section, train_set, jobs, clock, executor, reporter, share)
    return {kind: done[(kind, ModelVariant.PERCEIVED)] for kind in section.kinds}
