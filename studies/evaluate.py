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

The V2V channel as the receivers met it (:data:`CHANNEL_METRICS`, :func:`channel_stats`, also model
independent, in ``sensing`` beside the shares): over the same pre-impact frames, those of the ordered
pairs whose both ends are equipped (the V2V link frames), the share at which a new message had arrived
(``v2v_delivery_ratio``), the mean age of the newest message held (``v2v_message_age_s``) and the share
holding one young enough for the fusion (``v2v_usable_ratio``), each with a run bootstrap 95% CI. Per
frame, not per broadcast: the 10 Hz broadcasts outnumber the 7.4 Hz frames, so a frame's news survives
one lost message when the next one arrives before the frame. A cell whose V2V losses change these but
not the warning time shows that the messages which do arrive carry the information.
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
    from sightline.models.scoring import check_finite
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
    check_finite(prob, out)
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
    samples = prefix_samples(data, scores, cfg)
    return cell_metrics_of(samples, run_table(data, scores, cfg, threshold), threshold, n_boot, seed)


def cell_metrics_of(
    samples: pd.DataFrame, per_run: pd.DataFrame, threshold: float, n_boot: int, seed: int
) -> tuple[dict[str, float], pd.DataFrame, pd.DataFrame]:
    """:func:`cell_metrics` from the cell's :func:`prefix_samples` and :func:`run_table` (those of
    pieces of runs, concatenated in run order, are the cell's)."""
    from sightline.models.metrics import binary_scores, mean_ci, prefix_metrics, reliability_bins

    rng = np.random.default_rng([seed, 7])
    out: dict[str, float] = {}
    y, p = samples["y"].to_numpy(), samples["p"].to_numpy()
    groups = [np.asarray(g) for g in samples.groupby("run_id").indices.values()] if len(samples) else []
    point = prefix_metrics(y, p, threshold) if len(y) else {}
    keys = ("precision", "recall", "f1", "auc")
    boot: dict[str, list[float]] = {k: [] for k in keys}
    for _ in range(n_boot if groups else 0):
        pick = rng.integers(0, len(groups), len(groups))
        sample = np.concatenate([groups[i] for i in pick])
        for k, v in zip(keys, binary_scores(y[sample], p[sample], threshold), strict=True):
            if np.isfinite(v):
                boot[k].append(v)
    for key in keys:
        out[key] = float(point.get(key, math.nan))
        vals = boot[key]
        ok = len(vals) >= 2
        out[f"{key}_lo"] = float(np.percentile(vals, 2.5)) if ok else math.nan
        out[f"{key}_hi"] = float(np.percentile(vals, 97.5)) if ok else math.nan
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
    return status_shares_of(status_counts(runs, frames), prefix)


def status_counts(runs: pd.DataFrame, frames: pd.DataFrame) -> dict[str, dict[str, int]]:
    """Status column -> status -> pre-impact frame rows (:func:`status_shares`' counts), for the status
    columns ``frames`` has: counts of several pieces of runs add up to those of their union."""
    pre = pre_impact_frames(runs, frames)
    return {
        column: {str(k): int(v) for k, v in pre[column].dropna().astype(str).value_counts().items()}
        for column in SENSOR_STATUSES
        if column in frames.columns
    }


def add_counts(total: dict[str, dict[str, int]], part: dict[str, dict[str, int]]) -> None:
    """Add the :func:`status_counts` ``part`` into ``total``."""
    for column, counts in part.items():
        into = total.setdefault(column, {})
        for status, n in counts.items():
            into[status] = into.get(status, 0) + n


def status_shares_of(counts: dict[str, dict[str, int]], prefix: str = "") -> dict[str, float]:
    """:func:`status_shares` from its :func:`status_counts`."""
    out: dict[str, float] = {}
    for column, statuses in SENSOR_STATUSES.items():
        if column not in counts:
            continue
        sensor = column.removesuffix("_status")
        seen = counts[column]
        n = int(sum(seen.values()))
        extra = sorted(set(seen) - set(statuses))
        for status in (*statuses, *extra):
            out[f"{prefix}{sensor}_share_{status}"] = float(seen.get(status, 0)) / n if n else math.nan
        out[f"{prefix}{column}_n"] = float(n)
    return out


CHANNEL_METRICS: dict[str, str] = {
    "v2v_delivery_ratio": "share of the V2V link frames (frames before the impact of the collision runs, of "
    "the ordered pairs whose sender and receiver both carry an OBU) at which a new message had arrived "
    "since the pair's previous frame",
    "v2v_message_age_s": "mean age of the newest message the receiver holds at a V2V link frame: frame time "
    "minus the message's generation time, however old (a frame holding none is left out) (s)",
    "v2v_usable_ratio": "share of the V2V link frames holding a message no older than "
    "sensors.fusion.max_age_s, so that V2V can stand in where the ego's own sensors miss the target",
}
"""The V2V channel as the receivers met it, per cell (``summary.csv``, ``summary_long.parquet``): what
explains a change of the channel that does or does not cost warning time."""

CHANNEL_RUN_COLUMNS = (
    "run_id",
    "link_frames_n",
    "received_n",
    "aged_n",
    "age_sum_s",
    "usable_n",
)
"""Per-run sums behind :data:`CHANNEL_METRICS` (:func:`channel_runs`)."""

CHANNEL_FRAME_COLUMNS = ("v2v_equipped", "v2v_received", "v2v_age_s", "coop_d_m")
"""The frame columns :func:`channel_runs` reads (the ``pipeline`` layout has them, ``los`` does not)."""


def channel_runs(runs: pd.DataFrame, frames: pd.DataFrame) -> pd.DataFrame:
    """:data:`CHANNEL_RUN_COLUMNS`, one row per ok collision run with V2V link frames: over the
    pre-impact frames (:func:`pre_impact_frames`) whose target (the sender, ``v2v_equipped``) and ego
    (the receiver, ``runs``' ``<ego>_v2v_equipped``) are equipped, the number of such frames, of those
    with a new message (``v2v_received``), of those holding any message (finite ``v2v_age_s``) with the
    sum of its age, and of those holding one young enough for the fusion (finite ``coop_d_m``: the
    pipeline gives cooperative features only then). Empty without the columns."""
    empty = pd.DataFrame(columns=list(CHANNEL_RUN_COLUMNS))
    if not set(CHANNEL_FRAME_COLUMNS) <= set(frames.columns):
        return empty
    pre = pre_impact_frames(runs, frames)
    if len(pre) == 0:
        return empty
    flags = [c for c in runs.columns if c.endswith("_v2v_equipped")]
    equipped = runs.melt(id_vars="run_id", value_vars=flags, var_name="ego_id", value_name="ego_equipped")
    equipped["ego_id"] = equipped["ego_id"].str.removesuffix("_v2v_equipped")
    pre = pre.merge(equipped, on=["run_id", "ego_id"], how="left")
    link = pre[pre["v2v_equipped"].eq(True) & pre["ego_equipped"].eq(True)]
    if len(link) == 0:
        return empty
    age = pd.to_numeric(link["v2v_age_s"], errors="coerce")
    parts = pd.DataFrame(
        {
            "run_id": link["run_id"].to_numpy(),
            "link_frames_n": 1,
            "received_n": link["v2v_received"].eq(True).astype(int).to_numpy(),
            "aged_n": age.notna().astype(int).to_numpy(),
            "age_sum_s": age.fillna(0.0).to_numpy(),
            "usable_n": pd.to_numeric(link["coop_d_m"], errors="coerce").notna().astype(int).to_numpy(),
        }
    )
    return parts.groupby("run_id", as_index=False, sort=True).sum()[list(CHANNEL_RUN_COLUMNS)]


def channel_values(per_run: pd.DataFrame, idx: np.ndarray) -> dict[str, np.ndarray]:
    """Each :data:`CHANNEL_METRICS` metric of the runs ``idx`` picks from :func:`channel_runs`' table
    (resamples x runs, indices; one row per resample): ratios of sums over the chosen runs' frames."""
    sums = {c: per_run[c].to_numpy(dtype=np.float64)[idx].sum(axis=1) for c in CHANNEL_RUN_COLUMNS[1:]}
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "v2v_delivery_ratio": sums["received_n"] / sums["link_frames_n"],
            "v2v_message_age_s": sums["age_sum_s"] / sums["aged_n"],
            "v2v_usable_ratio": sums["usable_n"] / sums["link_frames_n"],
        }


def channel_ci(per_run: pd.DataFrame, n_boot: int, seed: int) -> dict[str, tuple[float, float, float]]:
    """Metric -> (value, lo, hi): :func:`channel_values` of all runs and its 95% CI from ``n_boot``
    resamples of runs (``numpy.random.default_rng(seed)``; NaN bounds without resamples)."""
    n = len(per_run)
    point = channel_values(per_run, np.arange(n)[None, :])
    boot = (
        channel_values(per_run, np.random.default_rng(seed).integers(0, n, size=(n_boot, n)))
        if n_boot > 0 and n
        else None
    )
    out = {}
    for metric in CHANNEL_METRICS:
        lo = hi = math.nan
        if boot is not None:
            values = boot[metric][np.isfinite(boot[metric])]
            if len(values) >= 2:
                lo, hi = (float(v) for v in np.percentile(values, [2.5, 97.5]))
        out[metric] = (float(point[metric][0]) if n else math.nan, lo, hi)
    return out


def channel_stats(runs: pd.DataFrame, frames: pd.DataFrame, n_boot: int, seed: int) -> dict[str, float]:
    """``summary.csv``'s channel columns: each :data:`CHANNEL_METRICS` metric with its ``_lo``/``_hi``
    95% bounds (:func:`channel_ci`) and ``v2v_link_frames_n``, the link frames counted; empty when
    ``frames`` lacks :data:`CHANNEL_FRAME_COLUMNS`."""
    if not set(CHANNEL_FRAME_COLUMNS) <= set(frames.columns):
        return {}
    return channel_stats_of(channel_runs(runs, frames), n_boot, seed)


def channel_stats_of(per_run: pd.DataFrame, n_boot: int, seed: int) -> dict[str, float]:
    """:func:`channel_stats` from its :func:`channel_runs` table (the tables of pieces of runs,
    concatenated in run order, are the table of their union)."""
    out: dict[str, float] = {}
    for metric, (value, lo, hi) in channel_ci(per_run, n_boot, seed).items():
        out[metric], out[f"{metric}_lo"], out[f"{metric}_hi"] = value, lo, hi
    out["v2v_link_frames_n"] = float(per_run["link_frames_n"].sum()) if len(per_run) else 0.0
    return out
