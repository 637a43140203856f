"""The report's Answer: paired effects of each change, per encounter kind and pooled, with paired
bootstrap CIs (studies.answer), on hand-built per-run outcomes with analytic answers."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from sightline.studies.answer import (
    ALL_ENCOUNTERS,
    ANSWER_COLUMNS,
    Comparison,
    Side,
    answer_sentences,
    answer_table,
    display_table,
    paired_effects,
)


def _runs(alarm: list[bool], tta_s: list[float], collision: list[bool], encounter: list[str]) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "run_id": np.arange(len(alarm)),
            "collision": collision,
            "alarm": alarm,
            "tta_s": tta_s,
            "encounter": encounter,
        }
    )


COLLISION = [True, True, True, True, False, False, False, False]
ENCOUNTER = ["crossing", "crossing", "following", "following"] * 2


def _effects(a: pd.DataFrame, b: pd.DataFrame, n_boot: int = 200) -> pd.DataFrame:
    comp = Comparison("v2v.penetration", "net", Side("p=0", a), Side("p=1", b))
    return pd.DataFrame(paired_effects(comp, n_boot, seed=1), columns=list(ANSWER_COLUMNS))


def _row(df: pd.DataFrame, encounter: str, metric: str) -> pd.Series:
    (row,) = [r for _, r in df.iterrows() if r["encounter"] == encounter and r["metric"] == metric]
    return row


def test_warning_given_back_at_crossings_only_is_significant_there_and_nowhere_else() -> None:
    # p=0: every collision warned 1 s ahead; p=1: crossings warned 3 s ahead, following unchanged
    a = _runs([True] * 4 + [False] * 4, [1.0] * 4 + [math.nan] * 4, COLLISION, ENCOUNTER)
    b = _runs([True] * 4 + [False] * 4, [3.0, 3.0, 1.0, 1.0] + [math.nan] * 4, COLLISION, ENCOUNTER)
    df = _effects(a, b)
    crossing = _row(df, "crossing", "warning_s")
    assert (crossing["from_value"], crossing["to_value"], crossing["effect"]) == (1.0, 3.0, 2.0)
    assert crossing["lo"] == crossing["hi"] == 2.0 and crossing["significant"]  # every resample: +2 s
    following = _row(df, "following", "warning_s")
    assert following["effect"] == 0.0 and not following["significant"]
    pooled = _row(df, ALL_ENCOUNTERS, "warning_s")
    assert pooled["effect"] == pytest.approx(1.0) and pooled["n_runs"] == 8
    assert 0.0 <= pooled["lo"] <= 1.0 <= pooled["hi"] <= 2.0


def test_a_missed_collision_counts_as_zero_warning_and_false_alarms_count_safe_runs_only() -> None:
    a = _runs([False, False, False, False, True, False, False, False], [math.nan] * 8, COLLISION, ENCOUNTER)
    b = _runs(
        [True, True, True, False, True, True, False, False],
        [2.0, 2.0, 2.0] + [math.nan] * 5,
        COLLISION,
        ENCOUNTER,
    )
    df = _effects(a, b, n_boot=0)
    pooled = {m: _row(df, ALL_ENCOUNTERS, m) for m in ("warning_s", "detection_rate", "false_alarm_rate")}
    assert pooled["warning_s"]["from_value"] == 0.0 and pooled["warning_s"]["to_value"] == 1.5  # (2+2+2+0)/4
    assert pooled["detection_rate"]["effect"] == 0.75
    assert pooled["false_alarm_rate"]["from_value"] == 0.25 and pooled["false_alarm_rate"]["to_value"] == 0.5
    assert math.isnan(pooled["warning_s"]["lo"]) and not pooled["warning_s"]["significant"]  # no bootstrap


def test_the_bootstrap_is_paired_and_seeded() -> None:
    rng = np.random.default_rng(0)
    n = 60
    collision = list(rng.random(n) < 0.5)
    tta = rng.uniform(0.5, 2.5, n)
    a = _runs([True] * n, list(tta), collision, ["crossing"] * n)
    b = _runs([True] * n, list(tta + 0.3), collision, ["crossing"] * n)  # the same runs, +0.3 s each
    first, again = _effects(a, b), _effects(a, b)
    pd.testing.assert_frame_equal(first, again)
    row = _row(first, ALL_ENCOUNTERS, "warning_s")
    # paired: the per-run difference is exactly 0.3 s, so every resample gives it (an unpaired
    # bootstrap would spread it by the runs' own 0.5-2.5 s variation)
    assert row["lo"] == pytest.approx(0.3) and row["hi"] == pytest.approx(0.3) and row["significant"]


def test_sentences_and_display_say_not_significant_where_the_ci_spans_zero() -> None:
    a = _runs([True] * 4 + [False] * 4, [1.0] * 4 + [math.nan] * 4, COLLISION, ENCOUNTER)
    b = _runs([True] * 4 + [False] * 4, [3.0, 3.0, 1.0, 1.0] + [math.nan] * 4, COLLISION, ENCOUNTER)
    table = answer_table([Comparison("v2v.penetration", "net", Side("p=0", a), Side("p=1", b))], 200, 1)
    (sentence,) = answer_sentences(table)
    assert sentence.startswith("v2v.penetration p=0 -> p=1 on net: mean warning")
    assert "+2.00 s [2.00, 2.00] at crossing encounters (1.00 -> 3.00 s, 4 runs)" in sentence
    assert (
        "+0.00 s [0.00, 0.00] at following encounters (1.00 -> 1.00 s, 4 runs, not significant)" in sentence
    )
    shown = display_table(table)
    assert list(shown["encounter"]) == [ALL_ENCOUNTERS, "crossing", "following"]
    assert shown.loc[2, "Δ mean warning (s)"].endswith("(n.s.)") and not shown.loc[
        1, "Δ mean warning (s)"
    ].endswith("(n.s.)")


def test_readme_glossary_is_the_code_table() -> None:
    """One table of definitions: README's glossary is exactly :data:`studies.glossary.GLOSSARY`."""
    from pathlib import Path

    from sightline.studies.glossary import GLOSSARY, glossary_lines

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("### Glossary", 1)[1]
    listed = [line for line in section.splitlines() if line.startswith("- `")][: len(GLOSSARY)]
    assert listed == glossary_lines()


def test_false_alarms_are_split_by_what_the_run_was() -> None:
    """Near misses (a conflict past the SSM thresholds, no collision) and safe runs are counted apart."""
    from sightline.studies.answer import metric_rows

    side = _runs(
        [True, False, True, True, True, False, False, False],
        [1.0, math.nan] + [math.nan] * 6,
        COLLISION,
        ENCOUNTER,
    )
    side["near_miss"] = [False, False, False, False, True, True, True, False]  # runs 4-6 near misses
    rows = {r["metric"]: r for r in metric_rows(side, 0, 0) if r["encounter"] == ALL_ENCOUNTERS}
    assert rows["false_alarm_rate"]["value"] == 0.25 and rows["false_alarm_rate"]["n"] == 4
    assert rows["near_miss_warned_rate"]["value"] == pytest.approx(1 / 3)
    assert rows["near_miss_warned_rate"]["n"] == 3
    assert rows["false_alarm_safe_rate"]["value"] == 0.0 and rows["false_alarm_safe_rate"]["n"] == 1
    assert rows["detection_rate"]["value"] == 0.75 and rows["warning_s"]["value"] == 0.25


def test_a_sentence_gives_safe_false_alarms_and_warned_near_misses_apart() -> None:
    """Runs 4-5 near misses, 6-7 safe: side a warns run 4 (a near miss) only, side b runs 4, 5 and 6, so
    the sentence says safe false alarms 0.00 -> 0.50 and warned near misses 0.50 -> 1.00, not one
    false-alarm rate of the non-collision runs."""
    a = _runs([True] * 4 + [True, False, False, False], [1.0] * 4 + [math.nan] * 4, COLLISION, ENCOUNTER)
    b = _runs([True] * 4 + [True, True, True, False], [1.0] * 4 + [math.nan] * 4, COLLISION, ENCOUNTER)
    for side in (a, b):
        side["near_miss"] = [False] * 4 + [True, True, False, False]
    table = answer_table([Comparison("v2v.penetration", "net", Side("p=0", a), Side("p=1", b))], 0, 1)
    (sentence,) = answer_sentences(table)
    assert "; false alarms on safe runs 0.00 -> 0.50 (+0.50" in sentence
    assert "; warned near misses 0.50 -> 1.00 (+0.50" in sentence
    assert "false alarms (runs)" not in sentence


def test_a_two_key_sweep_names_the_held_value_of_each_comparison() -> None:
    """Regression (occlusion_sweep's report crashed): with two swept keys, the setback comparison at
    each camera rig had the same label, so its sentence met two rows per metric; each comparison now
    names what the other key is held at, and the Answer has one sentence per comparison."""
    from types import SimpleNamespace

    from sightline.studies.answer import study_comparisons
    from sightline.studies.results import CellInfo

    keys = ["occlusion.setback_m", "sensors.cameras"]
    cells = [
        CellInfo(f"c00{i}", "cross4", {keys[0]: s, keys[1]: c}, (), 0.135)
        for i, (s, c) in enumerate([(0.1, "front"), (0.1, "d435"), (3.0, "front"), (3.0, "d435")])
    ]
    runs = _runs([True] * 4 + [False] * 4, [1.0] * 4 + [math.nan] * 4, COLLISION, ENCOUNTER)
    results = SimpleNamespace(done_cells=cells, sweep_keys=keys)
    comparisons = study_comparisons(
        results,  # type: ignore[arg-type]
        "lstm",
        outcomes_of=lambda cell_id, variant: runs if variant == "main" else None,
    )
    assert [c.network for c in comparisons] == [
        "cross4 cameras=front",
        "cross4 cameras=d435",
        "cross4 setback_m=0.1",
        "cross4 setback_m=3.0",
    ]
    assert len(answer_sentences(answer_table(comparisons, 0, 1))) == 4
