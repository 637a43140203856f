"""Build a study's report from its results (:class:`studies.results.StudyResults`) as a
:class:`~studies.report.document.Document`, then write it as ``report.md`` and ``report.html`` beside
the tables it is built from (``answer.csv``, ``summary_long.parquet``, ``table_i.csv``, ...).

The report says what the study found first: the Answer (the paired effect of each change, pooled and
per encounter kind, "not significant" where its CI contains 0), then the run-level headline per
encounter with the sweep figures, the representative run, the model's quality (prefix level, ROC/PR,
confusion at the operating point, reliability), sensing, the k-fold tables, every other column, the
files of the folder, the glossary and where the time went.
"""

from __future__ import annotations

import datetime as dt
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from sightline.core.writing import atomic_write_text
from sightline.cosim.storage import write_parquet
from sightline.studies.answer import (
    ANSWER_FILE,
    ANSWER_METRICS,
    answer_sentences,
    answer_table,
    display_table,
    matched_comparisons,
    study_comparisons,
    summary_long,
)
from sightline.studies.glossary import glossary_lines, header
from sightline.studies.report.document import Document, Figure, Section, Table, to_html, to_markdown
from sightline.studies.report.figures import HEATMAP_METRICS, draw_figure, representative_run
from sightline.studies.report.tables import (
    FEATURE_LABELS,
    WARNING_METRICS,
    detail_table,
    headline_table,
    label_noise_onset,
    main_table,
    phase_table,
    short_key,
    status_table,
    table_one,
)
from sightline.studies.results import StudyResults
from sightline.studies.runs_table import (
    RUNS_LONG_FILE,
    extreme_runs,
    run_commands,
    runs_long,
)

FigureJob = tuple[str, str, str, tuple[Any, ...]]
"""One figure to draw: (section key, caption, :data:`~studies.report.figures.FIGURES` name, arguments)."""


def write_report(root: Path, executor: Any = None) -> Path:
    """Write ``report.md``, ``report.html``, ``figures/*.png`` and the report's tables; returns the HTML
    path. With ``executor`` (a study's :class:`studies.executors.Executor` whose tasks see this folder),
    the figures are its tasks (:func:`~studies.report.figures.draw_figure`)."""
    results = StudyResults(Path(root))
    summary = results.summary
    kind = results.model_kinds[0]
    comparisons = study_comparisons(results, kind)
    matched = (results.study.get("evaluation") or {}).get("matched_false_alarm")
    if matched is not None:
        comparisons += matched_comparisons(results, kind, float(matched))
    answer = answer_table(comparisons, results.n_boot, results.seed)
    long = summary_long(results, kind)
    (results.folder / "figures").mkdir(exist_ok=True)
    jobs = _figure_jobs(results, summary, long, kind, with_answer=bool(len(answer)))
    calls = [(name, args) for _, _, name, args in jobs]
    drawn = (
        executor.run_calls(draw_figure, calls) if executor is not None else [draw_figure(*c) for c in calls]
    )
    figures: dict[str, list[Figure]] = {}
    notes = _figure_notes(results, summary)
    for (section, caption, _, _), path in zip(jobs, drawn, strict=True):
        if path is not None:
            figures.setdefault(section, []).append(Figure(caption, path, notes.get(caption, "")))
    runs = runs_long(results.store, results.manifest)
    content = _Content(results, summary, long, answer, kind, figures, runs)
    if len(content.table_i):
        atomic_write_text(results.folder / "table_i.csv", content.table_i.to_csv(index=False))
    if content.has_warning:
        atomic_write_text(results.folder / "table_warning.csv", content.warning.to_csv(index=False))
    if len(answer):
        atomic_write_text(results.folder / ANSWER_FILE, answer.to_csv(index=False))
    write_parquet(long, results.folder / "summary_long.parquet")
    write_parquet(runs, results.folder / RUNS_LONG_FILE)
    doc = build_document(content)  # after the tables: the folder's index lists them
    md, out = (results.folder / name for name in REPORT_FILES)
    atomic_write_text(md, to_markdown(doc))
    atomic_write_text(out, to_html(doc))
    return out


PER_CELL_FIGURES = (
    ("representative", "A representative run in every cell", "fig_representative", "representative"),
    ("model", "ROC and precision-recall curves (runs)", "fig_roc_pr", "roc_pr"),
    (
        "model",
        "Operating curve: detection and warning time against false alarms on safe runs",
        "fig_operating_curve",
        "operating_curve",
    ),
    ("model", "Confusion at the operating point (runs)", "fig_confusion", "confusion"),
    ("model", "Reliability (prefixes)", "fig_reliability", "reliability"),
)
"""The figures drawn from the study's results and model kind: (section, caption, figure, file stem)."""


def _figure_jobs(
    results: StudyResults, summary: pd.DataFrame, long: pd.DataFrame, kind: str, with_answer: bool = True
) -> list[FigureJob]:
    """The report's figures, in report order, each with the section it belongs to (the Answer's curves
    only ``with_answer``: the report has an Answer section)."""
    figdir = results.folder / "figures"
    keys = results.sweep_keys
    jobs: list[FigureJob] = []
    for key in keys if with_answer else []:
        others = [k for k in keys if k != key]
        title = f"WTL and time recovered by V2V vs {short_key(key, keys)}"
        stem = f"answer_{key.replace('.', '_')}.png"
        jobs.append(("answer", title, "fig_answer_curves", (summary, key, others, figdir / stem, title)))
    for key in keys:
        name = key.replace(".", "_")
        jobs.append(
            (
                "headline",
                f"Run level by encounter against {key}",
                "fig_encounter_sweep",
                (results, long, key, figdir / f"encounters_{name}.png"),
            )
        )
    for section, caption, name, stem in PER_CELL_FIGURES:
        jobs.append((section, caption, name, (results, kind, figdir / f"{stem}.png")))
    jobs.append(
        (
            "model",
            "Model comparison (Fig. 5 style)",
            "fig_model_bars",
            (summary, results.model_kinds, figdir / "model_comparison.png"),
        )
    )
    for key in keys:
        others = [k for k in keys if k != key]
        is_flip = key.endswith("label_flip")
        name = "label_noise" if is_flip else key.replace(".", "_")
        title = f"Label noise: metrics vs {key} (Fig. 7 style)" if is_flip else f"Metrics vs {key}"
        jobs.append(
            ("model", title, "fig_sweep_curves", (summary, key, others, figdir / f"sweep_{name}.png", title))
        )
    zipped = (results.study.get("sweep") or {}).get("zip") or {}
    grid = [k for k in keys if k not in zipped]
    if len(grid) >= 2:  # a zip sweep's keys change together: no grid to colour
        for metric, label, stem in HEATMAP_METRICS:
            jobs.append(
                (
                    "model",
                    f"{grid[0]} x {grid[1]}: {label}",
                    "fig_heatmap",
                    (summary, grid[:2], metric, figdir / f"heatmap_{stem}.png", label),
                )
            )
    jobs.append(
        (
            "sensing",
            "Sensing status before impact (what limits sensing)",
            "fig_status_shares",
            (summary, keys, figdir / "status_shares.png"),
        )
    )
    curves = [(cv.kind, cv.variant, cv.source, cv.folder) for cv in results.cv_tables]
    jobs.append(
        (
            "kfold",
            "Calibration and warning time vs false alarms (k-fold, one row per training set)",
            "fig_calibration",
            (curves, figdir / "calibration.png"),
        )
    )
    return jobs


def _figure_notes(results: StudyResults, summary: pd.DataFrame) -> dict[str, str]:
    notes = {}
    for key in results.sweep_keys:
        if key.endswith("label_flip") and (note := label_noise_onset(summary, key)):
            notes[f"Label noise: metrics vs {key} (Fig. 7 style)"] = note
    return notes


@dataclass(frozen=True)
class _Content:
    """What the sections are built from."""

    results: StudyResults
    summary: pd.DataFrame
    long: pd.DataFrame
    answer: pd.DataFrame
    kind: str
    figures: dict[str, list[Figure]]
    runs: pd.DataFrame
    """``runs_long.parquet`` (:func:`studies.runs_table.runs_long`), built once per report."""

    @functools.cached_property
    def table_i(self) -> pd.DataFrame:
        return table_one(self.results.cv_tables)

    @functools.cached_property
    def warning(self) -> pd.DataFrame:
        return table_one(self.results.cv_tables, WARNING_METRICS)

    @functools.cached_property
    def representative(self) -> tuple[str, int, str] | None:
        """:func:`~studies.report.figures.representative_run` of the report's model."""
        return representative_run(self.results, self.kind)

    @property
    def has_warning(self) -> bool:
        return any(m in self.warning.columns for m in WARNING_METRICS)


ANSWER_LEGEND = (
    "The paired effect of each change the study makes, over the same runs (the cells share seeds and run "
    "ids; twins are the same runs without buildings or without V2V), pooled and per encounter kind, with a "
    "paired bootstrap 95% CI; (n.s.): not significant, the CI contains 0. Run level: "
    + "; ".join(f"`{header(name)}`: {text}" for name, text in ANSWER_METRICS.items())
    + ". Every row: `answer.csv`."
)


def build_document(c: _Content) -> Document:
    """The report's sections, in order (a section without content is left out)."""
    sections = [
        _answer(c),
        _headline(c),
        _representative(c),
        _runs_behind(c),
        _model(c),
        _sensing(c),
        _kfold(c),
        _details(c),
        _files(c),
        Section("Glossary", bullets=tuple(g[2:] for g in glossary_lines())),
    ]
    phases = phase_table(c.results.manifest)
    if len(phases):
        sections.append(Section("Where the time went (last session of study run)", tables=(Table(phases),)))
    return Document(
        title=f"Study {c.results.study['name']}",
        intro=(str(c.results.study.get("description", "")),),
        facts=_facts(c),
        sections=tuple(s for s in sections if s is not None),
    )


def _facts(c: _Content) -> tuple[str, ...]:
    r = c.results
    study = r.study
    versions = r.manifest.get("versions", {})
    n_cells = len(r.manifest["cells"])
    runs = int(study["runs"])
    twins = sum(len(cell.variants) - 1 for cell in r.done_cells)
    model = study.get("model") or {}
    train = model.get("train_runs")
    thresholds = sorted({float(t) for t in _thresholds(c)})
    return (
        f"size: {n_cells} cells x {runs} runs = {n_cells * runs} evaluated runs, {twins} perception twins of "
        f"them, on {', '.join(study['networks'])}"
        + (f"; models trained on {train} separate runs" if train else ""),
        f"seed {r.seed}; perception {', '.join(sorted({d['perception'] for d in r.manifest['datasets']}))}; "
        f"models {', '.join(r.model_kinds)} (tables and figures: {c.kind})",
        "warnings at threshold "
        + (", ".join(f"{t:.3g}" for t in thresholds) or "?")
        + f" ({_threshold_source(c)}; a run is warned from the first frame its risk reaches it)",
        f"{versions.get('sumo', 'SUMO ?')}, git {r.manifest.get('git_revision')}",
        f"started {r.manifest.get('started_utc')}, "
        + (
            f"finished {r.manifest['finished_utc']}"
            if r.manifest.get("finished_utc")
            else f"report written {dt.datetime.now(dt.UTC).isoformat(timespec='seconds')}"
        ),
    )


def _threshold_source(c: _Content) -> str:
    """Where the warnings' threshold comes from, in words: the study's ``evaluation.threshold``, the
    model's chosen operating point (where: held-out training runs or cross-validation test folds; for
    what target; its rates there, false alarms on safe runs apart from warned near misses where the
    model folder records them) or its fixed ``eval.threshold``."""
    if (c.results.study.get("evaluation") or {}).get("threshold") is not None:
        return "the study's evaluation.threshold"
    cells = c.results.done_cells
    info = c.results.fit_info(cells[0].id, c.kind) if cells else {}
    if "operating_threshold" not in info:
        return "fixed: the model's eval.threshold"
    ev = c.results.model_config(cells[0].id, c.kind).get("eval") or {}
    rule = str(info.get("operating_rule", "false_alarm"))
    on = "safe runs" if info.get("operating_false_alarm_on") == "safe" else "runs without a collision"
    aims = {
        "false_alarm": f" for at most {100 * float(ev.get('target_false_alarm', math.nan)):.0f}% false "
        f"alarms on {on}",
        "detection": f" for at least {100 * float(ev.get('target_detection', math.nan)):.0f}% detection, "
        "the fewest false alarms there",
        "max_f1": " for the highest run-level F1",
        "cost": f" for the lowest cost, a missed collision costing {float(ev.get('cost_ratio', math.nan)):g} "
        "false alarms",
    }
    aim = aims.get(rule, "")
    n = int(info.get("operating_runs", 0))
    where = (
        f"{n} cross-validation test runs"
        if info.get("operating_source") == "cv"
        else f"{n} held-out training runs"
    )
    rates = [
        f"detection {float(info.get('operating_detection_rate', math.nan)):.2f}",
        f"false alarms {float(info.get('operating_false_alarm_rate', math.nan)):.2f}",
    ]
    if "operating_safe_false_alarm_rate" in info:
        rates = [
            rates[0],
            f"false alarms on safe runs {float(info['operating_safe_false_alarm_rate']):.2f}",
            f"near misses warned {float(info.get('operating_near_miss_warned_rate', math.nan)):.2f}",
        ]
    return f"chosen on {where}{aim}; there {', '.join(rates)}"


def _thresholds(c: _Content) -> list[float]:
    out = []
    for cell in c.results.done_cells:
        o = c.results.outcomes_of(cell.id, "main", c.kind)
        if o is not None and "threshold" in o.columns and len(o):
            out.append(float(o["threshold"].iloc[0]))
    return out


def _answer(c: _Content) -> Section | None:
    if not len(c.answer):
        return None
    return Section(
        "Answer",
        paragraphs=(ANSWER_LEGEND,),
        bullets=tuple(answer_sentences(c.answer)),
        tables=(Table(display_table(c.answer)),),
        figures=tuple(c.figures.get("answer", [])),
        figures_first=True,
    )


def _headline(c: _Content) -> Section | None:
    table = headline_table(c.long, c.results)
    if table.empty:
        return None
    legend = (
        "Each cell's own outcomes at the operating point, run level, pooled (`all`) and per encounter kind, "
        "as `value [lo, hi]` (bootstrap 95% CI over runs); false alarms split by what the run was "
        "(near miss: a conflict past the SSM thresholds without a collision; safe: neither). Tidy form, "
        "with n: `summary_long.parquet`."
    )
    return Section(
        "Run level, by encounter",
        paragraphs=(legend,),
        tables=(Table(table),),
        figures=tuple(c.figures.get("headline", [])),
    )


def _representative(c: _Content) -> Section | None:
    figures = c.figures.get("representative", [])
    pick = c.representative
    if not figures or pick is None:
        return None
    cell_id, rid, why = pick
    text = (
        f"Run {rid} of cell `{cell_id}`: {why}. Each panel is one cell (the same run, so the same "
        "trajectories); lines: the cell's own perception and its twins; the dotted line is the threshold, "
        "triangles the first warning as the metrics count it."
    )
    return Section("A representative run", paragraphs=(text,), figures=tuple(figures))


EXTREME_COLUMNS = {
    "extreme": "extreme",
    "cell": "cell",
    "variant": "variant",
    "encounter": "encounter",
    "run_id": "run",
    "label": "label",
    "first_warning_s": "first warning (s)",
    "tta_s": "TTA (s)",
    "wtl_s": "WTL (s)",
    "recovered_s": "recovered by V2V (s)",
}
"""The columns of the runs-behind table: ``runs_long`` column -> header."""


def _runs_behind(c: _Content) -> Section | None:
    """The runs behind the extremes (:func:`studies.runs_table.extreme_runs` of model ``c.kind``), each
    with the commands that show it, run from the study folder; the representative run's first."""
    long = c.runs
    picked = extreme_runs(long[long["model"] == c.kind]) if len(long) else long
    if picked.empty:
        return None
    rows = []
    for _, r in picked.iterrows():
        row = {h: r[col] for col, h in EXTREME_COLUMNS.items() if col in picked.columns}
        row["cell"] = str(r["cell"]).split("_")[0]
        cmds = run_commands(".", r, min_prefix=c.results.min_prefix(str(r["cell"]), c.kind))
        row["render"], row["export-sumo"], row["replay"] = cmds.lines()
        rows.append(row)
    code: tuple[str, ...] = ()
    pick = c.representative
    if pick is not None:
        rep = long[(long["cell"] == pick[0]) & (long["run_id"] == pick[1]) & (long["model"] == c.kind)]
        rep = rep[rep["variant"] == "main"]
        if len(rep):
            code = run_commands(".", rep.iloc[0], min_prefix=c.results.min_prefix(pick[0], c.kind)).lines()
    text = (
        f"Every run of every cell and twin is one row of `{RUNS_LONG_FILE}` (encounter, label, first "
        "warning, TTA, detected / false alarm, camera and LiDAR first sight, the same run in the twins). "
        "Below, the runs behind the extremes per cell, variant and encounter (latest and typical warning, "
        "a miss, the worst false alarm, the largest warning time lost and recovered), each with the "
        "commands that show it, run from the study folder (they write under `views/`); the "
        "representative run's commands first:"
    )
    return Section(
        "Runs behind the numbers",
        paragraphs=(text,),
        code=code,
        tables=(Table(pd.DataFrame(rows), f"Runs behind the extremes ({len(rows)})", folded=True),),
    )


def _model(c: _Content) -> Section:
    keys = c.results.sweep_keys
    legend = (
        f"Model {c.kind}, per cell. Prefix-level metrics count every supervised prefix of every track; "
        "the median TTA counts the detected collision runs only (it can rise while detection falls: read "
        "them together); WTL is the cell's own loss to the buildings, recovered the part V2V gives back."
    )
    return Section(
        "The model",
        paragraphs=(legend,),
        tables=(Table(main_table(c.summary, keys)),),
        figures=tuple(c.figures.get("model", [])),
    )


def _sensing(c: _Content) -> Section | None:
    statuses = status_table(c.summary, c.results.sweep_keys)
    figures = c.figures.get("sensing", [])
    if not len(statuses) and not figures:
        return None
    tables = (
        (Table(statuses, "Sensing status shares before impact (collision runs)", folded=True),)
        if len(statuses)
        else ()
    )
    return Section("Sensing", tables=tables, figures=tuple(figures))


def _kfold(c: _Content) -> Section | None:
    cvs = c.results.cv_tables
    if not cvs:
        return None
    several = len({cv.source for cv in cvs}) > 1
    labels = {cv.name: ", ".join([cv.kind, FEATURE_LABELS[cv.variant]] + [cv.source] * several) for cv in cvs}
    tables = [Table(c.table_i, "Table I")]
    if c.has_warning:
        tables.append(
            Table(c.warning, "Risk a warning system can use (operating point chosen on the training folds)")
        )
    tables += [Table(cv.table, f"Table I per fold: {labels[cv.name]} ({cv.name})", folded=True) for cv in cvs]
    return Section(
        "k-fold validation (Table I)",
        tables=tuple(tables),
        figures=tuple(c.figures.get("kfold", [])),
    )


REPORT_FILES = ("report.md", "report.html")
"""What :func:`write_report` writes after the document is built (so the index lists them already)."""


def _files(c: _Content) -> Section:
    """An index of the study folder: each row of :data:`studies.outputs.STUDY_OUTPUTS` that matches
    something in it, with how many paths match and one line on what they hold."""
    from sightline.studies.outputs import STUDY_OUTPUTS, output_matches

    root = c.results.folder
    present = sorted({p.relative_to(root).as_posix() for p in root.rglob("*")} | set(REPORT_FILES))
    rows = []
    for pattern, text in STUDY_OUTPUTS:
        n = sum(output_matches(pattern, p) for p in present)
        if n:
            rows.append({"path": pattern, "files": n, "what it holds": text})
    return Section(
        "Files in this folder",
        tables=(Table(pd.DataFrame(rows), f"The study folder's files ({len(present)} paths)", folded=True),),
    )


def _details(c: _Content) -> Section:
    details = detail_table(c.summary, c.results.sweep_keys)
    return Section(
        "Every summary column",
        tables=(Table(details, f"All other summary.csv columns ({len(details.columns) - 2})", folded=True),),
    )
