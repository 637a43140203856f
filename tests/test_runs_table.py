"""The long per-run table (``runs_long.parquet``): one row per (cell, variant, model, run), the report's
numbers recomputed from it, the runs behind the extremes and the commands that show a run."""

from __future__ import annotations

import math
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from sightline.core.errors import DataError
from sightline.core.tables import EncounterKind, RunKind
from sightline.studies.answer import ALL_ENCOUNTERS, ANSWER_METRICS
from sightline.studies.runs_table import (
    RUNS_LONG_COLUMNS,
    RUNS_LONG_FILE,
    RUNS_LONG_ID_COLUMNS,
    Extreme,
    extreme_runs,
    run_commands,
    runs_long,
)
from sightline.studies.storage import StudyDir

STUDY = """\
name: tiny_runs
seed: 3
networks: [cross4]
runs: 12
perception: los
model:
  kinds: [ttc, lstm]
  train_runs: 12
  train_set: {v2v.penetration: 0.5}
  config: {model: {hidden: 8}, train: {epochs: 1}}
evaluation: {twins: true, bootstrap: 10}
execution: {workers: 2, chunk_runs: 4}
sweep: {grid: {v2v.penetration: [0.0, 1.0]}}
"""
"""Two cells (no V2V: a reference twin; full V2V: reference and ego-only twins) and two models; ``ttc``
first, so the Answer's numbers are not all equal."""

# ---------------------------------------------------------------- hand-built tables


def _row(cell: str, variant: str, run_id: int, label: str, **values: Any) -> dict[str, Any]:
    collision = label == RunKind.COLLISION
    alarm = bool(values.pop("alarm", False))
    row: dict[str, Any] = dict.fromkeys((*RUNS_LONG_ID_COLUMNS, *RUNS_LONG_COLUMNS), math.nan)
    row.update(
        run_key=f"{cell}/{variant}/m/{run_id}",
        cell=cell,
        network="net",
        variant=variant,
        model="m",
        run_id=run_id,
        seed=1,
        encounter=EncounterKind.CROSSING.value,
        label=label,
        collision=collision,
        alarm=alarm,
        first_warning_frame=-1,
        detected=alarm if collision else pd.NA,
        false_alarm=pd.NA if collision else alarm,
    )
    row.update(values)
    return row


def _hand_table() -> pd.DataFrame:
    """Cell c0 (reference, ego-only and main variants, the same rows in each) and cell c1 (reference
    and main): every pick below is the only right one."""
    rows = []
    for variant in ("reference", "ego_only", "main"):
        rows += [
            _row("c0", variant, 0, "collision", alarm=True, tta_s=2.0, wtl_s=0.5, recovered_s=0.2),
            _row("c0", variant, 1, "collision", alarm=True, tta_s=0.5, wtl_s=0.0, recovered_s=0.7),
            _row("c0", variant, 2, "collision", alarm=True, tta_s=1.2, wtl_s=0.0, recovered_s=0.0),
            _row("c0", variant, 3, "collision", reference_warning_s=1.0, wtl_s=1.0, recovered_s=0.0),
            _row("c0", variant, 4, "collision", reference_warning_s=3.0, wtl_s=3.0, recovered_s=0.0),
            _row("c0", variant, 5, "near_miss", alarm=True, first_warning_frame=2),
            _row("c0", variant, 6, "safe", alarm=True, first_warning_frame=9),
            _row("c0", variant, 7, "safe"),
            _row("c0", variant, 8, "safe", encounter=EncounterKind.MERGING.value),
        ]
    for variant in ("reference", "main"):
        rows += [
            _row("c1", variant, 0, "collision", alarm=True, tta_s=1.0, wtl_s=0.0),
            _row("c1", variant, 1, "collision", alarm=True, tta_s=1.0, wtl_s=1.5),
        ]
    table = pd.DataFrame(rows)
    for column in ("detected", "false_alarm"):
        table[column] = table[column].astype("boolean")
    return table


def test_extreme_runs_pick_the_runs_behind_each_extreme() -> None:
    picked = extreme_runs(_hand_table())
    got = sorted(zip(picked["extreme"], picked["cell"], picked["variant"], picked["run_id"], strict=True))
    expected = [
        (e.value, "c0", v, run)
        for v in ("reference", "ego_only", "main")
        for e, run in (
            (Extreme.LATEST_DETECTED, 1),  # the shortest TTA
            (Extreme.TYPICAL_DETECTED, 2),  # TTA 1.2 s, the median of 2.0, 0.5, 1.2
            (Extreme.MISSED, 4),  # the reference twin warned 3 s before this one
            (Extreme.WORST_FALSE_ALARM, 6),  # a safe run, before the near miss warned earlier
        )
    ]
    expected += [
        (Extreme.LARGEST_WTL.value, "c0", "ego_only", 4),  # the occluded variant where V2V is off
        (Extreme.LARGEST_RECOVERED.value, "c0", "main", 1),
        (Extreme.LATEST_DETECTED.value, "c1", "reference", 0),  # a tie goes to the lower run id
        (Extreme.LATEST_DETECTED.value, "c1", "main", 0),
        (Extreme.TYPICAL_DETECTED.value, "c1", "reference", 0),
        (Extreme.TYPICAL_DETECTED.value, "c1", "main", 0),
        (Extreme.LARGEST_WTL.value, "c1", "main", 1),  # no ego-only twin: main is the occluded one
    ]
    assert got == sorted(expected)
    assert list(picked.columns) == ["extreme", *_hand_table().columns]
    assert extreme_runs(_hand_table().iloc[:0]).empty


def test_run_commands_name_the_run_s_folder_and_quote_paths(tmp_path: Path) -> None:
    root = tmp_path / "my study"
    cmds = run_commands(root, {"cell": "c001_x", "variant": "ego_only", "run_id": 7}, ego="v1")
    data = root / "cells" / "c001_x" / "twins" / "ego_only"
    views = root / "views" / "c001_x" / "ego_only"
    figure = str(views / "run-00007.png")
    assert shlex.split(cmds.render) == [
        "sightline",
        "render",
        str(data),
        "--run-id",
        "7",
        "--ego",
        "v1",
        "--out",
        figure,
    ]  # fmt: skip  (a row without a model: no risk trace)
    row = {"cell": "c001_x", "variant": "ego_only", "run_id": 7, "model": "lstm", "threshold": 0.25}
    assert shlex.split(run_commands(root, row, min_prefix=3).render)[7:] == [
        "--scores", str(data / "scores.parquet"), "--scores-model", "lstm", "--threshold", "0.25",
        "--min-prefix", "3", "--out", figure,
    ]  # fmt: skip
    assert shlex.split(cmds.export_sumo) == [
        "sightline", "export-sumo", str(data), "--run-id", "7", "--out", str(views / "run-00007-sumo"),
    ]  # fmt: skip
    assert shlex.split(cmds.replay) == [
        "sightline", "replay", str(views / "run-00007-sumo"), "--out", str(views / "run-00007-replay"),
    ]  # fmt: skip
    main_data = shlex.split(run_commands(root, {"cell": "c0", "variant": "main", "run_id": 0}).render)[2]
    assert main_data == str(root / "cells" / "c0")


def test_runs_long_refuses_a_swept_key_named_like_its_columns(tmp_path: Path) -> None:
    manifest = {"study": {"model": {"kinds": ["lstm"]}}, "cells": [], "sweep_keys": ["label"]}
    with pytest.raises(DataError, match=r"manifest.json: swept key 'label' is also a column"):
        runs_long(StudyDir(tmp_path), manifest)


# ---------------------------------------------------------------- a tiny real study


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from sightline.studies.cli import main

    tmp = tmp_path_factory.mktemp("runs_long")
    (tmp / "study.yaml").write_text(STUDY)
    out = tmp / "out"
    assert main(["study", "run", str(tmp / "study.yaml"), "--out", str(out), "--no-progress"]) == 0
    return out


def _manifest(root: Path) -> dict[str, Any]:
    return StudyDir(root).read_manifest()


@pytest.mark.sumo
def test_one_row_per_cell_variant_model_and_run_and_the_rates_of_summary_csv(study: Path) -> None:
    long = pd.read_parquet(study / RUNS_LONG_FILE)
    manifest = _manifest(study)
    assert list(long.columns) == [*RUNS_LONG_ID_COLUMNS, "v2v.penetration", *RUNS_LONG_COLUMNS]
    pd.testing.assert_frame_equal(long, runs_long(StudyDir(study), manifest))
    expected = set()
    for cell in manifest["cells"]:
        folder = study / "cells" / cell["id"]
        for variant, where in [("main", folder), *((t.name, t) for t in (folder / "twins").iterdir())]:
            runs = pd.read_parquet(where / "runs.parquet")
            ok = runs.loc[runs["status"] == "ok", "run_id"]
            expected |= {(cell["id"], variant, kind, int(i)) for kind in ("ttc", "lstm") for i in ok}
    got = list(zip(long["cell"], long["variant"], long["model"], long["run_id"], strict=True))
    assert len(got) == len(set(got)) == len(expected) and set(got) == expected
    assert long["run_key"].is_unique and set(long["variant"]) == {"main", "reference", "ego_only"}
    assert set(long["label"]) <= {k.value for k in RunKind}
    assert (long["collision"] == (long["label"] == RunKind.COLLISION)).all()
    summary = pd.read_csv(study / "summary.csv").set_index("cell")
    for (cell, kind), g in long[long["variant"] == "main"].groupby(["cell", "model"]):
        prefix = "" if kind == "ttc" else f"{kind}_"
        col, neg = g[g["collision"]], g[~g["collision"]]
        assert summary.loc[cell, f"{prefix}detection_rate"] == pytest.approx(col["alarm"].mean())
        assert summary.loc[cell, f"{prefix}false_alarm_rate"] == pytest.approx(neg["alarm"].mean())
        tta = col.loc[col["alarm"], "tta_s"]
        assert summary.loc[cell, f"{prefix}tta_mean_s"] == pytest.approx(tta.mean())
        assert summary.loc[cell, f"{prefix}wtl_s"] == pytest.approx(  # the cell's own loss
            (col["reference_warning_s"] - col["main_warning_s"]).mean()
        )
        assert col["detected"].notna().all() and g.loc[~g["collision"], "detected"].isna().all()
        assert neg["false_alarm"].notna().all() and col["false_alarm"].isna().all()


@pytest.mark.sumo
def test_twin_values_and_times_recomputed_from_the_data(study: Path) -> None:
    long = pd.read_parquet(study / RUNS_LONG_FILE)
    col = long[long["collision"]]
    # each variant's warning: tta_s, a missed collision counted as 0, on the same run's row
    own = np.where(col["detected"].astype(bool), col["tta_s"], 0.0)
    for variant in ("main", "reference", "ego_only"):
        mine = col["variant"] == variant
        assert np.allclose(col.loc[mine, f"{variant}_warning_s"], own[mine.to_numpy()])
    v2v = col[col["ego_only_warning_s"].notna()]
    # a cell's wtl_s is its own perception's loss; the ego-only twin's is wtl_ego_only_s
    ego_lost = v2v["reference_warning_s"] - v2v["ego_only_warning_s"]
    assert len(v2v) and np.allclose(v2v["wtl_ego_only_s"], ego_lost)
    assert np.allclose(v2v["recovered_s"], v2v["main_warning_s"] - v2v["ego_only_warning_s"])
    assert np.allclose(v2v["wtl_s"], v2v["reference_warning_s"] - v2v["main_warning_s"])
    plain = col[col["ego_only_warning_s"].isna()]
    assert len(plain) and np.allclose(plain["wtl_s"], plain["reference_warning_s"] - plain["main_warning_s"])
    assert plain["recovered_s"].isna().all() and long.loc[~long["collision"], "wtl_s"].isna().all()
    # a warning and its TTA end at the collision frame; first sight is the first detected frame
    for (cell, variant), g in long.groupby(["cell", "variant"]):
        where = StudyDir(study).variant_dir(cell, variant)
        frames = pd.read_parquet(where / "frames.parquet")
        runs = pd.read_parquet(where / "runs.parquet").set_index("run_id")
        t_of = frames.drop_duplicates(["run_id", "frame"]).set_index(["run_id", "frame"])["time_s"]
        warned = g[g["detected"].fillna(False).astype(bool)]
        impact = [t_of[(r, runs.loc[r, "collision_frame"])] for r in warned["run_id"]]
        assert np.allclose(warned["first_warning_s"] + warned["tta_s"], impact, atol=1e-9)
        assert g.loc[g["first_warning_frame"] < 0, "first_warning_s"].isna().all()
        seen = frames[frames["cam_status"] == "detected"].sort_values("time_s").drop_duplicates("run_id")
        first = seen.set_index("run_id")["time_s"].reindex(g["run_id"]).to_numpy()
        assert np.allclose(g["cam_first_sight_s"], first, equal_nan=True)
        assert g["lidar_first_sight_s"].isna().all()  # the los perception has no LiDAR


def _side(long: pd.DataFrame, manifest: dict[str, Any], row: pd.Series, label: str) -> pd.DataFrame:
    """The long table's rows behind one side of an answer.csv row (its labels, read here on their own)."""
    name = row["comparison"]
    if name in manifest["sweep_keys"]:
        cells = [
            c["id"]
            for c in manifest["cells"]
            if c["network"] == row["network"] and f"{c['values'][name]}" == label
        ]
        (cell,) = cells
        variant = "main"
    else:
        short = str(row["network"]).rsplit("(", 1)[1].rstrip(")")  # "cross4 penetration=1.0 (c001)"
        (cell,) = [c["id"] for c in manifest["cells"] if c["id"].split("_")[0] == short]
        variant = {
            "no buildings": "reference",
            "buildings, ego only": "ego_only",
            "buildings, V2V": "main",
            "buildings": "main",
        }[label]
    return long[(long["cell"] == cell) & (long["variant"] == variant) & (long["model"] == "ttc")]


def _metric(rows: pd.DataFrame, metric: str) -> float:
    """A metric of ANSWER_METRICS from the long table's own columns."""
    col = rows["label"] == RunKind.COLLISION
    if metric == "warning_s":
        values = np.where(rows["detected"].fillna(False).astype(bool), rows["tta_s"], 0.0)[col.to_numpy()]
    elif metric == "detection_rate":
        values = rows.loc[col, "detected"].astype(float).to_numpy()
    elif metric == "auc_runs":
        from sklearn.metrics import roc_auc_score

        both = col.nunique() == 2 and rows["score"].notna().all()
        return float(roc_auc_score(col, rows["score"])) if both else math.nan
    else:
        label = {"false_alarm_rate": None, "near_miss_warned_rate": "near_miss"}.get(metric, "safe")
        pick = ~col if label is None else rows["label"] == label
        values = rows.loc[pick, "false_alarm"].astype(float).to_numpy()
    return float(values.mean()) if len(values) else math.nan


@pytest.mark.sumo
def test_the_answer_is_recomputed_from_the_long_table(study: Path) -> None:
    long = pd.read_parquet(study / RUNS_LONG_FILE)
    manifest = _manifest(study)
    answer = pd.read_csv(study / "answer.csv")
    assert set(answer["metric"]) == set(ANSWER_METRICS) and len(answer) >= 60
    assert answer["to_value"].ne(answer["from_value"]).any()  # some change moves a number
    for _, row in answer.iterrows():
        a = _side(long, manifest, row, row["from"])
        b = _side(long, manifest, row, row["to"])
        pairs = a.merge(b, on="run_id", suffixes=("", "_b"))
        if row["encounter"] != ALL_ENCOUNTERS:
            pairs = pairs[pairs["encounter"] == row["encounter"]]
        side_b = pairs[[c for c in pairs.columns if c.endswith("_b")]]
        side_b.columns = [c.removesuffix("_b") for c in side_b.columns]
        va, vb = _metric(pairs, row["metric"]), _metric(side_b, row["metric"])
        where = f"{row['comparison']} {row['from']} -> {row['to']} {row['encounter']} {row['metric']}"
        assert row["n_runs"] == len(pairs), where
        assert row["from_value"] == pytest.approx(va, nan_ok=True), where
        assert row["to_value"] == pytest.approx(vb, nan_ok=True), where
        assert row["effect"] == pytest.approx(vb - va, nan_ok=True), where


@pytest.mark.sumo
def test_the_commands_of_a_run_show_it(study: Path) -> None:
    """render, export-sumo and replay of the latest-warned collision of the ego-only twin run as given
    (the `sightline` script beside this Python) and replay SUMO's collision."""
    long = pd.read_parquet(study / RUNS_LONG_FILE)
    picked = extreme_runs(long)
    row = picked[
        (picked["extreme"] == Extreme.LATEST_DETECTED)
        & (picked["variant"] == "ego_only")
        & (picked["model"] == "ttc")
    ].iloc[0]
    program = shutil.which(
        "sightline", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]])
    )
    assert program is not None, "the sightline console script is not installed"
    cmds = run_commands(study, row, program=program)
    outputs = []
    for line in cmds.lines():
        done = subprocess.run(shlex.split(line), capture_output=True, text=True, timeout=300, check=False)
        assert done.returncode == 0, f"{line}\n{done.stderr}"
        outputs.append(done.stdout)
    views = study / "views" / str(row["cell"]) / "ego_only"
    stem = f"run-{int(row['run_id']):05d}"
    assert (views / f"{stem}.png").stat().st_size > 0  # key frames over the model's risk trace
    assert list((views / f"{stem}-sumo").glob("*.sumocfg")) and (views / f"{stem}-replay").is_dir()
    assert "SUMO collision at" in outputs[2]
