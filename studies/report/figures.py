"""The report's figures: one function per figure, each drawing from plain data into a PNG and
returning its path (None where the data gives no such figure), all listed in :data:`FIGURES`, the
registry :func:`draw_figure` looks names up in (a study's executor draws them as tasks, by name)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sightline.core.tables import CamStatus, LidarStatus
from sightline.core.writing import atomic_path
from sightline.studies.glossary import header
from sightline.studies.report.tables import FEATURE_LABELS, _numeric, cell_label, short_key, status_keys
from sightline.studies.results import CellInfo, StudyResults
from sightline.studies.schema import ModelVariant, Twin

CURVE_METRICS = tuple(
    (m, header(m)) for m in ("f1", "auc", "recall", "tta_median_s", "detection_rate", "wtl_s", "recovered_s")
)
"""Metrics drawn against each sweep key (:func:`fig_sweep_curves`), with their glossary headers."""

ANSWER_CURVE_METRICS = tuple((m, header(m)) for m in ("wtl_s", "recovered_s"))
"""What the Answer's curves show against each sweep key (:func:`fig_answer_curves`): the warning time
occlusion costs and the time V2V gives back, per cell with its CI."""


HEATMAP_METRICS = tuple(
    (m, header(m), stem)
    for m, stem in (
        ("recovered_s", "recovered"),
        ("wtl_s", "wtl"),
        ("detection_rate", "detection"),
        ("false_alarm_rate", "false_alarms"),
        ("tta_median_s", "tta"),
    )
)
"""Metrics of the two-key heatmaps (:func:`fig_heatmap`): key, label, file stem."""


MIN_Y_SPAN = 0.1
"""Smallest y range of a sweep-curve column, so a constant metric is a flat line, not float noise."""


SIGNED_METRICS = frozenset({"wtl_s", "wtl_ego_only_s", "recovered_s"})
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


def _network_colours(networks: list[str]) -> dict[str, Any]:
    plt = _plt()
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {net: cycle[i % len(cycle)] for i, net in enumerate(networks)}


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


def fig_sweep_curves(
    summary: pd.DataFrame, key: str, others: list[str], out: Path, title: str
) -> Path | None:
    """Metrics (:data:`CURVE_METRICS`) against one sweep key as small multiples, written to ``out``
    (:meth:`SweepCurves.plot`); None where ``summary`` has nothing to draw
    (:meth:`SweepCurves.from_summary`)."""
    curves = SweepCurves.from_summary(summary, key, others)
    return None if curves is None else curves.plot(out, title)


def fig_answer_curves(
    summary: pd.DataFrame, key: str, others: list[str], out: Path, title: str
) -> Path | None:
    """The Answer's curves: :data:`ANSWER_CURVE_METRICS` against one sweep key, drawn as
    :func:`fig_sweep_curves`; None where the cells have neither (no twins)."""
    curves = SweepCurves.from_summary(summary, key, others, ANSWER_CURVE_METRICS)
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
    def from_summary(
        cls,
        summary: pd.DataFrame,
        key: str,
        others: list[str],
        wanted: tuple[tuple[str, str], ...] = CURVE_METRICS,
    ) -> SweepCurves | None:
        """The curves of ``key`` (numeric, at least two values) for the ``wanted`` (column, label)
        metrics, or None when it has none or no such column has a value."""
        if key not in summary.columns or summary[key].nunique() < 2 or not _numeric(summary[key]):
            return None
        metrics = [(m, lbl) for m, lbl in wanted if m in summary.columns and summary[m].notna().any()]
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
        top = 1.0 - 0.55 / fig.get_figheight()  # the title's line, then the legend's under it
        fig.suptitle(f"{title} (lines: network; bands: 95% CI)", fontsize=10, x=0.01, y=0.995, ha="left")
        fig.legend(
            handles, labels, loc="upper left", bbox_to_anchor=(0.01, top + 0.25 / fig.get_figheight()),
            fontsize=8, ncols=len(self.networks), frameon=False,
        )  # fmt: skip
        fig.tight_layout(rect=(0, 0, 1, top))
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


VARIANT_STYLE: dict[str, dict[str, Any]] = {
    Twin.REFERENCE: {"color": "0.55", "ls": "--", "lw": 2.6, "zorder": 2},
    Twin.EGO_ONLY: {"color": "#d95f02", "ls": "-", "lw": 2.2, "zorder": 3},
    Twin.MAIN: {"color": "#1b63a5", "ls": "-", "lw": 1.3, "zorder": 4},
}
"""Line style per perception variant in the representative-run figure: the wider lines underneath, so
a variant that equals another (no V2V at penetration 0) still shows."""


def representative_run(results: StudyResults, kind: str) -> tuple[str, int, str] | None:
    """The run the representative figure shows, picked for the study's question: a collision run (a
    crossing one where the study has any) whose warning the buildings delay, the one whose warning
    time lost (no-buildings twin minus the occluded ego-only twin, a miss counted from the impact) is
    nearest the median over those runs, in the first cell with twins (a V2V cell first). Returns
    (cell id, run id, why) or None without a collision run."""
    cells = [c for c in results.done_cells if Twin.REFERENCE in c.variants]
    cells = sorted(cells, key=lambda c: Twin.EGO_ONLY not in c.variants) or results.done_cells
    for cell in cells[:1]:
        main = results.outcomes_of(cell.id, Twin.MAIN, kind)
        if main is None:
            continue
        collisions = main[main["collision"].astype(bool)]
        if collisions.empty:
            continue
        ref = results.outcomes_of(cell.id, Twin.REFERENCE, kind)
        occ = results.outcomes_of(cell.id, Twin.EGO_ONLY, kind)
        occ = occ if occ is not None else main
        if ref is None:
            rid = int(collisions.sort_values("run_id")["run_id"].iloc[len(collisions) // 2])
            return cell.id, rid, "the middle collision run (no twins to compare)"
        pair = ref[["run_id", "tta_s", "encounter"]].merge(
            occ[["run_id", "tta_s"]], on="run_id", suffixes=("_ref", "_occ")
        )
        pair = pair[pair["run_id"].isin(collisions["run_id"]) & pair["tta_s_ref"].notna()]
        pair = pair.assign(lost_s=pair["tta_s_ref"] - pair["tta_s_occ"].fillna(0.0))
        delayed = pair[pair["lost_s"] > 0]
        crossing = delayed[delayed["encounter"] == "crossing"]
        pool = crossing if len(crossing) else delayed
        if pool.empty:
            rid = int(collisions.sort_values("run_id")["run_id"].iloc[len(collisions) // 2])
            return cell.id, rid, "no collision run's warning is delayed by the buildings; the middle one"
        med = float(pool["lost_s"].median())
        pick = pool.assign(d=(pool["lost_s"] - med).abs()).sort_values(["d", "run_id"]).iloc[0]
        why = (
            f"a {pick['encounter']} collision whose warning the buildings delay by {pick['lost_s']:.2f} s, "
            f"the median over the {len(pool)} such runs"
        )
        return cell.id, int(pick["run_id"]), why
    return None


def fig_representative(results: StudyResults, kind: str, out: Path) -> Path | None:
    """One representative collision run (:func:`representative_run`) in every cell of its network,
    side by side (one panel per swept value): its run curve (highest risk over its tracks per frame,
    from the prefix length the metrics count) in the cell and in each of the cell's twins, the
    threshold, each variant's first warning as the metrics count it (``f_first`` of the per-run
    tables) and the impact."""
    from sightline.models.metrics import run_curves

    pick = representative_run(results, kind)
    if pick is None:
        return None
    cell_id, rid, _ = pick
    network = results.cell(cell_id).network
    cells = [c for c in results.done_cells if c.network == network]
    runs = results.runs_of(cell_id)
    row = runs[runs["run_id"] == rid].iloc[0]
    plt = _plt()
    fig, axes = plt.subplots(1, len(cells), figsize=(4.3 * len(cells), 3.4), squeeze=False, sharey=True)
    keys = results.sweep_keys
    for ax, cell in zip(axes[0], cells, strict=True):
        min_prefix = results.min_prefix(cell.id, kind)
        threshold = 0.5
        for variant in sorted(cell.variants, key=lambda v: VARIANT_STYLE[v]["zorder"]):
            scores = results.scores_of_run(cell.id, variant, kind, rid)
            outcomes = results.outcomes_of(cell.id, variant, kind)
            if scores is None or outcomes is None:
                continue
            curve = run_curves(scores, runs, min_prefix)
            style = VARIANT_STYLE[variant]
            label = VARIANT_LABELS[variant]
            if variant == Twin.MAIN and Twin.EGO_ONLY in cell.variants:
                label = "this cell, with V2V"
            ax.plot(curve["frame"] * cell.frame_dt_s, curve["probability"], label=label, **style)
            o = outcomes[outcomes["run_id"] == rid]
            if "threshold" in outcomes.columns and len(outcomes):
                threshold = float(outcomes["threshold"].iloc[0])
            if len(o) and "f_first" in o.columns and int(o["f_first"].iloc[0]) >= 0:
                f = int(o["f_first"].iloc[0])
                ax.plot(
                    f * cell.frame_dt_s,
                    threshold,
                    "v",
                    color=style["color"],
                    ms=8,
                    zorder=5,
                    label=f"first warning, {label}",
                )
        ax.axhline(threshold, color="k", lw=0.8, ls=":", label=f"threshold {threshold:.2f}")
        if bool(row["collision"]):
            ax.axvline(int(row["collision_frame"]) * cell.frame_dt_s, color="#b2182b", lw=1.2, label="impact")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(cell.value_text(keys) or cell.id.split("_")[0], fontsize=9)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3, lw=0.5)
    axes[0][0].set_ylabel("collision risk (probability)")
    handles: dict[str, Any] = {}
    for ax in axes[0]:
        for h, lbl in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lbl, h)
    fig.legend(
        list(handles.values()),
        list(handles),
        loc="lower center",
        ncols=min(len(handles), 4),
        fontsize=7,
        frameon=False,
        bbox_to_anchor=(0.5, 0.0),
    )
    fig.suptitle(f"run {rid} ({row.get('encounter', '')}, {network}), model {kind}", fontsize=10)
    fig.tight_layout(rect=(0, 0.05 + 0.045 * math.ceil(len(handles) / 4), 1, 1))
    _save_figure(fig, out)
    plt.close(fig)
    return out


def _cell_title(cell: CellInfo, keys: list[str]) -> str:
    return f"{cell.id.split('_')[0]} {cell.network} {cell.value_text(keys)}".strip()


def fig_roc_pr(results: StudyResults, kind: str, out: Path) -> Path | None:
    """Run-level ROC and precision-recall curves of every cell (main variant): each run's highest risk
    score against whether it ended in a collision, one line per cell, the operating point (the
    threshold the warnings use) marked; None without a cell whose runs have both outcomes."""
    from sklearn.metrics import precision_recall_curve, roc_curve

    lines = []
    for cell in results.done_cells:
        o = results.outcomes_of(cell.id, Twin.MAIN, kind)
        if o is None or "score" not in o.columns or o["collision"].nunique() < 2:
            continue
        lines.append((cell, o))
    if not lines:
        return None
    plt = _plt()
    fig, (roc, pr) = plt.subplots(1, 2, figsize=(10, 4.2))
    keys = results.sweep_keys
    for cell, o in lines:
        y, s = o["collision"].to_numpy(dtype=bool), o["score"].to_numpy(dtype=float)
        fpr, tpr, _ = roc_curve(y, s)
        prec, rec, _ = precision_recall_curve(y, s)
        line = roc.plot(fpr, tpr, lw=1.4, label=_cell_title(cell, keys))[0]
        pr.plot(rec, prec, lw=1.4, color=line.get_color())
        a = o["alarm"].to_numpy(dtype=bool)
        op_fpr, op_tpr = float(a[~y].mean()), float(a[y].mean())
        op_prec = float((a & y).sum() / max(a.sum(), 1))
        roc.plot(op_fpr, op_tpr, "o", color=line.get_color(), ms=6, mec="k")
        pr.plot(op_tpr, op_prec, "o", color=line.get_color(), ms=6, mec="k")
    roc.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls="--", label="chance")
    roc.plot([], [], "o", color="w", mec="k", label="operating point (threshold in use)")
    roc.set(
        xlabel="false-alarm rate (share of runs without a collision)",
        ylabel="detection rate (share of collision runs)",
        xlim=(0, 1),
        ylim=(0, 1.01),
    )
    roc.set_title("ROC (runs)", fontsize=9, loc="left")
    pr.set(
        xlabel="detection rate (recall over collision runs)",
        ylabel="precision (share of warned runs that collide)",
        xlim=(0, 1),
        ylim=(0, 1.01),
    )
    pr.set_title("precision-recall (runs)", fontsize=9, loc="left")
    for ax in (roc, pr):
        ax.grid(alpha=0.3, lw=0.5)
    roc.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"model {kind}: each run's highest risk score", fontsize=10)
    fig.tight_layout()
    _save_figure(fig, out)
    plt.close(fig)
    return out


def operating_points(
    results: StudyResults, kind: str
) -> list[tuple[CellInfo, pd.DataFrame, dict[str, float]]]:
    """Per cell with scores and per-run outcomes (main variant): its operating curve over
    :data:`models.metrics.TTA_FA_THRESHOLDS` and the threshold in use
    (:func:`models.metrics.operating_curve` of the cell's run curves) and the point in use, from the
    per-run table (``threshold``, ``detection_rate``, ``safe_false_alarm_rate``,
    ``near_miss_warned_rate``, ``tta_mean_s``: a miss counting 0 s)."""
    from sightline.models.metrics import TTA_FA_THRESHOLDS, operating_curve

    out = []
    for cell in results.done_cells:
        o = results.outcomes_of(cell.id, Twin.MAIN, kind)
        if o is None or o.empty or "threshold" not in o.columns:
            continue
        runs = results.runs_of(cell.id)
        runs = runs[runs["run_id"].isin(o["run_id"])]
        curves = results.curves_of(cell.id, Twin.MAIN, kind, runs)
        if curves is None:
            continue
        thr = float(o["threshold"].iloc[0])
        curve = operating_curve(curves, runs, cell.frame_dt_s, np.union1d(TTA_FA_THRESHOLDS, [thr]))
        col = o["collision"].astype(bool).to_numpy()
        near = o["near_miss"].astype(bool).to_numpy() & ~col
        alarm = o["alarm"].fillna(False).astype(bool).to_numpy()
        nan = math.nan
        point = {
            "threshold": thr,
            "detection_rate": float(alarm[col].mean()) if col.any() else nan,
            "safe_false_alarm_rate": float(alarm[~col & ~near].mean()) if (~col & ~near).any() else nan,
            "near_miss_warned_rate": float(alarm[near].mean()) if near.any() else nan,
            "tta_mean_s": float(o.loc[col, "tta_s"].fillna(0.0).mean()) if col.any() else nan,
        }
        out.append((cell, curve, point))
    return out


def fig_operating_curve(results: StudyResults, kind: str, out: Path) -> Path | None:
    """The operating curve of every cell (main variant): run-level detection and mean warning time (a
    missed collision 0 s) against the false-alarm rate on safe runs (a warned near miss is not one)
    over decision thresholds, from the cell's scores, the point in use marked and, where the model
    chose its threshold for a false-alarm target, that target drawn; None without scored cells."""
    points = operating_points(results, kind)
    if not points:
        return None
    plt = _plt()
    fig, (det, tta) = plt.subplots(1, 2, figsize=(10, 4.2))
    keys = results.sweep_keys
    for cell, curve, point in points:
        c = curve.sort_values("threshold", ascending=False)
        line = det.plot(
            c["safe_false_alarm_rate"], c["detection_rate"], lw=1.4, label=_cell_title(cell, keys)
        )
        color = line[0].get_color()
        tta.plot(c["safe_false_alarm_rate"], c["tta_mean_s"], lw=1.4, color=color)
        x = point["safe_false_alarm_rate"]
        det.plot(x, point["detection_rate"], "o", color=color, ms=6, mec="k")
        tta.plot(x, point["tta_mean_s"], "o", color=color, ms=6, mec="k")
    det.plot([], [], "o", color="w", mec="k", label="operating point (threshold in use)")
    ev = results.model_config(points[0][0].id, kind).get("eval") or {}
    info = results.fit_info(points[0][0].id, kind)
    if "operating_threshold" in info and info.get("operating_rule", "false_alarm") == "false_alarm":
        target = float(ev.get("target_false_alarm", math.nan))
        on = "safe runs" if info.get("operating_false_alarm_on") == "safe" else "runs without a collision"
        for ax in (det, tta):
            ax.axvline(target, color="0.4", lw=0.8, ls=":")
        det.plot(
            [], [], color="0.4", lw=0.8, ls=":", label=f"false-alarm target {target:.2f} ({on}, training)"
        )
    xlabel = "false-alarm rate (share of safe runs warned)"
    det.set(xlabel=xlabel, ylabel="detection rate (share of collision runs)", xlim=(0, 1), ylim=(0, 1.01))
    det.set_title("detection (runs)", fontsize=9, loc="left")
    tta.set(xlabel=xlabel, ylabel="mean warning time (s, a miss 0 s)", xlim=(0, 1))
    tta.set_title("time to accident (collision runs)", fontsize=9, loc="left")
    for ax in (det, tta):
        ax.grid(alpha=0.3, lw=0.5)
    det.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"model {kind}: operating curve over thresholds", fontsize=10)
    fig.tight_layout()
    _save_figure(fig, out)
    plt.close(fig)
    return out


OUTCOME_ROWS = (("collision", "collision"), ("near_miss", "near miss"), ("safe", "safe"))


def fig_confusion(results: StudyResults, kind: str, out: Path) -> Path | None:
    """One confusion matrix per cell at the operating point: rows what the run was (collision, near
    miss, safe), columns whether it was warned, each square the run count and its share of the row."""
    mats = []
    for cell in results.done_cells:
        o = results.outcomes_of(cell.id, Twin.MAIN, kind)
        if o is None or o.empty:
            continue
        what = np.where(
            o["collision"].astype(bool),
            "collision",
            np.where(o["near_miss"].astype(bool), "near_miss", "safe"),
        )
        alarm = o["alarm"].fillna(False).astype(bool).to_numpy()
        m = np.array(
            [[int(((what == k) & alarm).sum()), int(((what == k) & ~alarm).sum())] for k, _ in OUTCOME_ROWS]
        )
        thr = float(o["threshold"].iloc[0]) if "threshold" in o.columns else math.nan
        mats.append((cell, m, thr))
    if not mats:
        return None
    plt = _plt()
    n = len(mats)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.1 * cols, 2.7 * rows + 0.4), squeeze=False)
    keys = results.sweep_keys
    for ax in axes.ravel()[n:]:
        ax.set_axis_off()
    for ax, (cell, m, thr) in zip(axes.ravel(), mats, strict=False):
        share = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
        ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
        for (i, j), v in np.ndenumerate(m):
            ax.text(
                j,
                i,
                f"{v}\n{100 * share[i, j]:.0f}%",
                ha="center",
                va="center",
                fontsize=8,
                color="white" if share[i, j] > 0.6 else "black",
            )
        ax.set_xticks([0, 1], ["warned", "not warned"], fontsize=8)
        ax.set_yticks(range(len(OUTCOME_ROWS)), [label for _, label in OUTCOME_ROWS], fontsize=8)
        ax.set_title(f"{_cell_title(cell, keys)}\nthreshold {thr:.2f}", fontsize=8)
    fig.suptitle(f"runs by outcome and warning (model {kind}, operating point in use)", fontsize=10)
    fig.tight_layout()
    _save_figure(fig, out)
    plt.close(fig)
    return out


def fig_reliability(results: StudyResults, kind: str, out: Path) -> Path | None:
    """Reliability per cell: the observed collision share of the supervised prefixes against their mean
    predicted probability per bin (``reliability_<kind>.csv`` of each cell), the diagonal being
    perfect calibration, with each bin's prefix count as the marker size."""
    from sightline.studies.evaluate import RELIABILITY_FILE

    found = []
    for cell in results.done_cells:
        path = results.store.dataset_dir(cell.id) / RELIABILITY_FILE.format(kind=kind)
        if path.is_file():
            rel = pd.read_csv(path)
            found.append((cell, rel[rel["n"] > 0]))
    if not found:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.2, 4.4))
    ax.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls="--", label="perfectly calibrated")
    keys = results.sweep_keys
    for cell, rel in found:
        size = 8 + 60 * rel["n"] / max(float(rel["n"].max()), 1.0)
        line = ax.plot(rel["mean_probability"], rel["positive_rate"], lw=1.2, label=_cell_title(cell, keys))[
            0
        ]
        ax.scatter(rel["mean_probability"], rel["positive_rate"], s=size, color=line.get_color(), alpha=0.7)
    ax.set(
        xlim=(0, 1),
        ylim=(0, 1),
        xlabel="predicted collision probability (prefix, bin mean)",
        ylabel="observed collision share (prefixes)",
    )
    ax.grid(alpha=0.3, lw=0.5)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(f"reliability (model {kind}; marker size: prefixes per bin)", fontsize=9)
    fig.tight_layout()
    _save_figure(fig, out)
    plt.close(fig)
    return out


ENCOUNTER_SWEEP_METRICS = (
    "warning_s",
    "detection_rate",
    "near_miss_warned_rate",
    "false_alarm_safe_rate",
    "wtl_s",
    "recovered_s",
    "v2v_usable_ratio",
)
"""The run-level metrics of :func:`fig_encounter_sweep`, one panel column each."""


def fig_encounter_sweep(results: StudyResults, long: pd.DataFrame, key: str, out: Path) -> Path | None:
    """Run-level metrics (:data:`ENCOUNTER_SWEEP_METRICS`, from ``summary_long``) against one swept key,
    one line per encounter kind and a black one pooled, 95% CI bands; one panel row per network and
    value of the other swept keys. None where the key is not numeric or has one value."""
    cells = {c.id: c for c in results.done_cells}
    main = long[(long["variant"] == "main") & long["cell"].isin(list(cells))].copy()
    if main.empty:
        return None
    main["x"] = [cells[c].values.get(key) for c in main["cell"]]
    x_num = pd.to_numeric(main["x"], errors="coerce")
    if x_num.isna().any() or x_num.nunique() < 2:
        return None
    main["x"] = x_num
    others = [k for k in results.sweep_keys if k != key]
    main["row"] = [
        " ".join(
            [
                cells[c].network,
                *(f"{short_key(o, results.sweep_keys)}={cells[c].values.get(o)}" for o in others),
            ]
        )
        for c in main["cell"]
    ]
    widest = main.groupby(["metric", "row"])["x"].nunique().groupby(level="metric").max()
    metrics = [m for m in ENCOUNTER_SWEEP_METRICS if int(widest.get(m, 0)) >= 2]
    if not metrics:
        return None
    spans = main.groupby("row")["x"].nunique()
    row_names = [r for r in dict.fromkeys(main["row"]) if spans[r] >= 2]  # a row of one value draws no line
    if not row_names:
        return None
    encounters = [e for e in dict.fromkeys(main["encounter"]) if e != "all"]
    plt = _plt()
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colour = {e: cycle[i % len(cycle)] for i, e in enumerate(encounters)} | {"all": "k"}
    fig, axes = plt.subplots(
        len(row_names),
        len(metrics),
        figsize=(2.6 * len(metrics) + 0.6, 2.3 * len(row_names) + 1.0),
        squeeze=False,
        sharex=True,
        sharey="col",
    )
    for r, name in enumerate(row_names):
        for c, m in enumerate(metrics):
            ax = axes[r][c]
            for e in ["all", *encounters]:
                g = main[
                    (main["row"] == name) & (main["metric"] == m) & (main["encounter"] == e)
                ].sort_values("x")
                if g.empty:
                    continue
                ax.plot(
                    g["x"],
                    g["value"],
                    marker="o",
                    ms=3,
                    lw=2.0 if e == "all" else 1.3,
                    color=colour[e],
                    label="pooled" if e == "all" else e,
                )
                ax.fill_between(g["x"], g["lo"], g["hi"], color=colour[e], alpha=0.12, lw=0)
            if m in SIGNED_METRICS:
                ax.axhline(0.0, color="grey", lw=0.6)
            ax.grid(alpha=0.3, lw=0.5)
            ax.tick_params(labelsize=7)
            if r == 0:
                ax.set_title(header(m), fontsize=8)
            if c == 0:
                ax.set_ylabel(name, fontsize=7)
            if r == len(row_names) - 1:
                ax.set_xlabel(short_key(key, results.sweep_keys), fontsize=8)
    handles: dict[str, Any] = {}
    for ax in axes.ravel():
        for h, lbl in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lbl, h)
    fig.legend(
        list(handles.values()),
        list(handles),
        loc="upper right",
        ncols=len(handles),
        fontsize=8,
        frameon=False,
    )
    fig.suptitle(f"run level, by encounter, against {key} (bands: 95% CI)", fontsize=10, x=0.01, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    _save_figure(fig, out)
    plt.close(fig)
    return out


FIGURES: dict[str, Callable[..., Path | None]] = {
    fn.__name__: fn
    for fn in (
        fig_representative,
        fig_encounter_sweep,
        fig_roc_pr,
        fig_operating_curve,
        fig_confusion,
        fig_reliability,
        fig_model_bars,
        fig_sweep_curves,
        fig_answer_curves,
        fig_heatmap,
        fig_status_shares,
        fig_calibration,
    )
}
"""Every figure of the report, by name: the registry :func:`draw_figure` reads."""


def draw_figure(name: str, args: tuple[Any, ...]) -> Path | None:
    """Draw one of the report's figures: ``name`` is a key of :data:`FIGURES`, called with ``args``;
    returns the PNG's path, or None where the data gives no such figure. A task of its own, so a
    study's executor draws the figures side by side. An unknown name is a ValueError listing them."""
    fn = FIGURES.get(name)
    if fn is None:
        raise ValueError(f"{name}: not a report figure (one of {', '.join(sorted(FIGURES))})")
    return fn(*args)
