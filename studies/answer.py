"""The study's answer: the paired effect of each change the study makes, on run-level outcomes, per
encounter kind and pooled.

A study's cells share the seed and the run ids, so run ``i`` of one cell and run ``i`` of another are
the same encounter (the same trajectories wherever the sweep leaves ``scenario`` and ``sim`` alone), and
a cell's perception twins are the same runs perceived without buildings or without V2V. Every
comparison is therefore paired: the effect is the difference of a run-level metric between the two
sides, and its 95% CI comes from a paired bootstrap that resamples run ids once for both sides.

Comparisons: for each swept key, the cells that differ only in that key, each value against the key's
first value (same network and other keys); for each cell with twins, ``buildings`` (no buildings ->
the cell's occluded ego-only perception: the warning the buildings cost) and ``v2v`` (ego-only -> the
cell with V2V: the warning V2V recovers). A difference whose CI contains 0 is not significant.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from sightline.studies.glossary import BY_NAME, header
from sightline.studies.results import StudyResults
from sightline.studies.schema import Twin

ANSWER_METRICS: dict[str, str] = {
    name: BY_NAME[name].text
    for name in (
        "warning_s",
        "detection_rate",
        "false_alarm_rate",
        "near_miss_warned_rate",
        "false_alarm_safe_rate",
        "auc_runs",
    )
}
"""The run-level metrics of the answer, with what each means (:data:`studies.glossary.TERMS`)."""

ANSWER_FILE = "answer.csv"
"""The answer's file in a study folder (:data:`ANSWER_COLUMNS`), written with the report."""

ALL_ENCOUNTERS = "all"
"""The encounter label of the pooled rows."""

ANSWER_COLUMNS = (
    "comparison",
    "network",
    "from",
    "to",
    "encounter",
    "metric",
    "from_value",
    "to_value",
    "effect",
    "lo",
    "hi",
    "n_runs",
    "significant",
)
"""The columns of ``answer.csv``, one row per (comparison, encounter, metric)."""


@dataclass(frozen=True)
class Side:
    """One side of a comparison: its label and its per-run outcomes (``run_id``, ``encounter``,
    ``collision``, ``alarm``, ``tta_s``; one row per run)."""

    label: str
    runs: pd.DataFrame


@dataclass(frozen=True)
class Comparison:
    """Two sides over the same runs: ``name`` says what changes (a swept key, ``buildings``, ``v2v``)."""

    name: str
    network: str
    a: Side
    b: Side


def _auc(score: np.ndarray, positive: np.ndarray) -> np.ndarray:
    """ROC-AUC of each row of ``score`` against ``positive`` (both resamples x runs), ties counted
    half (the Mann-Whitney statistic over average ranks); NaN where a row lacks either class."""
    from scipy.stats import rankdata

    ranks = rankdata(score, axis=1)
    n1 = positive.sum(axis=1).astype(np.float64)
    n0 = positive.shape[1] - n1
    with np.errstate(invalid="ignore", divide="ignore"):
        auc = ((ranks * positive).sum(axis=1) - n1 * (n1 + 1) / 2) / (n1 * n0)
    return np.where((n1 > 0) & (n0 > 0), auc, np.nan)


def _metric_matrix(
    collision: np.ndarray,
    alarm: np.ndarray,
    warning_s: np.ndarray,
    near_miss: np.ndarray,
    score: np.ndarray,
    idx: np.ndarray,
) -> dict[str, np.ndarray]:
    """Each metric of :data:`ANSWER_METRICS` for every row of ``idx`` (resamples x runs, indices)."""
    c = collision[idx]
    a = alarm[idx]
    w = warning_s[idx]
    nm = near_miss[idx] & ~c
    safe = ~c & ~nm
    sc = score[idx]
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "warning_s": np.where(c, w, 0.0).sum(axis=1) / c.sum(axis=1),
            "detection_rate": (a & c).sum(axis=1) / c.sum(axis=1),
            "false_alarm_rate": (a & ~c).sum(axis=1) / (~c).sum(axis=1),
            "near_miss_warned_rate": (a & nm).sum(axis=1) / nm.sum(axis=1),
            "false_alarm_safe_rate": (a & safe).sum(axis=1) / safe.sum(axis=1),
            "auc_runs": _auc(sc, c) if np.isfinite(score).all() else np.full(len(idx), np.nan),
        }


Arrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""collision, alarm, warning (s, 0 unless a warned collision), near miss, score, one entry per run."""


def _arrays(side: pd.DataFrame) -> Arrays:
    collision = side["collision"].to_numpy(dtype=bool)
    alarm = side["alarm"].fillna(False).to_numpy(dtype=bool)
    warning = np.where(alarm & collision, side["tta_s"].fillna(0.0).to_numpy(dtype=np.float64), 0.0)
    near_miss = (
        side["near_miss"].to_numpy(dtype=bool) if "near_miss" in side.columns else np.zeros(len(side), bool)
    )
    score = (
        side["score"].to_numpy(dtype=np.float64) if "score" in side.columns else np.full(len(side), np.nan)
    )
    return collision, alarm, np.maximum(warning, 0.0), near_miss, score


def paired_effects(comparison: Comparison, n_boot: int, seed: int) -> list[dict[str, Any]]:
    """The rows of :data:`ANSWER_COLUMNS` for one comparison: per encounter kind and pooled, each metric
    on both sides over the runs both sides hold, the effect (b - a) and its paired bootstrap 95% CI
    (``n_boot`` resamples of run ids from ``numpy.random.default_rng(seed)``, one draw for all
    metrics and both sides)."""
    a, b = (
        side.runs.assign(near_miss=side.runs.get("near_miss", False)) for side in (comparison.a, comparison.b)
    )
    merged = a.merge(b, on="run_id", suffixes=("_a", "_b"))
    merged = merged.sort_values("run_id", kind="stable").reset_index(drop=True)
    groups = [(ALL_ENCOUNTERS, merged)] + [
        (str(k), g.reset_index(drop=True)) for k, g in merged.groupby("encounter_a", sort=True)
    ]
    rows: list[dict[str, Any]] = []
    for encounter, g in groups:
        n = len(g)
        if n == 0:
            continue
        sides = []
        for s in ("a", "b"):
            cols = ["collision", "alarm", "tta_s", "near_miss", "score"]
            part = g[[f"{c}_{s}" for c in cols if f"{c}_{s}" in g.columns]]
            part.columns = [c for c in cols if f"{c}_{s}" in g.columns]
            sides.append(_arrays(part))
        full = np.arange(n)[None, :]
        point = [_metric_matrix(*arrs, full) for arrs in sides]
        rng = np.random.default_rng(seed)
        idx = rng.integers(0, n, size=(max(n_boot, 1), n)) if n_boot > 0 else full
        boot = [_metric_matrix(*arrs, idx) for arrs in sides]
        for metric in ANSWER_METRICS:
            va, vb = float(point[0][metric][0]), float(point[1][metric][0])
            diffs = boot[1][metric] - boot[0][metric]
            diffs = diffs[np.isfinite(diffs)]
            lo, hi = (
                np.percentile(diffs, [2.5, 97.5]).tolist() if n_boot > 0 and len(diffs) else [np.nan, np.nan]
            )
            effect = vb - va
            rows.append(
                {
                    "comparison": comparison.name,
                    "network": comparison.network,
                    "from": comparison.a.label,
                    "to": comparison.b.label,
                    "encounter": encounter,
                    "metric": metric,
                    "from_value": va,
                    "to_value": vb,
                    "effect": effect,
                    "lo": float(lo),
                    "hi": float(hi),
                    "n_runs": n,
                    "significant": bool(np.isfinite(lo) and np.isfinite(hi) and (lo > 0 or hi < 0)),
                }
            )
    return rows


def answer_table(comparisons: Sequence[Comparison], n_boot: int, seed: int) -> pd.DataFrame:
    """``answer.csv``: :func:`paired_effects` of every comparison, in order."""
    rows = [row for c in comparisons for row in paired_effects(c, n_boot, seed)]
    return pd.DataFrame(rows, columns=list(ANSWER_COLUMNS))


def _ci(effect: float, lo: float, hi: float, sign: float = 1.0) -> str:
    a, b = sorted((sign * lo + 0.0, sign * hi + 0.0))  # + 0.0: no "-0.00"
    return f"{sign * effect + 0.0:.2f} s [{a:.2f}, {b:.2f}]"


def _where(encounter: str) -> str:
    return "over all encounters" if encounter == ALL_ENCOUNTERS else f"at {encounter} encounters"


FALSE_ALARM_WORDS = (
    ("false_alarm_safe_rate", "false alarms on safe runs"),
    ("near_miss_warned_rate", "warned near misses"),
)
"""What a swept comparison's sentence says of the warnings on runs without a collision: false alarms
on safe runs and warned near misses apart (a warned near miss is no false alarm of a safe run)."""


def answer_sentences(table: pd.DataFrame) -> list[str]:
    """Plain sentences, "not significant" wherever the CI contains 0. One per swept comparison (the
    mean warning time's change pooled and per encounter kind, and the pooled changes of the false alarms
    on safe runs and of the warned near misses that came with it, :data:`FALSE_ALARM_WORDS`) and one
    per cell with twins (per encounter: the warning time the buildings cost and the part of it V2V
    recovered)."""
    lines = []
    warn = table[table["metric"] == "warning_s"]
    twin = warn["comparison"].isin(list(TWIN_COMPARISONS))
    for (name, network, a, b), g in warn[~twin].groupby(["comparison", "network", "from", "to"], sort=False):
        parts = []
        for _, r in g.iterrows():
            verdict = "" if r["significant"] else ", not significant"
            parts.append(
                f"{r['effect']:+.2f} s [{r['lo']:.2f}, {r['hi']:.2f}] {_where(r['encounter'])} "
                f"({r['from_value']:.2f} -> {r['to_value']:.2f} s, {int(r['n_runs'])} runs{verdict})"
            )
        pooled = table[
            (table["comparison"] == name)
            & (table["network"] == network)
            & (table["from"] == a)
            & (table["to"] == b)
            & (table["encounter"] == ALL_ENCOUNTERS)
        ].set_index("metric")
        tail = ""
        for metric, label in FALSE_ALARM_WORDS:
            if metric not in pooled.index:
                continue
            f = pooled.loc[metric]
            if not (np.isfinite(f["from_value"]) or np.isfinite(f["to_value"])):
                continue
            verdict = "" if f["significant"] else ", not significant"
            tail += (
                f"; {label} {f['from_value']:.2f} -> {f['to_value']:.2f} "
                f"({f['effect']:+.2f} [{f['lo']:.2f}, {f['hi']:.2f}]{verdict})"
            )
        lines.append(f"{name} {a} -> {b} on {network}: mean warning " + "; ".join(parts) + tail + ".")
    for where, g in warn[twin].groupby("network", sort=False):
        parts = []
        for encounter, e in g.groupby("encounter", sort=False):
            said = []
            lost = e[e["comparison"] == "buildings"]
            rec = e[e["comparison"] == "v2v"]
            if len(lost):
                r = lost.iloc[0]  # effect = occluded - no buildings = -(warning time lost)
                ns = "" if r["significant"] else " (not significant)"
                said.append(f"the buildings cost {_ci(r['effect'], r['lo'], r['hi'], -1.0)}{ns}")
            if len(rec):
                r = rec.iloc[0]
                ns = "" if r["significant"] else " (not significant)"
                said.append(f"V2V recovered {_ci(r['effect'], r['lo'], r['hi'])}{ns}")
            n = int(e["n_runs"].iloc[0])
            parts.append(f"{_where(str(encounter))} ({n} runs) " + " and ".join(said))
        lines.append(f"{where}: " + "; ".join(parts) + ".")
    return lines


TWIN_COMPARISONS: dict[str, str] = {
    "buildings": "no buildings -> the cell's occluded ego-only perception: minus the warning time lost",
    "v2v": "the cell's ego-only twin -> the cell with V2V: the warning time recovered",
}
"""The twin comparisons of every cell with twins."""


def study_comparisons(
    results: StudyResults,
    kind: str,
    outcomes_of: Callable[[str, str], pd.DataFrame | None] | None = None,
    suffix: str = "",
) -> list[Comparison]:
    """Every comparison of a finished study (``results``) for model ``kind``: the swept keys first (in
    the sweep's order; where several keys are swept, each comparison's ``network`` names the values
    the other keys are held at, so no two rows of ``answer.csv`` share a label), then each cell's twins
    (:data:`TWIN_COMPARISONS`). A ``v2v`` twin comparison
    whose two sides are the same outcomes (a cell without V2V) is left out: it says nothing.
    ``outcomes_of(cell_id, variant)``: the per-run outcomes of a side (default: the study's,
    :meth:`StudyResults.outcomes_of`); ``suffix`` is added to every comparison's name."""
    get = outcomes_of or (lambda cell_id, variant: results.outcomes_of(cell_id, variant, kind))
    cells = results.done_cells
    keys = results.sweep_keys
    sides: dict[str, Side] = {}
    for cell in cells:
        runs = get(cell.id, Twin.MAIN)
        if runs is not None:
            sides[cell.id] = Side(cell.id, runs)
    out: list[Comparison] = []
    for key in keys:
        baseline: dict[tuple[Any, ...], Any] = {}
        for cell in cells:
            if cell.id not in sides:
                continue
            others = tuple(sorted((k, repr(v)) for k, v in cell.values.items() if k != key))
            first = baseline.setdefault((cell.network, others), cell)
            if first is cell:
                continue
            a = Side(f"{first.values[key]}", sides[first.id].runs)
            b = Side(f"{cell.values[key]}", sides[cell.id].runs)
            held = cell.value_text([k for k in keys if k != key])
            where = f"{cell.network} {held}" if held else cell.network
            out.append(Comparison(key + suffix, where, a, b))
    for cell in cells:
        if cell.id not in sides:
            continue
        ref = get(cell.id, Twin.REFERENCE)
        ego = get(cell.id, Twin.EGO_ONLY)
        main = sides[cell.id]
        values = cell.value_text(keys)
        where = f"{cell.network}{' ' + values if values else ''} ({cell.id.split('_')[0]})"
        if ref is not None:
            occluded = ego if ego is not None else main.runs
            label = "buildings, ego only" if ego is not None else "buildings"
            out.append(
                Comparison("buildings" + suffix, where, Side("no buildings", ref), Side(label, occluded))
            )
        if ego is not None and not _same_outcomes(ego, main.runs):
            out.append(
                Comparison(
                    "v2v" + suffix, where, Side("buildings, ego only", ego), Side("buildings, V2V", main.runs)
                )
            )
    return out


MATCHED_SUFFIX = ", thresholds matched post hoc to {target:.2f} safe false alarms"
"""What a matched comparison's name adds to the comparison's (:func:`matched_comparisons`)."""


def matched_outcomes(
    results: StudyResults, cell_id: str, variant: str, kind: str, target: float
) -> pd.DataFrame | None:
    """One variant of a cell's per-run outcomes (:meth:`StudyResults.outcomes_of`'s columns) at the
    threshold chosen post hoc on its own evaluation runs: the lowest at which at most ``target`` of its
    safe runs warn (near misses neither counted nor in the denominator;
    :func:`models.metrics.choose_threshold`), from its streamed scores; None without scores."""
    from sightline.models.metrics import choose_threshold, run_level, run_scores, with_near_miss
    from sightline.studies.results import run_outcomes

    held = results.outcomes_of(cell_id, variant, kind)
    if held is None:
        return None
    runs = results.runs_of(cell_id)
    runs = runs[runs["run_id"].isin(held["run_id"])]
    curves = results.curves_of(cell_id, variant, kind, runs)
    if curves is None or len(curves) == 0:
        return None
    table = with_near_miss(run_scores(curves, runs), runs)
    thr = choose_threshold(table, "false_alarm", target_false_alarm=target, false_alarm_on="safe")
    per_run = run_level(curves, runs, results.cell(cell_id).frame_dt_s, thr).assign(threshold=thr)
    return run_outcomes(per_run, runs)


def matched_comparisons(results: StudyResults, kind: str, target: float) -> list[Comparison]:
    """:func:`study_comparisons` with every side (each cell and each twin) at its own threshold for
    ``target`` safe-run false alarms (:func:`matched_outcomes`), so both sides of every comparison
    warn on the same share of safe runs (at most ``target``: run counts are whole). Post hoc: the
    thresholds are chosen on the evaluation runs themselves, so a matched comparison says what the
    sides give at a common false-alarm rate, not what the deployed model does; its name says so
    (:data:`MATCHED_SUFFIX`)."""
    return study_comparisons(
        results,
        kind,
        lambda cell_id, variant: matched_outcomes(results, cell_id, variant, kind, target),
        MATCHED_SUFFIX.format(target=target),
    )


def _same_outcomes(a: pd.DataFrame, b: pd.DataFrame) -> bool:
    cols = [c for c in ("run_id", "alarm", "tta_s", "score") if c in a.columns and c in b.columns]
    x = a[cols].sort_values("run_id").reset_index(drop=True)
    y = b[cols].sort_values("run_id").reset_index(drop=True)
    return x.equals(y)


DISPLAY_METRICS = (
    "warning_s",
    "detection_rate",
    "near_miss_warned_rate",
    "false_alarm_safe_rate",
    "auc_runs",
)
"""The metrics of the Answer's table in the report (every metric is in ``answer.csv``)."""


def _signed(v: float) -> str:
    return f"{v + 0.0:+.3f}"


COMPARISON_KEY = ["comparison", "network", "from", "to"]
"""The columns of ``answer.csv`` that name one comparison."""


def repeated_comparisons(table: pd.DataFrame) -> dict[tuple[Any, ...], tuple[Any, ...]]:
    """The comparisons of ``table`` (``answer.csv``) whose every number repeats an earlier one's (the
    same runs on both sides, e.g. a cell's ego-only twin and the penetration-0 cell): each mapped to the
    first comparison with those numbers. Shown once, in the report and in the terminal."""
    first_of: dict[tuple[Any, ...], tuple[Any, ...]] = {}
    out: dict[tuple[Any, ...], tuple[Any, ...]] = {}
    for comp, g in table.groupby(COMPARISON_KEY, sort=False):
        values = np.round(g[["from_value", "to_value", "effect"]].to_numpy(dtype=float), 9).ravel().tolist()
        sig = (tuple(g["encounter"]), tuple(g["metric"]), tuple("nan" if np.isnan(v) else v for v in values))
        if sig in first_of:
            out[tuple(comp)] = first_of[sig]
        else:
            first_of[sig] = tuple(comp)
    return out


def display_table(table: pd.DataFrame) -> pd.DataFrame:
    """The answer as the report shows it: one row per (comparison, encounter), each of
    :data:`DISPLAY_METRICS` as ``effect [lo, hi]`` with ``(n.s.)`` where the CI contains 0 (``-``
    where the metric is undefined, e.g. no near miss among the runs). A comparison whose numbers repeat
    an earlier one's exactly (the same runs on both sides, e.g. a cell's ego-only twin and the
    penetration-0 cell) is shown once, its later names listed in the ``same as`` column."""
    rows: dict[tuple[Any, ...], dict[str, Any]] = {}
    shown = table[table["metric"].isin(DISPLAY_METRICS)]
    repeats = repeated_comparisons(table)
    for comp, g in shown.groupby(COMPARISON_KEY, sort=False):
        if comp in repeats:
            first = repeats[comp]
            for key in [k for k in rows if k[:4] == first]:
                rows[key]["same as"] = ", ".join(
                    filter(None, [rows[key].get("same as", ""), f"{comp[0]} {comp[1]}"])
                )
            continue
        for _, r in g.iterrows():
            key = (*comp, r["encounter"])
            row = rows.setdefault(
                key,
                {
                    "change": f"{r['comparison']}: {r['from']} -> {r['to']}",
                    "network": r["network"],
                    "encounter": r["encounter"],
                    "runs": int(r["n_runs"]),
                },
            )
            ns = "" if r["significant"] else " (n.s.)"
            row[f"Δ {header(r['metric'])}"] = (
                "-"
                if not np.isfinite(r["effect"])
                else f"{_signed(r['effect'])} [{_signed(r['lo'])}, {_signed(r['hi'])}]{ns}"
            )
    out = pd.DataFrame(list(rows.values()))
    if "same as" in out.columns:
        out["same as"] = out["same as"].fillna("")
    return out


LONG_COLUMNS = ("cell", "network", "variant", "encounter", "metric", "value", "lo", "hi", "n")
"""``summary_long.parquet``: one row per (cell, perception variant, encounter, metric)."""


def metric_rows(side: pd.DataFrame, n_boot: int, seed: int) -> list[dict[str, Any]]:
    """Each :data:`ANSWER_METRICS` metric of one set of per-run outcomes, pooled and per encounter
    kind, with its bootstrap 95% CI (``n_boot`` resamples of runs, ``default_rng(seed)``) and ``n``,
    the runs it is a share or mean of (collision runs for warning and detection, the others for false
    alarms)."""
    groups = [(ALL_ENCOUNTERS, side)] + [(str(k), g) for k, g in side.groupby("encounter", sort=True)]
    rows = []
    for encounter, g in groups:
        arrays = _arrays(g.reset_index(drop=True))
        n = len(g)
        point = _metric_matrix(*arrays, np.arange(n)[None, :])
        idx = np.random.default_rng(seed).integers(0, n, size=(n_boot, n)) if n_boot > 0 else None
        boot = _metric_matrix(*arrays, idx) if idx is not None else None
        collision, _, _, near_miss, _ = arrays
        near = near_miss & ~collision
        counts = {
            "warning_s": int(collision.sum()),
            "detection_rate": int(collision.sum()),
            "false_alarm_rate": int((~collision).sum()),
            "near_miss_warned_rate": int(near.sum()),
            "false_alarm_safe_rate": int((~collision & ~near).sum()),
            "auc_runs": n,
        }
        for metric in ANSWER_METRICS:
            lo = hi = float("nan")
            if boot is not None:
                values = boot[metric][np.isfinite(boot[metric])]
                if len(values):
                    lo, hi = (float(v) for v in np.percentile(values, [2.5, 97.5]))
            rows.append(
                {
                    "encounter": encounter,
                    "metric": metric,
                    "value": float(point[metric][0]),
                    "lo": lo,
                    "hi": hi,
                    "n": counts[metric],
                }
            )
    return rows


PAIRED_LONG: dict[str, tuple[str, str, str, float]] = {
    "wtl_s": (Twin.REFERENCE, Twin.MAIN, "warning_s", -1.0),
    "recovered_s": (Twin.EGO_ONLY, Twin.MAIN, "warning_s", 1.0),
    "wtl_ego_only_s": (Twin.REFERENCE, Twin.EGO_ONLY, "warning_s", -1.0),
}
"""The paired twin rows of a cell's ``main`` variant in ``summary_long``: metric -> (from variant, to
variant, compared metric, sign). WTL is the cell's own (no buildings minus the cell itself)."""


def channel_rows(runs: pd.DataFrame, frames: pd.DataFrame, n_boot: int, seed: int) -> list[dict[str, Any]]:
    """Each :data:`studies.evaluate.CHANNEL_METRICS` metric of one cell's frames, pooled and per
    encounter kind, with its run bootstrap 95% CI (:func:`studies.evaluate.channel_ci`) and ``n``, the
    collision runs with V2V link frames; none where ``frames`` has no channel columns or no link."""
    from sightline.studies.evaluate import channel_runs

    return channel_rows_of(runs, channel_runs(runs, frames), n_boot, seed)


def channel_rows_of(
    runs: pd.DataFrame, per_run: pd.DataFrame, n_boot: int, seed: int
) -> list[dict[str, Any]]:
    """:func:`channel_rows` from the cell's :func:`studies.evaluate.channel_runs` table."""
    from sightline.studies.evaluate import channel_ci

    if len(per_run) == 0:
        return []
    if "encounter" in runs.columns:
        encounter = per_run["run_id"].map(runs.set_index("run_id")["encounter"]).fillna("unknown").astype(str)
    else:
        encounter = pd.Series("unknown", index=per_run.index)
    groups = [(ALL_ENCOUNTERS, per_run)] + [(str(k), g) for k, g in per_run.groupby(encounter, sort=True)]
    rows = []
    for name, g in groups:
        for metric, (value, lo, hi) in channel_ci(g.reset_index(drop=True), n_boot, seed).items():
            rows.append(
                {"encounter": name, "metric": metric, "value": value, "lo": lo, "hi": hi, "n": len(g)}
            )
    return rows


def _channel_per_run(runs: pd.DataFrame, path: Any) -> pd.DataFrame:
    """:func:`studies.evaluate.channel_runs` of the cell's ``frames.parquet`` at ``path``, read piece by
    piece (whole runs, :func:`models.pieces.parquet_pieces`; the per-run rows of the pieces are those
    of the whole table); empty without the channel columns."""
    import pyarrow.parquet as pq

    from sightline.models.pieces import parquet_pieces
    from sightline.studies.evaluate import CHANNEL_FRAME_COLUMNS, channel_runs

    wanted = ["run_id", "frame", "ego_id", *CHANNEL_FRAME_COLUMNS]
    if not path.is_file() or not set(wanted) <= set(pq.read_schema(path).names):
        return channel_runs(runs, pd.DataFrame(columns=wanted))
    parts = [channel_runs(runs, piece) for piece in parquet_pieces(path, wanted)]
    parts = [p for p in parts if len(p)]
    return pd.concat(parts, ignore_index=True) if parts else channel_runs(runs, pd.DataFrame(columns=wanted))


def summary_long(results: StudyResults, kind: str) -> pd.DataFrame:
    """``summary_long.parquet``: :func:`metric_rows` of every cell and each of its perception twins for
    model ``kind``, and on the ``main`` rows the paired twin differences (:data:`PAIRED_LONG`, with
    their paired bootstrap CIs); tidy (one row per cell, variant, encounter and metric), so pandas users
    filter it without renaming columns; then the cell's V2V channel (:func:`channel_rows`, main variant
    only: the twins have no V2V). CIs: ``results.n_boot`` resamples, seeded by the study seed."""
    from sightline.core.tables import FRAMES_FILE

    rows = []
    n_boot, seed = results.n_boot, results.seed
    for cell in results.done_cells:
        sides = {v: results.outcomes_of(cell.id, v, kind) for v in Twin}
        for variant, side in sides.items():
            if side is None:
                continue
            for row in metric_rows(side, n_boot, seed):
                rows.append({"cell": cell.id, "network": cell.network, "variant": str(variant), **row})
        for metric, (a, b, compared, sign) in PAIRED_LONG.items():
            side_a, side_b = sides[Twin(a)], sides[Twin(b)]
            if side_a is None or side_b is None:
                continue
            if metric == "recovered_s" and _same_outcomes(side_a, side_b):
                continue
            comparison = Comparison(metric, cell.network, Side(a, side_a), Side(b, side_b))
            collisions = side_b.groupby("encounter")["collision"].sum()
            for r in paired_effects(comparison, n_boot, seed):
                if r["metric"] != compared:
                    continue
                lo, hi = sorted((sign * r["lo"], sign * r["hi"]))
                n = int(
                    side_b["collision"].sum()
                    if r["encounter"] == ALL_ENCOUNTERS
                    else collisions.get(r["encounter"], 0)
                )
                rows.append(
                    {
                        "cell": cell.id,
                        "network": cell.network,
                        "variant": str(Twin.MAIN),
                        "encounter": r["encounter"],
                        "metric": metric,
                        "value": sign * r["effect"],
                        "lo": lo,
                        "hi": hi,
                        "n": n,
                    }
                )
        runs = results.runs_of(cell.id)
        per_run = _channel_per_run(runs, results.store.dataset_dir(cell.id) / FRAMES_FILE)
        for row in channel_rows_of(runs, per_run, n_boot, seed):
            rows.append({"cell": cell.id, "network": cell.network, "variant": str(Twin.MAIN), **row})
    return pd.DataFrame(rows, columns=list(LONG_COLUMNS))
