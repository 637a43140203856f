"""Streaming scoring of every frame and the per-cell statistics of a study.

Scoring feeds every frame of every run, in time order, to :class:`models.streaming.StreamingScorer`
(the online scorer a vehicle would run; equal to whole-track scoring within float tolerance).
Per cell, from those scores: prefix-level precision/recall/F1/AUC over the supervised window frames
(the Table I definition with ``data.window.warmup = track``, the default), run-level TTA (eq. 15),
detection and false-alarm rates, and, with twins, the warning time lost (WTL) and the time V2V
recovers (:func:`models.metrics.warning_time_summary` of the per-run tables). 95% CIs: run-level
bootstrap for P/R/F1/AUC and the median TTA, Student-t for means, Wilson for rates. Paired
cell-to-cell differences use the run ids both cells share (same seed and run ids).

Sensing status shares (:func:`status_shares`, model-independent, so ``cell.json`` keeps them under
``sensing`` and ``summary.csv`` gets them as columns): over the frame rows (one per frame and ordered
(ego, target) pair) of the ok collision runs before impact (``frame < collision_frame``), the share
of each ``cam_status`` value (:data:`core.tables.CAM_STATUSES`) as ``cam_share_<status>`` and of each
``lidar_status`` value (:data:`core.tables.LIDAR_STATUSES`) as ``lidar_share_<status>``, with the
number of frame rows counted in ``cam_status_n`` / ``lidar_status_n`` (a row whose status is null
is not counted). Every status of the contract
gets a key (0 when it never occurs; a value outside the contract gets its own key), so a sensor's
shares sum to 1; with no pre-impact frame they are NaN. Frames without the column (the pipeline
before it records statuses, a ground-truth table) give no keys for that sensor. The cell's main
variant gives the plain keys; its ``ego_only`` twin (occluded, V2V off), where the cell has one, the
same keys prefixed ``ego_only_`` (``ego_only_cam_share_occluded_building``).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pandas as pd

from sightline.core.tables import (
    CAM_STATUSES,
    LIDAR_STATUSES,
    SCORE_KEY_COLUMNS,
    STATUS_COLUMNS,
    TRACK_SCORE_COLUMNS,
)

SENSOR_STATUSES: dict[str, tuple[str, ...]] = {
    STATUS_COLUMNS[0]: CAM_STATUSES,
    STATUS_COLUMNS[1]: LIDAR_STATUSES,
}
"""Status column -> its values in the contract's order (``cam_status``, ``lidar_status``)."""


def stream_scores(model: Any, frames: pd.DataFrame) -> pd.DataFrame:
    """:data:`core.tables.TRACK_SCORE_COLUMNS` (``run_id, frame, ego_id, target_id, probability, mode,
    step``) for every row of ``frames`` (validated frames of ok runs), scored frame by frame with one
    batched scorer step per frame index across all runs. Rows keep the order of ``frames``; ``step`` is
    the 1-based prefix length. The model reads the columns its ``data`` config names
    (:func:`models.dataset.frame_inputs`: the oracle the ground truth, ``ego_speed`` the ego's speed,
    ``v2v_ttc`` the V2V intent TTC)."""
    from sightline.models.dataset import frame_inputs
    from sightline.models.streaming import StreamingScorer

    n = len(frames)
    prob = np.full(n, np.nan)
    if n:
        scorer = StreamingScorer(model, capacity=max(16, 2 * frames["run_id"].nunique()))
        keys = list(zip(frames["run_id"], frames["ego_id"], frames["target_id"], strict=True))
        d, th, psi, v, mode, age, speed, ttc_s = frame_inputs(frames, model.config.data)
        fr = frames["frame"].to_numpy()
        order = np.argsort(fr, kind="stable")
        bounds = np.flatnonzero(np.r_[True, np.diff(fr[order]) != 0, True])
        for a, b in itertools.pairwise(bounds):
            idx = order[a:b]
            prob[idx] = scorer.step(
                [keys[i] for i in idx],
                d[idx],
                th[idx],
                psi[idx],
                v[idx],
                mode[idx],
                age[idx],
                None if speed is None else speed[idx],
                None if ttc_s is None else ttc_s[idx],
            )
    out = frames[[*SCORE_KEY_COLUMNS, "mode"]].copy()
    out["probability"] = prob
    out["step"] = frames.groupby(["run_id", "ego_id", "target_id"], sort=False).cumcount().to_numpy() + 1
    return out[list(TRACK_SCORE_COLUMNS)]


def wilson(k: float, n: float, z: float = 1.959964) -> tuple[float, float, float]:
    """Share k/n and its Wilson 95% interval; NaN for n = 0."""
    if n <= 0:
        return (math.nan, math.nan, math.nan)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (p, centre - half, centre + half)


def prefix_samples(data: Any, scores: pd.DataFrame, cfg: Any) -> pd.DataFrame:
    """``run_id, y, p``: one row per supervised prefix (window frames with prefix >= min_prefix)."""
    from sightline.models.dataset import build_tracks, make_windows

    tracks = build_tracks(data, cfg.data)
    windows = make_windows(tracks)
    prob = scores["probability"].to_numpy()
    rows: list[np.ndarray] = []
    for first, start, stop in zip(windows["first"], windows["start"], windows["stop"], strict=True):
        lo = max(int(start), int(first) + cfg.data.min_prefix - 1)
        if lo < stop:
            rows.append(np.arange(lo, int(stop)))
    idx = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    run_of_row = np.repeat(tracks.keys["run_id"].to_numpy(), np.diff(tracks.offsets))
    return pd.DataFrame({"run_id": run_of_row[idx], "y": tracks.label[idx], "p": prob[idx]})


def _bootstrap(
    groups: list[np.ndarray], stat: Any, n_boot: int, rng: np.random.Generator
) -> tuple[float, float]:
    vals = []
    for _ in range(n_boot):
        pick = rng.integers(0, len(groups), len(groups))
        sample = np.concatenate([groups[i] for i in pick]) if len(pick) else np.zeros(0, dtype=np.int64)
        v = stat(sample)
        if np.isfinite(v):
            vals.append(v)
    if len(vals) < 2:
        return (math.nan, math.nan)
    return (float(np.percentile(vals, 2.5)), float(np.percentile(vals, 97.5)))


def run_table(data: Any, scores: pd.DataFrame, cfg: Any, threshold: float) -> pd.DataFrame:
    """Per-run ``tta_s``, ``alarm``, ... (:func:`models.metrics.run_level`) from the streamed scores;
    seconds in the frame period of ``data`` (a :class:`models.tables.DataFolder`, ``frame_dt_s``)."""
    from sightline.models.metrics import run_curves, run_level

    curves = run_curves(scores, data.runs, cfg.data.min_prefix)
    if len(curves) == 0:
        return pd.DataFrame(columns=["run_id", "collision", "tta_s", "alarm"])
    return run_level(curves, data.runs, data.frame_dt_s, threshold)


RELIABILITY_FILE = "reliability_{kind}.csv"
"""A cell's reliability-diagram bins of model ``kind`` over its supervised prefixes
(:func:`models.metrics.reliability_bins`), beside ``per_run_<kind>.parquet``."""


def cell_metrics(
    data: Any, scores: pd.DataFrame, cfg: Any, threshold: float, n_boot: int, seed: int
) -> tuple[dict[str, float], pd.DataFrame, pd.DataFrame]:
    """(metrics with ``_lo``/``_hi`` 95% bounds, per-run table, reliability bins of the supervised
    prefixes) of one model on one cell."""
    from sightline.models.metrics import mean_ci, prefix_metrics, reliability_bins

    rng = np.random.default_rng([seed, 7])
    out: dict[str, float] = {}
    samples = prefix_samples(data, scores, cfg)
    y, p = samples["y"].to_numpy(), samples["p"].to_numpy()
    groups = [np.asarray(g) for g in samples.groupby("run_id").indices.values()] if len(samples) else []
    point = prefix_metrics(y, p, threshold) if len(y) else {}
    keys = ("precision", "recall", "f1", "auc")
    boot: dict[str, list[float]] = {k: [] for k in keys}
    for _ in range(n_boot if groups else 0):
        pick = rng.integers(0, len(groups), len(groups))
        sample = np.concatenate([groups[i] for i in pick])
        m = prefix_metrics(y[sample], p[sample], threshold)
        for k in keys:
            if np.isfinite(m[k]):
                boot[k].append(m[k])
    for key in keys:
        out[key] = float(point.get(key, math.nan))
        vals = boot[key]
        ok = len(vals) >= 2
        out[f"{key}_lo"] = float(np.percentile(vals, 2.5)) if ok else math.nan
        out[f"{key}_hi"] = float(np.percentile(vals, 97.5)) if ok else math.nan
    per_run = run_table(data, scores, cfg, threshold)
    col = per_run[per_run["collision"].astype(bool)] if len(per_run) else per_run
    neg = per_run[~per_run["collision"].astype(bool)] if len(per_run) else per_run
    tta = col["tta_s"].dropna().to_numpy(dtype=np.float64) if len(col) else np.zeros(0)
    out["tta_mean_s"], out["tta_mean_s_lo"], out["tta_mean_s_hi"] = mean_ci(tta)
    out["tta_median_s"] = float(np.median(tta)) if len(tta) else math.nan
    tgroups = [np.array([i]) for i in range(len(tta))]
    lo, hi = _bootstrap(tgroups, lambda s: float(np.median(tta[s])) if len(s) else math.nan, n_boot, rng)
    out["tta_median_s_lo"], out["tta_median_s_hi"] = lo, hi
    out["detection_rate"], out["detection_rate_lo"], out["detection_rate_hi"] = wilson(
        float(col["alarm"].sum()) if len(col) else 0.0, float(len(col))
    )
    out["false_alarm_rate"], out["false_alarm_rate_lo"], out["false_alarm_rate_hi"] = wilson(
        float(neg["alarm"].sum()) if len(neg) else 0.0, float(len(neg))
    )
    out["n_prefixes"] = float(len(y))
    return out, per_run, reliability_bins(y, p)


def paired_difference(a: pd.DataFrame, b: pd.DataFrame, column: str) -> dict[str, float]:
    """Mean and 95% CI of ``b[column] - a[column]`` over the run ids both per-run tables hold."""
    from sightline.models.metrics import mean_ci

    if column not in a.columns or column not in b.columns:
        return {}
    merged = a[["run_id", column]].merge(b[["run_id", column]], on="run_id", suffixes=("_a", "_b"))
    diff = (merged[f"{column}_b"] - merged[f"{column}_a"]).to_numpy(dtype=np.float64)
    m, lo, hi = mean_ci(diff)
    return {"mean": m, "lo": lo, "hi": hi, "n": float(np.isfinite(diff).sum())}


def pre_impact_frames(runs: pd.DataFrame, frames: pd.DataFrame) -> pd.DataFrame:
    """The rows of ``frames`` that belong to ok collision runs of ``runs`` and lie before the impact
    (``frame < collision_frame``)."""
    if len(runs) == 0 or len(frames) == 0:
        return frames.iloc[:0]
    ok = runs["status"].astype(str) == "ok"
    hit = pd.to_numeric(runs["collision"], errors="coerce").fillna(0).astype(bool)
    cf = pd.to_numeric(runs["collision_frame"], errors="coerce").fillna(-1)
    impact = pd.Series(cf[ok & hit & (cf >= 0)].to_numpy(), index=runs.loc[ok & hit & (cf >= 0), "run_id"])
    limit = frames["run_id"].map(impact)
    keep = limit.notna().to_numpy() & (frames["frame"].to_numpy() < limit.fillna(-1).to_numpy())
    return frames[keep]


def status_shares(runs: pd.DataFrame, frames: pd.DataFrame, prefix: str = "") -> dict[str, float]:
    """``{prefix}cam_share_<status>``, ``{prefix}lidar_share_<status>`` and the counts
    ``{prefix}cam_status_n`` / ``{prefix}lidar_status_n`` over the pre-impact frames of the collision
    runs (:func:`pre_impact_frames`; see the module docstring). Only the status columns ``frames``
    has give keys; empty when it has none."""
    out: dict[str, float] = {}
    pre = pre_impact_frames(runs, frames)
    for column, statuses in SENSOR_STATUSES.items():
        if column not in frames.columns:
            continue
        sensor = column.removesuffix("_status")
        values = pre[column].dropna().astype(str)
        counts = values.value_counts()
        n = int(counts.sum())
        extra = sorted(set(counts.index) - set(statuses))
        for status in (*statuses, *extra):
            out[f"{prefix}{sensor}_share_{status}"] = float(counts.get(status, 0)) / n if n else math.nan
        out[f"{prefix}{column}_n"] = float(n)
    return out
