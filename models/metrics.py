"""Prefix-level and run-level metrics: precision/recall/F1/AUC, calibration (Brier score, expected
calibration error, reliability bins), TTA (eq. 15), false alarms, the accident-anticipation run-level
conventions (average precision, TTA at 80 % recall, the TTA-false-alarm curve, an operating point
chosen for a target false-alarm rate), stabilization time, warning time lost, fold confidence
intervals.

Run-level quantities use the **run curve**: at each frame, the maximum probability over the run's
(ego, target) tracks, counting only prefixes of length >= ``min_prefix``. On collision runs the curve
stops at the collision frame. Decisions are ``probability >= threshold``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pandas as pd

from sightline.core.tables import RunKind


def decisions(prob: np.ndarray, threshold: float) -> np.ndarray:
    """The thresholded decision at each probability: ``prob >= threshold`` (an alarm; NaN never is)."""
    return np.asarray(prob, dtype=np.float64) >= threshold


def binary_scores(y_true: np.ndarray, prob: np.ndarray, threshold: float = 0.5) -> tuple[float, ...]:
    """(precision, recall, F1, ROC-AUC) of 0/1 labels ``y_true`` (n,) against probabilities ``prob`` (n,)
    at ``threshold``: the numbers scikit-learn's ``precision_recall_fscore_support(average="binary",
    zero_division=0)`` and ``roc_auc_score`` give, bit for bit (the same counts, the same ROC points after
    its ``drop_intermediate``, the same trapezoid), without their input validation, which cost 40 ms a
    call in a cell's bootstrap. AUC is NaN with one class; a ratio with a zero denominator is 0.
    Non-finite probabilities go to scikit-learn (which refuses them)."""
    y = np.asarray(y_true).astype(int)
    p = np.asarray(prob)
    if not np.isfinite(p).all() or not np.isin(y, (0, 1)).all():
        return _sklearn_scores(y, p, threshold)
    pred = decisions(p, threshold)
    positives = int(y.sum())
    tp = int(np.count_nonzero(pred & (y == 1)))
    predicted = int(np.count_nonzero(pred))
    precision = tp / predicted if predicted else 0.0
    recall = tp / positives if positives else 0.0
    f1 = 2.0 * tp / (positives + predicted) if positives + predicted else 0.0
    if positives == 0 or positives == len(y):
        return precision, recall, f1, math.nan
    order = np.argsort(-p, kind="stable")
    ends = np.concatenate([np.flatnonzero(np.diff(p[order])), [len(y) - 1]])
    tps = np.cumsum(y[order], dtype=np.float64)[ends]
    fps = 1.0 + ends.astype(np.float64) - tps
    if len(fps) > 2:
        keep = np.concatenate([[True], np.logical_or(np.diff(fps, 2), np.diff(tps, 2)), [True]])
        fps, tps = fps[keep], tps[keep]
    fps, tps = np.concatenate([[0.0], fps]), np.concatenate([[0.0], tps])
    return precision, recall, f1, float(np.trapezoid(tps / tps[-1], fps / fps[-1]))


def _sklearn_scores(y: np.ndarray, p: np.ndarray, threshold: float) -> tuple[float, ...]:
    """:func:`binary_scores` by scikit-learn itself (the reference; also what refuses NaN inputs)."""
    from sklearn.metrics import precision_recall_fscore_support, roc_auc_score

    pred = decisions(p, threshold).astype(int)
    pr, r, f, _ = precision_recall_fscore_support(y, pred, average="binary", zero_division=0)
    auc = float(roc_auc_score(y, p)) if len(np.unique(y)) == 2 else float("nan")
    return float(pr), float(r), float(f), auc


def prefix_metrics(y_true: np.ndarray, prob: np.ndarray, threshold: float = 0.5) -> dict[str, float]:
    """Precision, recall, F1 (positive class = collision) at ``threshold`` and ROC-AUC over prefix
    samples (:func:`binary_scores`), with the Brier score and ECE. ``y_true`` (n,) 0/1, ``prob`` (n,) in
    [0, 1]. AUC is NaN when only one class is present; precision is 0 when nothing is predicted
    positive (sklearn's ``zero_division=0``)."""
    y = np.asarray(y_true).astype(int)
    p, r, f, auc = binary_scores(y, prob, threshold)
    return {
        "precision": p,
        "recall": r,
        "f1": f,
        "auc": auc,
        "brier": brier_score(y, prob),
        "ece": expected_calibration_error(y, prob),
        "n_prefixes": float(len(y)),
    }


CALIBRATION_BINS = 10
"""Equal-width probability bins of the reliability diagram and the ECE (the usual 10)."""


def brier_score(y_true: np.ndarray, prob: np.ndarray) -> float:
    """Mean squared error of the probabilities against the 0/1 labels (NaN for no samples)."""
    y, p = np.asarray(y_true, dtype=np.float64), np.asarray(prob, dtype=np.float64)
    return float(np.mean((p - y) ** 2)) if len(y) else float("nan")


def reliability_bins(y_true: np.ndarray, prob: np.ndarray, n_bins: int = CALIBRATION_BINS) -> pd.DataFrame:
    """Reliability diagram data: per equal-width bin of ``prob`` on [0, 1] (the last bin closed),
    ``bin_lo, bin_hi, n, mean_probability, positive_rate`` (NaN means where a bin is empty)."""
    y, p = np.asarray(y_true, dtype=np.float64), np.asarray(prob, dtype=np.float64)
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    idx = np.clip(np.searchsorted(edges, p, side="right") - 1, 0, n_bins - 1)
    n = np.bincount(idx, minlength=n_bins).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.bincount(idx, weights=p, minlength=n_bins) / n
        rate = np.bincount(idx, weights=y, minlength=n_bins) / n
    return pd.DataFrame(
        {"bin_lo": edges[:-1], "bin_hi": edges[1:], "n": n, "mean_probability": mean_p, "positive_rate": rate}
    )


def expected_calibration_error(y_true: np.ndarray, prob: np.ndarray, n_bins: int = CALIBRATION_BINS) -> float:
    """ECE: the sample-weighted mean over :func:`reliability_bins` of ``|positive_rate - mean_prob|``."""
    bins = reliability_bins(y_true, prob, n_bins)
    full = bins[bins["n"] > 0]
    if full["n"].sum() == 0:
        return float("nan")
    gap = (full["positive_rate"] - full["mean_probability"]).abs()
    return float((gap * full["n"]).sum() / full["n"].sum())


def crossing_index(prob: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """For each of ``thresholds`` (T,), the index of the first ``prob >= t`` in ``prob`` (N,), ``N``
    when there is none (NaN never reaches): where the running maximum first reaches ``t``, one sorted
    search for every threshold."""
    p = np.asarray(prob, dtype=np.float64)
    peak = np.maximum.accumulate(np.where(np.isnan(p), -np.inf, p))
    return np.searchsorted(peak, np.asarray(thresholds, dtype=np.float64), side="left")


def stabilization_frame(frames: np.ndarray, prob: np.ndarray, threshold: float = 0.5) -> int:
    """First frame after which the thresholded decision never changes (frames ascending, non-empty)."""
    d = decisions(prob, threshold)
    changes = np.flatnonzero(d[1:] != d[:-1])
    return int(frames[0] if len(changes) == 0 else frames[changes[-1] + 1])


def run_curves(scores: pd.DataFrame, runs: pd.DataFrame, min_prefix: int = 2) -> pd.DataFrame:
    """Run curves from per-frame track scores.

    ``scores``: columns ``run_id, frame, probability`` and ``step`` (1-based prefix length of the track);
    ``runs``: ``run_id, collision, collision_frame``. Returns ``run_id, frame, probability`` (max over
    tracks), sorted, with collision runs cut at their collision frame.
    """
    s = scores[scores["step"] >= min_prefix]
    curve = s.groupby(["run_id", "frame"], as_index=False)["probability"].max()
    info = runs.set_index("run_id")[["collision", "collision_frame"]]
    cf = info.reindex(curve["run_id"])
    keep = ~(cf["collision"].to_numpy(dtype=bool) & (cf["collision_frame"].to_numpy() >= 0)) | (
        curve["frame"].to_numpy() <= cf["collision_frame"].to_numpy()
    )
    return curve[keep].sort_values(["run_id", "frame"]).reset_index(drop=True)


def _crossings(
    curves: pd.DataFrame, runs: pd.DataFrame, frame_dt_s: float, thresholds: np.ndarray
) -> Iterator[tuple[Any, np.ndarray, np.ndarray, bool, np.ndarray, np.ndarray]]:
    """Per run (ascending id): ``run_id, frames, prob, collision``, the first frame at or above each
    threshold (T,) (-1 when never) and eq. (15)'s TTA at each (T,) seconds (NaN when missed, for a
    non-collision run and for a collision without a frame). The one first-crossing rule of
    :func:`run_level` and :func:`tta_false_alarm_curve`."""
    thr = np.asarray(thresholds, dtype=np.float64)
    collision_of = dict(zip(runs["run_id"], runs["collision"].astype(bool), strict=True))
    cf_of = dict(zip(runs["run_id"], runs["collision_frame"].astype(np.int64), strict=True))
    for run_id, g in curves.groupby("run_id", sort=True):
        frames = g["frame"].to_numpy()
        prob = g["probability"].to_numpy(dtype=np.float64)
        idx = crossing_index(prob, thr)
        hit = idx < len(frames)
        f_first = np.where(hit, frames[np.minimum(idx, len(frames) - 1)], -1).astype(np.int64)
        collision, cf = bool(collision_of[run_id]), int(cf_of[run_id])
        tta = np.full(len(thr), math.nan)
        if collision and cf >= 0:
            warned = hit & (f_first <= cf)  # eq. (15) counts frames up to the collision only
            tta[warned] = (cf - f_first[warned]) * frame_dt_s
        yield run_id, frames, prob, collision, f_first, tta


def run_level(
    curves: pd.DataFrame, runs: pd.DataFrame, frame_dt_s: float, threshold: float = 0.5
) -> pd.DataFrame:
    """Per run: ``run_id, collision, f_first, tta_s`` (NaN if missed or non-collision), ``alarm`` (any
    decision positive), ``stable_frame``, ``stabilization_s`` (from the curve's first frame),
    ``final_decision`` and ``score``, the run curve's highest probability (the run alarms at a
    threshold iff its score reaches it: the run-level ranking score of ROC and PR curves). Seconds are
    frames times ``frame_dt_s``, the data's frame period (:attr:`models.tables.DataFolder.frame_dt_s`)."""
    rows = []
    for run_id, frames, prob, collision, f_first, tta in _crossings(
        curves, runs, frame_dt_s, np.array([threshold])
    ):
        stable = stabilization_frame(frames, prob, threshold)
        rows.append(
            {
                "run_id": run_id,
                "collision": collision,
                "f_first": int(f_first[0]),
                "tta_s": float(tta[0]),
                "alarm": bool(f_first[0] >= 0),
                "stable_frame": stable,
                "stabilization_s": (stable - int(frames[0])) * frame_dt_s,
                "final_decision": bool(decisions(prob[-1:], threshold)[0]),
                "score": float(prob.max()),
            }
        )
    return pd.DataFrame(rows)


def run_summary(per_run: pd.DataFrame) -> dict[str, float]:
    """``tta_mean_s`` (over detected collision runs), ``detection_rate`` (collision runs warned),
    ``false_alarm_rate`` (non-collision runs with any alarm), ``stabilization_mean_s``."""
    if len(per_run) == 0:
        nan = float("nan")
        return {
            "tta_mean_s": nan,
            "detection_rate": nan,
            "false_alarm_rate": nan,
            "stabilization_mean_s": nan,
        }
    col = per_run[per_run["collision"]]
    neg = per_run[~per_run["collision"]]
    tta = col["tta_s"].dropna()
    return {
        "tta_mean_s": float(tta.mean()) if len(tta) else float("nan"),
        "detection_rate": float(col["alarm"].mean()) if len(col) else float("nan"),
        "false_alarm_rate": float(neg["alarm"].mean()) if len(neg) else float("nan"),
        "stabilization_mean_s": float(per_run["stabilization_s"].mean()),
    }


def run_scores(curves: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """``run_id, collision, score``: each run's highest probability over its run curve (a run alarms at
    a threshold iff its score reaches it), the run-level ranking score of average precision."""
    score = curves.groupby("run_id")["probability"].max()
    collision = runs.set_index("run_id")["collision"].astype(bool)
    out = pd.DataFrame({"run_id": score.index, "score": score.to_numpy()})
    out["collision"] = collision.reindex(out["run_id"]).to_numpy(dtype=bool)
    return out[["run_id", "collision", "score"]]


TTA_FA_THRESHOLDS = np.round(np.linspace(0.02, 0.98, 49), 4)
"""Decision thresholds of the TTA-false-alarm curve."""


def tta_false_alarm_curve(
    curves: pd.DataFrame, runs: pd.DataFrame, frame_dt_s: float, thresholds: np.ndarray = TTA_FA_THRESHOLDS
) -> pd.DataFrame:
    """Per threshold: ``threshold, false_alarm_rate, detection_rate, tta_mean_s`` (mean over the
    collision runs of eq. 15's TTA, a missed collision counting 0 s, the accident-anticipation
    convention of scoring late and missing alike): :func:`run_level`'s figures at every threshold,
    from one pass over the runs (:func:`_crossings`)."""
    thr = np.asarray(thresholds, dtype=np.float64)
    alarms, is_col, ttas = [], [], []
    for _, _, _, collision, f_first, tta in _crossings(curves, runs, frame_dt_s, thr):
        alarms.append(f_first >= 0)
        is_col.append(collision)
        if collision:
            ttas.append(np.nan_to_num(tta, nan=0.0))
    alarm = np.array(alarms, dtype=bool).reshape(len(alarms), len(thr))
    col = np.array(is_col, dtype=bool)
    nan = np.full(len(thr), math.nan)
    return pd.DataFrame(
        {
            "threshold": thr,
            "false_alarm_rate": alarm[~col].mean(axis=0) if (~col).any() else nan,
            "detection_rate": alarm[col].mean(axis=0) if col.any() else nan,
            "tta_mean_s": np.array(ttas).mean(axis=0) if ttas else nan,
        }
    )


def operating_curve(
    curves: pd.DataFrame, runs: pd.DataFrame, frame_dt_s: float, thresholds: np.ndarray = TTA_FA_THRESHOLDS
) -> pd.DataFrame:
    """Per threshold: ``threshold, detection_rate, false_alarm_rate`` (runs without a collision),
    ``safe_false_alarm_rate`` (safe runs; all runs without a collision where ``runs`` has no ``kind``),
    ``near_miss_warned_rate`` (near misses warned; NaN without any) and ``tta_mean_s`` (over the
    collision runs, a miss counting 0 s): :func:`tta_false_alarm_curve` with false alarms on safe runs
    apart from warned near misses (:class:`core.tables.RunKind`)."""
    thr = np.asarray(thresholds, dtype=np.float64)
    near_of = (
        dict(zip(runs["run_id"], runs["kind"].astype(str) == RunKind.NEAR_MISS.value, strict=True))
        if "kind" in runs.columns
        else {}
    )
    alarms, is_col, is_near, ttas = [], [], [], []
    for run_id, _, _, collision, f_first, tta in _crossings(curves, runs, frame_dt_s, thr):
        alarms.append(f_first >= 0)
        is_col.append(collision)
        is_near.append(not collision and bool(near_of.get(run_id, False)))
        if collision:
            ttas.append(np.nan_to_num(tta, nan=0.0))
    alarm = np.array(alarms, dtype=bool).reshape(len(alarms), len(thr))
    col, near = np.array(is_col, dtype=bool), np.array(is_near, dtype=bool)

    def share(mask: np.ndarray) -> np.ndarray:
        return alarm[mask].mean(axis=0) if mask.any() else np.full(len(thr), math.nan)

    return pd.DataFrame(
        {
            "threshold": thr,
            "detection_rate": share(col),
            "false_alarm_rate": share(~col),
            "safe_false_alarm_rate": share(~col & ~near),
            "near_miss_warned_rate": share(near),
            "tta_mean_s": np.array(ttas).mean(axis=0) if ttas else np.full(len(thr), math.nan),
        }
    )


def threshold_for_false_alarm(scores: pd.DataFrame, target: float) -> float:
    """The lowest threshold whose run-level false-alarm rate over ``scores`` (:func:`run_scores`) is
    at most ``target``: just above the ``k``-th highest non-collision score, ``k = floor(target * n)``
    runs being allowed to alarm (1.0 + tiny when none may)."""
    neg = np.sort(scores.loc[~scores["collision"], "score"].to_numpy(dtype=np.float64))[::-1]
    if len(neg) == 0:
        return 0.5
    k = math.floor(target * len(neg) + 1e-9)
    return float(np.nextafter(neg[k], np.inf)) if k < len(neg) else float(neg[-1])


OPERATING_RULES = ("false_alarm", "detection", "max_f1", "cost")
"""How an operating threshold is chosen on run scores (:func:`choose_threshold`)."""

FALSE_ALARM_RUNS = ("non_collision", "safe")
"""Which runs a false alarm is counted on: every run without a collision, or safe runs only (near
misses neither in the numerator nor the denominator: a warned near miss is not a false alarm)."""


def _negatives(scores: pd.DataFrame, false_alarm_on: str) -> np.ndarray:
    """Mask of the runs a false alarm is counted on (:data:`FALSE_ALARM_RUNS`)."""
    neg = ~scores["collision"].to_numpy(dtype=bool)
    if false_alarm_on == "safe" and "near_miss" in scores.columns:
        neg &= ~scores["near_miss"].to_numpy(dtype=bool)
    return neg


def choose_threshold(
    scores: pd.DataFrame,
    rule: str = "false_alarm",
    *,
    target_false_alarm: float = 0.1,
    target_detection: float = 0.8,
    cost_ratio: float = 10.0,
    false_alarm_on: str = "non_collision",
) -> float:
    """The operating threshold on run scores (``run_id, collision, score`` and optionally ``near_miss``,
    :func:`run_scores`) by ``rule`` (:data:`OPERATING_RULES`); false alarms are counted on the runs
    ``false_alarm_on`` names (:data:`FALSE_ALARM_RUNS`), and every other rule's false positives too.

    ``false_alarm``: the lowest threshold whose false-alarm rate is at most ``target_false_alarm`` (the
    highest detection there, :func:`threshold_for_false_alarm`). ``detection``: the highest threshold
    that warns at least ``target_detection`` of the collision runs (the fewest false alarms there).
    ``max_f1``: the threshold of the highest run-level F1 (collision runs positive). ``cost``: the
    lowest ``cost_ratio * missed collisions + false alarms`` (a miss costs ``cost_ratio`` false alarms).
    Ties go to the highest threshold (fewer alarms)."""
    neg_mask = _negatives(scores, false_alarm_on)
    col_mask = scores["collision"].to_numpy(dtype=bool)
    score = scores["score"].to_numpy(dtype=np.float64)
    if rule == "false_alarm":
        kept = scores[col_mask | neg_mask]
        return threshold_for_false_alarm(kept, target_false_alarm)
    pos, neg = np.sort(score[col_mask])[::-1], np.sort(score[neg_mask])[::-1]
    if rule == "detection":
        if len(pos) == 0:
            return 0.5
        return float(pos[max(0, math.ceil(target_detection * len(pos) - 1e-9) - 1)])
    if rule not in ("max_f1", "cost"):
        raise ValueError(f"operating rule: expected one of {', '.join(OPERATING_RULES)}, got {rule!r}")
    everything = np.concatenate([pos, neg])
    if len(everything) == 0:
        return 0.5
    top = float(np.nextafter(everything.max(), np.inf))
    candidates = np.unique(np.concatenate([pos if rule == "max_f1" else everything, [top]]))[::-1]
    tp = (pos[None, :] >= candidates[:, None]).sum(axis=1)
    fp = (neg[None, :] >= candidates[:, None]).sum(axis=1)
    fn = len(pos) - tp
    if rule == "max_f1":
        denom = 2 * tp + fp + fn
        value = np.where(denom > 0, 2 * tp / np.maximum(denom, 1), 0.0)
        return float(candidates[int(np.argmax(value))])
    cost = cost_ratio * fn + fp
    return float(candidates[int(np.argmin(cost))])


def operating_rates(scores: pd.DataFrame, threshold: float) -> dict[str, float]:
    """At ``threshold`` on run scores (:func:`choose_threshold`'s table): ``detection_rate`` (collision
    runs warned), ``false_alarm_rate`` (runs without a collision warned), ``safe_false_alarm_rate``
    (safe runs warned) and ``near_miss_warned_rate`` (near-miss runs warned: a warned near miss, not a
    false alarm of a safe run); NaN where a group is empty or (near misses) unknown."""
    warned = scores["score"].to_numpy(dtype=np.float64) >= threshold
    col = scores["collision"].to_numpy(dtype=bool)
    near = scores["near_miss"].to_numpy(dtype=bool) if "near_miss" in scores.columns else None

    def share(mask: np.ndarray | None) -> float:
        return float(warned[mask].mean()) if mask is not None and mask.any() else math.nan

    return {
        "detection_rate": share(col),
        "false_alarm_rate": share(~col),
        "safe_false_alarm_rate": share(~col & ~near) if near is not None else share(~col),
        "near_miss_warned_rate": share(~col & near) if near is not None else math.nan,
    }


def with_near_miss(scores: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """``scores`` with ``near_miss`` from ``runs``' ``kind`` column (:class:`core.tables.RunKind`)
    where ``runs`` has one; unchanged otherwise."""
    if "kind" not in runs.columns:
        return scores
    kind = runs.set_index("run_id")["kind"].astype(str)
    near = kind.reindex(scores["run_id"]).to_numpy() == RunKind.NEAR_MISS.value
    return scores.assign(near_miss=near & ~scores["collision"].to_numpy(dtype=bool))


def anticipation_metrics(
    curves: pd.DataFrame,
    runs: pd.DataFrame,
    frame_dt_s: float,
    threshold: float,
    recall: float = 0.8,
    false_alarm_on: str = "non_collision",
) -> dict[str, float]:
    """Run-level ``ap`` (average precision of :func:`run_scores`), ``tta_at_recall_s`` (mean TTA over
    the collision runs at the highest threshold that detects ``recall`` of them, missed ones 0 s) and,
    at ``threshold`` (an operating point fixed beforehand): ``op_detection_rate``,
    ``op_false_alarm_rate`` (counted on the runs ``false_alarm_on`` names, :data:`FALSE_ALARM_RUNS`,
    as the operating point's target is), ``op_tta_mean_s`` (missed ones 0 s)."""
    from sklearn.metrics import average_precision_score

    nan = math.nan
    keys = ("ap", "tta_at_recall_s", "op_detection_rate", "op_false_alarm_rate", "op_tta_mean_s")
    if len(curves) == 0:
        return {**dict.fromkeys(keys, nan), "op_threshold": float(threshold)}
    scores = run_scores(curves, runs)
    y = scores["collision"].to_numpy(dtype=int)
    ap = float(average_precision_score(y, scores["score"])) if len(np.unique(y)) == 2 else nan
    col = np.sort(scores.loc[scores["collision"], "score"].to_numpy(dtype=np.float64))[::-1]
    tta_rec = nan
    if len(col):
        t_rec = float(col[max(0, math.ceil(recall * len(col)) - 1)])
        at = run_level(curves, runs, frame_dt_s, t_rec)
        tta_rec = float(at.loc[at["collision"], "tta_s"].fillna(0.0).mean())
    op = run_level(curves, runs, frame_dt_s, threshold)
    c = op[op["collision"]]
    n = op[_negatives(with_near_miss(op, runs), false_alarm_on)]
    return {
        "ap": ap,
        "tta_at_recall_s": tta_rec,
        "op_threshold": float(threshold),
        "op_detection_rate": float(c["alarm"].mean()) if len(c) else nan,
        "op_false_alarm_rate": float(n["alarm"].mean()) if len(n) else nan,
        "op_tta_mean_s": float(c["tta_s"].fillna(0.0).mean()) if len(c) else nan,
    }


def warning_time_lost(
    reference: pd.DataFrame, occluded: pd.DataFrame, v2v: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per collision run present in both tables (``run_id, tta_s`` per-run outputs of :func:`run_level`):
    ``tta_ref_s, tta_occ_s``, ``wtl_s = tta_ref - tta_occ``; with ``v2v`` also ``tta_v2v_s``,
    ``wtl_v2v_s = tta_ref - tta_v2v`` and ``recovered_s = tta_v2v - tta_occ``. A missed collision counts
    as 0 s of warning."""

    def col(t: pd.DataFrame, name: str) -> pd.DataFrame:
        sub = t[t["collision"]] if "collision" in t.columns else t
        return sub[["run_id", "tta_s"]].rename(columns={"tta_s": name}).fillna({name: 0.0})

    out = col(reference, "tta_ref_s").merge(col(occluded, "tta_occ_s"), on="run_id", how="inner")
    out["wtl_s"] = out["tta_ref_s"] - out["tta_occ_s"]
    if v2v is not None:
        out = out.merge(col(v2v, "tta_v2v_s"), on="run_id", how="inner")
        out["wtl_v2v_s"] = out["tta_ref_s"] - out["tta_v2v_s"]
        out["recovered_s"] = out["tta_v2v_s"] - out["tta_occ_s"]
    return out.sort_values("run_id").reset_index(drop=True)


def mean_ci(
    values: np.ndarray | list[float], level: float = 0.95, bounds: tuple[float, float] | None = None
) -> tuple[float, float, float]:
    """Mean and Student-t confidence interval ``mean ± t_{(1+level)/2, n-1} s / sqrt(n)`` of the finite
    values, clipped to ``bounds`` (the range the metric can take, e.g. (0, 1) for a rate, so a rate of
    1.0 in four folds of five never gets an upper bound of 1.004); the interval collapses to the mean
    for one value, all NaN for none."""
    from scipy import stats

    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return (math.nan, math.nan, math.nan)
    m = float(v.mean())
    if len(v) == 1:
        return (m, m, m)
    half = float(stats.t.ppf((1 + level) / 2, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))
    lo, hi = (-math.inf, math.inf) if bounds is None else bounds
    return (m, max(m - half, lo), min(m + half, hi))


WTL_COLUMNS = ("wtl_s", "wtl_v2v_s", "recovered_s")
"""The :func:`warning_time_lost` columns :func:`warning_time_summary` summarises by default."""


def warning_time_summary(
    reference: pd.DataFrame,
    occluded: pd.DataFrame,
    v2v: pd.DataFrame | None = None,
    columns: tuple[str, ...] = WTL_COLUMNS,
) -> tuple[dict[str, float], pd.DataFrame]:
    """(summary, table): the :func:`warning_time_lost` table of the per-run tables and, over its runs,
    ``n_twins`` and for each of ``columns`` the table has ``COL`` (mean), ``COL_lo``, ``COL_hi`` (95%
    Student-t interval, :func:`mean_ci`). An empty ``reference`` or ``occluded`` gives ``({}, empty)``."""
    if len(reference) == 0 or len(occluded) == 0:
        return {}, pd.DataFrame()
    table = warning_time_lost(reference, occluded, v2v)
    out: dict[str, float] = {"n_twins": float(len(table))}
    for col in columns:
        if col in table.columns:
            out[col], out[f"{col}_lo"], out[f"{col}_hi"] = mean_ci(table[col].to_numpy(dtype=np.float64))
    return out, table
