"""Metrics against hand-computed examples (models.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from sightline.models.evaluation import METRICS, fold_table, metric_bounds
from sightline.models.metrics import (
    mean_ci,
    prefix_metrics,
    run_curves,
    run_level,
    run_summary,
    stabilization_frame,
    warning_time_lost,
)
from tests.oracles import time_to_accident


def test_prefix_metrics_hand_computed() -> None:
    y = np.array([1, 1, 1, 0, 0, 0, 0, 1])
    p = np.array([0.9, 0.6, 0.4, 0.7, 0.2, 0.1, 0.3, 0.8])
    m = prefix_metrics(y, p, 0.5)
    assert m["precision"] == pytest.approx(3 / 4)
    assert m["recall"] == pytest.approx(3 / 4)
    assert m["f1"] == pytest.approx(3 / 4)
    # positives 0.9 0.6 0.4 0.8 vs negatives 0.7 0.2 0.1 0.3: 14 of 16 pairs ranked right
    assert m["auc"] == pytest.approx(14 / 16)
    assert math.isnan(prefix_metrics(np.ones(3), np.ones(3))["auc"])


def test_tta_eq15() -> None:
    frames = np.arange(10, 30)
    prob = np.where(frames >= 17, 0.9, 0.1)
    assert time_to_accident(frames, prob, 27, 0.135) == pytest.approx(10 * 0.135)
    assert math.isnan(time_to_accident(frames, np.zeros(20), 27, 0.135))
    late = np.where(frames >= 28, 0.9, 0.1)
    assert math.isnan(time_to_accident(frames, late, 27, 0.135))
    # run_level's tta_s is the same figure (one collision run per curve)
    for run_id, p in enumerate((prob, np.zeros(20), late)):
        curves = pd.DataFrame({"run_id": run_id, "frame": frames, "probability": p})
        runs = pd.DataFrame({"run_id": [run_id], "collision": [True], "collision_frame": [27]})
        tta = run_level(curves, runs, frame_dt_s=0.135)["tta_s"].iloc[0]
        expected = time_to_accident(frames, p, 27, 0.135)
        assert (math.isnan(tta) and math.isnan(expected)) or tta == expected


def test_stabilization_frame() -> None:
    frames = np.arange(5, 15)
    prob = np.array([0.1, 0.6, 0.2, 0.7, 0.8, 0.4, 0.9, 0.9, 0.95, 0.99])
    assert stabilization_frame(frames, prob) == 11
    assert stabilization_frame(frames, np.full(10, 0.2)) == 5
    assert stabilization_frame(frames, np.r_[np.full(9, 0.2), 0.7]) == 14


def test_run_level_and_summary() -> None:
    runs = pd.DataFrame({"run_id": [1, 2], "collision": [True, False], "collision_frame": [8, -1]})
    rows = []
    for ego, tgt, shift in (("a", "b", 0.0), ("b", "a", 0.3)):
        for f in range(12):
            p1 = 0.9 if f >= 5 else 0.1
            rows.append(
                {
                    "run_id": 1,
                    "frame": f,
                    "ego_id": ego,
                    "target_id": tgt,
                    "step": f + 1,
                    "probability": min(p1 + (shift if f == 3 else 0.0), 1.0),
                }
            )
            p2 = 0.6 if f in (0, 7) else 0.1
            rows.append(
                {"run_id": 2, "frame": f, "ego_id": ego, "target_id": tgt, "step": f + 1, "probability": p2}
            )
    curves = run_curves(pd.DataFrame(rows), runs, min_prefix=2)
    assert curves[curves["run_id"] == 1]["frame"].tolist() == list(range(1, 9))
    per_run = run_level(curves, runs, frame_dt_s=0.5).set_index("run_id")
    # run 1: frame 3 crosses via track b->a (0.1 + 0.3 < 0.5, no), so first crossing is frame 5
    assert per_run.at[1, "f_first"] == 5
    assert per_run.at[1, "tta_s"] == pytest.approx((8 - 5) * 0.5)
    assert per_run.at[1, "stable_frame"] == 5
    assert per_run.at[1, "stabilization_s"] == pytest.approx((5 - 1) * 0.5)
    # run 2: frame 0 is a 1-frame prefix (ignored); frame 7 alarms, decision flips back at 8
    assert bool(per_run.at[2, "alarm"])
    assert per_run.at[2, "stable_frame"] == 8
    s = run_summary(per_run.reset_index())
    assert s["false_alarm_rate"] == 1.0
    assert s["detection_rate"] == 1.0
    assert s["tta_mean_s"] == pytest.approx(1.5)


def test_warning_time_lost() -> None:
    ref = pd.DataFrame({"run_id": [1, 2, 3], "collision": [True, True, False], "tta_s": [2.0, 1.5, np.nan]})
    occ = pd.DataFrame(
        {"run_id": [1, 2, 3], "collision": [True, True, False], "tta_s": [0.5, np.nan, np.nan]}
    )
    v2v = pd.DataFrame({"run_id": [1, 2, 3], "collision": [True, True, False], "tta_s": [1.9, 1.0, np.nan]})
    w = warning_time_lost(ref, occ, v2v).set_index("run_id")
    assert list(w.index) == [1, 2]
    assert w.at[1, "wtl_s"] == pytest.approx(1.5)
    assert w.at[2, "wtl_s"] == pytest.approx(1.5)
    assert w.at[1, "recovered_s"] == pytest.approx(1.4)
    assert w.at[2, "wtl_v2v_s"] == pytest.approx(0.5)


def test_mean_ci_student_t() -> None:
    m, lo, hi = mean_ci([0.97, 0.94, 0.95, 0.91, 0.98])
    assert m == pytest.approx(0.95)
    half = 2.7764451 * np.std([0.97, 0.94, 0.95, 0.91, 0.98], ddof=1) / math.sqrt(5)
    assert (lo, hi) == pytest.approx((0.95 - half, 0.95 + half))
    assert mean_ci([0.5]) == (0.5, 0.5, 0.5)
    assert all(math.isnan(v) for v in mean_ci([]))


def test_mean_ci_stays_in_the_metric_range() -> None:
    """Regression: a detection rate of 1.0 in four folds of five was reported as [0.991-1.004]."""
    rates = [1.0, 1.0, 0.9875, 1.0, 1.0]
    m, lo, hi = mean_ci(rates)
    assert hi > 1.0
    assert mean_ci(rates, bounds=(0.0, 1.0)) == (m, lo, 1.0)
    assert metric_bounds("detection_rate") == (0.0, 1.0) and metric_bounds("tta_mean_s") == (0.0, math.inf)
    folds = pd.DataFrame([{k: 1.0 for k, _ in METRICS} | {"detection_rate": r} for r in rates])
    summary, table = fold_table(folds)
    row = table.set_index("metric").loc["Detection rate"]
    assert row["95% CI"].endswith("-1.000]")
    assert summary.set_index("metric").loc["detection_rate", "ci_high"] == 1.0


def test_calibration_hand_computed() -> None:
    from sightline.models.metrics import brier_score, expected_calibration_error, reliability_bins

    assert brier_score(np.array([0, 1]), np.array([0.2, 0.6])) == pytest.approx((0.04 + 0.16) / 2)
    p = np.full(10, 0.75)
    assert expected_calibration_error(np.r_[np.ones(7), np.zeros(3)], p) == pytest.approx(0.05)
    assert expected_calibration_error(np.r_[np.ones(5), np.zeros(5)], p) == pytest.approx(0.25)
    bins = reliability_bins(np.array([1, 0, 1]), np.array([1.0, 0.0, 0.05]))
    assert bins["n"].tolist() == [2, 0, 0, 0, 0, 0, 0, 0, 0, 1]  # p = 1 lands in the last bin
    assert bins.loc[0, "positive_rate"] == pytest.approx(0.5)
    assert bins.loc[0, "mean_probability"] == pytest.approx(0.025)
    m = prefix_metrics(np.array([0, 1]), np.array([0.2, 0.6]))
    assert m["brier"] == pytest.approx(0.1) and "ece" in m


def _hand_curves() -> tuple[pd.DataFrame, pd.DataFrame]:
    """Runs 0, 1 collide at frame 10; 2, 3 are safe. Each curve is 0.1 until a step at frame f_up to
    the level p_up: run 0 reaches 0.9 at frame 4, run 1 0.6 at frame 8, run 2 0.7 at 5, run 3 0.3 at 2."""
    steps = {0: (4, 0.9), 1: (8, 0.6), 2: (5, 0.7), 3: (2, 0.3)}
    rows = [
        {"run_id": r, "frame": f, "probability": (up if f >= f_up else 0.1)}
        for r, (f_up, up) in steps.items()
        for f in range(11)
    ]
    runs = pd.DataFrame(
        {"run_id": [0, 1, 2, 3], "collision": [True, True, False, False], "collision_frame": [10, 10, -1, -1]}
    )
    return pd.DataFrame(rows), runs


def test_anticipation_metrics_hand_computed() -> None:
    from sightline.models.metrics import (
        anticipation_metrics,
        run_scores,
        threshold_for_false_alarm,
        tta_false_alarm_curve,
    )

    curves, runs = _hand_curves()
    scores = run_scores(curves, runs)
    assert scores["score"].tolist() == [0.9, 0.6, 0.7, 0.3]
    # half the safe runs may alarm: just above the second-highest safe score (0.3); none: above 0.7
    assert 0.3 < threshold_for_false_alarm(scores, 0.5) < 0.3 + 1e-12
    assert 0.7 < threshold_for_false_alarm(scores, 0.0) < 0.7 + 1e-12
    m = anticipation_metrics(curves, runs, 0.1, threshold=0.65)
    # ranking 0.9 (hit) 0.7 (miss) 0.6 (hit) 0.3: AP = (1/1 + 2/3) / 2
    assert m["ap"] == pytest.approx((1 + 2 / 3) / 2)
    # 80 % recall of 2 collision runs needs both: threshold 0.6, TTAs (10-4) and (10-8) frames
    assert m["tta_at_recall_s"] == pytest.approx((0.6 + 0.2) / 2)
    # at 0.65: run 0 warned 0.6 s ahead, run 1 missed (0 s), run 2 alarms, run 3 not
    assert m["op_detection_rate"] == pytest.approx(0.5)
    assert m["op_false_alarm_rate"] == pytest.approx(0.5)
    assert m["op_tta_mean_s"] == pytest.approx(0.3)
    curve = tta_false_alarm_curve(curves, runs, 0.1, np.array([0.05, 0.5, 0.95]))
    assert curve["false_alarm_rate"].tolist() == [1.0, 0.5, 0.0]
    assert curve["tta_mean_s"].tolist() == pytest.approx([1.0, 0.4, 0.0])


def test_anticipation_false_alarms_count_the_runs_the_target_counts() -> None:
    """Regression (issue 28): the cross-validated operating point's false alarms were counted on every
    run without a collision although the target is on safe runs; a warned near miss is not one."""
    from sightline.models.metrics import anticipation_metrics

    curves, runs = _hand_curves()
    runs = runs.assign(kind=["collision", "collision", "near_miss", "safe"])
    # at 0.65 run 2 (the near miss) alarms, run 3 (safe) does not
    assert anticipation_metrics(curves, runs, 0.1, threshold=0.65)["op_false_alarm_rate"] == 0.5
    safe = anticipation_metrics(curves, runs, 0.1, threshold=0.65, false_alarm_on="safe")
    assert safe["op_false_alarm_rate"] == 0.0


def test_anticipation_metrics_without_runs_are_nan() -> None:
    from sightline.models.metrics import anticipation_metrics

    curves, runs = _hand_curves()
    m = anticipation_metrics(curves.iloc[:0], runs, 0.1, threshold=0.4)
    assert m["op_threshold"] == 0.4
    assert all(math.isnan(v) for k, v in m.items() if k != "op_threshold")


def test_run_level_and_the_curve_equal_a_brute_force_scan_at_every_threshold() -> None:
    """:func:`run_level` and the one-pass curve (both on one running-maximum search) give what a
    frame-by-frame scan gives, threshold by threshold, on random curves with NaN scores, collisions
    without a collision frame, collision frames before or after the curve ends, scores equal to a
    threshold, and runs that never cross."""
    from sightline.models.metrics import TTA_FA_THRESHOLDS, run_level, tta_false_alarm_curve

    rng = np.random.default_rng(3)
    rows, runs = [], []
    for run_id in range(40):
        n = int(rng.integers(1, 30))
        first = int(rng.integers(0, 5))
        prob = rng.random(n) * rng.random()
        exact = rng.random(n) < 0.3  # a score equal to a threshold reaches it
        prob[exact] = rng.choice(TTA_FA_THRESHOLDS, int(exact.sum()))
        prob[rng.random(n) < 0.1] = np.nan
        rows += [{"run_id": run_id, "frame": first + k, "probability": p} for k, p in enumerate(prob)]
        collision = bool(rng.random() < 0.5)
        cf = int(first + rng.integers(-2, n + 2)) if collision and rng.random() < 0.9 else -1
        runs.append({"run_id": run_id, "collision": collision, "collision_frame": cf})
    curves, runs_df = pd.DataFrame(rows), pd.DataFrame(runs)

    def scan(t: float) -> list[tuple[int, float]]:
        out = []
        for r in runs:
            g = curves[curves["run_id"] == r["run_id"]]
            first = next((int(f) for f, p in zip(g["frame"], g["probability"], strict=True) if p >= t), -1)
            warned = r["collision"] and r["collision_frame"] >= 0 and 0 <= first <= r["collision_frame"]
            out.append((first, (r["collision_frame"] - first) * 0.1 if warned else math.nan))
        return out

    curve = tta_false_alarm_curve(curves, runs_df, 0.1)
    col = runs_df["collision"].to_numpy()
    for t, got in zip(TTA_FA_THRESHOLDS, curve.itertuples(), strict=True):
        ref = scan(float(t))
        per_run = run_level(curves, runs_df, 0.1, float(t))
        assert per_run["f_first"].tolist() == [f for f, _ in ref]
        np.testing.assert_allclose(per_run["tta_s"], [x for _, x in ref], atol=1e-12)
        alarm = np.array([f >= 0 for f, _ in ref])
        tta = np.nan_to_num(np.array([x for _, x in ref]), nan=0.0)
        assert got.false_alarm_rate == float(alarm[~col].mean())
        assert got.detection_rate == float(alarm[col].mean())
        assert got.tta_mean_s == pytest.approx(float(tta[col].mean()), abs=1e-12)


def _op_table() -> pd.DataFrame:
    """Four collision runs (0.9, 0.8, 0.6, 0.3), two near misses (0.85, 0.7), four safe runs
    (0.75, 0.5, 0.4, 0.2)."""
    return pd.DataFrame(
        {
            "run_id": range(10),
            "collision": [True] * 4 + [False] * 6,
            "near_miss": [False] * 4 + [True, True] + [False] * 4,
            "score": [0.9, 0.8, 0.6, 0.3, 0.85, 0.7, 0.75, 0.5, 0.4, 0.2],
        }
    )


def test_choose_threshold_false_alarm_on_safe_runs_excludes_near_misses() -> None:
    """Target 0.25 on the 4 safe runs lets floor(0.25 * 4) = 1 alarm: just above the 2nd highest safe
    score (0.5); on all 6 non-collision runs floor(1.5) = 1 alarms: just above 0.75 (the 2nd highest)."""
    from sightline.models.metrics import choose_threshold, operating_rates

    t = _op_table()
    safe = choose_threshold(t, "false_alarm", target_false_alarm=0.25, false_alarm_on="safe")
    assert safe == np.nextafter(0.5, np.inf)
    every = choose_threshold(t, "false_alarm", target_false_alarm=0.25)
    assert every == np.nextafter(0.75, np.inf)
    rates = operating_rates(t, safe)
    assert rates["detection_rate"] == 0.75  # 0.9, 0.8, 0.6
    assert rates["safe_false_alarm_rate"] == 0.25  # 0.75
    assert rates["near_miss_warned_rate"] == 1.0  # 0.85, 0.7: warned near misses, not false alarms
    assert rates["false_alarm_rate"] == 0.5  # 3 of the 6 non-collision runs
    no_kind = operating_rates(t.drop(columns="near_miss"), safe)
    assert no_kind["safe_false_alarm_rate"] == 0.5 and math.isnan(no_kind["near_miss_warned_rate"])


def test_choose_threshold_detection_f1_and_cost_rules() -> None:
    """Detection >= 0.5 of 4 collisions: the 2nd highest collision score (0.8); >= 0.6: ceil(2.4) = 3rd
    (0.6). Max F1 on safe runs: at 0.9 F1 2/5, 0.8 4/6, 0.6 (tp 3, fp 1, fn 1) 6/8, 0.3 (tp 4, fp 3)
    8/11: 0.6. Cost 10 per miss on safe runs: 0.3 costs 3 (no miss), 0.6 costs 10 + 1: 0.3. Cost 0.5
    per miss: 0.8 costs 1 (two misses, no safe alarm), less than alarming nothing (2), 0.9 (1.5), 0.75
    (1 + 1) or 0.6 (0.5 + 1)."""
    from sightline.models.metrics import choose_threshold

    t = _op_table()
    assert choose_threshold(t, "detection", target_detection=0.5) == 0.8
    assert choose_threshold(t, "detection", target_detection=0.6) == 0.6
    assert choose_threshold(t, "detection", target_detection=1.0) == 0.3
    assert choose_threshold(t, "max_f1", false_alarm_on="safe") == 0.6
    assert choose_threshold(t, "cost", cost_ratio=10.0, false_alarm_on="safe") == 0.3
    assert choose_threshold(t, "cost", cost_ratio=0.5, false_alarm_on="safe") == 0.8
    with pytest.raises(ValueError, match="operating rule"):
        choose_threshold(t, "best")


def test_with_near_miss_reads_the_runs_kind() -> None:
    from sightline.models.metrics import with_near_miss

    t = _op_table().drop(columns="near_miss")
    runs = pd.DataFrame({"run_id": range(10), "kind": ["collision"] * 4 + ["near_miss"] * 2 + ["safe"] * 4})
    assert with_near_miss(t, runs)["near_miss"].tolist() == [False] * 4 + [True, True] + [False] * 4
    assert "near_miss" not in with_near_miss(t, runs.drop(columns="kind")).columns


def test_operating_curve_counts_false_alarms_on_safe_runs_and_misses_as_zero() -> None:
    """One collision run (risk 0.1, 0.3, 0.7, 0.9 at frames 0-3, impact at frame 3), a near miss peaking
    at 0.8 and a safe run at 0.6, frame period 0.5 s. At 0.5: all warned, TTA (3 - 2) * 0.5; at 0.75:
    the safe run not, TTA 0 s (first at frame 3, the impact); at 0.95 nothing, the miss counting 0 s."""
    from sightline.models.metrics import operating_curve

    curves = pd.DataFrame(
        {
            "run_id": [0, 0, 0, 0, 1, 2],
            "frame": [0, 1, 2, 3, 0, 0],
            "probability": [0.1, 0.3, 0.7, 0.9, 0.8, 0.6],
        }
    )
    runs = pd.DataFrame(
        {
            "run_id": [0, 1, 2],
            "collision": [True, False, False],
            "collision_frame": [3, -1, -1],
            "kind": ["collision", "near_miss", "safe"],
        }
    )
    c = operating_curve(curves, runs, 0.5, np.array([0.5, 0.75, 0.95]))
    assert c["detection_rate"].tolist() == [1.0, 1.0, 0.0]
    assert c["safe_false_alarm_rate"].tolist() == [1.0, 0.0, 0.0]
    assert c["near_miss_warned_rate"].tolist() == [1.0, 1.0, 0.0]
    assert c["false_alarm_rate"].tolist() == [1.0, 0.5, 0.0]
    assert c["tta_mean_s"].tolist() == [0.5, 0.0, 0.0]
    plain = operating_curve(curves, runs.drop(columns="kind"), 0.5, np.array([0.75]))
    assert plain["safe_false_alarm_rate"].tolist() == [0.5] and plain["near_miss_warned_rate"].isna().all()


def test_binary_scores_are_scikit_learns_bit_for_bit() -> None:
    """The bootstrap's fast precision/recall/F1/AUC equal scikit-learn's exactly: ties (rounded
    scores), float32 and float64 scores, one class only, nothing predicted positive."""
    from sightline.models.metrics import _sklearn_scores, binary_scores

    rng = np.random.default_rng(0)
    cases = [(np.zeros(5, int), np.full(5, 0.2), 0.5), (np.ones(4, int), np.array([0.1, 0.9, 0.9, 0.4]), 0.5)]
    for _ in range(400):
        n = int(rng.integers(1, 300))
        y = (rng.random(n) < rng.random()).astype(int)
        p = np.round(rng.random(n), int(rng.integers(1, 6))).astype(rng.choice([np.float32, np.float64]))
        cases.append((y, p, float(rng.choice([0.3, 0.5, 0.9, float(p[0])]))))
    for y, p, t in cases:
        fast, ref = binary_scores(y, p, t), _sklearn_scores(y, p, t)
        assert np.array_equal(fast, ref, equal_nan=True), (fast, ref)
