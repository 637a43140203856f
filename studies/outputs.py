"""What a study folder holds: one table of definitions, every file and folder a ``study run`` (and
``sightline report``) writes, as a glob relative to the folder and one line saying what it is.

The study reference (``docs/study-reference.md``, :mod:`studies.reference`) renders it, the report's
file index reads it, and a test checks that every file a small study writes matches one row. In a
pattern ``*`` stands for one path part: a cell id (``c001_cross4_penetration-0.5``), a training set id
(``train_cross4``, or ``train_<cell>`` per cell), a twin (``reference``, ``ego_only``), a model kind
(``lstm``) or a model folder (``lstm-<fingerprint>``, ``lstm-oracle-<fingerprint>``).
"""

from __future__ import annotations

from fnmatch import fnmatchcase

from sightline.core.tables import FRAMES_FILE, META_FILE, RUNS_FILE, SCORES_FILE
from sightline.studies.storage import LOCK_FILE

_DATA = (
    (RUNS_FILE, "one row per run of the {of}: seed, plan, outcome, SSM measures (`core.tables`)"),
    (FRAMES_FILE, "one row per (run, sensor frame, ego, target) of the {of}: perceived features, truth"),
    (META_FILE, "what the {of}'s runs are: network, resolved simulate config, frame period, versions"),
)
_SCORED = (
    (SCORES_FILE, "every model's streamed risk per frame of the {of} (`model` column first)"),
    (
        "per_run_*.parquet",
        "per run of the {of}, for model kind `*`: run-level warning, time to accident, score, threshold",
    ),
)


def _data_rows(prefix: str, of: str, files: tuple[tuple[str, str], ...]) -> tuple[tuple[str, str], ...]:
    return tuple((f"{prefix}/{name}", text.format(of=of)) for name, text in files)


STUDY_OUTPUTS: tuple[tuple[str, str], ...] = (
    (
        "manifest.json",
        "the resolved study, its cells, datasets, seeds, versions, git revision and phase times",
    ),
    (LOCK_FILE, "held (flock) while a `study run` writes the folder; a second run on it stops at once"),
    ("summary.csv", "one row per cell: swept values, metrics with 95% CIs, warning time, sensing shares"),
    (
        "summary_long.parquet",
        "one row per (cell, perception variant, encounter, metric): value, bootstrap 95% CI and n",
    ),
    ("answer.csv", "the paired effect of each swept change and of each cell's twins, with its 95% CI"),
    (
        "runs_long.parquet",
        "one row per (cell, twin, model, run): encounter, label, first warning, TTA, detected, false alarm, "
        "first sight, the same run in the twins (`studies.runs_table`)",
    ),
    ("table_i.csv", "Table I: each cross-validated model (and oracle, intent) per training set"),
    ("table_warning.csv", "the warning-system operating points of the cross-validated models"),
    ("report.md", "the report in Markdown, the Answer first"),
    ("report.html", "the same report, self-contained (figures embedded)"),
    ("figures", "the report's figures"),
    (
        "figures/*.png",
        "one figure of the report (encounter sweeps, representative run, ROC/PR, confusion, reliability, "
        "sweep curves, heatmaps, sensing, calibration)",
    ),
    ("views", "what the report's `render` / `export-sumo` / `replay` commands write, when you run them"),
    ("cells", "one folder per cell"),
    ("cells/*", "a cell: its main variant's data folder, scores and evaluation"),
    ("cells/*/chunks", "the cell's runs as simulated, chunk by chunk (what `--resume` continues from)"),
    ("cells/*/chunks/*.frames.parquet", "frame rows of chunk `<variant>-<k>` (written before its runs)"),
    ("cells/*/chunks/*.runs.parquet", "run rows of chunk `<variant>-<k>`; its presence marks the chunk done"),
    *_data_rows("cells/*", "cell", _DATA + _SCORED),
    ("cells/*/cell.json", "the cell's evaluation (metrics, sensing shares, model folders); written last"),
    (
        "cells/*/reliability_*.csv",
        "the reliability bins of model kind `*` over the cell's supervised prefixes",
    ),
    ("cells/*/twins", "the cell's perception twins (with `evaluation.twins`)"),
    ("cells/*/twins/*", "one twin: the same runs without buildings (reference) or without V2V (ego_only)"),
    *_data_rows("cells/*/twins/*", "twin", _DATA + _SCORED),
    ("train", "the training sets (one per network, or one per cell with `model.retrain: per_cell`)"),
    ("train/*", "a training set: a data folder like a cell's main variant"),
    ("train/*/chunks", "the training runs as simulated, chunk by chunk"),
    ("train/*/chunks/*.frames.parquet", "frame rows of one chunk of training runs"),
    ("train/*/chunks/*.runs.parquet", "run rows of one chunk of training runs; marks the chunk done"),
    *_data_rows("train/*", "training set", _DATA),
    ("models", "the trained models, cached by training data and config"),
    ("models/*", "one model folder, as `sightline train` writes it (`sightline evaluate` reads it)"),
    ("models/*/model.pt", "the network's weights (a torch state dict)"),
    ("models/*/config.json", "the training config (`model.config` with the kind)"),
    ("models/*/normalization.json", "the feature normalisation fitted on the training set"),
    ("models/*/meta.json", "the model's kind, data fingerprint, versions and training history"),
    (
        "models/*/metrics.json",
        "the training set (`trained_on`), the variant and the cross-validation figures",
    ),
    ("models/*/cv_table.csv", "with `model.cv_folds`: the Table I row of the cross-validation"),
    ("models/*/cv_folds.csv", "with `model.cv_folds`: one row per fold"),
    ("models/*/cv_per_run.csv", "with `model.cv_folds`: the run-level rows of every test fold"),
    ("models/*/cv.json", "with `model.cv_folds`: the cross-validation result as JSON"),
    ("models/*/cv_reliability.csv", "with `model.cv_folds`: the calibration curve of the test folds"),
    ("models/*/cv_tta_fa.csv", "with `model.cv_folds`: time to accident against the false-alarm rate"),
)
"""Every file and folder of a study folder: (glob relative to the folder, what it is), in the order of a
listing. ``*`` matches one path part (never a ``/``)."""


def output_matches(pattern: str, relative: str) -> bool:
    """Whether the POSIX relative path ``relative`` matches ``pattern`` of :data:`STUDY_OUTPUTS`, part by
    part (``*`` never crosses a ``/``)."""
    parts, want = relative.split("/"), pattern.split("/")
    return len(parts) == len(want) and all(fnmatchcase(p, w) for p, w in zip(parts, want, strict=True))


def describe_output(relative: str) -> str | None:
    """What the file or folder at ``relative`` (POSIX, relative to the study folder) is, from
    :data:`STUDY_OUTPUTS`, or None when no row matches."""
    return next((text for pattern, text in STUDY_OUTPUTS if output_matches(pattern, relative)), None)
