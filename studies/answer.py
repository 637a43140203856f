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

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from sightline.core.tables import RunKind

ANSWER_METRICS: dict[str, str] = {
    "warning_s": "mean warning time over the collision runs, a missed collision counted as 0 (s)",
    "detection_rate": "share of the collision runs warned before the impact (run level)",
    "false_alarm_rate": "share of the runs without a collision that were warned (run level)",
    "false_alarm_near_miss_rate": "share of the near-miss runs (no collision, but a conflict measure past "
    "the conflicts thresholds, as SUMO's SSM device reports them) that were warned (run level)",
    "false_alarm_safe_rate": "share of the safe runs (neither a collision nor a near miss) that were "
    "warned (run level)",
}
"""The run-level metrics of the answer, with what each means."""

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


def run_outcomes(per_run: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """A cell's per-run model outcomes (``per_run_<kind>.parquet``: ``run_id, collision, alarm, tta_s``)
    with each run's ``encounter`` (``runs.parquet``); runs that failed are not in ``per_run``."""
    cols = ["run_id", *(c for c in ("encounter", "kind") if c in runs.columns)]
    out = per_run[["run_id", "collision", "alarm", "tta_s"]].merge(runs[cols], on="run_id", how="left")
    if "encounter" not in out.columns:
        out["encounter"] = "unknown"
    out["encounter"] = out["encounter"].fillna("unknown").astype(str)
    out["near_miss"] = out["kind"].eq(RunKind.NEAR_MISS) if "kind" in out.columns else False
    return out.drop(columns=["kind"], errors="ignore")


def _metric_matrix(
    collision: np.ndarray, alarm: np.ndarray, warning_s: np.ndarray, near_miss: np.ndarray, idx: np.ndarray
) -> dict[str, np.ndarray]:
    """Each metric of :data:`ANSWER_METRICS` for every row of ``idx`` (resamples x runs, indices)."""
    c = collision[idx]
    a = alarm[idx]
    w = warning_s[idx]
    nm = near_miss[idx] & ~c
    safe = ~c & ~nm
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "warning_s": np.where(c, w, 0.0).sum(axis=1) / c.sum(axis=1),
            "detection_rate": (a & c).sum(axis=1) / c.sum(axis=1),
            "false_alarm_rate": (a & ~c).sum(axis=1) / (~c).sum(axis=1),
            "false_alarm_near_miss_rate": (a & nm).sum(axis=1) / nm.sum(axis=1),
            "false_alarm_safe_rate": (a & safe).sum(axis=1) / safe.sum(axis=1),
        }


def _arrays(side: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    collision = side["collision"].to_numpy(dtype=bool)
    alarm = side["alarm"].fillna(False).to_numpy(dtype=bool)
    warning = np.where(alarm & collision, side["tta_s"].fillna(0.0).to_numpy(dtype=np.float64), 0.0)
    near_miss = (
        side["near_miss"].to_numpy(dtype=bool) if "near_miss" in side.columns else np.zeros(len(side), bool)
    )
    return collision, alarm, np.maximum(warning, 0.0), near_miss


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
            part = g[[f"collision_{s}", f"alarm_{s}", f"tta_s_{s}", f"near_miss_{s}"]]
            part.columns = ["collision", "alarm", "tta_s", "near_miss"]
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


def answer_sentences(table: pd.DataFrame) -> list[str]:
    """One plain sentence per (comparison, network, from, to): the mean warning time's change pooled
    and per encounter kind, each with its CI, "not significant" where the CI contains 0."""
    lines = []
    warn = table[table["metric"] == "warning_s"]
    for (name, network, a, b), g in warn.groupby(["comparison", "network", "from", "to"], sort=False):
        parts = []
        for _, r in g.iterrows():
            where = (
                "over all encounters"
                if r["encounter"] == ALL_ENCOUNTERS
                else f"in {r['encounter']} encounters"
            )
            verdict = "" if r["significant"] else ", not significant"
            parts.append(
                f"{r['effect']:+.2f} s [{r['lo']:.2f}, {r['hi']:.2f}] {where} "
                f"({r['from_value']:.2f} -> {r['to_value']:.2f} s, {int(r['n_runs'])} runs{verdict})"
            )
        lines.append(f"{name} on {network}, {a} -> {b}: mean warning time " + "; ".join(parts) + ".")
    return lines


def _side(folder: Any, kind: str, runs: pd.DataFrame, label: str) -> Side | None:
    path = folder / f"per_run_{kind}.parquet"
    if not path.is_file():
        return None
    return Side(label, run_outcomes(pd.read_parquet(path), runs))


def study_comparisons(store: Any, manifest: dict[str, Any], kind: str) -> list[Comparison]:
    """Every comparison of a finished study folder (``store``: a :class:`studies.storage.StudyDir`) for
    model ``kind``: the swept keys first (in the sweep's order), then each cell's twins."""
    from sightline.core.tables import RUNS_FILE

    cells = manifest["cells"]
    keys = list(manifest.get("sweep_keys", []))
    sides: dict[str, Side] = {}
    runs_of: dict[str, pd.DataFrame] = {}
    for cell in cells:
        folder = store.dataset_dir(cell["id"])
        if not (folder / RUNS_FILE).is_file():
            continue
        runs_of[cell["id"]] = pd.read_parquet(folder / RUNS_FILE)
        side = _side(folder, kind, runs_of[cell["id"]], cell["id"])
        if side is not None:
            sides[cell["id"]] = side
    out: list[Comparison] = []
    for key in keys:
        baseline: dict[tuple[Any, ...], dict[str, Any]] = {}
        for cell in cells:
            if cell["id"] not in sides:
                continue
            others = tuple(sorted((k, repr(v)) for k, v in cell["values"].items() if k != key))
            group = (cell["network"], others)
            first = baseline.setdefault(group, cell)
            if first is cell:
                continue
            a = Side(f"{key}={first['values'][key]}", sides[first["id"]].runs)
            b = Side(f"{key}={cell['values'][key]}", sides[cell["id"]].runs)
            out.append(Comparison(key, cell["network"], a, b))
    for cell in cells:
        if cell["id"] not in sides:
            continue
        twins = store.dataset_dir(cell["id"]) / "twins"
        ref = _side(twins / "reference", kind, runs_of[cell["id"]], "no buildings")
        ego = _side(twins / "ego_only", kind, runs_of[cell["id"]], "buildings, ego only")
        main = sides[cell["id"]]
        where = f"{cell['network']} ({cell['id']})"
        if ref is not None:
            occluded = ego if ego is not None else Side("buildings", main.runs)
            out.append(Comparison("buildings", where, ref, occluded))
        if ego is not None:
            out.append(Comparison("v2v", where, ego, Side("buildings, V2V", main.runs)))
    return out


def display_table(table: pd.DataFrame) -> pd.DataFrame:
    """The answer as the report shows it: one row per (comparison, encounter), each metric as
    ``effect [lo, hi]`` with ``(n.s.)`` where the CI contains 0."""
    rows: dict[tuple[Any, ...], dict[str, Any]] = {}
    for _, r in table.iterrows():
        key = (r["comparison"], r["network"], r["from"], r["to"], r["encounter"])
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
        row[f"Δ {r['metric']}"] = f"{r['effect']:+.3f} [{r['lo']:.3f}, {r['hi']:.3f}]{ns}"
    return pd.DataFrame(list(rows.values()))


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
        collision, _, _, near_miss = arrays
        near = near_miss & ~collision
        counts = {
            "warning_s": int(collision.sum()),
            "detection_rate": int(collision.sum()),
            "false_alarm_rate": int((~collision).sum()),
            "false_alarm_near_miss_rate": int(near.sum()),
            "false_alarm_safe_rate": int((~collision & ~near).sum()),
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


def channel_rows(runs: pd.DataFrame, frames: pd.DataFrame, n_boot: int, seed: int) -> list[dict[str, Any]]:
    """Each :data:`studies.evaluate.CHANNEL_METRICS` metric of one cell's frames, pooled and per
    encounter kind, with its run bootstrap 95% CI (:func:`studies.evaluate.channel_ci`) and ``n``, the
    collision runs with V2V link frames; none where ``frames`` has no channel columns or no link."""
    from sightline.studies.evaluate import channel_ci, channel_runs

    per_run = channel_runs(runs, frames)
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


def _channel_frames(path: Any) -> pd.DataFrame:
    """The columns of a ``frames.parquet`` that :func:`channel_rows` reads (all of them or none)."""
    import pyarrow.parquet as pq

    from sightline.studies.evaluate import CHANNEL_FRAME_COLUMNS

    wanted = ["run_id", "frame", "ego_id", *CHANNEL_FRAME_COLUMNS]
    if not path.is_file() or not set(wanted) <= set(pq.read_schema(path).names):
        return pd.DataFrame(columns=wanted)
    return pd.read_parquet(path, columns=wanted)


def summary_long(store: Any, manifest: dict[str, Any], kind: str, n_boot: int, seed: int) -> pd.DataFrame:
    """``summary_long.parquet``: :func:`metric_rows` of every cell and each of its perception twins for
    model ``kind``, then the cell's V2V channel (:func:`channel_rows`, main variant only: the twins have
    no V2V); tidy (one row per cell, variant, encounter and metric), so pandas users filter it without
    renaming columns."""
    from sightline.core.tables import FRAMES_FILE, RUNS_FILE

    rows = []
    for cell in manifest["cells"]:
        folder = store.dataset_dir(cell["id"])
        if not (folder / RUNS_FILE).is_file():
            continue
        runs = pd.read_parquet(folder / RUNS_FILE)
        for variant, where in [
            ("main", folder),
            *((t, folder / "twins" / t) for t in ("reference", "ego_only")),
        ]:
            side = _side(where, kind, runs, variant)
            if side is None:
                continue
            for row in metric_rows(side.runs, n_boot, seed):
                rows.append({"cell": cell["id"], "network": cell["network"], "variant": variant, **row})
        for row in channel_rows(runs, _channel_frames(folder / FRAMES_FILE), n_boot, seed):
            rows.append({"cell": cell["id"], "network": cell["network"], "variant": "main", **row})
    return pd.DataFrame(rows, columns=list(LONG_COLUMNS))
