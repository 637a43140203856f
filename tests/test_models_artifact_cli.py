"""Model folders and the train / evaluate / score commands (models.artifact, studies.cli.train)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from sightline.models.artifact import (
    CV_FILES,
    FILES,
    load_model,
    save_model,
    save_model_folder,
    train_validated,
)
from sightline.models.config import build_config
from sightline.models.errors import ArtifactError
from sightline.models.scoring import score_frames
from sightline.models.training import train_model
from sightline.studies.cli import main
from tests.synthetic import WHOLE_FIT, synthetic_tables, write_synthetic_folder

FAST = ["--set", "model.hidden=8", "--set", "train.epochs=2", *(a for s in WHOLE_FIT for a in ("--set", s))]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, pd.DataFrame, pd.DataFrame]:
    runs, frames = synthetic_tables(20, seed=4, n_frames=25)
    cfg = build_config(sets=["model.name=gru", "model.hidden=8", "train.epochs=2", *WHOLE_FIT])
    tm = train_model(frames, runs, cfg)
    folder = save_model(tm, tmp_path_factory.mktemp("m") / "gru")
    return folder, runs, frames


def test_round_trip(trained) -> None:  # type: ignore[no-untyped-def]
    folder, runs, frames = trained
    loaded = load_model(folder)
    assert loaded.config.model.name == "gru"
    assert len(loaded.fingerprint) == 64
    assert loaded.versions["torch"] == torch.__version__
    a = score_frames(loaded, frames, runs)
    assert list(a.columns) == ["run_id", "frame", "ego_id", "target_id", "probability", "mode"]
    assert len(a) == len(frames)
    b = score_frames(load_model(folder), frames, runs)
    np.testing.assert_array_equal(a["probability"], b["probability"])


@pytest.mark.parametrize("name", ["model.pt", "config.json", "normalization.json", "meta.json"])
def test_missing_or_corrupt_file_names_it(trained, tmp_path: Path, name: str) -> None:  # type: ignore[no-untyped-def]
    import shutil

    folder, _, _ = trained
    copy = tmp_path / "m"
    shutil.copytree(folder, copy)
    (copy / name).unlink()
    with pytest.raises(ArtifactError, match=re.escape(name)):
        load_model(copy)
    (copy / name).write_bytes(b"\x00garbage{")
    with pytest.raises(ArtifactError, match=re.escape(name)):
        load_model(copy)


def test_config_with_retired_fps_hz_loads(trained, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A model folder saved while the frame rate was config (``data.fps_hz``) still loads: the frame
    period now comes from the data, so the key is dropped."""
    import shutil

    folder, runs, frames = trained
    copy = tmp_path / "m"
    shutil.copytree(folder, copy)
    cfg = json.loads((copy / "config.json").read_text())
    cfg["data"]["fps_hz"] = 7.4
    (copy / "config.json").write_text(json.dumps(cfg))
    loaded = load_model(copy)
    assert "fps_hz" not in loaded.config.data.model_dump()
    a = score_frames(loaded, frames, runs)
    np.testing.assert_array_equal(
        a["probability"], score_frames(load_model(folder), frames, runs)["probability"]
    )


def test_weights_not_matching_config(trained, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import shutil

    folder, _, _ = trained
    copy = tmp_path / "m"
    shutil.copytree(folder, copy)
    cfg = json.loads((copy / "config.json").read_text())
    cfg["model"]["hidden"] = 9
    (copy / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ArtifactError, match=r"model\.pt"):
        load_model(copy)


def test_save_model_folder_replaces_only_model_folders(tmp_path: Path) -> None:
    from sightline.models.tables import validate_tables

    runs, frames = synthetic_tables(12, seed=2, n_frames=20)
    cfg = build_config(sets=["model.name=gru", "model.hidden=4", "train.epochs=1", *WHOLE_FIT])
    model, cv = train_validated(validate_tables(runs, frames), cfg)
    assert cv is None and model.metrics == {}
    folder = tmp_path / "m"
    save_model_folder(model, cv, folder)
    save_model_folder(model, cv, folder)  # a model folder is replaced as a whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]
    assert sorted(p.name for p in folder.iterdir()) == sorted(FILES) and not set(CV_FILES) & set(FILES)
    assert load_model(folder).config == cfg
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(ArtifactError, match=r"notes\.txt"):
        save_model_folder(model, cv, folder)
    assert (folder / "notes.txt").is_file()


def test_cli_train_score_evaluate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = write_synthetic_folder(tmp_path / "data", n_runs=20, seed=6, n_frames=25, occlusion=True)
    ref = write_synthetic_folder(tmp_path / "ref", n_runs=20, seed=6, n_frames=25)
    v2v = write_synthetic_folder(tmp_path / "v2v", n_runs=20, seed=6, n_frames=25, occlusion=True, v2v=True)
    out = tmp_path / "model"
    code = main(
        [
            "train",
            "--data",
            str(data),
            "--model",
            "lstm",
            "--folds",
            "3",
            "--out",
            str(out),
            *FAST,
            "--seed",
            "3",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "F1-Score" in printed and "AUC" in printed
    assert {p.name for p in out.iterdir()} == {*FILES, *CV_FILES}
    table = pd.read_csv(out / "cv_table.csv")
    assert list(table.columns[:4]) == ["metric", "fold 1", "fold 2", "fold 3"]
    assert json.loads((out / "metrics.json").read_text())["summary"]["f1"]
    assert load_model(out).config.train.seed == 3
    scores = tmp_path / "scores.parquet"
    assert main(["score", "--model", str(out), "--data", str(data), "--out", str(scores)]) == 0
    s = pd.read_parquet(scores)
    assert s["probability"].between(0, 1).all() and set(s["mode"]) <= {"ego", "coop", "none"}
    report = tmp_path / "eval.json"
    code = main(
        [
            "evaluate",
            "--model",
            str(out),
            "--data",
            str(data),
            "--reference",
            str(ref),
            "--v2v",
            str(v2v),
            "--json",
            str(report),
        ]
    )
    assert code == 0
    wtl = json.loads(report.read_text())["wtl"]
    assert wtl["n_twins"] > 0 and {"recovered_s", "recovered_s_lo", "wtl_s", "tta_ref_s"} <= set(wtl)


def test_cli_user_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = write_synthetic_folder(tmp_path / "data", n_runs=10, seed=1, n_frames=20)
    out = str(tmp_path / "m")
    assert main(["train", "--data", str(data), "--out", out, "--set", "model.hiden=3"]) == 2
    err = capsys.readouterr().err
    assert "model.hiden" in err and len(err.strip().splitlines()) == 1
    assert main(["train", "--data", str(data), "--out", out, "--set", "train.lr=fast"]) == 2
    assert "train.lr" in capsys.readouterr().err
    assert main(["train", "--data", str(tmp_path / "nope"), "--out", out]) == 2
    assert "data folder not found" in capsys.readouterr().err
    frames = pd.read_parquet(data / "frames.parquet").drop(columns=["psi_rad"])
    frames.to_parquet(data / "frames.parquet")
    assert main(["train", "--data", str(data), "--out", out]) == 2
    err = capsys.readouterr().err
    assert "frames.parquet" in err and "psi_rad" in err
    assert main(["score", "--model", str(tmp_path / "none"), "--data", str(data), "--out", out]) == 2
