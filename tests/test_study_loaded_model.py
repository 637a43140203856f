"""A study that loads a trained model (``model.retrain: none``): its process never imports torch, and a
broken model folder stops it with one line before any cell is scored."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from sightline.models.artifact import save_model
from sightline.models.config import build_config
from sightline.models.training import train_model
from sightline.studies.cli import main
from tests.synthetic import WHOLE_FIT, synthetic_tables

pytestmark = pytest.mark.sumo

REPO = Path(__file__).resolve().parents[1]

LOADED = """\
name: loaded
seed: 5
networks: [cross4]
runs: 4
perception: los
model: {{kinds: [lstm], retrain: none, path: {path}}}
evaluation: {{bootstrap: 10}}
execution: {{workers: 2, chunk_runs: 2}}
"""


@pytest.fixture(scope="module")
def model_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    runs, frames = synthetic_tables(12, seed=2, n_frames=20)
    tm = train_model(frames, runs, build_config(sets=["model.hidden=8", "train.epochs=1", *WHOLE_FIT]))
    return save_model(tm, tmp_path_factory.mktemp("m") / "lstm")


def _study(tmp: Path, model: Path) -> Path:
    path = tmp / "loaded.yaml"
    path.write_text(LOADED.format(path=model))
    return path


def test_the_study_process_never_imports_torch(model_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = (
        "import sys\n"
        "from sightline.studies.cli import main\n"
        f"rc = main(['study', 'run', {str(_study(tmp_path, model_folder))!r}, '--out', {str(out)!r},"
        " '--no-progress'])\n"
        "print('torch' in sys.modules)\n"
        "raise SystemExit(rc)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "False"
    assert len(pd.read_csv(out / "summary.csv")) == 1
    (cell,) = (out / "cells").iterdir()
    assert not pd.read_parquet(cell / "scores.parquet").empty


def test_a_broken_model_stops_the_study_before_any_cell_is_scored(
    model_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "broken"
    shutil.copytree(model_folder, broken)
    (broken / "model.pt").write_bytes(b"not a state dict")
    out = tmp_path / "out"
    assert main(["study", "run", str(_study(tmp_path, broken)), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "model.pt" in err[0], err
    assert not list(out.glob("cells/*/scores.parquet")) and not list(out.glob("cells/*/cell.json"))
