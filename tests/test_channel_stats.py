"""The V2V channel as the receivers met it (``v2v_delivery_ratio``, ``v2v_message_age_s``,
``v2v_usable_ratio``): hand-built runs and frames with analytic values, their run bootstrap CI, and the
columns they give ``summary.csv`` and ``summary_long.parquet`` (no SUMO)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sightline.core.tables import FRAMES_FILE, RUNS_FILE
from sightline.studies.answer import ALL_ENCOUNTERS, channel_rows, summary_long
from sightline.studies.evaluate import CHANNEL_METRICS, channel_ci, channel_runs, channel_stats
from sightline.studies.glossary import BY_NAME
from sightline.studies.results import StudyResults
from sightline.studies.storage import StudyDir

NAN = math.nan


def _runs() -> pd.DataFrame:
    """Run 0: collision at frame 4, both equipped (crossing); run 1: safe; run 2: collision but failed;
    run 3: collision, v1 unequipped; run 4: collision at frame 2, both equipped (merging)."""
    return pd.DataFrame(
        {
            "run_id": [0, 1, 2, 3, 4],
            "collision": [True, False, True, True, True],
            "collision_frame": [4, -1, 3, 3, 2],
            "status": ["ok", "ok", "error: boom", "ok", "ok"],
            "encounter": ["crossing", "crossing", "crossing", "merging", "merging"],
            "v0_v2v_equipped": [True, True, True, True, True],
            "v1_v2v_equipped": [True, True, True, False, True],
        }
    )


def _track(run: int, ego: str, tgt: str, equipped: bool, rec: list, age: list, coop: list) -> list:
    return [
        {
            "run_id": run,
            "frame": f,
            "ego_id": ego,
            "target_id": tgt,
            "v2v_equipped": equipped,
            "v2v_received": r,
            "v2v_age_s": a,
            "coop_d_m": c,
        }
        for f, (r, a, c) in enumerate(zip(rec, age, coop, strict=True))
    ]


def _frames() -> pd.DataFrame:
    """Run 0, v0 -> v1, frames 0..3 before the impact: new messages at frames 1 and 3, ages (none held,
    0.05, 0.20, 0.60 s), usable at frames 1 and 2; frames 4, 5 (after the impact) must not count. Run 4,
    v1 -> v0, frames 0..1: new, 0.1 s old, usable at both. Every other track is outside the link: the safe
    run, the failed run, run 3 (v1 unequipped: neither sender nor receiver of a link)."""
    rows = _track(
        0,
        "v0",
        "v1",
        True,
        [False, True, False, True, True, True],
        [NAN, 0.05, 0.20, 0.60, 0.0, 0.0],
        [NAN, 3.0, 3.0, NAN, 1.0, 1.0],
    )
    rows += _track(4, "v1", "v0", True, [True, True, True], [0.1, 0.1, 0.1], [2.0, 2.0, 2.0])
    for run in (1, 2):
        rows += _track(run, "v0", "v1", True, [True] * 5, [0.0] * 5, [1.0] * 5)
    rows += _track(3, "v0", "v1", False, [False] * 3, [NAN] * 3, [NAN] * 3)
    rows += _track(3, "v1", "v0", True, [True] * 3, [0.0] * 3, [1.0] * 3)
    return pd.DataFrame(rows)


def test_channel_runs_sums_the_link_frames_before_impact() -> None:
    per_run = channel_runs(_runs(), _frames())
    assert per_run["run_id"].tolist() == [0, 4]
    assert per_run["link_frames_n"].tolist() == [4, 2]
    assert per_run["received_n"].tolist() == [2, 2]
    assert per_run["aged_n"].tolist() == [3, 2]
    assert per_run["age_sum_s"].tolist() == pytest.approx([0.85, 0.2])
    assert per_run["usable_n"].tolist() == [2, 2]


def test_channel_stats_are_ratios_of_sums_over_the_runs() -> None:
    stats = channel_stats(_runs(), _frames(), n_boot=0, seed=0)
    assert stats["v2v_delivery_ratio"] == pytest.approx(4 / 6)  # not the mean of 2/4 and 2/2
    assert stats["v2v_message_age_s"] == pytest.approx(1.05 / 5)
    assert stats["v2v_usable_ratio"] == pytest.approx(4 / 6)
    assert stats["v2v_link_frames_n"] == 6.0
    assert all(math.isnan(stats[f"{m}_{b}"]) for m in CHANNEL_METRICS for b in ("lo", "hi"))


def test_channel_ci_is_seeded_and_spans_the_runs() -> None:
    per_run = channel_runs(_runs(), _frames())
    a, b = channel_ci(per_run, 200, 5), channel_ci(per_run, 200, 5)
    assert a == b
    value, lo, hi = a["v2v_delivery_ratio"]
    assert lo == pytest.approx(0.5) and hi == pytest.approx(1.0)  # all run 0, all run 4
    assert lo <= value <= hi


def test_channel_stats_without_columns_or_link() -> None:
    frames = _frames()
    assert channel_stats(_runs(), frames.drop(columns="coop_d_m"), 10, 0) == {}
    nobody = _runs().assign(v0_v2v_equipped=False, v1_v2v_equipped=False)
    stats = channel_stats(nobody, frames, 10, 0)
    assert stats["v2v_link_frames_n"] == 0.0 and math.isnan(stats["v2v_delivery_ratio"])
    assert channel_rows(nobody, frames, 10, 0) == []


def test_channel_rows_pooled_and_per_encounter() -> None:
    rows = pd.DataFrame(channel_rows(_runs(), _frames(), 50, 1)).set_index(["encounter", "metric"])
    assert set(rows.index.get_level_values(0)) == {ALL_ENCOUNTERS, "crossing", "merging"}
    assert rows.loc[(ALL_ENCOUNTERS, "v2v_delivery_ratio"), "value"] == pytest.approx(4 / 6)
    assert rows.loc[("crossing", "v2v_message_age_s"), "value"] == pytest.approx(0.85 / 3)
    assert rows.loc[("merging", "v2v_usable_ratio"), "value"] == pytest.approx(1.0)
    assert rows.loc[(ALL_ENCOUNTERS, "v2v_delivery_ratio"), "n"] == 2
    assert rows.loc[("crossing", "v2v_delivery_ratio"), "n"] == 1


def test_summary_long_has_the_channel_rows_of_the_main_variant(tmp_path: Path) -> None:
    store = StudyDir(tmp_path)
    folder = store.dataset_dir("c000_cross4")
    folder.mkdir(parents=True)
    runs, frames = _runs(), _frames()
    runs.to_parquet(folder / RUNS_FILE)
    frames.to_parquet(folder / FRAMES_FILE)
    ok = runs[runs["status"] == "ok"]
    per_run = pd.DataFrame(
        {"run_id": ok["run_id"], "collision": ok["collision"], "alarm": True, "tta_s": 1.0}
    )
    per_run.to_parquet(folder / "per_run_lstm.parquet")
    (folder / "cell.json").write_text(json.dumps({"id": "c000_cross4"}))
    manifest = {
        "cells": [{"id": "c000_cross4", "network": "cross4"}],
        "study": {"evaluation": {"bootstrap": 20}},
        "seed": 0,
    }
    store.manifest_path.write_text(json.dumps(manifest))
    long = summary_long(StudyResults(tmp_path), "lstm")
    chan = long[long["metric"].isin(list(CHANNEL_METRICS))]
    assert set(chan["variant"]) == {"main"} and len(chan) == 3 * 3
    pooled = chan[(chan["encounter"] == ALL_ENCOUNTERS) & (chan["metric"] == "v2v_message_age_s")]
    assert pooled["value"].iloc[0] == pytest.approx(1.05 / 5)
    assert np.isfinite(pooled[["lo", "hi"]].to_numpy()).all()
    assert (long["metric"] == "warning_s").any()  # the run-level rows are still there


def test_the_channel_metrics_are_in_the_glossary() -> None:
    assert set(CHANNEL_METRICS) <= set(BY_NAME)
    assert all(BY_NAME[name].text == text for name, text in CHANNEL_METRICS.items())


@pytest.mark.sumo
def test_a_channel_that_loses_every_message_is_the_ego_only_twin() -> None:
    """studies/channel_loss.yaml's floor: with ``v2v.channel.loss=1`` nothing is delivered, so every
    fused frame (mode and features) is the one of the same runs without V2V (penetration 0): the sensors'
    draws do not depend on the V2V settings. The channel columns say why: no link frame got a message."""
    from sightline.cosim.config import load_simulate_config
    from sightline.cosim.networks import resolve_network
    from sightline.cosim.runner import simulate

    def run(*sets: str) -> tuple[pd.DataFrame, pd.DataFrame]:
        cfg = load_simulate_config(None, ["v2v.channel.model=realistic", *sets])
        runs, frames = simulate(resolve_network("cross4"), cfg, 4, seed=31, workers=1, sensing=True)
        return pd.DataFrame(runs), pd.DataFrame(frames)

    runs, lossy = run("v2v.channel.loss=1.0")
    _, ego_only = run("v2v.penetration=0.0")
    fused = ["run_id", "frame", "ego_id", "target_id", "mode", "d_m", "theta_rad", "psi_rad", "v_mps"]
    assert len(lossy) > 0 and lossy[fused].equals(ego_only[fused])
    assert (lossy["mode"] != "coop").all()
    assert lossy["v2v_equipped"].all() and not lossy["v2v_received"].any()
    assert runs["collision"].sum() == 2  # runs 0 and 3: link frames before their impacts
    stats = channel_stats(runs, lossy, 0, 0)
    assert stats["v2v_link_frames_n"] > 0
    assert stats["v2v_delivery_ratio"] == 0.0 and stats["v2v_usable_ratio"] == 0.0
    assert math.isnan(stats["v2v_message_age_s"])
    # the clean channel: 10 Hz broadcasts reach nearly every 7.4 Hz frame, on average ~0.05 s old
    clean = channel_stats(*run(), 0, 0)
    assert clean["v2v_link_frames_n"] == stats["v2v_link_frames_n"]
    assert clean["v2v_delivery_ratio"] > 0.9 and 0.03 < clean["v2v_message_age_s"] < 0.1
