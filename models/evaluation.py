"""K-fold cross-validation (grouped by run, stratified by collision) and evaluation of a trained model.

Per fold: the normaliser and model are fitted on the training runs only; prefix-level metrics use the
test runs' windows (every prefix t >= min_prefix, as in Table I), run-level metrics use the test runs'
whole tracks scored from their first frame (see :mod:`models.metrics`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from sightline.models.config import TrainConfig
from sightline.models.dataset import TrackSet, build_tracks, make_windows, split_folds, validation_split
from sightline.models.errors import ModelsError
from sightline.models.metrics import (
    WTL_COLUMNS,
    anticipation_metrics,
    choose_threshold,
    mean_ci,
    operating_rates,
    prefix_metrics,
    reliability_bins,
    run_curves,
    run_level,
    run_scores,
    run_summary,
    tta_false_alarm_curve,
    warning_time_summary,
    with_near_miss,
)
from sightline.models.nets import CausalNet
from sightline.models.scoring import predict_windows, score_tracks
from sightline.models.tables import DataFolder, validate_tables
from sightline.models.training import TrainedModel, fit_on_tracks, held_out_share, train_model

METRICS = (
    ("precision", "Precision"),
    ("recall", "Recall"),
    ("f1", "F1-Score"),
    ("auc", "AUC"),
    ("tta_mean_s", "TTA (s)"),
    ("detection_rate", "Detection rate"),
    ("false_alarm_rate", "False-alarm rate"),
    ("stabilization_mean_s", "Stabilization (s)"),
    ("brier", "Brier score"),
    ("ece", "ECE"),
    ("ap", "AP (runs)"),
    ("tta_at_recall_s", "TTA @ 80% recall (s)"),
    ("op_threshold", "Threshold @ FA target"),
    ("op_detection_rate", "Detection @ FA target"),
    ("op_false_alarm_rate", "False alarms @ FA target"),
    ("op_tta_mean_s", "TTA @ FA target (s)"),
)


def metric_bounds(key: str) -> tuple[float, float]:
    """The range a :data:`METRICS` value can take: seconds are >= 0, every other metric (rates,
    scores, probabilities) lies in [0, 1]."""
    return (0.0, math.inf) if key.endswith("_s") else (0.0, 1.0)


WTL_SUMMARY_COLUMNS = ("tta_ref_s", "tta_occ_s", "tta_v2v_s", *WTL_COLUMNS)
"""What :func:`evaluate_model` summarises of the warning-time-lost table: the study's columns plus the
three TTAs (a missed collision counts as 0 s)."""


def evaluate_net(
    net: CausalNet,
    normalizer: Any,
    tracks: TrackSet,
    windows: pd.DataFrame,
    runs: pd.DataFrame,
    cfg: TrainConfig,
    operating_threshold: float | None = None,
    threshold: float | None = None,
) -> tuple[dict[str, float], pd.DataFrame]:
    """Prefix-level metrics on ``windows`` plus run-level summary on the runs of those windows, both at
    ``threshold`` (default ``cfg.eval.threshold``), and the run-level anticipation metrics
    (:func:`models.metrics.anticipation_metrics`) at ``operating_threshold`` (default ``threshold``).
    Returns (metrics, per-run table)."""
    metrics, per_run, _ = _evaluate(
        net, normalizer, tracks, windows, runs, cfg, operating_threshold, threshold
    )
    return metrics, per_run


def _evaluate(
    net: CausalNet,
    normalizer: Any,
    tracks: TrackSet,
    windows: pd.DataFrame,
    runs: pd.DataFrame,
    cfg: TrainConfig,
    operating_threshold: float | None,
    threshold: float | None = None,
) -> tuple[dict[str, float], pd.DataFrame, tuple[np.ndarray, np.ndarray, pd.DataFrame]]:
    """:func:`evaluate_net` plus what cross-validation pools: (prefix labels, probabilities, curves)."""
    thr = cfg.eval.threshold if threshold is None else threshold
    y, p = predict_windows(net, tracks, windows, normalizer)
    metrics = prefix_metrics(y, p, thr)
    curves = _curves(net, normalizer, tracks, runs, cfg, windows["run_id"].unique())
    per_run = run_level(curves, runs, tracks.frame_dt_s, thr)
    metrics.update(run_summary(per_run))
    op = thr if operating_threshold is None else operating_threshold
    metrics.update(
        anticipation_metrics(curves, runs, tracks.frame_dt_s, op, false_alarm_on=cfg.eval.false_alarm_on)
    )
    metrics["n_runs"] = float(len(per_run))
    return metrics, per_run, (y, p, curves)


def _curves(
    net: CausalNet,
    normalizer: Any,
    tracks: TrackSet,
    runs: pd.DataFrame,
    cfg: TrainConfig,
    run_ids: np.ndarray,
) -> pd.DataFrame:
    """Run curves (:func:`models.metrics.run_curves`) of ``run_ids``, their whole tracks scored."""
    ids = np.flatnonzero(tracks.keys["run_id"].isin(run_ids).to_numpy())
    scores = score_tracks(net, tracks, normalizer, ids)
    return run_curves(scores, runs, cfg.data.min_prefix)


def run_table(
    net: CausalNet,
    normalizer: Any,
    tracks: TrackSet,
    runs: pd.DataFrame,
    cfg: TrainConfig,
    run_ids: np.ndarray,
    threshold: float | None = None,
) -> pd.DataFrame:
    """Per-run TTA, alarm and stabilization for ``run_ids`` at ``threshold`` (default
    ``cfg.eval.threshold``; whole tracks, see ``metrics.run_level``; seconds in the frame period of the
    tracks' data)."""
    curves = _curves(net, normalizer, tracks, runs, cfg, run_ids)
    return run_level(curves, runs, tracks.frame_dt_s, cfg.eval.threshold if threshold is None else threshold)


@dataclass(frozen=True)
class CVResult:
    """``folds``: one row per fold (``fold``, counts, every metric of :data:`METRICS`); ``summary``:
    ``metric, mean, ci_low, ci_high`` (95% Student-t over folds); ``per_run``: run-level rows with
    ``fold``; ``table``: Table I layout (rows metrics, columns ``fold 1..k``, ``mean``, ``95% CI``);
    ``reliability``: the reliability diagram of every fold's test prefixes pooled
    (:func:`models.metrics.reliability_bins`); ``tta_fa``: the TTA-false-alarm curve of the pooled
    out-of-fold run curves (each run scored by the fold model that did not train on it)."""

    folds: pd.DataFrame
    summary: pd.DataFrame
    per_run: pd.DataFrame
    table: pd.DataFrame
    reliability: pd.DataFrame | None = None
    tta_fa: pd.DataFrame | None = None

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict with the fold rows and the summary."""
        return {
            "folds": self.folds.to_dict(orient="records"),
            "summary": {
                r["metric"]: [r["mean"], r["ci_low"], r["ci_high"]] for r in self.summary.to_dict("records")
            },
        }


def fold_table(folds: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(summary, Table-I-style table) from per-fold metric rows."""
    summary_rows = []
    table_rows = []
    for key, label in METRICS:
        values = folds[key].to_numpy(dtype=np.float64)
        m, lo, hi = mean_ci(values, bounds=metric_bounds(key))
        summary_rows.append({"metric": key, "mean": m, "ci_low": lo, "ci_high": hi})
        row: dict[str, Any] = {"metric": label}
        for i, v in enumerate(values):
            row[f"fold {i + 1}"] = v
        row["mean"] = m
        row["95% CI"] = f"[{lo:.3f}-{hi:.3f}]"
        table_rows.append(row)
    return pd.DataFrame(summary_rows), pd.DataFrame(table_rows)


def cv_fold(
    data: DataFolder,
    cfg: TrainConfig,
    fold: int,
    prepared: tuple[TrackSet, pd.DataFrame] | None = None,
    progress: Callable[[int, float], None] | None = None,
) -> dict[str, Any]:
    """Fold ``fold`` (0-based) of :func:`cross_validate`: fit on the other folds, pick the operating
    point on their run scores as ``cfg.eval`` asks (:func:`operating_point_of`: rule, target and the
    runs a false alarm is counted on), evaluate on this one. The result depends on nothing but
    ``data``, ``cfg`` and ``fold`` (every fit seeds itself), so folds may run in any process and in any
    order.
    ``prepared``: the (tracks, windows) of ``data`` when the caller has them already; ``progress``:
    called after every epoch of the fit (:func:`models.training.fit_net`)."""
    tracks, windows = prepared or prepare(data, cfg)
    tr, te = split_folds(windows, cfg.eval.folds, cfg.train.seed)[fold]
    train = windows.iloc[tr].reset_index(drop=True)
    net, normalizer, _, _ = fit_on_tracks(tracks, train, cfg, progress)
    test = windows.iloc[te].reset_index(drop=True)
    train_curves = _curves(net, normalizer, tracks, data.runs, cfg, train["run_id"].unique())
    train_scores = with_near_miss(run_scores(train_curves, data.runs), data.runs)
    op = operating_point_of(train_scores, cfg, "cv")["operating_threshold"]
    metrics, per_run, (y, p, curves) = _evaluate(net, normalizer, tracks, test, data.runs, cfg, op)
    row = {
        "fold": fold + 1,
        "n_train_runs": int(windows.iloc[tr]["run_id"].nunique()),
        "n_test_runs": int(test["run_id"].nunique()),
        **metrics,
    }
    return {"row": row, "per_run": per_run.assign(fold=fold + 1), "y": y, "p": p, "curves": curves}


def prepare(data: DataFolder, cfg: TrainConfig) -> tuple[TrackSet, pd.DataFrame]:
    """The tracks of ``data`` under ``cfg.data`` and their windows: what every fold and the final fit of
    a model with that data config start from (:func:`cv_fold`, :func:`fit_final` take them ready)."""
    tracks = build_tracks(data, cfg.data)
    return tracks, make_windows(tracks)


def assemble_cv(data: DataFolder, cfg: TrainConfig, folds: Sequence[dict[str, Any]]) -> CVResult:
    """The :class:`CVResult` of the fold results of :func:`cv_fold` (in fold order)."""
    ordered = sorted(folds, key=lambda f: int(f["row"]["fold"]))
    table_rows = pd.DataFrame([f["row"] for f in ordered])
    summary, table = fold_table(table_rows)
    reliability = reliability_bins(
        np.concatenate([f["y"] for f in ordered]), np.concatenate([f["p"] for f in ordered])
    )
    curves = pd.concat([f["curves"] for f in ordered], ignore_index=True)
    tta_fa = tta_false_alarm_curve(curves, data.runs, data.frame_dt_s)
    return CVResult(
        folds=table_rows,
        summary=summary,
        per_run=pd.concat([f["per_run"] for f in ordered], ignore_index=True),
        table=table,
        reliability=reliability,
        tta_fa=tta_fa,
    )


def cross_validate(
    frames: pd.DataFrame | DataFolder,
    runs: pd.DataFrame | None = None,
    config: TrainConfig | None = None,
    progress: Callable[[str], None] | None = None,
) -> CVResult:
    """``config.eval.folds``-fold CV of ``config.model`` on the tables (or a :class:`DataFolder`).

    Folds come from :func:`split_folds` with ``config.train.seed``; label flipping applies to training
    folds only. Returns a :class:`CVResult`. The folds run here one after another; a study runs them as
    parallel tasks (:func:`cv_fold`, :func:`assemble_cv`) with the same result.
    """
    cfg = config or TrainConfig()
    data = frames if isinstance(frames, DataFolder) else validate_tables(_need(runs), frames)
    prepared = prepare(data, cfg)
    results = []
    for k in range(cfg.eval.folds):
        result = cv_fold(data, cfg, k, prepared)
        results.append(result)
        if progress is not None:
            m = result["row"]
            progress(f"fold {k + 1}/{cfg.eval.folds}: F1 {m['f1']:.3f} AUC {m['auc']:.3f}")
    return assemble_cv(data, cfg, results)


def operating_point_of(scores: pd.DataFrame, cfg: TrainConfig, source: str) -> dict[str, Any]:
    """The operating point ``cfg.eval`` asks for on run scores (``run_id, collision, score``, optional
    ``near_miss``; :func:`models.metrics.choose_threshold`), as the model folder records it
    (``fit_info``): ``operating_source`` (``held_out`` or ``cv``), ``operating_rule``,
    ``operating_target`` (the rule's target: a false-alarm rate, a detection rate, a cost ratio; NaN
    for ``max_f1``), ``operating_false_alarm_on``, ``operating_threshold`` and, on those runs at it,
    ``operating_detection_rate``, ``operating_false_alarm_rate`` (runs without a collision),
    ``operating_safe_false_alarm_rate``, ``operating_near_miss_warned_rate`` and ``operating_runs``."""
    ev = cfg.eval
    threshold = choose_threshold(
        scores,
        ev.operating_rule,
        target_false_alarm=ev.target_false_alarm,
        target_detection=ev.target_detection,
        cost_ratio=ev.cost_ratio,
        false_alarm_on=ev.false_alarm_on,
    )
    target = {
        "false_alarm": ev.target_false_alarm,
        "detection": ev.target_detection,
        "cost": ev.cost_ratio,
    }.get(ev.operating_rule, math.nan)
    rates = operating_rates(scores, threshold)
    return {
        "operating_source": source,
        "operating_rule": ev.operating_rule,
        "operating_target": float(target),
        "operating_false_alarm_on": ev.false_alarm_on,
        "operating_threshold": threshold,
        **{f"operating_{k}": v for k, v in rates.items()},
        "operating_runs": float(len(scores)),
    }


def choose_operating_point(
    model: TrainedModel, data: DataFolder, prepared: tuple[TrackSet, pd.DataFrame] | None = None
) -> dict[str, Any]:
    """The operating point of ``model`` (trained on ``data`` with ``train.val_share`` > 0) on the runs
    of ``data`` its fit held out (the :func:`models.dataset.validation_split` that
    :func:`models.training.fit_on_tracks` made), from their whole tracks' run scores by
    ``eval.operating_rule`` (:func:`operating_point_of`; the default: the lowest threshold at which at
    most ``eval.target_false_alarm`` of those runs without a collision alarm, so the highest run-level
    detection at that false-alarm rate). ``prepared``: :func:`prepare` of ``data`` if the caller has it."""
    cfg = model.config
    tracks, windows = prepared or prepare(data, cfg)
    _, held = validation_split(windows, held_out_share(cfg), cfg.train.seed)
    if len(held) == 0:
        raise ModelsError("eval.operating_point: held_out needs training runs held out (train.val_share > 0)")
    curves = _curves(model.net, model.normalizer, tracks, data.runs, cfg, held["run_id"].unique())
    scores = with_near_miss(run_scores(curves, data.runs), data.runs)
    return operating_point_of(scores, cfg, "held_out")


def fit_final(
    data: DataFolder,
    config: TrainConfig,
    progress: Callable[[int, float], None] | None = None,
    cv_per_run: pd.DataFrame | None = None,
    prepared: tuple[TrackSet, pd.DataFrame] | None = None,
) -> TrainedModel:
    """:func:`models.training.train_model` on ``data``, then, with ``eval.operating_point: held_out``,
    its operating point on the held-out training runs (:func:`choose_operating_point`), with ``cv`` on
    ``cv_per_run`` (the cross-validation's per-run table, :attr:`CVResult.per_run`: each run's test-fold
    ``score``), in ``fit_info``, which :attr:`models.training.TrainedModel.threshold` reads: how a model
    folder is trained (``sightline train`` and a study's final fits). ``progress(epoch, loss)`` after
    each epoch; ``prepared``: :func:`prepare` of ``data`` if the caller has it (the same model)."""
    if config.eval.operating_point == "cv" and cv_per_run is None:
        raise ModelsError(
            "eval.operating_point: cv chooses the threshold on the cross-validation's test folds; "
            "run the cross-validation (model.cv_folds in a study, sightline train --folds)"
        )
    model = train_model(data, config=config, progress=progress, prepared=prepared)
    if config.eval.operating_point == "held_out":
        model.fit_info.update(choose_operating_point(model, data, prepared))
    elif config.eval.operating_point == "cv" and cv_per_run is not None:
        scores = with_near_miss(
            cv_per_run[["run_id", "collision", "score"]].reset_index(drop=True), data.runs
        )
        model.fit_info.update(operating_point_of(scores, config, "cv"))
    return model


def evaluate_model(
    model: TrainedModel,
    data: DataFolder,
    reference: DataFolder | None = None,
    v2v: DataFolder | None = None,
) -> dict[str, Any]:
    """Metrics of a trained model on ``data`` (prefix-level on windows, run-level on whole tracks), its
    decisions at its own threshold (:attr:`models.training.TrainedModel.threshold`).

    With ``reference`` (the same runs without buildings) adds the warning time lost per collision run
    present in both; with ``v2v`` (the same occluded runs with V2V) also the time recovered. Returns
    ``{"metrics": {...}, "per_run": DataFrame, "wtl": DataFrame | None, "wtl_summary": {...}}``, the
    summary of :func:`models.metrics.warning_time_summary` (keys ``n_twins``, ``COL``, ``COL_lo``,
    ``COL_hi`` for :data:`WTL_SUMMARY_COLUMNS`, as in a study's ``summary.csv``).
    """
    cfg, thr = model.config, model.threshold
    tracks = build_tracks(data, cfg.data)
    windows = make_windows(tracks)
    metrics, per_run = evaluate_net(
        model.net, model.normalizer, tracks, windows, data.runs, cfg, threshold=thr
    )
    out: dict[str, Any] = {"metrics": metrics, "per_run": per_run, "wtl": None, "wtl_summary": {}}
    if reference is None:
        return out

    def per_run_of(folder: DataFolder) -> pd.DataFrame:
        t = build_tracks(folder, cfg.data)
        ids = folder.runs["run_id"].to_numpy()
        return run_table(model.net, model.normalizer, t, folder.runs, cfg, ids, thr)

    check_twins(data, reference, "--reference")
    if v2v is not None:
        check_twins(data, v2v, "--v2v")
    ref_runs = per_run_of(reference)
    v2v_runs = per_run_of(v2v) if v2v is not None else None
    summary, wtl = warning_time_summary(ref_runs, per_run, v2v_runs, WTL_SUMMARY_COLUMNS)
    out["wtl"] = wtl
    out["wtl_summary"] = summary
    return out


def _seed_of(folder: DataFolder) -> int | None:
    if folder.meta is not None:
        return int(folder.meta.seed)
    if "seed" in folder.runs.columns and len(folder.runs):
        return int(folder.runs["seed"].iloc[0])
    return None


def check_twins(data: DataFolder, twin: DataFolder, what: str) -> None:
    """``twin`` must hold the same runs as ``data`` perceived another way: the same simulate seed and
    shared collision run ids (a twin from another seed pairs nothing, and WTL would be silently empty)."""
    seeds = (_seed_of(data), _seed_of(twin))
    if None not in seeds and seeds[0] != seeds[1]:
        raise ModelsError(
            f"{what} {twin.path}: simulated with seed {seeds[1]}, the data with seed {seeds[0]}"
        )
    hits = set(data.runs.loc[data.runs["collision"], "run_id"])
    if not hits & set(twin.runs["run_id"]):
        raise ModelsError(f"{what} {twin.path}: shares no collision run id with the data (not its twin)")


def _need(runs: pd.DataFrame | None) -> pd.DataFrame:
    if runs is None:
        raise ModelsError("cross_validate needs the runs table with the frames table")
    return runs
