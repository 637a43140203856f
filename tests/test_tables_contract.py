"""The one data contract (core.tables): what simulate writes, the one reader's errors, and the frame
period every time-based metric takes from the data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sightline.core.errors import DataError
from sightline.core.tables import (
    FRAME_LAYOUTS,
    GT_FRAME_COLUMNS,
    RUN_COLUMNS,
    RUN_SCENE_COLUMNS,
    RUN_SENSING_COLUMNS,
    DataMeta,
    infer_frame_dt_s,
    open_data_folder,
    read_meta,
)
from sightline.models.config import TrainConfig
from sightline.models.dataset import build_tracks
from sightline.models.errors import DataTableError
from sightline.models.tables import load_data_folder, validate_tables
from sightline.studies.cli import main
from sightline.studies.evaluate import run_table
from tests.synthetic import synthetic_tables, write_synthetic_folder

LEAD_FRAMES = 3
"""The fake scorer below warns this many frames before the collision frame."""


def _warning_scores(frames: pd.DataFrame, runs: pd.DataFrame, lead: int = LEAD_FRAMES) -> pd.DataFrame:
    """Per-frame scores of validated frames: probability 1 from ``lead`` frames before each collision
    frame on, 0 before (and 0 on non-collision runs)."""
    cf = frames["run_id"].map(runs.set_index("run_id")["collision_frame"]).to_numpy()
    out = frames[["run_id", "frame", "ego_id", "target_id", "mode"]].copy()
    out["probability"] = ((cf >= 0) & (frames["frame"].to_numpy() >= cf - lead)).astype(float)
    out["step"] = frames.groupby(["run_id", "ego_id", "target_id"], sort=False).cumcount().to_numpy() + 1
    return out


def _check_tta(data: object, frame_dt_s: float) -> int:
    """TTA of every collision run = LEAD_FRAMES frames times the data's frame period; returns how many
    runs were checked."""
    per_run = run_table(data, _warning_scores(data.frames, data.runs), TrainConfig(), 0.5)  # type: ignore[attr-defined]
    cf = per_run["run_id"].map(data.runs.set_index("run_id")["collision_frame"])  # type: ignore[attr-defined]
    timed = per_run[per_run["collision"].astype(bool) & (cf > LEAD_FRAMES)]
    np.testing.assert_allclose(timed["tta_s"].to_numpy(), LEAD_FRAMES * frame_dt_s, rtol=0, atol=1e-12)
    return len(timed)


# ---------------------------------------------------------------- reader and frame period, no SUMO


def test_reader_errors_name_the_file(tmp_path: Path) -> None:
    folder = write_synthetic_folder(tmp_path / "d", n_runs=4, seed=1, n_frames=12)
    files = open_data_folder(folder, ("run_id",), ("run_id", "frame"))
    assert files.meta.network == "synthetic" and files.frame_dt_s == pytest.approx(0.135)
    assert read_meta(folder) == files.meta

    def error(path: Path | str, **kwargs: object) -> str:
        with pytest.raises(DataError) as info:
            open_data_folder(path, **kwargs)  # type: ignore[arg-type]
        line = str(info.value)
        assert "\n" not in line
        return line

    assert "data folder not found" in error(tmp_path / "nope")
    assert "frames.parquet: missing column 'nope_m'" in error(folder, frames_required=("frame", "nope_m"))
    meta = folder / "meta.json"
    good = meta.read_text()
    meta.write_text("{broken")
    assert "meta.json: not valid JSON" in error(folder)
    data = json.loads(good)
    del data["frame_dt_s"]
    meta.write_text(json.dumps(data))
    assert "meta.json: frame_dt_s: Field required" in error(folder)
    meta.unlink()
    assert "meta.json: not found" in error(folder)
    meta.write_text(good)
    (folder / "runs.parquet").write_bytes(b"not parquet")
    assert "runs.parquet: not a readable Parquet file" in error(folder)
    (folder / "runs.parquet").unlink()
    assert "runs.parquet: not found" in error(folder)
    with pytest.raises(DataTableError, match=r"runs\.parquet: not found"):
        load_data_folder(folder)


@pytest.mark.parametrize("frame_dt_s", [0.135, 0.2])
def test_time_metrics_use_the_frame_period_of_the_data(tmp_path: Path, frame_dt_s: float) -> None:
    folder = write_synthetic_folder(tmp_path / "d", n_runs=12, seed=2, n_frames=40, frame_dt_s=frame_dt_s)
    data = load_data_folder(folder)
    assert data.frame_dt_s == frame_dt_s == data.meta.frame_dt_s  # type: ignore[union-attr]
    assert _check_tta(data, frame_dt_s) > 0
    tracks = build_tracks(data, TrainConfig().data)
    cf = tracks.keys["collision_frame"].to_numpy()[
        np.repeat(np.arange(tracks.n_tracks), np.diff(tracks.offsets))
    ]
    hit = cf >= 0
    np.testing.assert_allclose(tracks.time_to_collision_s[hit], (cf[hit] - tracks.frame[hit]) * frame_dt_s)
    # in memory: the period the frames show, or the caller's; a disagreement is an error
    runs, frames = synthetic_tables(6, seed=3, n_frames=20, frame_dt_s=frame_dt_s)
    assert infer_frame_dt_s(frames) == frame_dt_s
    assert validate_tables(runs, frames).frame_dt_s == frame_dt_s
    assert validate_tables(runs, frames, frame_dt_s=frame_dt_s).frame_dt_s == frame_dt_s
    with pytest.raises(DataTableError, match="time_s"):
        validate_tables(runs, frames, frame_dt_s=2 * frame_dt_s)
    with pytest.raises(DataTableError, match="frame period"):
        validate_tables(runs, frames.drop(columns=["time_s"]))
    assert validate_tables(runs, frames.drop(columns=["time_s"]), frame_dt_s=0.3).frame_dt_s == 0.3


# ---------------------------------------------------------------- real SUMO


@pytest.mark.sumo
def test_simulate_writes_the_contract(tmp_path: Path) -> None:
    """frames.parquet / runs.parquet of a tiny simulate call hold exactly the contract's columns in its
    order, with the sensor pipeline and ground truth only; meta.json validates."""
    for sensing in (True, False):
        out = tmp_path / ("pipeline" if sensing else "gt")
        args = ["simulate", "-n", "cross4", "--runs", "2", "--seed", "5", "--out", str(out)]
        assert main(args + ([] if sensing else ["--no-sensors"])) == 0
        frames = pd.read_parquet(out / "frames.parquet")
        runs = pd.read_parquet(out / "runs.parquet")
        assert len(frames) > 0 and (runs["status"] == "ok").all()
        layout = FRAME_LAYOUTS["pipeline"] if sensing else GT_FRAME_COLUMNS
        assert tuple(frames.columns) == layout
        expected_runs = [
            c for c in RUN_COLUMNS if (sensing or c not in RUN_SENSING_COLUMNS) and c not in RUN_SCENE_COLUMNS
        ]
        assert list(runs.columns) == expected_runs
        meta = read_meta(out)
        assert isinstance(meta, DataMeta) and meta.sensing is sensing and meta.runs == 2
        assert meta.frame_dt_s == pytest.approx(0.135) and infer_frame_dt_s(frames) == pytest.approx(0.135)
        if not sensing:  # the los perception's layout on the same ground-truth rows
            from sightline.cosim.perception import perceive_los
            from sightline.cosim.storage import frames_frame
            from sightline.sensors.geometry import Footprints
            from sightline.studies.schema import CellConfig

            rows = frames[frames["run_id"] == 0].to_dict("records")
            los = perceive_los(rows, CellConfig(), Footprints(), np.random.default_rng(0))
            for r in los:
                r.pop("v2v_equipped_ego", None)
            assert tuple(frames_frame(los).columns) == FRAME_LAYOUTS["los"]


@pytest.mark.sumo
@pytest.mark.parametrize(("rate_hz", "frame_dt_s"), [(7.4, 0.135), (5.0, 0.2)])
def test_sensor_rate_sweep_tta_in_frames_of_the_data(
    tmp_path: Path, rate_hz: float, frame_dt_s: float
) -> None:
    """``sim.sensor_rate_hz`` sets the frame period (SUMO step in whole ms x 5 substeps); the data folder
    carries it and TTA in seconds is frames times it."""
    out = tmp_path / "d"
    sets = [f"sim.sensor_rate_hz={rate_hz}", "scenario.collision_share=1.0", "scenario.near_miss_share=0"]
    args = ["simulate", "-n", "cross4", "--runs", "3", "--seed", "1", "--out", str(out)]
    assert main(args + [a for s in sets for a in ("--set", s)]) == 0
    data = load_data_folder(out)
    assert data.frame_dt_s == pytest.approx(frame_dt_s, abs=1e-12)
    assert infer_frame_dt_s(data.frames) == pytest.approx(frame_dt_s, abs=1e-9)
    assert _check_tta(data, data.frame_dt_s) > 0


def test_row_batch_round_trip_keeps_every_row_as_it_was() -> None:
    """Rows cross process boundaries as Arrow tables (:class:`core.tables.RowBatch`): a failed run's
    row without the plan columns, NaN, inf, bools and strings come back as they went."""
    import math

    from sightline.core.tables import RowBatch

    runs = [
        {"run_id": 0, "status": "error: planning failed", "collision": False},
        {
            "run_id": 1,
            "status": "ok",
            "collision": True,
            "min_ttc_s": math.inf,
            "pet_s": math.nan,
            "route_pair": "a|b",
        },
    ]
    frames = [
        {"run_id": 1, "frame": 0, "d_m": 1.5, "mode": "ego"},
        {"run_id": 1, "frame": 1, "d_m": math.nan},
    ]
    batch = RowBatch.from_rows(runs, frames)
    back = batch.run_rows()
    assert back[0] == runs[0] and set(back[1]) == set(runs[1])
    assert (
        back[1]["min_ttc_s"] == math.inf and math.isnan(back[1]["pet_s"]) and back[1]["route_pair"] == "a|b"
    )
    fr = batch.frame_rows()
    assert fr[0] == frames[0] and math.isnan(fr[1]["d_m"]) and "mode" not in fr[1]
    assert RowBatch.from_rows([], []).run_rows() == []
