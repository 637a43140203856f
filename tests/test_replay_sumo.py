"""The SUMO round trip: an exported run replays exactly in SUMO's own ``sumo`` binary through TraCI.

Simulated data -> ``sightline export-sumo`` -> ``sightline replay`` (and the folder's standalone
``replay.py``): positions at every sensor frame within 1 mm of ``frames.parquet``, SUMO's
``--collision-output`` at ``collision_time_s`` for a collision and empty for a near miss and a safe run.
"""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest

from sightline.core.qcar import QCAR_LENGTH_M
from sightline.cosim import traci_replay
from sightline.cosim.session import body_centre
from sightline.studies.cli import main

pytestmark = pytest.mark.sumo


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """12 cross4 runs (seed 7, ground truth only): collisions, a near miss and safe runs."""
    out = tmp_path_factory.mktemp("replay") / "d"
    argv = ["simulate", "-n", "cross4", "--runs", "12", "--seed", "7", "--out", str(out), "--no-sensors"]
    assert main(argv) == 0
    return out


def _first(runs: pd.DataFrame, kind: str) -> int:
    ids = runs[runs["kind"] == kind]["run_id"].tolist()
    assert ids, f"no {kind} run in the fixture"
    return int(ids[0])


@pytest.mark.parametrize("kind", ["collision", "near_miss", "safe"])
def test_exported_run_replays_exactly_in_sumo(data: Path, tmp_path: Path, kind: str) -> None:
    runs = pd.read_parquet(data / "runs.parquet")
    run_id = _first(runs, kind)
    run = runs[runs["run_id"] == run_id].iloc[0]
    folder, out = tmp_path / "x", tmp_path / "o"
    assert main(["export-sumo", str(data), "--run-id", str(run_id), "--out", str(folder)]) == 0
    assert main(["replay", str(folder), "--out", str(out)]) == 0
    result = traci_replay.replay(folder)
    frames = pd.read_parquet(data / "frames.parquet")
    frames = frames[frames["run_id"] == run_id]
    index = {t: i for i, t in enumerate(result.times_s)}
    half = 0.5 * QCAR_LENGTH_M
    worst = 0.0
    for rec in frames.to_dict("records"):
        i = index[round(float(rec["time_s"]), 3)]
        for prefix, vid in (("ego", rec["ego_id"]), ("tgt", rec["target_id"])):
            got = result.front[str(vid)][i]
            assert got is not None
            cx, cy, _ = body_centre(got[0], got[1], got[2], half)
            worst = max(worst, abs(cx - rec[f"{prefix}_x_m"]), abs(cy - rec[f"{prefix}_y_m"]))
    assert worst < 1e-3, worst
    assert result.max_fcd_error_m < 1e-3
    hits = [float(c.get("time")) for c in ET.parse(out / f"run{run_id}.collisions.xml").getroot()]
    if kind == "collision":
        assert hits and hits[0] == pytest.approx(float(run["collision_time_s"]), abs=1e-9)
        assert result.collisions[0][0] == pytest.approx(float(run["collision_time_s"]), abs=1e-9)
    else:
        assert hits == [] and result.collisions == []


def test_replay_script_runs_without_sightline(data: Path, tmp_path: Path) -> None:
    """The folder's replay.py is standalone: run by path from another folder with -I (no cwd, no
    PYTHONPATH), it replays and reports the collision."""
    runs = pd.read_parquet(data / "runs.parquet")
    run_id = _first(runs, "collision")
    folder = tmp_path / "x"
    assert main(["export-sumo", str(data), "--run-id", str(run_id), "--out", str(folder)]) == 0
    proc = subprocess.run(
        [sys.executable, "-I", str(folder / "replay.py")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "SUMO collision at" in proc.stdout
    assert "Retrying" not in proc.stdout + proc.stderr  # regression: traci.start's message leaked
    spec = json.loads((folder / "replay.json").read_text())
    assert spec["speed_mode"] == 32 and spec["lane_change_mode"] == 0
    vtype = ET.parse(folder / f"run{run_id}.rou.xml").getroot().find("vType")
    assert vtype is not None and float(vtype.get("speedDev", "nan")) == 0.0
    cfg = ET.parse(folder / f"run{run_id}.sumocfg").getroot()
    assert cfg.find("gui_only/gui-settings-file") is not None
    assert cfg.find("input/additional-files") is not None  # the buildings


def test_replay_says_only_what_it_replayed(
    data: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """Regression: ``traci.start`` printed " Retrying in 1 seconds" (and waited a second) while SUMO
    opened its port; the replay now connects quietly, so its output is its three lines of summary."""
    folder = tmp_path / "x"
    assert (
        main(
            [
                "export-sumo",
                str(data),
                "--run-id",
                str(_first(pd.read_parquet(data / "runs.parquet"), "safe")),
                "--out",
                str(folder),
            ]
        )
        == 0
    )
    capfd.readouterr()
    assert main(["replay", str(folder)]) == 0
    out, err = capfd.readouterr()
    assert "Retrying" not in out + err and err == ""
    assert out.splitlines()[0].startswith("replayed ") and len(out.splitlines()) == 3


def test_export_and_replay_refuse_bad_folders(
    data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "x"
    folder.mkdir()
    (folder / "keep.txt").write_text("mine")
    argv = ["export-sumo", str(data), "--run-id", "0", "--out", str(folder)]
    assert main(argv) == 2
    assert "--force" in capsys.readouterr().err
    assert (folder / "keep.txt").read_text() == "mine"
    assert main([*argv, "--force"]) == 0
    (folder / "replay.json").write_text("{not json")
    assert main(["replay", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "replay.json" in err[0]
