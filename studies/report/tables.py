"""The report's tables, as pandas frames built from a study's results: the per-encounter headline
table, the prefix-level model table, every other ``summary.csv`` column (folded), the sensing status
shares, Table I and the warning-system table of the k-fold folders, paired TTA differences and the
phase times."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from sightline.studies.glossary import header
from sightline.studies.results import CVTable, StudyResults
from sightline.studies.schema import ModelVariant


def _numeric(series: pd.Series) -> bool:
    return bool(pd.to_numeric(series, errors="coerce").notna().all())


def short_key(key: str, keys: list[str]) -> str:
    """A sweep key's last dotted part (``occlusion.setback_m`` -> ``setback_m``) unless two keys share
    it, then the whole key."""
    last = key.split(".")[-1]
    return last if sum(k.split(".")[-1] == last for k in keys) == 1 else key


def short_cell(cell_id: str) -> str:
    """``c003`` of ``c003_cross4_setback_m-0.3``: the index part of a cell id (its folder name)."""
    return str(cell_id).split("_")[0]


def _value_text(v: Any) -> str:
    """A swept value as written in the tables: ``0.75``, ``4``, ``cross4``."""
    if isinstance(v, float | np.floating) and math.isfinite(float(v)):
        return f"{float(v):g}"
    return str(v)


def ci_text(value: Any, lo: Any = math.nan, hi: Any = math.nan, digits: int = 2) -> str:
    """``0.12 [0.05, 0.19]``; the value alone without a finite interval; ``-`` for a missing value."""

    def num(v: Any) -> float:
        try:
            return float(v)
        except (TypeError, ValueError):
            return math.nan

    v, a, b = num(value) + 0.0, num(lo) + 0.0, num(hi) + 0.0  # + 0.0: no "-0.00"
    if not math.isfinite(v):
        return "-"
    if math.isfinite(a) and math.isfinite(b):
        return f"{v:.{digits}f} [{a:.{digits}f}, {b:.{digits}f}]"
    return f"{v:.{digits}f}"


def cell_label(row: Any, keys: list[str]) -> str:
    """``c003 cross4 setback_m=0.3 size_m=2``: short cell id, network and swept values."""
    parts = [short_cell(row["cell"]), str(row["network"])]
    parts += [
        f"{short_key(k, keys)}={row[k]:g}" if isinstance(row[k], float) else f"{short_key(k, keys)}={row[k]}"
        for k in keys
        if k in row
    ]
    return " ".join(parts)


def label_noise_onset(summary: pd.DataFrame, key: str, metric: str = "f1") -> str | None:
    """Where ``metric`` starts to drop along the label-flip axis ``key``: the smallest flip share whose
    95% CI lies wholly below the clean-label (smallest share) CI, per network; None without CIs."""
    cols = {metric, f"{metric}_lo", f"{metric}_hi", key}
    if not cols <= set(summary.columns):
        return None
    parts = []
    for network, group in summary.groupby("network", sort=True) if "network" in summary else [("", summary)]:
        g = group.sort_values(key)
        clean = g.iloc[0]
        below = g[g[f"{metric}_hi"] < clean[f"{metric}_lo"]]
        where = (
            f"first below it at {below.iloc[0][key]:g} ({metric.upper()} {below.iloc[0][metric]:.3f})"
            if len(below)
            else "no share tested falls below it"
        )
        label = (str(network) + ": ") if network else ""
        parts.append(
            f"{label}{metric.upper()} {clean[metric]:.3f} [{clean[f'{metric}_lo']:.3f}, "
            f"{clean[f'{metric}_hi']:.3f}] at flip share {clean[key]:g}; {where}"
        )
    return "Where it drops (95% CIs that do not overlap): " + "; ".join(parts) + "."


ID_COLUMNS = ("cell", "network")


MAIN_METRICS = ("f1", "auc", "recall", "tta_median_s", "wtl_s", "recovered_s")
"""The metrics of the per-cell model table (:func:`main_table`), each written as ``value [lo, hi]``
(95% CI) under its glossary header (:func:`studies.glossary.header`)."""

HEADLINE_METRICS = (
    "warning_s",
    "detection_rate",
    "near_miss_warned_rate",
    "false_alarm_safe_rate",
    "auc_runs",
    "wtl_s",
    "recovered_s",
    "v2v_delivery_ratio",
    "v2v_message_age_s",
    "v2v_usable_ratio",
)
"""The run-level metrics of the headline table (:func:`headline_table`), one row per cell and encounter."""


def _collisions(summary: pd.DataFrame) -> pd.Series | None:
    """Collision runs per cell (``collision_share`` x ``runs_ok``, both of ``summary.csv``)."""
    if "collision_share" not in summary.columns:
        return None
    n = summary["runs_ok"] if "runs_ok" in summary.columns else summary.get("runs")
    if n is None:
        return None
    count = (pd.to_numeric(summary["collision_share"], errors="coerce") * n).round()
    return count.astype("Int64")


def _cell_columns(summary: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """The columns every per-cell table starts with: short cell id, network, the swept values."""
    out = pd.DataFrame(index=summary.index)
    out["cell"] = summary["cell"].map(short_cell)
    out["network"] = summary["network"]
    for k in keys:
        if k in summary.columns:
            out[short_key(k, keys)] = summary[k].map(_value_text)
    return out


def main_table(summary: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """The per-cell model table: short cell id, network, the swept values (short key names), runs,
    collision runs, and :data:`MAIN_METRICS` of the primary model as ``value [lo, hi]`` under their
    glossary headers (a metric no cell has is left out)."""
    out = _cell_columns(summary, keys)
    if "runs" in summary.columns:
        out[header("runs")] = summary["runs"]
    collisions = _collisions(summary)
    if collisions is not None:
        out[header("collisions")] = collisions
    for m in MAIN_METRICS:
        if m not in summary.columns or not summary[m].notna().any():
            continue
        lo = summary.get(f"{m}_lo", pd.Series(math.nan, index=summary.index))
        hi = summary.get(f"{m}_hi", pd.Series(math.nan, index=summary.index))
        out[header(m)] = [ci_text(v, a, b) for v, a, b in zip(summary[m], lo, hi, strict=True)]
    return out.reset_index(drop=True)


def headline_table(long: pd.DataFrame, results: StudyResults) -> pd.DataFrame:
    """The run-level headline: one row per cell and encounter kind (``all`` first: pooled), the main
    variant's :data:`HEADLINE_METRICS` from ``summary_long`` (``long``) as ``value [lo, hi]`` under
    their glossary headers, with the collision and non-collision runs each rate is over."""
    keys = results.sweep_keys
    main = long[long["variant"] == "main"]
    rows = []
    for cell in results.done_cells:
        sub = main[main["cell"] == cell.id]
        for encounter in dict.fromkeys(sub["encounter"]):
            g = sub[sub["encounter"] == encounter].set_index("metric")
            row: dict[str, Any] = {"cell": short_cell(cell.id), "network": cell.network}
            for k in keys:
                row[short_key(k, keys)] = _value_text(cell.values.get(k))
            row[header("encounter")] = encounter
            if "warning_s" in g.index:
                row[header("collisions")] = int(g.at["warning_s", "n"])
            if "false_alarm_rate" in g.index:
                row[header("runs_no_collision")] = int(g.at["false_alarm_rate", "n"])
            for m in HEADLINE_METRICS:
                if m in g.index:
                    row[header(m)] = ci_text(g.at[m, "value"], g.at[m, "lo"], g.at[m, "hi"])
            rows.append(row)
    return pd.DataFrame(rows)


def _is_status_column(column: str) -> bool:
    return "_share_" in column or column.endswith("_status_n")


def detail_table(summary: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Everything :func:`main_table` leaves out (the status shares excepted, see :func:`status_table`):
    the full cell id (its folder under ``cells/``), then every other ``summary.csv`` column, a metric
    with ``_lo``/``_hi`` bounds merged into one ``value [lo, hi]`` column."""
    shown = {*ID_COLUMNS, *keys, "runs", *MAIN_METRICS}
    shown |= {f"{m}_{b}" for m in MAIN_METRICS for b in ("lo", "hi")}
    out = pd.DataFrame(index=summary.index)
    out["cell"] = summary["cell"].map(short_cell)
    out["folder"] = summary["cell"]
    columns = list(summary.columns)
    for c in columns:
        if c in shown or _is_status_column(c) or c.endswith(("_lo", "_hi")):
            continue
        if f"{c}_lo" in summary.columns and f"{c}_hi" in summary.columns:
            lo, hi = summary[f"{c}_lo"], summary[f"{c}_hi"]
            out[header(c)] = [ci_text(v, a, b, 3) for v, a, b in zip(summary[c], lo, hi, strict=True)]
        else:
            out[header(c)] = _integral(summary[c])
    return out.reset_index(drop=True)


def _integral(col: pd.Series) -> pd.Series:
    """Counts stored as floats (``n_prefixes``, ``n_twins``) as integers; other columns unchanged."""
    values = pd.to_numeric(col, errors="coerce")
    if col.dtype.kind != "f" or not values.notna().any():
        return col
    finite = values.dropna()
    if bool((finite == finite.round()).all()) and bool((finite.abs() >= 1).any()) and finite.max() > 1:
        return values.round().astype("Int64")
    return col


def status_keys(summary: pd.DataFrame, sensor: str, prefix: str = "") -> list[str]:
    """The statuses of ``sensor`` (``cam`` / ``lidar``) that ``summary`` has share columns for, in the
    contract's order (:data:`core.tables.CAM_STATUSES`, :data:`core.tables.LIDAR_STATUSES`), then any
    other value found."""
    from sightline.studies.evaluate import SENSOR_STATUSES

    head = f"{prefix}{sensor}_share_"
    found = [c[len(head) :] for c in summary.columns if c.startswith(head)]
    known = SENSOR_STATUSES[f"{sensor}_status"]
    return [s for s in known if s in found] + sorted(s for s in found if s not in known)


def status_table(summary: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Sensing status shares per cell as percentages (``cam detected``, ``lidar out of range``, ...;
    ``ego_only`` twin columns after the main ones) and the pre-impact frame rows counted; empty when
    ``summary`` has no share column."""
    if not any("_share_" in c for c in summary.columns):
        return pd.DataFrame()
    out = _cell_columns(summary, keys)
    for prefix in ("", "ego_only_"):
        for sensor in ("cam", "lidar"):
            statuses = status_keys(summary, sensor, prefix)
            if not statuses:
                continue
            who = f"{prefix.replace('_', ' ')}{sensor}"
            n = summary.get(f"{prefix}{sensor}_status_n")
            if n is not None:
                out[f"{who} frames"] = pd.to_numeric(n, errors="coerce").round().astype("Int64")
            for status in statuses:
                share = pd.to_numeric(summary[f"{prefix}{sensor}_share_{status}"], errors="coerce")
                out[f"{who} {status.replace('_', ' ')}"] = [
                    "-" if not math.isfinite(v) else f"{100 * v:.0f}%" for v in share
                ]
    return out.reset_index(drop=True)


TABLE_I_METRICS = ("Precision", "Recall", "F1-Score", "AUC", "TTA (s)", "Detection rate", "False-alarm rate")
"""The rows of a model folder's ``cv_table.csv`` that become Table I's columns, in order."""


WARNING_METRICS = (
    "Brier score",
    "ECE",
    "AP (runs)",
    "TTA @ 80% recall (s)",
    "Threshold @ FA target",
    "Detection @ FA target",
    "False alarms @ FA target",
    "TTA @ FA target (s)",
)
"""The rows that become the warning-system table's columns: calibration, the run-level
accident-anticipation figures and the operating point chosen on the training folds."""


FEATURE_LABELS: dict[str, str] = {
    ModelVariant.PERCEIVED: "perceived",
    ModelVariant.ORACLE: "ground truth (oracle)",
    ModelVariant.INTENT: "perceived + V2V intent",
}
"""Table I's ``features`` column per training variant (:data:`studies.schema.MODEL_VARIANTS`)."""


def table_one(cv_tables: list[CVTable], metrics: tuple[str, ...] = TABLE_I_METRICS) -> pd.DataFrame:
    """Table I: one row per cross-validated model folder, the k-fold mean of each of ``metrics`` with
    its 95% CI; ``trained on`` names the training set (one per network, or per cell when a study
    retrains per cell, e.g. one per protocol), ``features`` whether the model read the perceived
    features, the ground truth (the oracle) or the perceived features with the V2V intent channels, so
    each model stands next to its perception ceiling and to what route sharing adds."""
    rows = []
    for cv in cv_tables:
        means = dict(zip(cv.table["metric"], cv.table["mean"].astype(float), strict=True))
        cis = dict(zip(cv.table["metric"], cv.table["95% CI"].astype(str), strict=True))
        row: dict[str, object] = {
            "trained on": cv.source,
            "model": cv.kind,
            "features": FEATURE_LABELS[cv.variant],
        }
        for metric in metrics:
            if metric in means:
                row[metric] = f"{means[metric]:.3f} {cis[metric]}"
        rows.append(row)
    out = pd.DataFrame(rows)
    if len(out):
        out = out.sort_values(["trained on", "model", "features"], kind="stable").reset_index(drop=True)
    return out


def phase_table(manifest: dict[str, Any]) -> pd.DataFrame:
    """Wall and CPU seconds per phase (``manifest["phases_last_session"]``, :mod:`studies.phases`),
    with CPU/wall (above 1: several cores worked), each phase's share of the wall time, its work per
    second where it counted it and its CPU by part where its tasks reported that; "other"
    (start-up, checks) makes the rows add up to the session's wall time. Written by a running
    ``study run``, the times are its clock's now (:func:`studies.phases.live_times`)."""
    from sightline.studies.phases import PHASES, live_times

    manifest = {**manifest, **(live_times(manifest.get("session_id")) or {})}
    phases = manifest.get("phases_last_session") or {}
    if not isinstance(phases, dict) or not phases:
        return pd.DataFrame()
    rows = [
        {"phase": name, "wall_s": float(v.get("wall_s", 0.0)), "cpu_s": float(v.get("cpu_s", 0.0))}
        for name, v in phases.items()
        if isinstance(v, dict)
    ]
    rows.sort(key=lambda r: PHASES.index(r["phase"]) if r["phase"] in PHASES else len(PHASES))
    table = pd.DataFrame(rows)
    total = table["wall_s"].sum()
    session = manifest.get("wall_s_last_session")
    if isinstance(session, int | float):
        if session > total:
            rows.append({"phase": "other", "wall_s": float(session) - total, "cpu_s": float("nan")})
            table = pd.DataFrame(rows)
        total = float(session)  # the wall time `study run` printed
    table.loc[len(table)] = {"phase": "total", "wall_s": total, "cpu_s": table["cpu_s"].sum()}
    table["cpu_per_wall"] = (table["cpu_s"] / table["wall_s"].where(table["wall_s"] > 0)).round(2)
    table["share"] = (table["wall_s"] / total).round(3) if total > 0 else 0.0
    table["wall_s"] = table["wall_s"].round(1)
    table["cpu_s"] = table["cpu_s"].round(1)
    table["per_s"] = [_work(phases.get(name)) for name in table["phase"]]
    table["cpu_by_part"] = [_shares(phases.get(name)) for name in table["phase"]]
    return table


def _work(entry: Any) -> str:
    """ "12.3 runs/s (40.5 ms CPU each)" of a phase entry that counted its work, with ", 600 SUMO
    drives" where its runs share drives (twins), else ""."""
    if not isinstance(entry, dict) or not isinstance(entry.get("per_s"), int | float):
        return ""
    each = entry.get("cpu_ms_per")
    drives = entry.get("drives")
    tail = f"{each:.1f} ms CPU each" if isinstance(each, int | float) else ""
    if isinstance(drives, int) and drives != entry.get("count"):
        tail = f"{tail}, {drives} SUMO drives" if tail else f"{drives} SUMO drives"
    return f"{entry['per_s']:.2f} {entry.get('unit', 'tasks')}/s" + (f" ({tail})" if tail else "")


def _shares(entry: Any) -> str:
    """ "sumo 31%, sensing 45%, ..." of a phase entry whose tasks reported CPU by part, else ""."""
    shares = entry.get("cpu_shares") if isinstance(entry, dict) else None
    if not isinstance(shares, dict):
        return ""
    return ", ".join(f"{k} {100 * v:.0f}%" for k, v in shares.items() if isinstance(v, int | float))
