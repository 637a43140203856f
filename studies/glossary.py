"""The one table of what every reported metric means: :data:`TERMS`.

Each :class:`Term` names a column (``summary.csv``, ``summary_long.parquet``, ``answer.csv``), the
header the report's tables and figures show for it, whether it is counted per run or per prefix, its
unit, and a plain definition. The report's glossary, its table headers and figure labels, the Answer's
metric descriptions and README's glossary all come from here (tests walk the report's headers and
README against it), so the words cannot drift from the code.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sightline.studies.evaluate import CHANNEL_METRICS


@dataclass(frozen=True)
class Term:
    """One reported quantity."""

    name: str
    """Its column name in the study's tables."""
    header: str
    """How tables and figures label it (the level in the name, the unit in brackets)."""
    level: Literal["run", "prefix", "study"]
    """``run``: one sample per run (the warning system's view); ``prefix``: one sample per supervised
    track prefix (the classifier's view); ``study``: a property of the study's design."""
    text: str
    pattern: str = ""
    """A regular expression for a family of headers (``cam occluded building``, ``fold 3``) the term
    defines; empty: the header alone."""


TERMS: tuple[Term, ...] = (
    Term(
        "warning_s",
        "mean warning (s)",
        "run",
        "mean warning time over the collision runs, from the first warning to the impact, a missed "
        "collision counted as 0 (s)",
    ),
    Term("detection_rate", "detection (runs)", "run", "share of the collision runs warned before the impact"),
    Term(
        "false_alarm_rate",
        "warned, no collision (runs)",
        "run",
        "share of the runs without a collision (near misses and safe runs together) that were warned",
    ),
    Term(
        "near_miss_warned_rate",
        "near misses warned (runs)",
        "run",
        "share of the near-miss runs (no collision, but a conflict measure past the conflicts thresholds, "
        "as SUMO's SSM device reports them) that were warned",
    ),
    Term(
        "false_alarm_safe_rate",
        "false alarms (safe runs)",
        "run",
        "share of the safe runs (neither a collision nor a near miss) that were warned: the false alarms "
        "a driver would not accept; a warned near miss is counted apart (near_miss_warned_rate)",
    ),
    Term(
        "auc_runs",
        "AUC (runs)",
        "run",
        "area under the ROC curve of each run's highest risk score, collision runs against the others: "
        "how well the score ranks runs, at every threshold at once",
    ),
    Term(
        "wtl_s",
        "WTL (s)",
        "run",
        "warning time lost to the buildings by this cell's own perception: its no-buildings twin's "
        "mean warning minus its own, over the same collision runs, a miss counted as 0 (s)",
    ),
    Term(
        "recovered_s",
        "recovered by V2V (s)",
        "run",
        "warning time V2V gives back: the cell's mean warning with V2V minus its ego-only twin's, over "
        "the same collision runs, a miss counted as 0 (s)",
    ),
    Term(
        "wtl_ego_only_s",
        "WTL, ego only (s)",
        "run",
        "warning time the buildings cost without V2V: the no-buildings twin's mean warning minus the "
        "ego-only twin's (s)",
    ),
    Term(
        "tta_median_s",
        "median TTA of detected runs (s)",
        "run",
        "time to accident (eq. 15), from the first warning of a collision run to its impact, median over "
        "the collision runs that were warned only: it rises when hard runs are missed, so read it with "
        "detection (s)",
    ),
    Term(
        "tta_mean_s",
        "mean TTA of detected runs (s)",
        "run",
        "time to accident (eq. 15), mean over the collision runs that were warned only (s)",
    ),
    Term(
        "first_warning_s",
        "first warning (s)",
        "run",
        "when the run was first warned, on its clock (s; empty if never)",
    ),
    Term(
        "threshold",
        "threshold",
        "run",
        "the operating point: a run is warned from the first frame its risk score reaches it (the study's "
        "evaluation.threshold, else the model's, by default chosen on its held-out training runs "
        "(eval.operating_point held_out; cv: the cross-validation test folds) by eval.operating_rule, "
        "by default the highest detection at most eval.target_false_alarm (0.1) of the safe runs "
        "warned; with eval.operating_point fixed, eval.threshold)",
    ),
    Term(
        "f1",
        "F1 (prefix)",
        "prefix",
        "F1 of the collision class over every supervised prefix of every track, at the threshold, "
        "labelled as the model's training labels are (label.kind: run outcome, or within label.horizon_s "
        "of the impact)",
    ),
    Term(
        "precision",
        "precision (prefix)",
        "prefix",
        "share of the prefixes warned that carry a collision label",
    ),
    Term("recall", "recall (prefix)", "prefix", "share of the collision-labelled prefixes warned"),
    Term(
        "auc",
        "AUC (prefix)",
        "prefix",
        "area under the ROC curve of the prefix scores (threshold-free): how the classifier ranks prefixes",
    ),
    Term("runs", "runs", "study", "runs per cell (the same run ids, so the same encounters, in every cell)"),
    Term("collisions", "collisions", "study", "collision runs among a cell's ok runs"),
    Term(
        "runs_no_collision",
        "no collision",
        "study",
        "ok runs without a collision (false alarms are over these)",
    ),
    Term("collision_share", "collision share", "study", "share of the ok runs that ended in a collision"),
    Term(
        "n",
        "n",
        "study",
        "the runs a value is a share or mean of: collision runs for warning, detection and WTL, the runs "
        "without a collision for false alarms, all runs for AUC",
    ),
    Term(
        "twins",
        "twins",
        "study",
        "the same runs (same seed and run ids, so the same trajectories) perceived again without the "
        "buildings (reference) or without V2V (ego_only)",
    ),
    Term(
        "encounter",
        "encounter",
        "study",
        "how the two vehicles meet: crossing (paths cross at the junction), merging (one turns into the "
        "other's lane) or following (same lane, rear-end)",
    ),
    *(
        Term(name, header, "run", CHANNEL_METRICS[name])
        for name, header in (
            ("v2v_delivery_ratio", "V2V delivery (share of link frames)"),
            ("v2v_message_age_s", "V2V message age (s)"),
            ("v2v_usable_ratio", "V2V usable (share of link frames)"),
        )
    ),
    Term(
        "v2v_link_frames_n",
        "v2v_link_frames_n",
        "study",
        "the V2V link frames the channel metrics count (pre-impact frames of the collision runs, both ends "
        "equipped)",
    ),
    Term(
        "cam_share_<status>",
        "cam <status>",
        "run",
        "share of the pre-impact frames of the collision runs in which the ego camera's status toward the "
        "other vehicle was <status> (detected, out of range, out of fov, occluded building, occluded "
        "vehicle, too small, missed); `lidar <status>` the same for the LiDAR; `ego only`: the ego-only "
        "twin's; `frames`: the frames counted",
        pattern=r"(ego only )?(cam|lidar) [a-z ]+",
    ),
    Term("runs_ok", "runs_ok", "study", "runs that SUMO finished (the others failed and are left out)"),
    Term("runs_failed", "runs_failed", "study", "runs that failed (a SUMO error); left out of every metric"),
    Term("n_prefixes", "n_prefixes", "prefix", "supervised track prefixes the prefix-level metrics count"),
    Term(
        "n_twins",
        "n_twins",
        "study",
        "collision runs present in the cell and its no-buildings twin (WTL's n)",
    ),
    Term("model", "model", "study", "the model kind (lstm, gru, tcn, ttc)"),
    Term(
        "Table I",
        "Precision",
        "prefix",
        "k-fold tables (Table I, per fold): Precision, Recall, F1-Score, AUC at prefix level; TTA (s), "
        "Detection rate and False-alarm rate at run level; each a test-fold value (`fold k`), the mean "
        "over the folds and its Student-t `95% CI`",
        pattern=r"Precision|Recall|F1-Score|AUC|TTA \(s\)|Detection rate|False-alarm rate|"
        r"fold \d+|mean|95% CI",
    ),
    Term(
        "warning-system table",
        "Brier score",
        "prefix",
        "calibration of the prefix probabilities (Brier score, ECE: expected calibration error), the "
        "run-level average precision (AP (runs)), the mean warning at the threshold that detects 80% of "
        "the collision runs, and the operating point chosen on the training folds as eval asks (rule, "
        "target, eval.false_alarm_on) with its threshold, detection, false alarms (counted on the same "
        "runs: by default the safe ones) and TTA on the test fold",
        pattern=r"Brier score|ECE|AP \(runs\)|TTA @ 80% recall \(s\)|Threshold @ FA target|"
        r"Detection @ FA target|False alarms @ FA target|TTA @ FA target \(s\)",
    ),
    Term(
        "phase",
        "phase",
        "study",
        "a phase of `study run` (simulate, train, score, evaluate, report, ...); wall_s and cpu_s its wall "
        "and CPU seconds, cpu_per_wall above 1 when several cores worked, share its part of the wall "
        "time, per_s the runs (simulate: each twin counts as a run, and the SUMO drives the twins share "
        "with their main runs are named), folds, models or cells it did per wall second and the CPU ms "
        "each took, cpu_by_part the shares of the simulate phase's CPU spent in SUMO (reset, insertion, "
        "steps), the sensor pipelines, planning runs, writing chunks and the rest (other: rows, SSM "
        "measures, pickling, scheduling)",
        pattern=r"phase|wall_s|cpu_s|cpu_per_wall|share|per_s|cpu_by_part",
    ),
    Term(
        "identifiers",
        "cell",
        "study",
        "what a row is: cell (its folder's index, cells/<folder>), folder, network, change (a comparison "
        "of the Answer), same as (comparisons with identical numbers), trained on, features (what the "
        "model read), metric, variant (main: the cell; reference, ego_only: its twins), run (the run id), "
        "label (collision, near_miss, safe), extreme (why a run is listed), the render / export-sumo / "
        "replay commands that show a run, path / files / what it holds (the folder's index), and each swept "
        "key by its last part",
        pattern=r"cell|folder|network|change|same as|trained on|features|metric|variant|run|label|extreme|"
        r"render|export-sumo|replay|path|files|what it holds",
    ),
)
"""Every reported quantity, in the order the glossary lists them."""

BY_NAME: dict[str, Term] = {t.name: t for t in TERMS}
BY_HEADER: dict[str, Term] = {t.header: t for t in TERMS}

GLOSSARY: dict[str, str] = {t.header: t.text for t in TERMS}
"""Header -> what it means."""


def defines(shown: str) -> bool:
    """Whether a table header or figure label ``shown`` is defined here (a ``Δ`` prefix, the change of
    a metric, counts as the metric)."""
    import re

    text = shown.removeprefix("Δ ")
    return any(text == t.header or (t.pattern and re.fullmatch(t.pattern, text)) for t in TERMS)


def header(name: str) -> str:
    """The display header of column ``name`` (the name itself for a column the table does not know)."""
    term = BY_NAME.get(name)
    return term.header if term is not None else name


def glossary_lines() -> list[str]:
    """The glossary as Markdown list items, ``- `header` (`column`, level): definition``."""
    return [f"- `{t.header}` (`{t.name}`, {t.level} level): {t.text}" for t in TERMS]
