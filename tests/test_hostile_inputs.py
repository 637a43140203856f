"""Bounded inputs: YAML files past the size, expansion or depth limits, duplicate keys, non-UTF-8
text and sweeps past the study limits are refused in ``study validate`` with one ``error:`` line, in
well under a second of work (the billion-laughs file took 42 s and 5.6 GB before)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sightline.core import config as core_config
from sightline.studies.cli import main


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("error: ") and "Traceback" not in err[0]
    return err[0]


LAUGHS = (
    "name: lol\na: &a ["
    + ", ".join(['"lol"'] * 9)
    + "]\n"
    + "".join(
        f"{k}: &{k} [" + ", ".join([f"*{p}"] * 9) + "]\n" for p, k in zip("abcdefgh", "bcdefghi", strict=True)
    )
)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (LAUGHS, "expands to more than"),
        ("a: " + "[" * 5000 + "]" * 5000 + "\n", "nested deeper than 64"),
        ("name: x\nruns: 1\nname: y\n", "duplicate key 'name'"),
        ("name: x\nsweep:\n  grid:\n    a: [1]\n    a: [2]\n", "duplicate key 'a'"),
    ],
)
def test_yaml_past_the_limits_is_one_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expected: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    assert main(["study", "validate", str(path)]) == 2
    line = _one_error_line(capsys)
    assert expected in line and str(path) in line


def test_non_utf8_and_oversized_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "s.yaml"
    path.write_bytes(b"name: \xff\xfe\n")
    assert main(["study", "validate", str(path)]) == 2
    assert "not UTF-8" in _one_error_line(capsys)
    monkeypatch.setattr(core_config, "YAML_MAX_BYTES", 10)
    path.write_text("name: quite-long-name\n")
    assert main(["study", "validate", str(path)]) == 2
    assert "more than the 10" in _one_error_line(capsys)


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ("runs: 100000000000\n", "limits.max_runs_per_cell"),
        (
            "runs: 2\nsweep:\n  grid:\n"
            + "".join(
                f"    scenario.{k}: [{', '.join(str(i / 200) for i in range(40))}]\n" for k in ("a", "b")
            )
            + "    sim.substeps: [1, 2]\n",
            "3200 cells: more than limits.max_cells (1000)",
        ),
    ],
)
def test_study_size_limits(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: str, expected: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("name: big\nnetworks: [cross4]\n" + extra)
    assert main(["study", "validate", str(path)]) == 2
    assert expected in _one_error_line(capsys)
    path.write_text(path.read_text() + "limits: {max_cells: 5000, max_runs_per_cell: 100000000000}\n")
    capsys.readouterr()
    code = main(["study", "validate", str(path)])
    assert code == 0 or "limits.max_" not in capsys.readouterr().err


def _poly(folder: Path, shape: str) -> None:
    (folder / "tjunction.poly.xml").write_text(
        f'<additional><poly id="b" type="building" shape="{shape}"/></additional>'
    )


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("shape", "expected"),
    [
        ("1.1,-5.1 nan,-5.1 5.1,-1.1 1.1,-1.1", "finite"),
        ("1.1,-5.1 5.1,-1.1 5.1,-5.1 1.1,-1.1", "not a simple polygon"),  # a bow tie
        ("1.1,-5.1 1.1,-5.1 1.1,-5.1", "at least 3 points"),
        ("1.1,-5.1 5.1,-5.1 9.1,-5.1 1.1,-5.1 3,-5.1", "not a simple polygon"),
        ("-30,-30 30,-30 30,30 -30,30", "covers lane"),  # the whole network
        ("1.1,-5.1,0 5.1,-5.1", "at least 3 points"),
    ],
)
def test_bad_building_polygons(
    net_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], shape: str, expected: str
) -> None:
    _poly(net_copy, shape)
    out = tmp_path / "o"
    assert main(["simulate", "-n", str(net_copy), "--runs", "1", "--no-sensors", "--out", str(out)]) == 2
    assert expected in _one_error_line(capsys)
    assert not out.exists()


@pytest.mark.sumo
def test_three_d_polygon_shapes_keep_their_footprint(net_copy: Path) -> None:
    """Regression: "x,y,z" points were read as a flat list of numbers and re-paired (garbage corners)."""
    from sightline.cosim.networks import load_network, resolve_network

    _poly(net_copy, "1.1,-5.1,3 5.1,-5.1,3 5.1,-1.1,3 1.1,-1.1,3")
    (poly,) = load_network(resolve_network(net_copy)).footprints.polygons
    assert poly.tolist() == [[1.1, -5.1], [5.1, -5.1], [5.1, -1.1], [1.1, -1.1]]


@pytest.fixture(scope="module")
def small_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("hostile") / "d"
    assert main(["simulate", "-n", "cross4", "--runs", "4", "--seed", "3", "--out", str(out)]) == 0
    return out


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("table", "expected"),
    [
        ("runs:collision_str", "column 'collision' must be boolean"),
        ("runs:all_failed", "no completed run"),
        ("frames:nan_frame", "column 'frame' must hold whole numbers"),
        ("frames:inf_feature", "column 'd_m' has infinite values"),
        ("frames:duplicate_rows", "duplicate rows"),
    ],
)
def test_bad_tables_are_one_error_before_training(
    small_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str, expected: str
) -> None:
    import shutil

    import numpy as np
    import pandas as pd

    name, case = table.split(":")
    data = tmp_path / "d"
    shutil.copytree(small_data, data)
    path = data / f"{name}.parquet"
    df = pd.read_parquet(path)
    if case == "collision_str":
        df["collision"] = df["collision"].map(str)
    elif case == "all_failed":
        df["status"] = "error: planning failed"
    elif case == "nan_frame":
        df["frame"] = df["frame"].astype(float).where(df.index != 3, np.nan)
    elif case == "inf_feature":
        df["d_m"] = df["d_m"].where(df.index != 5, np.inf)
    else:
        df = pd.concat([df, df.iloc[:10]])
    df.to_parquet(path, index=False)
    out = tmp_path / "m"
    assert main(["train", "--data", str(data), "--out", str(out), "--folds", "2"]) == 2
    line = _one_error_line(capsys)
    assert expected in line and f"{name}.parquet" in line
    assert not out.exists()


@pytest.mark.sumo
def test_a_twin_from_another_seed_is_refused(small_data: Path, tmp_path: Path) -> None:
    from sightline.models.errors import ModelsError
    from sightline.models.evaluation import check_twins
    from sightline.models.tables import load_data_folder

    other = tmp_path / "other"
    assert main(["simulate", "-n", "cross4", "--runs", "4", "--seed", "4", "--out", str(other)]) == 0
    data = load_data_folder(small_data)
    with pytest.raises(ModelsError, match="seed 4, the data with seed 3"):
        check_twins(data, load_data_folder(other), "--reference")
    check_twins(data, data, "--reference")


def test_a_study_folder_has_one_writer(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """While one process holds the folder's lock, a second ``study run --resume`` stops at once."""
    from sightline.studies.storage import StudyDir

    study = tmp_path / "s.yaml"
    study.write_text("name: lockme\nnetworks: [cross4]\nruns: 2\nevaluation: {twins: false}\n")
    out = tmp_path / "out"
    with StudyDir(out).locked():
        assert main(["study", "run", str(study), "--out", str(out), "--resume", "--no-progress"]) == 2
        assert "another `study run`" in _one_error_line(capsys)
    assert not (out / "manifest.json").exists()


@pytest.mark.parametrize(
    ("name", "text", "expected"),
    [
        ("manifest.json", "{broken", "not valid JSON"),
        ("manifest.json", "[1, 2]", "expected a JSON object"),
        ("manifest.json", '{"study": {}}', "missing key 'cells'"),
        ("summary.csv", "a,b\n1,2\n", "missing column 'cell'"),
    ],
)
def test_report_of_a_broken_study_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, text: str, expected: str
) -> None:
    (tmp_path / "manifest.json").write_text('{"study": {"name": "x"}, "cells": [], "seed": 0}')
    (tmp_path / name).write_text(text)
    if name == "summary.csv" or not (tmp_path / "summary.csv").exists():
        (tmp_path / "summary.csv").write_text(text if name == "summary.csv" else "cell,network\n")
    assert main(["report", str(tmp_path)]) == 2
    line = _one_error_line(capsys)
    assert expected in line and name in line


@pytest.mark.sumo
def test_study_on_a_network_without_the_encounters_asked_stops_before_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study = tmp_path / "s.yaml"
    study.write_text("name: s\nnetworks: [straight]\nruns: 4\nscenario: {encounters: [crossing]}\n")
    out = tmp_path / "out"
    assert main(["study", "run", str(study), "--out", str(out), "--no-progress"]) == 2
    assert "no conflicting lane paths" in _one_error_line(capsys)
    assert not out.exists()
