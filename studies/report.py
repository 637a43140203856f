"""``sightline report DIR``: ``report.md`` and a self-contained ``report.html`` (PNG figures in
``DIR/figures/``, embedded as base64 in the HTML) from a finished study folder.

Tables: a compact main table (:func:`main_table`: short cell id, network, swept values, runs,
collision runs, F1, AUC, recall, median TTA and WTL as ``value [lo, hi]``), then, folded
(``<details>``), every other ``summary.csv`` column (:func:`detail_table`) and the sensing status
shares (:func:`status_table`).

Figures, where the data allows: collision-probability trajectories of representative runs (safe,
near miss, collision) with the twins overlaid (no buildings / occluded ego only / cooperative, as the
paper's Fig. 3-4); model comparison bars (Fig. 5); the k-fold table (Table I); the label-noise curve
(Fig. 7) when a sweep key is a ``label_flip``; metric-vs-sweep-value curves as small multiples (one
column per metric, one row per value of the other sweep keys, one line and 95% CI band per network);
heatmaps of the median TTA, recall and WTL for two-key sweeps (one panel per network, the colour
scale fitted to the values, diverging around zero for signed metrics, each value written in its
square); stacked bars of the pre-impact camera (and LiDAR) status shares per cell; paired TTA
differences against the first cell of each network (same seeds and run ids).
"""

from __future__ import annotations

import base64
import html
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sightline.core.errors import DataError
from sightline.core.tables import RUNS_FILE, SCORES_FILE, CamStatus, LidarStatus, RunKind, read_meta
from sightline.core.writing import atomic_path, atomic_write_text
from sightline.cosim.storage import write_parquet
from sightline.studies.answer import (
    ANSWER_METRICS,
    answer_sentences,
    answer_table,
    display_table,
    study_comparisons,
    summary_long,
)
from sightline.studies.glossary import GLOSSARY, glossary_lines
from sightline.studies.schema import ModelVariant, Twin, model_variant_of
from sightline.studies.storage import StudyDir

CURVE_METRICS = (
    ("f1", "F1"),
    ("auc", "AUC"),
    ("recall", "recall"),
    ("tta_median_s", "median TTA (s)"),
    ("wtl_s", "WTL (s)"),
)
"""Metrics drawn against each sweep key (:func:`fig_sweep_curves`), with their labels."""
HEATMAP_METRICS = (
    ("tta_median_s", "median TTA (s)", "tta"),
    ("recall", "recall", "recall"),
    ("wtl_s", "WTL (s)", "wtl"),
)
"""Metrics of the two-key heatmaps (:func:`fig_heatmap`): key, label, file stem."""
MIN_Y_SPAN = 0.1
"""Smallest y range of a sweep-curve column, so a constant metric is a flat line, not float noise."""
SIGNED_METRICS = frozenset({"wtl_s", "wtl_v2v_s", "recovered_s"})
"""Metrics whose sign matters: drawn with a zero line and, in heatmaps, a diverging map around zero."""
VARIANT_LABELS: dict[str, str] = {
    Twin.REFERENCE: "no buildings",
    Twin.EGO_ONLY: "occluded, ego only",
    Twin.MAIN: "this cell",
}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save_figure(fig: Any, out: Path, **kwargs: Any) -> None:
    """``fig`` as ``out`` (the suffix picks the format; 110 dpi), written atomically."""
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, **kwargs)


def _run_curve(scores: pd.DataFrame, run_id: int, kind: str) -> pd.DataFrame:
    s = scores[(scores["run_id"] == run_id) & (scores["model"] == kind)]
    curve = s.groupby("frame", as_index=False).agg(probability=("probability", "max"))
    return curve


def _first_crossing(curve: pd.DataFrame, threshold: float = 0.5) -> int | None:
    """The first frame of a run curve at or above ``threshold`` (None if it never gets there)."""
    hit = curve[curve["probability"] >= threshold]
    return int(hit["frame"].iloc[0]) if len(hit) else None


def _representative_collision(
    runs: pd.DataFrame, variants: dict[str, pd.DataFrame], kind: str, fallback: int
) -> int:
    """The collision run whose warning time lost (reference crossing minus occluded ego-only crossing,
    in frames, a missed warning counting from the collision frame) is nearest the median over the
    runs the reference warns on: the one Fig. 4 shows."""
    lost: dict[int, int] = {}
    for rid, cf in zip(runs["run_id"].tolist(), runs["collision_frame"].tolist(), strict=True):
        ref = _first_crossing(_run_curve(variants[Twin.REFERENCE], int(rid), kind))
        occ = _first_crossing(_run_curve(variants[Twin.EGO_ONLY], int(rid), kind))
        if ref is not None and ref <= cf:
            lost[int(rid)] = (cf if occ is None or occ > cf else occ) - ref
    if not lost:
        return fallback
    med = float(np.median(list(lost.values())))
    return min(lost, key=lambda r: (abs(lost[r] - med), r))


def fig_trajectories(store: StudyDir, cell: dict[str, Any], kind: str, out: Path) -> Path | None:
    """Run curves (max probability over the run's tracks per frame) of one safe, near-miss and
    collision run of ``cell``, every variant overlaid, each curve's first 0.5 crossing marked with its
    frame (the paper's Fig. 4); with twins the collision run is the representative one
    (:func:`_representative_collision`); time is frames times the cell's frame period (its
    ``meta.json``)."""
    folder = store.dataset_dir(cell["id"])
    if not (folder / SCORES_FILE).is_file():
        return None
    runs = pd.read_parquet(folder / RUNS_FILE)
    runs = runs[runs["status"] == "ok"]
    variants: dict[str, pd.DataFrame] = {Twin.MAIN: pd.read_parquet(folder / SCORES_FILE)}
    for twin in (Twin.REFERENCE, Twin.EGO_ONLY):
        p = store.variant_dir(cell["id"], twin) / SCORES_FILE
        if p.is_file():
            variants[twin] = pd.read_parquet(p)
    main_label = (
        "cooperative (V2V)"
        if Twin.EGO_ONLY in variants
        else ("occluded" if Twin.REFERENCE in variants else "")
    )
    picks = []
    for k in RunKind:
        sub = runs[runs["kind"] == k]
        if len(sub):
            rid = int(sub.sort_values("n_frames")["run_id"].iloc[len(sub) // 2])
            if k == RunKind.COLLISION and Twin.REFERENCE in variants and Twin.EGO_ONLY in variants:
                rid = _representative_collision(sub, variants, kind, rid)
            picks.append((k, rid))
    if not picks:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, len(picks), figsize=(4.2 * len(picks), 3.2), squeeze=False)
    frame_dt_s = read_meta(folder).frame_dt_s  # the twins share the cell's time base
    for ax, (k, rid) in zip(axes[0], picks, strict=True):
        for v, sc in variants.items():
            c = _run_curve(sc, rid, kind)
            label = main_label or "model" if v == Twin.MAIN else VARIANT_LABELS[v]
            line = ax.plot(c["frame"] * frame_dt_s, c["probability"], label=label, lw=1.6)[0]
            f_cross = _first_crossing(c)
            if f_cross is not None:  # the paper's Fig. 4 marks where each curve first reaches 0.5
                ax.plot(f_cross * frame_dt_s, 0.5, "o", color=line.get_color(), ms=5)
                ax.annotate(
                    f"f{f_cross}",
                    (f_cross * frame_dt_s, 0.5),
                    textcoords="offset points",
                    xytext=(2, 4 + 8 * len(ax.texts)),
                    fontsize=6,
                    color=line.get_color(),
                )
        row = runs[runs["run_id"] == rid].iloc[0]
        if bool(row["collision"]):
            ax.axvline(int(row["collision_frame"]) * frame_dt_s, color="k", ls="--", lw=1, label="collision")
        ax.axhline(0.5, color="grey", lw=0.6)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"{k.replace('_', ' ')} (run {rid})")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("collision probability")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{cell['id']}: {kind}", fontsize=9)
    fig.tight_layout()
    _save_figure(fig, out)
    plt.close(fig)
    return out


def fig_model_bars(summary: pd.DataFrame, kinds: list[str], out: Path) -> Path | None:
    """Fig. 5: precision/recall/F1/AUC per model (first cell), 95% CI error bars."""
    if len(kinds) < 2 or summary.empty:
        return None
    row = summary.iloc[0]
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.4))
    keys = ["precision", "recall", "f1", "auc"]
    width = 0.8 / len(kinds)
    for i, kind in enumerate(kinds):
        pre = "" if i == 0 else f"{kind}_"
        vals = np.array([row.get(pre + k, np.nan) for k in keys], dtype=float)
        lo = np.array([row.get(pre + k + "_lo", np.nan) for k in keys], dtype=float)
        hi = np.array([row.get(pre + k + "_hi", np.nan) for k in keys], dtype=float)
        err = np.nan_to_num(np.stack([vals - lo, hi - vals]), nan=0.0).clip(min=0)
        ax.bar(np.arange(len(keys)) + i * width, vals, width, yerr=err, capsize=2, label=kind)
    ax.set_xticks(np.arange(len(keys)) + width * (len(kinds) - 1) / 2, ["Precision", "Recall", "F1", "AUC"])
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    ax.set_title(f"model comparison ({row['cell']})", fontsize=9)
    fig.tight_layout()
    _save_figure(fig, out)
    plt.close(fig)
    return out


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


def _network_colours(networks: list[str]) -> dict[str, Any]:
    plt = _plt()
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {net: cycle[i % len(cycle)] for i, net in enumerate(networks)}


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


def fig_sweep_curves(
    summary: pd.DataFrame, key: str, others: list[str], out: Path, title: str
) -> Path | None:
    """Metrics (:data:`CURVE_METRICS`) against one sweep key as small multiples, written to ``out``
    (:meth:`SweepCurves.plot`); None where ``summary`` has nothing to draw
    (:meth:`SweepCurves.from_summary`)."""
    curves = SweepCurves.from_summary(summary, key, others)
    return None if curves is None else curves.plot(out, title)


@dataclass(frozen=True)
class SweepCurves:
    """The data of :func:`fig_sweep_curves`, computed once from ``summary.csv``'s rows, then drawn
    (:meth:`plot`): one panel row per value (combination) of the ``others`` sweep keys, one panel
    column per metric, one line per network with its 95% CI band, so no panel holds more bands than
    networks."""

    key: str
    others: list[str]
    """The other sweep keys (those ``summary`` has)."""
    metrics: list[tuple[str, str]]
    """``(column, label)`` of the :data:`CURVE_METRICS` with a value somewhere: the panel columns."""
    combos: list[tuple[Any, ...]]
    """The values of ``others`` of each panel row (``[()]`` without others)."""
    networks: list[str]
    xs: np.ndarray
    """The key's values, sorted (float)."""
    log_x: bool
    """Whether the x axis is logarithmic: the key's values are positive and span a factor of 10 or more."""
    lines: dict[
        tuple[int, int], list[tuple[str, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray] | None]]
    ]
    """Per panel ``(row, column)``: ``(network, x, y, (lo, hi) or None)`` of each network that has
    cells there, in network order."""

    @classmethod
    def from_summary(cls, summary: pd.DataFrame, key: str, others: list[str]) -> SweepCurves | None:
        """The curves of ``key`` (numeric, at least two values), or None when it has none or no
        :data:`CURVE_METRICS` column has a value."""
        if key not in summary.columns or summary[key].nunique() < 2 or not _numeric(summary[key]):
            return None
        metrics = [(m, lbl) for m, lbl in CURVE_METRICS if m in summary.columns and summary[m].notna().any()]
        if not metrics:
            return None
        others = [o for o in others if o in summary.columns]
        combos: list[tuple[Any, ...]] = (
            sorted(
                {tuple(r) for r in summary[others].itertuples(index=False)}, key=lambda t: [str(v) for v in t]
            )
            if others
            else [()]
        )
        networks = list(dict.fromkeys(summary["network"].astype(str)))
        xs = np.sort(pd.to_numeric(summary[key]).unique().astype(float))
        log_x = bool(xs.min() > 0 and xs.max() / xs.min() >= 10)
        lines: dict[tuple[int, int], list[Any]] = {}
        for r, combo in enumerate(combos):
            sub = summary
            for o, v in zip(others, combo, strict=True):
                sub = sub[sub[o] == v]
            for c, (m, _) in enumerate(metrics):
                panel = lines[(r, c)] = []
                for net in networks:
                    g = sub[sub["network"].astype(str) == net].sort_values(key)
                    if g.empty:
                        continue
                    x = pd.to_numeric(g[key]).to_numpy(dtype=float)
                    y = g[m].to_numpy(dtype=float)
                    band = None
                    if f"{m}_lo" in g.columns and f"{m}_hi" in g.columns:
                        band = (g[f"{m}_lo"].to_numpy(float), g[f"{m}_hi"].to_numpy(float))
                    panel.append((net, x, y, band))
        return cls(key, others, metrics, combos, networks, xs, log_x, lines)

    def plot(self, out: Path, title: str) -> Path:
        """Draw the panels (shared x axis, y axis shared down each column, at least
        :data:`MIN_Y_SPAN` tall; a zero line for :data:`SIGNED_METRICS`) and write them to ``out``."""
        key, others, metrics = self.key, self.others, self.metrics
        colours = _network_colours(self.networks)
        plt = _plt()
        n_rows, n_cols = len(self.combos), len(metrics)
        fig, axes = plt.subplots(
            n_rows,
            n_cols,
            figsize=(2.7 * n_cols + 0.6, 2.0 * n_rows + 0.9),
            squeeze=False,
            sharex=True,
            sharey="col",
        )
        for r, combo in enumerate(self.combos):
            for c, (m, label) in enumerate(metrics):
                ax = axes[r][c]
                for net, x, y, band in self.lines[(r, c)]:
                    ax.plot(x, y, marker="o", ms=3.5, lw=1.5, color=colours[net], label=net)
                    if band is not None:
                        ax.fill_between(x, band[0], band[1], color=colours[net], alpha=0.15, lw=0)
                if m in SIGNED_METRICS:
                    ax.axhline(0.0, color="grey", lw=0.6)
                ax.grid(alpha=0.3, lw=0.5)
                ax.tick_params(labelsize=7)
                if r == 0:
                    ax.set_title(label, fontsize=9)
                if r == n_rows - 1:
                    ax.set_xlabel(short_key(key, [key, *others]), fontsize=8)
                if c == 0 and others:
                    what = ", ".join(
                        f"{short_key(o, [key, *others])}={v}" for o, v in zip(others, combo, strict=True)
                    )
                    ax.set_ylabel(what, fontsize=8)
        for c in range(len(metrics)):  # a flat column (one value everywhere) gets a readable span
            lo, hi = axes[0][c].get_ylim()
            if hi - lo < MIN_Y_SPAN:
                mid = 0.0 if abs(lo + hi) < 1e-9 else 0.5 * (lo + hi)
                axes[0][c].set_ylim(mid - MIN_Y_SPAN / 2, mid + MIN_Y_SPAN / 2)
        if self.log_x:
            axes[0][0].set_xscale("log")
        if self.log_x or len(self.xs) <= 8:
            for ax in axes[-1]:
                ax.set_xticks(self.xs, [f"{v:g}" for v in self.xs])
                ax.minorticks_off()
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="upper right", fontsize=8, ncols=len(self.networks), frameon=False)
        fig.suptitle(f"{title} (lines: network; bands: 95% CI)", fontsize=10, x=0.01, ha="left")
        fig.tight_layout(rect=(0, 0, 1, 0.97))
        _save_figure(fig, out)
        plt.close(fig)
        return out


def _text_colour(rgba: Any) -> str:
    r, g, b = rgba[:3]
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.55 else "white"


def fig_heatmap(
    summary: pd.DataFrame, keys: list[str], metric: str, out: Path, label: str | None = None
) -> Path | None:
    """Two-key sweep heatmap of ``metric`` written to ``out`` (:meth:`Heatmap.plot`); None where
    ``summary`` has no two-by-two grid with a finite value (:meth:`Heatmap.from_summary`)."""
    heatmap = Heatmap.from_summary(summary, keys, metric)
    return None if heatmap is None else heatmap.plot(out, label)


@dataclass(frozen=True)
class Heatmap:
    """The data of :func:`fig_heatmap`, computed once from ``summary.csv``'s rows, then drawn
    (:meth:`plot`): one grid of ``metric`` per network (cells of the same values averaged), all on one
    colour scale. The scale spans the data (its min to max); a signed metric (:data:`SIGNED_METRICS`)
    gets a diverging scale centred on zero (-max|v| .. +max|v|). The key with more values runs along x."""

    metric: str
    keys: list[str]
    kx: str
    ky: str
    tables: dict[str, pd.DataFrame]
    """Per network with at least two values of each key: the grid (index ``ky``, columns ``kx``)."""
    signed: bool
    vmin: float
    vmax: float
    """The colour scale's ends (a constant metric: its value -/+ 0.5)."""

    @classmethod
    def from_summary(cls, summary: pd.DataFrame, keys: list[str], metric: str) -> Heatmap | None:
        """The grids of ``metric`` over the first two ``keys``, or None when there are fewer keys, no
        value, no network with a two-by-two grid or no finite value in one."""
        if len(keys) < 2 or metric not in summary.columns or not summary[metric].notna().any():
            return None
        ky, kx = keys[0], keys[1]
        if summary[kx].nunique() < summary[ky].nunique():
            kx, ky = ky, kx
        networks = list(dict.fromkeys(summary["network"].astype(str)))
        tables = {}
        for net in networks:
            sub = summary[summary["network"].astype(str) == net]
            table = sub.pivot_table(index=ky, columns=kx, values=metric, aggfunc="mean", dropna=False)
            if table.shape[0] >= 2 and table.shape[1] >= 2:
                tables[net] = table
        if not tables:
            return None
        values = np.concatenate([t.to_numpy(dtype=float).ravel() for t in tables.values()])
        finite = values[np.isfinite(values)]
        if finite.size == 0:
            return None
        signed = metric in SIGNED_METRICS
        if signed:
            span = float(np.abs(finite).max()) or 1.0
            lo, hi = -span, span
        else:
            lo, hi = float(finite.min()), float(finite.max())
            if hi - lo < 1e-12:
                lo, hi = lo - 0.5, hi + 0.5
        return cls(metric, keys, kx, ky, tables, signed, lo, hi)

    def plot(self, out: Path, label: str | None = None) -> Path:
        """Draw one panel per network with each value written in its square (``-`` where there is
        none), one colour bar labelled ``label`` (default: the metric), and write them to ``out``."""
        plt = _plt()
        from matplotlib.colors import Normalize, TwoSlopeNorm

        keys, kx, ky, tables = self.keys, self.kx, self.ky, self.tables
        if self.signed:
            norm: Any = TwoSlopeNorm(vcenter=0.0, vmin=self.vmin, vmax=self.vmax)
            cmap = plt.get_cmap("RdBu_r").with_extremes(bad="#dddddd")
        else:
            norm = Normalize(vmin=self.vmin, vmax=self.vmax)
            cmap = plt.get_cmap("viridis").with_extremes(bad="#dddddd")
        first = next(iter(tables.values()))
        w = 0.75 * first.shape[1] + 1.2
        h = 0.55 * first.shape[0] + 1.5
        fig, axes = plt.subplots(
            1, len(tables), figsize=(w * len(tables) + 1.2, h), squeeze=False, layout="constrained"
        )
        im = None
        for ax, (net, table) in zip(axes[0], tables.items(), strict=True):
            data = table.to_numpy(dtype=float)
            im = ax.imshow(np.ma.masked_invalid(data), cmap=cmap, norm=norm, aspect="auto", origin="lower")
            ax.set_xticks(
                range(table.shape[1]), [f"{c:g}" if isinstance(c, float) else str(c) for c in table.columns]
            )
            ax.set_yticks(
                range(table.shape[0]), [f"{i:g}" if isinstance(i, float) else str(i) for i in table.index]
            )
            ax.set_xlabel(short_key(kx, keys), fontsize=8)
            ax.set_ylabel(short_key(ky, keys), fontsize=8)
            ax.tick_params(labelsize=7)
            for (i, j), v in np.ndenumerate(data):
                if math.isnan(v):
                    ax.text(j, i, "-", ha="center", va="center", color="black", fontsize=8)
                else:
                    colour = _text_colour(cmap(norm(v)))
                    ax.text(j, i, f"{v:.2f}", ha="center", va="center", color=colour, fontsize=8)
            ax.set_title(net, fontsize=9)
        label = label or self.metric
        fig.colorbar(im, ax=list(axes[0]), label=label, shrink=0.9, pad=0.02)
        fig.suptitle(f"{label} ({short_key(ky, keys)} x {short_key(kx, keys)})", fontsize=10)
        _save_figure(fig, out, bbox_inches="tight")
        plt.close(fig)
        return out


def status_keys(summary: pd.DataFrame, sensor: str, prefix: str = "") -> list[str]:
    """The statuses of ``sensor`` (``cam`` / ``lidar``) that ``summary`` has share columns for, in the
    contract's order (:data:`core.tables.CAM_STATUSES`, :data:`core.tables.LIDAR_STATUSES`), then any
    other value found."""
    from sightline.studies.evaluate import SENSOR_STATUSES

    head = f"{prefix}{sensor}_share_"
    found = [c[len(head) :] for c in summary.columns if c.startswith(head)]
    known = SENSOR_STATUSES[f"{sensor}_status"]
    return [s for s in known if s in found] + sorted(s for s in found if s not in known)


STATUS_COLOURS: dict[str, str] = {
    CamStatus.DETECTED: "#4daf4a",
    CamStatus.OUT_OF_RANGE: "#999999",
    CamStatus.OUT_OF_FOV: "#80b1d3",
    CamStatus.OCCLUDED_BUILDING: "#a6611a",
    CamStatus.OCCLUDED_VEHICLE: "#ff7f00",
    CamStatus.TOO_SMALL: "#984ea3",
    CamStatus.MISSED: "#e41a1c",
    LidarStatus.TOO_FEW_POINTS: "#f781bf",
}
"""One colour per sensing status (the same status has the same colour on both sensors' panels: the
statuses both sensors have are equal strings, so one key)."""


def cell_label(row: Any, keys: list[str]) -> str:
    """``c003 cross4 setback_m=0.3 size_m=2``: short cell id, network and swept values."""
    parts = [short_cell(row["cell"]), str(row["network"])]
    parts += [
        f"{short_key(k, keys)}={row[k]:g}" if isinstance(row[k], float) else f"{short_key(k, keys)}={row[k]}"
        for k in keys
        if k in row
    ]
    return " ".join(parts)


CalibrationCurve = tuple[str, str, str, Path]
"""One cross-validated model folder for :func:`fig_calibration`: (kind, variant, training set, folder)."""

VARIANT_STYLES: dict[str, str] = {
    ModelVariant.PERCEIVED: "-",
    ModelVariant.ORACLE: ":",
    ModelVariant.INTENT: "--",
}
"""Line style per training variant in the calibration figure (one colour per model kind)."""


def fig_calibration(curves: list[CalibrationCurve], out: Path) -> Path | None:
    """Small multiples over the cross-validated model folders: one row per training set, two panels per
    row. Left, the reliability diagram of the pooled test prefixes (``cv_reliability.csv``: observed
    collision share against mean predicted probability per bin, the diagonal being perfect
    calibration); right, the run-level TTA-false-alarm curve (``cv_tta_fa.csv``: mean warning time
    over the collision runs, a miss counting 0 s, against the share of safe runs that alarm, one point
    per threshold). Colour = model kind, line style = features (:data:`VARIANT_STYLES`), one legend for
    the figure, so a row holds at most kinds x variants lines. None when no folder has either file."""
    found = [
        (kind, variant, source, folder / "cv_reliability.csv", folder / "cv_tta_fa.csv")
        for kind, variant, source, folder in curves
        if (folder / "cv_reliability.csv").is_file() or (folder / "cv_tta_fa.csv").is_file()
    ]
    if not found:
        return None
    plt = _plt()
    sources = sorted({source for _, _, source, _, _ in found})
    kinds = list(dict.fromkeys(kind for kind, *_ in found))
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colour = {kind: cycle[i % len(cycle)] for i, kind in enumerate(kinds)}
    height = 3.3 * len(sources) + 0.9
    fig, axes = plt.subplots(len(sources), 2, figsize=(10, height), squeeze=False)
    headings: list[tuple[Any, str]] = []
    for (left, right), source in zip(axes, sources, strict=True):
        left.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls="--")
        for kind, variant, src, rel_path, fa_path in found:
            if src != source:
                continue
            style = {"color": colour[kind], "ls": VARIANT_STYLES.get(variant, "-"), "marker": "o", "ms": 2.5}
            if rel_path.is_file():
                rel = pd.read_csv(rel_path)
                rel = rel[rel["n"] > 0]
                left.plot(rel["mean_probability"], rel["positive_rate"], lw=1.2, **style)
            if fa_path.is_file():
                fa = pd.read_csv(fa_path).sort_values("false_alarm_rate")
                right.plot(fa["false_alarm_rate"], fa["tta_mean_s"], lw=1.2, **style)
        left.set(xlim=(0, 1), ylim=(0, 1), ylabel="observed collision share")
        left.set_title("reliability (test prefixes)", fontsize=9, loc="left")
        right.set(xlim=(0, 1), ylabel="mean TTA over collision runs (s)")
        right.set_title("warning time vs false alarms (test runs)", fontsize=9, loc="left")
        if source:
            headings.append((left, f"trained on {source}"))
        for ax in (left, right):
            ax.grid(alpha=0.3, lw=0.5)
    axes[-1][0].set_xlabel("predicted collision probability (bin mean)")
    axes[-1][1].set_xlabel("run-level false-alarm rate (thresholds 0.02-0.98)")
    variants = list(dict.fromkeys(variant for _, variant, *_ in found))
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colour[k], lw=2, label=k) for k in kinds]
    handles += [
        Line2D([], [], color="0.3", ls=VARIANT_STYLES.get(v, "-"), lw=1.2, label=FEATURE_LABELS.get(v, v))
        for v in variants
    ]
    handles.append(Line2D([], [], color="0.6", ls="--", lw=0.8, label="perfectly calibrated"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    top = 1 - 0.3 / height if headings else 1
    fig.tight_layout(rect=(0, 0.4 / height, 1, top), h_pad=2.2 if headings else None)
    for ax, text in headings:  # each row's heading, over both panels (placed after the layout, so long
        pos = ax.get_position()  # training-set names do not narrow the panels)
        fig.text(pos.x0, pos.y1 + 0.3 / height, text, weight="bold", va="bottom")
    _save_figure(fig, out, bbox_inches="tight")
    plt.close(fig)
    return out


def fig_status_shares(summary: pd.DataFrame, keys: list[str], out: Path) -> Path | None:
    """One horizontal stacked bar per cell of the pre-impact camera status shares (``cam_share_*``) and,
    when the cells have them, a second panel of the LiDAR shares (``lidar_share_*``): how much of the
    time before impact the target was sensed, or out of range, out of the field of view, behind a
    building, ...; None when no cell has camera or LiDAR shares."""
    sensors = [
        (sensor, title)
        for sensor, title in (("cam", "camera"), ("lidar", "LiDAR"))
        if (cols := [f"{sensor}_share_{s}" for s in status_keys(summary, sensor)])
        and summary[cols].notna().any(axis=None)
    ]
    if not sensors or summary.empty:
        return None
    plt = _plt()
    n = len(summary)
    fig, axes = plt.subplots(
        1, len(sensors), figsize=(5.2 * len(sensors) + 2.6, 0.26 * n + 1.9), squeeze=False, sharey=True
    )
    labels = [cell_label(row, keys) for _, row in summary.iterrows()]
    y = np.arange(n)
    legend: dict[str, Any] = {}
    for ax, (sensor, title) in zip(axes[0], sensors, strict=True):
        left = np.zeros(n)
        for status in status_keys(summary, sensor):
            share = summary[f"{sensor}_share_{status}"].to_numpy(dtype=float)
            share = np.nan_to_num(share, nan=0.0)
            if not (share > 0).any():
                continue  # a status no cell shows stays out of the bars and the legend
            colour = STATUS_COLOURS.get(status)
            bars = ax.barh(y, share, left=left, height=0.8, color=colour, label=status.replace("_", " "))
            legend.setdefault(status.replace("_", " "), bars)
            left += share
        counted = summary.get(f"{sensor}_status_n")
        if counted is not None:
            for yi, k in zip(y, counted.to_numpy(dtype=float), strict=True):
                if not np.isfinite(k) or k == 0:
                    ax.text(0.01, yi, "no pre-impact frames", va="center", fontsize=7)
        ax.set_xlim(0, 1)
        ax.set_xticks([0, 0.25, 0.5, 0.75, 1.0], ["0", "25%", "50%", "75%", "100%"])
        ax.tick_params(labelsize=7)
        ax.set_title(f"{title}: status of pre-impact frames", fontsize=9)
        ax.grid(axis="x", alpha=0.3, lw=0.5)
    axes[0][0].set_yticks(y, labels, fontsize=7)
    axes[0][0].invert_yaxis()
    if legend:
        fig.legend(
            list(legend.values()),
            list(legend),
            loc="upper center",
            bbox_to_anchor=(0.5, 0.0),
            ncols=min(len(legend), 6),
            fontsize=8,
            frameon=False,
        )
    fig.suptitle("Why the target was (not) sensed before impact (collision runs, main variant)", fontsize=10)
    fig.tight_layout()
    _save_figure(fig, out, bbox_inches="tight")
    plt.close(fig)
    return out


def paired_table(store: StudyDir, cells: list[dict[str, Any]], kind: str) -> pd.DataFrame:
    """TTA difference (cell - first cell of the same network) over shared collision runs, mean and CI."""
    from sightline.studies.evaluate import paired_difference

    rows = []
    first: dict[str, pd.DataFrame] = {}
    for cell in cells:
        p = store.dataset_dir(cell["id"]) / f"per_run_{kind}.parquet"
        if not p.is_file():
            continue
        per_run = pd.read_parquet(p)
        per_run = per_run[per_run["collision"].astype(bool)].fillna({"tta_s": 0.0})
        base = first.setdefault(cell["network"], per_run)
        if base is per_run:
            base_id = cell["id"]
            first[cell["network"] + "/id"] = pd.DataFrame({"id": [base_id]})
            continue
        d = paired_difference(base, per_run, "tta_s")
        if d:
            rows.append(
                {
                    "cell": cell["id"],
                    "baseline": str(first[cell["network"] + "/id"]["id"].iloc[0]),
                    "paired runs": int(d["n"]),
                    "mean ΔTTA (s)": d["mean"],
                    "95% CI": f"[{d['lo']:.3f}, {d['hi']:.3f}]",
                }
            )
    return pd.DataFrame(rows)


def _fmt(v: Any) -> str:
    if v is pd.NA:
        return "-"
    if isinstance(v, float | np.floating):
        return "-" if math.isnan(float(v)) else f"{float(v):.3f}"
    return str(v)


def _md_table(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_fmt(v) for v in row) + " |")
    return "\n".join(lines)


def _html_table(df: pd.DataFrame) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in row) + "</tr>"
        for row in df.itertuples(index=False)
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


MAIN_METRICS = (
    ("f1", "F1"),
    ("auc", "AUC"),
    ("recall", "recall"),
    ("tta_median_s", "median TTA (s)"),
    ("wtl_s", "WTL (s)"),
)
"""The metrics of the main summary table, each written as ``value [lo, hi]`` (95% CI)."""

ID_COLUMNS = ("cell", "network")

CSS = (
    "body{font-family:sans-serif;max-width:1200px;margin:auto;padding:0 12px}"
    "table{border-collapse:collapse;font-size:12px}"
    "td,th{border:1px solid #ccc;padding:2px 6px;white-space:nowrap}th{background:#f2f2f2}"
    "tbody tr:nth-child(even){background:#fafafa}td{text-align:right}"
    "td:first-child,td:nth-child(2){text-align:left}.scroll{overflow-x:auto;max-width:100%}"
    "details{margin:8px 0}summary{cursor:pointer;font-weight:bold}img{max-width:100%}"
    ".legend{font-size:13px;color:#444}"
)
"""The report page's style: compact tables, wide ones scroll inside their box instead of the page."""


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

    v, a, b = num(value), num(lo), num(hi)
    if not math.isfinite(v):
        return "-"
    if math.isfinite(a) and math.isfinite(b):
        return f"{v:.{digits}f} [{a:.{digits}f}, {b:.{digits}f}]"
    return f"{v:.{digits}f}"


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
    """The compact table: short cell id, network, the swept values (short key names), runs, collision
    runs, and :data:`MAIN_METRICS` of the primary model as ``value [lo, hi]`` (a metric no cell has is
    left out)."""
    out = _cell_columns(summary, keys)
    if "runs" in summary.columns:
        out["runs"] = summary["runs"]
    collisions = _collisions(summary)
    if collisions is not None:
        out["collisions"] = collisions
    for m, label in MAIN_METRICS:
        if m not in summary.columns or not summary[m].notna().any():
            continue
        lo = summary.get(f"{m}_lo", pd.Series(math.nan, index=summary.index))
        hi = summary.get(f"{m}_hi", pd.Series(math.nan, index=summary.index))
        out[label] = [ci_text(v, a, b) for v, a, b in zip(summary[m], lo, hi, strict=True)]
    return out.reset_index(drop=True)


def _is_status_column(column: str) -> bool:
    return "_share_" in column or column.endswith("_status_n")


def detail_table(summary: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Everything :func:`main_table` leaves out (the status shares excepted, see :func:`status_table`):
    the full cell id (its folder under ``cells/``), then every other ``summary.csv`` column, a metric
    with ``_lo``/``_hi`` bounds merged into one ``value [lo, hi]`` column."""
    shown = {*ID_COLUMNS, *keys, "runs", *(m for m, _ in MAIN_METRICS)}
    shown |= {f"{m}_{b}" for m, _ in MAIN_METRICS for b in ("lo", "hi")}
    out = pd.DataFrame(index=summary.index)
    out["cell"] = summary["cell"].map(short_cell)
    out["folder"] = summary["cell"]
    columns = list(summary.columns)
    for c in columns:
        if c in shown or _is_status_column(c) or c.endswith(("_lo", "_hi")):
            continue
        if f"{c}_lo" in summary.columns and f"{c}_hi" in summary.columns:
            lo, hi = summary[f"{c}_lo"], summary[f"{c}_hi"]
            out[c] = [ci_text(v, a, b, 3) for v, a, b in zip(summary[c], lo, hi, strict=True)]
        else:
            out[c] = _integral(summary[c])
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


def _md_details(summary_line: str, body: str) -> list[str]:
    """A folded block in Markdown (HTML ``<details>``, which GitHub and most viewers fold)."""
    return ["<details>", f"<summary>{html.escape(summary_line)}</summary>", "", body, "", "</details>", ""]


def _html_details(summary_line: str, body: str) -> str:
    return (
        f"<details><summary>{html.escape(summary_line)}</summary><div class='scroll'>{body}</div></details>"
    )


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
    )


def read_cv_tables(models_dir: Path) -> list[CVTable]:
    """Every cross-validated model folder under ``models_dir`` (:func:`read_cv_table`), sorted by folder
    name."""
    return [read_cv_table(path.parent) for path in sorted(models_dir.glob("*/cv_table.csv"))]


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


FEATURE_LABELS: dict[str, str] = {
    ModelVariant.PERCEIVED: "perceived",
    ModelVariant.ORACLE: "ground truth (oracle)",
    ModelVariant.INTENT: "perceived + V2V intent",
}
"""Table I's ``features`` column per training variant (:data:`studies.schema.MODEL_VARIANTS`)."""


def phase_table(manifest: dict[str, Any]) -> pd.DataFrame:
    """Wall and CPU seconds per phase (``manifest["phases_last_session"]``, :mod:`studies.phases`),
    with CPU/wall (above 1: several cores worked) and each phase's share of the wall time; "other"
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
    return table


def read_summary(path: Path) -> pd.DataFrame:
    """A study's ``summary.csv`` (one row per cell, ``cell`` and ``network`` columns); a broken file is a
    one-line :class:`DataError` naming it."""
    from sightline.cosim.errors import DataError

    try:
        summary = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as exc:
        raise DataError(f"{path}: not a readable CSV table ({' '.join(str(exc).split())[:200]})") from None
    missing = [c for c in ("cell", "network") if c not in summary.columns]
    if missing:
        raise DataError(f"{path}: missing column {missing[0]!r} (not a study summary)")
    return summary


def draw_figure(name: str, args: tuple[Any, ...]) -> Path | None:
    """Draw one of the report's figures: ``name`` is one of the ``fig_*`` functions of this module,
    called with ``args``; returns the PNG's path, or None where the data gives no such figure. A task
    of its own, so a study's executor draws the figures side by side."""
    fn = globals().get(name)
    if not (name.startswith("fig_") and callable(fn)):
        raise ValueError(f"{name}: not a figure of studies.report")
    out: Path | None = fn(*args)
    return out


def write_report(root: Path, executor: Any = None) -> Path:
    """Write ``report.md``, ``report.html`` and ``figures/*.png``; returns the HTML path. With
    ``executor`` (a study's :class:`studies.executors.Executor` whose tasks see this folder), the
    figures are its tasks (:func:`draw_figure`)."""
    store = StudyDir(Path(root))
    manifest = store.read_manifest()
    summary_path = store.root / "summary.csv"
    if not summary_path.is_file():
        from sightline.cosim.errors import DataError

        raise DataError(f"{summary_path}: not found (the study has not finished; run `study run --resume`)")
    summary = read_summary(summary_path)
    cells = [store.read_cell(c["id"]) for c in manifest["cells"] if store.cell_done(c["id"])]
    figdir = store.root / "figures"
    figdir.mkdir(exist_ok=True)
    cv_tables = read_cv_tables(store.root / "models")
    jobs, notes = _figure_jobs(store, manifest, summary, cells, cv_tables)
    calls = [(fn, args) for _, fn, args in jobs]
    drawn = (
        executor.run_calls(draw_figure, calls) if executor is not None else [draw_figure(*c) for c in calls]
    )
    figures = [(caption, f) for (caption, _, _), f in zip(jobs, drawn, strict=True) if f]
    content = _report_content(store, manifest, summary, cells, cv_tables, figures, notes)
    if len(content.table_i):
        atomic_write_text(store.root / "table_i.csv", content.table_i.to_csv(index=False))
    if content.has_warning:
        atomic_write_text(store.root / "table_warning.csv", content.warning.to_csv(index=False))
    if len(content.answer):
        atomic_write_text(store.root / "answer.csv", content.answer.to_csv(index=False))
    n_boot, seed = _bootstrap_settings(manifest)
    write_parquet(
        summary_long(store, manifest, _kinds_and_keys(manifest)[0][0], n_boot, seed),
        store.root / "summary_long.parquet",
    )
    atomic_write_text(store.root / "report.md", "\n".join(_markdown(content)) + "\n")
    parts = _html_parts(content)
    out = store.root / "report.html"
    atomic_write_text(out, "\n".join(parts))
    return out


def _kinds_and_keys(manifest: dict[str, Any]) -> tuple[list[str], list[str]]:
    """The study's model kinds (the first is the one the tables and trajectories show) and sweep keys."""
    kinds = list((manifest["study"].get("model") or {}).get("kinds") or ["lstm"])
    return kinds, list(manifest.get("sweep_keys", []))


def _figure_jobs(
    store: StudyDir,
    manifest: dict[str, Any],
    summary: pd.DataFrame,
    cells: list[dict[str, Any]],
    cv_tables: list[CVTable],
) -> tuple[list[tuple[str, str, tuple[Any, ...]]], dict[str, str]]:
    """The report's figures as (caption, figure function, its arguments), in report order, and the
    notes printed under some of them (by caption)."""
    kinds, keys = _kinds_and_keys(manifest)
    figdir = store.root / "figures"
    jobs: list[tuple[str, str, tuple[Any, ...]]] = []  # (caption, figure function, its arguments)
    notes: dict[str, str] = {}
    if cells:
        coop = [c for c in cells if store.variant_dir(c["id"], Twin.EGO_ONLY).is_dir()]
        jobs.append(
            (
                "Collision probability of representative runs (Fig. 3-4 style)",
                "fig_trajectories",
                (store, (coop or cells)[0], kinds[0], figdir / "trajectories.png"),
            )
        )
    jobs.append(
        (
            "Model comparison (Fig. 5 style)",
            "fig_model_bars",
            (summary, kinds, figdir / "model_comparison.png"),
        )
    )
    for key in keys:
        others = [k for k in keys if k != key]
        is_flip = key.endswith("label_flip")
        name = "label_noise" if is_flip else key.replace(".", "_")
        title = f"label noise: metrics vs {key} (Fig. 7 style)" if is_flip else f"metrics vs {key}"
        jobs.append((title, "fig_sweep_curves", (summary, key, others, figdir / f"sweep_{name}.png", title)))
        if is_flip and (note := label_noise_onset(summary, key)):
            notes[title] = note
    if len(keys) >= 2:
        for metric, label, stem in HEATMAP_METRICS:
            jobs.append(
                (
                    f"{keys[0]} x {keys[1]}: {label}",
                    "fig_heatmap",
                    (summary, keys[:2], metric, figdir / f"heatmap_{stem}.png", label),
                )
            )
    jobs.append(
        (
            "Sensing status before impact (what limits sensing)",
            "fig_status_shares",
            (summary, keys, figdir / "status_shares.png"),
        )
    )
    jobs.append(
        (
            "Calibration and warning time vs false alarms (k-fold, one row per training set)",
            "fig_calibration",
            (
                [(cv.kind, cv.variant, cv.source, store.root / "models" / cv.name) for cv in cv_tables],
                figdir / "calibration.png",
            ),
        )
    )
    return jobs, notes


@dataclass(frozen=True)
class _ReportContent:
    """Everything ``report.md`` and ``report.html`` show, in the order they show it."""

    title: str
    description: str
    meta_lines: list[str]
    """Markdown list items (``- ...``) of the study's seed, size, perception, models, versions, times."""
    legend: str
    main: pd.DataFrame
    details: pd.DataFrame
    statuses: pd.DataFrame
    figures: list[tuple[str, Path]]
    """(caption, PNG) of the figures the data gave."""
    notes: dict[str, str]
    table_i: pd.DataFrame
    warning: pd.DataFrame
    has_warning: bool
    cv_tables: list[CVTable]
    labels: dict[str, str]
    """Each model folder's label in the per-fold tables' captions."""
    paired: pd.DataFrame
    phases: pd.DataFrame
    answer: pd.DataFrame
    """:func:`studies.answer.answer_table` (``answer.csv``)."""

    @property
    def detail_caption(self) -> str:
        return f"All other summary columns ({len(self.details.columns) - 2})"


_STATUS_CAPTION = "Sensing status shares before impact (collision runs)"
_ANSWER_LEGEND = (
    "The paired effect of each change the study makes, over the same runs (the cells share seeds and run "
    "ids; twins are the same runs without buildings or V2V), pooled and per encounter kind, with a paired "
    "bootstrap 95% CI; (n.s.): the CI contains 0. "
    + "; ".join(f"{name}: {text}" for name, text in ANSWER_METRICS.items())
    + ". All rows: answer.csv."
)
_WARNING_TITLE = "Risk a warning system can use (k-fold; operating point chosen on the training folds)"
_PHASE_TITLE = "Where the time went (last session of study run)"


def _bootstrap_settings(manifest: dict[str, Any]) -> tuple[int, int]:
    """(resamples, seed) of the report's bootstrap CIs: the study's ``evaluation.bootstrap`` and seed."""
    evaluation = manifest["study"].get("evaluation") or {}
    return int(evaluation.get("bootstrap", 200)), int(manifest["seed"])


def _report_content(
    store: StudyDir,
    manifest: dict[str, Any],
    summary: pd.DataFrame,
    cells: list[dict[str, Any]],
    cv_tables: list[CVTable],
    figures: list[tuple[str, Path]],
    notes: dict[str, str],
) -> _ReportContent:
    """The report's tables and texts from the study folder's manifest, summary, cells and k-fold tables."""
    kinds, keys = _kinds_and_keys(manifest)
    study = manifest["study"]
    several_sets = len({cv.source for cv in cv_tables}) > 1
    labels = {
        cv.name: ", ".join([cv.kind, FEATURE_LABELS[cv.variant]] + [cv.source] * several_sets)
        for cv in cv_tables
    }
    versions = manifest.get("versions", {})
    meta_lines = [
        f"- seed {manifest['seed']}, {len(manifest['cells'])} cells, {study['runs']} runs per cell, "
        f"networks {', '.join(study['networks'])}",
        f"- perception: {', '.join(sorted({d['perception'] for d in manifest['datasets']}))}; "
        f"models: {', '.join(kinds)}",
        f"- {versions.get('sumo', 'SUMO ?')}, git {manifest.get('git_revision')}",
        f"- started {manifest.get('started_utc')}, finished {manifest.get('finished_utc')}",
    ]
    legend = (
        f"Model {kinds[0]}; values with their 95% CI as `value [lo, hi]`. cell: the index of the cell's "
        "folder (full name in the folded table); collisions: collision runs among the ok runs; TTA: time "
        "to accident (eq. 15)"
        + (
            "; WTL: warning time lost to the buildings (no-buildings twin minus this cell)."
            if "wtl_s" in summary.columns
            else "."
        )
    )
    warning = table_one(cv_tables, WARNING_METRICS)
    evaluation = study.get("evaluation") or {}
    answer = answer_table(
        study_comparisons(store, manifest, kinds[0]),
        int(evaluation.get("bootstrap", 200)),
        int(manifest["seed"]),
    )
    return _ReportContent(
        title=f"Study {study['name']}",
        description=study.get("description", ""),
        meta_lines=meta_lines,
        legend=legend,
        main=main_table(summary, keys),
        details=detail_table(summary, keys),
        statuses=status_table(summary, keys),
        figures=figures,
        notes=notes,
        table_i=table_one(cv_tables),
        warning=warning,
        has_warning=any(m in warning.columns for m in WARNING_METRICS),
        cv_tables=cv_tables,
        labels=labels,
        paired=paired_table(store, cells, kinds[0]),
        phases=phase_table(manifest),
        answer=answer,
    )


def _markdown(c: _ReportContent) -> list[str]:
    """The lines of ``report.md``."""
    md = [f"# {c.title}", "", c.description.strip(), "", *c.meta_lines, ""]
    if len(c.answer):
        md += ["## Answer", "", _ANSWER_LEGEND, ""]
        md += [f"- {line}" for line in answer_sentences(c.answer)]
        md += ["", _md_table(display_table(c.answer)), ""]
    md += ["## Summary", ""]
    md += [c.legend, "", _md_table(c.main), ""]
    md += _md_details(c.detail_caption, _md_table(c.details))
    if len(c.statuses):
        md += _md_details(_STATUS_CAPTION, _md_table(c.statuses))
    for caption, path in c.figures:
        md += [f"## {caption}", "", f"![{caption}](figures/{path.name})", ""]
        if caption in c.notes:
            md += [c.notes[caption], ""]
    if len(c.table_i):
        md += ["## k-fold validation (Table I)", "", _md_table(c.table_i), ""]
    if c.has_warning:
        md += [f"## {_WARNING_TITLE}", "", _md_table(c.warning), ""]
    for cv in c.cv_tables:
        md += _md_details(f"Table I per fold: {c.labels[cv.name]} ({cv.name})", _md_table(cv.table))
    if len(c.paired):
        md += ["## Paired TTA differences (same seeds and run ids)", "", _md_table(c.paired), ""]
    md += ["## Glossary", "", *glossary_lines(), ""]
    if len(c.phases):
        md += [f"## {_PHASE_TITLE}", "", _md_table(c.phases), ""]
    return md


def _html_parts(c: _ReportContent) -> list[str]:
    """The pieces of ``report.html`` (joined by newlines), the figures embedded as PNG data."""
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>{html.escape(c.title)}</title><style>{CSS}</style></head><body>",
        f"<h1>{html.escape(c.title)}</h1><p>{html.escape(c.description)}</p><ul>",
        *(f"<li>{html.escape(line[2:])}</li>" for line in c.meta_lines),
        "</ul>",
    ]
    if len(c.answer):
        parts += [
            f"<h2>Answer</h2><p class='legend'>{html.escape(_ANSWER_LEGEND)}</p><ul>",
            *(f"<li>{html.escape(line)}</li>" for line in answer_sentences(c.answer)),
            f"</ul><div class='scroll'>{_html_table(display_table(c.answer))}</div>",
        ]
    parts += [
        "<h2>Summary</h2>",
        f"<p class='legend'>{html.escape(c.legend.replace('`', ''))}</p>",
        f"<div class='scroll'>{_html_table(c.main)}</div>",
        _html_details(c.detail_caption, _html_table(c.details)),
    ]
    if len(c.statuses):
        parts.append(_html_details(_STATUS_CAPTION, _html_table(c.statuses)))
    for caption, path in c.figures:
        data = base64.b64encode(path.read_bytes()).decode()
        alt = html.escape(caption)
        parts.append(f"<h2>{alt}</h2><img alt='{alt}' src='data:image/png;base64,{data}'>")
        if caption in c.notes:
            parts.append(f"<p>{html.escape(c.notes[caption])}</p>")
    if len(c.table_i):
        parts += [
            "<h2>k-fold validation (Table I)</h2>",
            f"<div class='scroll'>{_html_table(c.table_i)}</div>",
        ]
    if c.has_warning:
        parts += [
            f"<h2>{html.escape(_WARNING_TITLE)}</h2>",
            f"<div class='scroll'>{_html_table(c.warning)}</div>",
        ]
    for cv in c.cv_tables:
        parts.append(
            _html_details(f"Table I per fold: {c.labels[cv.name]} ({cv.name})", _html_table(cv.table))
        )
    if len(c.paired):
        parts += ["<h2>Paired TTA differences (same seeds and run ids)</h2>", _html_table(c.paired)]
    parts += ["<h2>Glossary</h2><ul>"]
    parts += [f"<li><code>{html.escape(t)}</code>: {html.escape(d)}</li>" for t, d in GLOSSARY.items()]
    parts += ["</ul>"]
    if len(c.phases):
        parts += [f"<h2>{html.escape(_PHASE_TITLE)}</h2>", _html_table(c.phases)]
    parts.append("</body></html>")
    return parts
