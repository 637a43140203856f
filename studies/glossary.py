"""The one table of what every reported metric means: the report's glossary and README's are rendered
from :data:`GLOSSARY` (a test checks README against it), so the words cannot drift from the code."""

from __future__ import annotations

from sightline.studies.answer import ANSWER_METRICS

GLOSSARY: dict[str, str] = {
    **ANSWER_METRICS,
    "detection_rate (summary.csv)": "the same run-level share as in the Answer, with a Wilson 95% CI",
    "tta_mean_s, tta_median_s": "time to accident (eq. 15): from the first warning of a collision run to "
    "its impact (s), mean and median over the collision runs that were warned only (a miss does not count)",
    "wtl_s": "warning time lost to the buildings: the no-buildings twin's warning minus the occluded "
    "ego-only warning, per collision run, a miss counted as 0 (s)",
    "recovered_s": "warning time V2V gives back: the cell's warning with V2V minus its ego-only twin's, per "
    "collision run, a miss counted as 0 (s)",
    "twins": "the same runs (same seed and run ids, so the same trajectories) perceived again without the "
    "buildings (reference) or without V2V (ego_only)",
    "precision, recall, f1": "prefix level: every supervised prefix of every track is one sample, labelled "
    "as the model's training labels are (label.kind: run outcome, or within label.horizon_s of the "
    "impact), classified at the threshold (the study's evaluation.threshold, else the model's: "
    "eval.threshold, or with eval.operating_point held_out the one chosen on its held-out training runs)",
    "auc": "prefix level: area under the ROC curve of the prefix scores, threshold-free",
    "collision_share": "share of the ok runs that ended in a collision",
    "n (summary_long)": "the runs a value is a share or mean of: collision runs for warning and "
    "detection, the runs without a collision for false alarms",
}
"""Metric or column -> what it means, in plain words with units."""


def glossary_lines() -> list[str]:
    """The glossary as Markdown list items, ``- `term`: definition``."""
    return [f"- `{term}`: {text}" for term, text in GLOSSARY.items()]
