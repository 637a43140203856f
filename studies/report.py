"""``sightline report DIR``: ``report.md`` and a self-contained ``report.html`` (PNG figures in
``DIR/figures/``, embedded as base64 in the HTML) from a finished study folder.

Figures, where the data allows: collision-probability trajectories of representative runs (safe,
near miss, collision) with the twins overlaid (no buildings / occluded ego only / cooperative, as the
paper's Fig. 3-4); model comparison bars (Fig. 5); the k-fold table (Table I); the label-noise curve
(Fig. 7) when a sweep key is a ``label_flip``; metric-vs-sweep-value curves with 95% CI bands; a
heatmap of the median TTA for two-key sweeps; paired TTA differences against the first cell of each
network (same seeds and run ids).
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from core.tables import read_meta
from studies.storage import StudyDir

CURVE_METRICS = (("f1", "F1"), ("auc", "AUC"), ("tta_median_s", "median TTA (s)"), ("wtl_s", "WTL (s)"))
VARIANT_LABELS = {"reference": "no buildings", "ego_only": "occluded, ego only", "main": "this cell"}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _run_curve(scores: pd.DataFrame, run_id: int, kind: str) -> pd.DataFrame:
    s = scores[(scores["run_id"] == run_id) & (scores["model"] == kind)]
    curve = s.groupby("frame", as_index=False).agg(probability=("probability", "max"))
    return curve


def fig_trajectories(store: StudyDir, cell: dict[str, Any], kind: str, out: Path) -> Path | None:
    """Run curves (max probability over the run's tracks per frame) of one safe, near-miss and
    collision run of ``cell``, every variant overlaid; time is frames times the cell's frame period
    (its ``meta.json``)."""
    folder = store.dataset_dir(cell["id"])
    if not (folder / "scores.parquet").is_file():
        return None
    runs = pd.read_parquet(folder / "runs.parquet")
    runs = runs[runs["status"] == "ok"]
    variants = {"main": pd.read_parquet(folder / "scores.parquet")}
    for v in ("reference", "ego_only"):
        p = folder / "twins" / v / "scores.parquet"
        if p.is_file():
            variants[v] = pd.read_parquet(p)
    main_label = (
        "cooperative (V2V)" if "ego_only" in variants else ("occluded" if "reference" in variants else "")
    )
    picks = []
    for k in ("safe", "near_miss", "collision"):
        sub = runs[runs["kind"] == k]
        if len(sub):
            picks.append((k, int(sub.sort_values("n_frames")["run_id"].iloc[len(sub) // 2])))
    if not picks:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, len(picks), figsize=(4.2 * len(picks), 3.2), squeeze=False)
    frame_dt_s = read_meta(folder).frame_dt_s  # the twins share the cell's time base
    for ax, (k, rid) in zip(axes[0], picks, strict=True):
        for v, sc in variants.items():
            c = _run_curve(sc, rid, kind)
            label = main_label or "model" if v == "main" else VARIANT_LABELS[v]
            ax.plot(c["frame"] * frame_dt_s, c["probability"], label=label, lw=1.6)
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
    fig.savefig(out, dpi=110)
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
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _numeric(series: pd.Series) -> bool:
    return bool(pd.to_numeric(series, errors="coerce").notna().all())


def fig_sweep_curves(
    summary: pd.DataFrame, key: str, others: list[str], out: Path, title: str
) -> Path | None:
    """Metric vs one sweep key, one line per network (and other-key value), 95% CI bands."""
    if key not in summary.columns or summary[key].nunique() < 2 or not _numeric(summary[key]):
        return None
    metrics = [(m, lbl) for m, lbl in CURVE_METRICS if m in summary.columns and summary[m].notna().any()]
    if not metrics:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.6 * len(metrics), 3.1), squeeze=False)
    group_cols = ["network"] + [o for o in others if o in summary.columns]
    for ax, (m, label) in zip(axes[0], metrics, strict=True):
        for name, g in summary.groupby(group_cols, sort=True):
            g = g.sort_values(key)
            x = pd.to_numeric(g[key]).to_numpy(dtype=float)
            y = g[m].to_numpy(dtype=float)
            parts = name if isinstance(name, tuple) else (name,)
            line = ax.plot(x, y, marker="o", label=" ".join(str(n) for n in parts))
            if f"{m}_lo" in g.columns:
                ax.fill_between(
                    x,
                    g[f"{m}_lo"].to_numpy(float),
                    g[f"{m}_hi"].to_numpy(float),
                    color=line[0].get_color(),
                    alpha=0.2,
                )
        ax.set_xlabel(key)
        ax.set_ylabel(label)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def fig_heatmap(summary: pd.DataFrame, keys: list[str], metric: str, out: Path) -> Path | None:
    """Two-key sweep heatmap of ``metric`` (first network)."""
    if len(keys) < 2 or metric not in summary.columns:
        return None
    net = summary["network"].iloc[0]
    sub = summary[summary["network"] == net]
    table = sub.pivot_table(index=keys[0], columns=keys[1], values=metric, aggfunc="mean")
    if table.shape[0] < 2 or table.shape[1] < 2:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(1.2 * table.shape[1] + 2.5, 0.8 * table.shape[0] + 1.8))
    im = ax.imshow(table.to_numpy(dtype=float), cmap="viridis", aspect="auto", origin="lower")
    ax.set_xticks(range(table.shape[1]), [str(c) for c in table.columns])
    ax.set_yticks(range(table.shape[0]), [str(i) for i in table.index])
    ax.set_xlabel(keys[1])
    ax.set_ylabel(keys[0])
    for (i, j), v in np.ndenumerate(table.to_numpy(dtype=float)):
        ax.text(j, i, "-" if math.isnan(v) else f"{v:.2f}", ha="center", va="center", color="w", fontsize=8)
    fig.colorbar(im, ax=ax, label=metric)
    ax.set_title(f"{net}: {metric}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def paired_table(store: StudyDir, cells: list[dict[str, Any]], kind: str) -> pd.DataFrame:
    """TTA difference (cell - first cell of the same network) over shared collision runs, mean and CI."""
    from studies.evaluate import paired_difference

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


SUMMARY_COLUMNS = (
    "runs",
    "runs_failed",
    "collision_share",
    "precision",
    "recall",
    "f1",
    "f1_lo",
    "f1_hi",
    "auc",
    "auc_lo",
    "auc_hi",
    "tta_median_s",
    "tta_median_s_lo",
    "tta_median_s_hi",
    "tta_mean_s",
    "false_alarm_rate",
    "wtl_s",
    "wtl_s_lo",
    "wtl_s_hi",
    "recovered_s",
)


def write_report(root: Path) -> Path:
    """Write ``report.md``, ``report.html`` and ``figures/*.png``; returns the HTML path."""
    store = StudyDir(Path(root))
    manifest = store.read_manifest()
    summary_path = store.root / "summary.csv"
    if not summary_path.is_file():
        from cosim.errors import DataError

        raise DataError(f"{summary_path}: not found (the study has not finished; run `study run --resume`)")
    summary = pd.read_csv(summary_path)
    cells = [store.read_cell(c["id"]) for c in manifest["cells"] if store.cell_done(c["id"])]
    study = manifest["study"]
    kinds = list((study.get("model") or {}).get("kinds") or ["lstm"])
    keys = list(manifest.get("sweep_keys", []))
    figdir = store.root / "figures"
    figdir.mkdir(exist_ok=True)
    figures: list[tuple[str, Path]] = []
    if cells:
        coop = [c for c in cells if (store.dataset_dir(c["id"]) / "twins" / "ego_only").is_dir()]
        f = fig_trajectories(store, (coop or cells)[0], kinds[0], figdir / "trajectories.png")
        if f:
            figures.append(("Collision probability of representative runs (Fig. 3-4 style)", f))
    f = fig_model_bars(summary, kinds, figdir / "model_comparison.png")
    if f:
        figures.append(("Model comparison (Fig. 5 style)", f))
    for key in keys:
        others = [k for k in keys if k != key]
        is_flip = key.endswith("label_flip")
        name = "label_noise" if is_flip else key.replace(".", "_")
        title = f"label noise: metrics vs {key} (Fig. 7 style)" if is_flip else f"metrics vs {key}"
        f = fig_sweep_curves(summary, key, others, figdir / f"sweep_{name}.png", title)
        if f:
            figures.append((title, f))
    if len(keys) >= 2:
        f = fig_heatmap(summary, keys[:2], "tta_median_s", figdir / "heatmap_tta.png")
        if f:
            figures.append((f"{keys[0]} x {keys[1]}: median TTA", f))
    cv_tables = []
    for folder in sorted((store.root / "models").glob("*/cv_table.csv")):
        cv_tables.append((folder.parent.name, pd.read_csv(folder)))
    paired = paired_table(store, cells, kinds[0])
    cols = ["cell", "network", *keys, *[c for c in SUMMARY_COLUMNS if c in summary.columns]]
    short = summary[[c for c in dict.fromkeys(cols) if c in summary.columns]]
    title = f"Study {study['name']}"
    versions = manifest.get("versions", {})
    meta_lines = [
        f"- seed {manifest['seed']}, {len(manifest['cells'])} cells, {study['runs']} runs per cell, "
        f"networks {', '.join(study['networks'])}",
        f"- perception: {', '.join(sorted({d['perception'] for d in manifest['datasets']}))}; "
        f"models: {', '.join(kinds)}",
        f"- SUMO {versions.get('sumo', '?')}, git {manifest.get('git_revision')}",
        f"- started {manifest.get('started_utc')}, finished {manifest.get('finished_utc')}",
    ]
    md = [f"# {title}", "", study.get("description", "").strip(), "", *meta_lines, "", "## Summary", ""]
    md += [_md_table(short), ""]
    for caption, path in figures:
        md += [f"## {caption}", "", f"![{caption}](figures/{path.name})", ""]
    for name, table in cv_tables:
        md += [f"## k-fold validation (Table I): {name}", "", _md_table(table), ""]
    if len(paired):
        md += ["## Paired TTA differences (same seeds and run ids)", "", _md_table(paired), ""]
    (store.root / "report.md").write_text("\n".join(md) + "\n")
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title><style>body{{font-family:sans-serif;max-width:1200px;margin:auto}}"
        "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px}"
        "img{max-width:100%}</style></head><body>",
        f"<h1>{html.escape(title)}</h1><p>{html.escape(study.get('description', ''))}</p><ul>",
        *(f"<li>{html.escape(line[2:])}</li>" for line in meta_lines),
        "</ul><h2>Summary</h2>",
        _html_table(short),
    ]
    for caption, path in figures:
        data = base64.b64encode(path.read_bytes()).decode()
        alt = html.escape(caption)
        parts.append(f"<h2>{alt}</h2><img alt='{alt}' src='data:image/png;base64,{data}'>")
    for name, table in cv_tables:
        parts += [f"<h2>k-fold validation (Table I): {html.escape(name)}</h2>", _html_table(table)]
    if len(paired):
        parts += ["<h2>Paired TTA differences (same seeds and run ids)</h2>", _html_table(paired)]
    parts.append("</body></html>")
    out = store.root / "report.html"
    from cosim.storage import atomic_write_bytes

    atomic_write_bytes(out, "\n".join(parts).encode())
    return out
