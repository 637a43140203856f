"""Hostile model folders and tables (issue 29, points 3 and 4): every case is one ``error:`` line, exit
code 2, no traceback and nothing it read changed (:func:`tests.hostile.refuses`).

Model folders are data: ``config.json`` is bounded and typed before anything is allocated, the JSON is
size- and depth-limited, ``model.pt`` must hold the config's tensors, finite, and a net that overflows
gives no score. Tables are typed on read: the data folder's columns, a study's chunks on ``--resume``,
``summary.csv`` for ``report``. And ``train`` removes only the folders it created: a ``M.partial`` or
``M.replaced`` beside the model folder, plain or a symlink, is left as it was.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch

from sightline.core.tables import FRAMES_FILE, RUNS_FILE
from sightline.models.artifact import FILES, load_model, save_model, save_model_folder
from sightline.models.config import build_config
from sightline.models.errors import ModelsError
from sightline.models.tables import load_data_folder
from sightline.models.training import train_model
from sightline.studies.cli import main
from tests.hostile import digest, refuses
from tests.synthetic import WHOLE_FIT, write_synthetic_folder

FAST_TRAIN = [a for s in ("model.hidden=4", "train.epochs=1", *WHOLE_FIT) for a in ("--set", s)]


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A data folder (``data``) and a tiny GRU trained on it (``model``), built once."""
    root = tmp_path_factory.mktemp("hostile_models")
    data = write_synthetic_folder(root / "data", n_runs=20, seed=6, n_frames=25)
    folder = load_data_folder(data)
    cfg = build_config(sets=["model.name=gru", "model.hidden=4", "train.epochs=1", *WHOLE_FIT])
    save_model(train_model(folder, config=cfg), root / "model")
    return root


def _copy(base: Path, tmp_path: Path, name: str) -> Path:
    dst = tmp_path / name
    shutil.copytree(base / name, dst, symlinks=True)
    return dst


# ---------------------------------------------------------------- model folders

Edit = Callable[[Path], None]


def _config(path: str, value: Any) -> Edit:
    """Set ``path`` (dotted) in ``config.json``."""

    def edit(model: Path) -> None:
        cfg = json.loads((model / "config.json").read_text())
        *parents, leaf = path.split(".")
        node = cfg
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
        (model / "config.json").write_text(json.dumps(cfg))

    return edit


def _text(name: str, text: str | bytes) -> Edit:
    def edit(model: Path) -> None:
        target = model / name
        target.write_bytes(text if isinstance(text, bytes) else text.encode())

    return edit


def _json(name: str, change: Callable[[Any], Any]) -> Edit:
    def edit(model: Path) -> None:
        data = json.loads((model / name).read_text())
        (model / name).write_text(json.dumps(change(data)))

    return edit


def _both(*edits: Edit) -> Edit:
    def edit(model: Path) -> None:
        for e in edits:
            e(model)

    return edit


def _weights(change: Callable[[dict[str, torch.Tensor]], Any]) -> Edit:
    def edit(model: Path) -> None:
        state = torch.load(model / "model.pt", weights_only=True)
        out = change(state)
        torch.save(state if out is None else out, model / "model.pt")

    return edit


def _fill(value: float) -> Callable[[dict[str, torch.Tensor]], None]:
    def change(state: dict[str, torch.Tensor]) -> None:
        first = next(iter(state.values()))
        first.view(-1)[0] = value

    return change


def _overflowing(state: dict[str, torch.Tensor]) -> None:
    """Finite weights so large (±3e38, alternating) that the net's sums are inf - inf: NaN."""
    for tensor in state.values():
        flat = tensor.view(-1)
        flat.copy_(torch.where(torch.arange(flat.numel()) % 2 == 0, 3e38, -3e38))


def _put(name: str, tensor: torch.Tensor | None) -> Callable[[dict[str, torch.Tensor]], None]:
    def change(state: dict[str, torch.Tensor]) -> None:
        if tensor is None:
            del state[name]
        else:
            state[name] = tensor

    return change


def _truncate(name: str) -> Edit:
    def edit(model: Path) -> None:
        raw = (model / name).read_bytes()
        (model / name).write_bytes(raw[: len(raw) // 2])

    return edit


def _held_out_threshold(value: Any) -> Edit:
    """A model whose decisions use meta.json's operating threshold, set to ``value``."""

    def set_threshold(meta: dict[str, Any]) -> dict[str, Any]:
        meta["fit_info"]["operating_threshold"] = value
        return meta

    return _both(
        _config("eval.operating_point", "held_out"),
        _config("train.val_share", 0.25),
        _json("meta.json", set_threshold),
    )


DEEP = "[" * 100_000 + "]" * 100_000

MODEL_CASES = [
    pytest.param(_config("model.hidden", 2_000_000), "model.hidden", id="hidden-huge"),
    pytest.param(_config("model.layers", 100_000), "model.layers", id="layers-huge"),
    pytest.param(_config("model.kernel_size", 10**6), "model.kernel_size", id="kernel-huge"),
    pytest.param(_config("model.channels", 10**7), "model.channels", id="channels-huge"),
    pytest.param(_config("model.levels", 1000), "model.levels", id="levels-huge"),
    pytest.param(_config("model.hidden", 4096), "weights, more than", id="weights-too-many"),
    pytest.param(
        _both(_config("model.name", "tcn"), _config("model.kernel_size", 64), _config("model.levels", 12)),
        "looks back",
        id="tcn-receptive-field",
    ),
    pytest.param(_text("config.json", DEEP), "nested deeper than", id="json-deep-100000"),
    pytest.param(_config("model.extra", json.loads("[" * 70 + "]" * 70)), "nested deeper", id="json-deep-70"),
    pytest.param(_config("model.hidden", "4"), "model.hidden", id="hidden-string"),
    pytest.param(_config("model.hidden", True), "model.hidden", id="hidden-bool"),
    pytest.param(_config("model.hidden", 4.5), "model.hidden", id="hidden-float"),
    pytest.param(_config("model.hidden", -4), "model.hidden", id="hidden-negative"),
    pytest.param(_config("model.hidden", None), "model.hidden", id="hidden-null"),
    pytest.param(_config("eval.threshold", float("nan")), "eval.threshold", id="threshold-nan"),
    pytest.param(_config("model.dropout", float("inf")), "model.dropout", id="dropout-inf"),
    pytest.param(_config("model.hiden", 4), "model.hiden", id="unknown-key"),
    pytest.param(_config("extra_section", {}), "extra_section", id="unknown-section"),
    pytest.param(_config("model.name", "transformer"), "unknown model", id="unknown-model"),
    pytest.param(_config("data", [1, 2]), "config.json", id="section-a-list"),
    pytest.param(_text("config.json", "[1, 2, 3]"), "expected a JSON object", id="config-a-list"),
    pytest.param(
        _text("config.json", '{"model": {"name": "gru"}, "model": {"name": "lstm"}}'),
        "duplicate key 'model'",
        id="duplicate-key",
    ),
    pytest.param(_text("config.json", b"\xff\xfe{}"), "not UTF-8", id="config-not-utf8"),
    pytest.param(_truncate("config.json"), "not valid JSON", id="config-truncated"),
    pytest.param(
        _json("normalization.json", lambda n: {**n, "std": [0.0] * 6}), "finite stds", id="std-zero"
    ),
    pytest.param(
        _json("normalization.json", lambda n: {**n, "std": [1e-300] * 6}), "finite stds", id="std-tiny"
    ),
    pytest.param(
        _text("normalization.json", '{"mean": [NaN, 0, 0, 0, 0, 0], "std": [1, 1, 1, 1, 1, 1]}'),
        "finite means",
        id="mean-nan",
    ),
    pytest.param(
        _text("normalization.json", '{"mean": [0, 0, 0, 0, 0, 0], "std": [Infinity, 1, 1, 1, 1, 1]}'),
        "finite stds",
        id="std-inf",
    ),
    pytest.param(
        _json("normalization.json", lambda n: {**n, "mean": [0.0] * 3}), "6 finite", id="mean-short"
    ),
    pytest.param(_text("normalization.json", "[]"), "normalization.json", id="normalization-a-list"),
    pytest.param(_held_out_threshold(float("nan")), "operating_threshold", id="operating-threshold-nan"),
    pytest.param(_held_out_threshold("high"), "operating_threshold", id="operating-threshold-text"),
    pytest.param(_held_out_threshold(7.0), "operating_threshold", id="operating-threshold-7"),
    pytest.param(_json("meta.json", lambda m: {**m, "format": 99}), "meta.json", id="meta-format"),
    pytest.param(_json("meta.json", lambda m: {**m, "history": "long"}), "history", id="meta-history-text"),
    pytest.param(_weights(_fill(float("nan"))), "non-finite", id="weights-nan"),
    pytest.param(_weights(_fill(float("inf"))), "non-finite", id="weights-inf"),
    pytest.param(_weights(_put("head.weight", torch.zeros(1, 9))), "shape", id="weights-wrong-shape"),
    pytest.param(_weights(_put("head.bias", None)), "lacks tensor 'head.bias'", id="weights-missing-tensor"),
    pytest.param(
        _weights(_put("extra.weight", torch.zeros(2))), "has tensor 'extra.weight'", id="weights-extra"
    ),
    pytest.param(
        _weights(_put("head.bias", torch.zeros(1, dtype=torch.int64))), "torch.int64", id="weights-int-dtype"
    ),
    pytest.param(_weights(lambda s: list(s.values())), "expected a state_dict", id="weights-a-list"),
    pytest.param(_truncate("model.pt"), "model.pt", id="weights-truncated"),
    pytest.param(_text("model.pt", "not a zip file\n"), "model.pt", id="weights-not-a-zip"),
    pytest.param(_text("model.pt", b"\0" * (3 << 20)), "far more than", id="weights-oversized"),
    pytest.param(_weights(_overflowing), "not a number", id="weights-overflow-nan-scores"),
    pytest.param(
        _json("normalization.json", lambda n: {**n, "mean": [1e300 * (-1) ** i for i in range(6)]}),
        "not a number",
        id="normalization-overflow-nan-scores",
    ),
]


@pytest.mark.parametrize(("edit", "expected"), MODEL_CASES)
def test_score_refuses_a_hostile_model_folder(
    base: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: Edit, expected: str
) -> None:
    model = _copy(base, tmp_path, "model")
    edit(model)
    out = tmp_path / "scores.parquet"
    argv = ["score", "--model", model, "--data", base / "data", "--out", out]
    line = refuses(argv, capsys, victims=(model, base / "data"), contains=(expected,))
    assert "model" in line
    assert not out.exists()


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        pytest.param(_config("model.layers", 100_000), "model.layers", id="layers-huge"),
        pytest.param(_text("config.json", DEEP), "nested deeper than", id="json-deep"),
        pytest.param(_weights(_fill(float("nan"))), "non-finite", id="weights-nan"),
        pytest.param(_weights(_overflowing), "not a number", id="weights-overflow-nan-scores"),
    ],
)
def test_evaluate_refuses_a_hostile_model_folder(
    base: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: Edit, expected: str
) -> None:
    model = _copy(base, tmp_path, "model")
    edit(model)
    out = tmp_path / "eval.json"
    argv = ["evaluate", "--model", model, "--data", base / "data", "--json", out]
    refuses(argv, capsys, victims=(model, base / "data"), contains=(expected,))
    assert not out.exists()


def test_json_size_limit(
    base: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A model-folder JSON file past ``core.config.JSON_MAX_BYTES`` is refused before it is parsed."""
    monkeypatch.setattr("sightline.core.config.JSON_MAX_BYTES", 64)
    model = _copy(base, tmp_path, "model")
    argv = ["score", "--model", model, "--data", base / "data", "--out", tmp_path / "s.parquet"]
    refuses(argv, capsys, victims=(model,), contains=("config.json", "bytes, more than the 64"))


def test_streaming_scores_refuse_an_overflowing_net(base: Path, tmp_path: Path) -> None:
    """The study's frame-by-frame scorer gives no NaN probability either."""
    from sightline.studies.evaluate import stream_scores

    model = _copy(base, tmp_path, "model")
    _weights(_overflowing)(model)
    data = load_data_folder(base / "data")
    with pytest.raises(ModelsError, match="not a number"):
        stream_scores(load_model(model), data.frames)
    assert np.isfinite(stream_scores(load_model(base / "model"), data.frames)["probability"]).all()


def test_the_limits_can_be_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    """The bounds are documented constants: the weight budget is read when a config is checked, the
    field bounds come from environment variables read at import."""
    import os
    import subprocess
    import sys

    from sightline.models import config

    with pytest.raises(ModelsError, match="weights, more than 50,000,000"):
        build_config(sets=["model.hidden=4096"])
    monkeypatch.setattr(config, "MAX_PARAMETERS", 10**9)
    assert build_config(sets=["model.hidden=4096"]).model.parameter_count() > 50_000_000
    with pytest.raises(ModelsError, match="less than or equal to 4096"):
        build_config(sets=["model.hidden=5000"])
    code = "from sightline.models.config import build_config; build_config(sets=['model.hidden=5000'])"
    env = {"SIGHTLINE_MODEL_MAX_HIDDEN": "8192", "SIGHTLINE_MODEL_MAX_PARAMETERS": str(10**9)}

    done = subprocess.run(
        [sys.executable, "-c", code], env={**os.environ, **env}, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr


# ---------------------------------------------------------------- data-folder tables


def _column(table: str, column: str, value: Callable[[pd.DataFrame], Any] | Any) -> Edit:
    """Set ``column`` of ``table`` (runs or frames) to ``value`` (a constant or a function of it)."""

    def edit(data: Path) -> None:
        path = data / f"{table}.parquet"
        df = pd.read_parquet(path)
        df[column] = value(df) if callable(value) else value
        df.to_parquet(path, index=False)

    return edit


def _drop(table: str, column: str) -> Edit:
    def edit(data: Path) -> None:
        path = data / f"{table}.parquet"
        pd.read_parquet(path).drop(columns=[column]).to_parquet(path, index=False)

    return edit


def _as_csv(table: str) -> Edit:
    def edit(data: Path) -> None:
        path = data / f"{table}.parquet"
        pd.read_parquet(path).to_csv(path, index=False)

    return edit


def _row3(table: str, column: str, value: Any) -> Edit:
    def edit(data: Path) -> None:
        path = data / f"{table}.parquet"
        df = pd.read_parquet(path)
        values = df[column].to_numpy(dtype=np.float64 if isinstance(value, float) else None, copy=True)
        values[3] = value
        df[column] = values
        df.to_parquet(path, index=False)

    return edit


TABLE_CASES = [
    pytest.param(
        _column("runs", "collision_frame", "soon"), "runs.parquet", "'collision_frame'", id="cf-word"
    ),
    pytest.param(
        _column("runs", "collision_frame", lambda d: d["collision_frame"].astype(str)),
        "runs.parquet",
        "'collision_frame'",
        id="cf-digits-as-text",
    ),
    pytest.param(_column("runs", "collision_frame", -7), "runs.parquet", "below -1", id="cf-below-minus-1"),
    pytest.param(_column("runs", "collision", "yes"), "runs.parquet", "must be boolean", id="collision-text"),
    pytest.param(_column("runs", "status", 0), "runs.parquet", "'status' must hold text", id="status-int"),
    pytest.param(
        _column("runs", "run_id", lambda d: -d["run_id"] - 1), "runs.parquet", "'run_id'", id="run-id-neg"
    ),
    pytest.param(
        _column("runs", "run_id", lambda d: d["run_id"] + 0.5),
        "runs.parquet",
        "'run_id'",
        id="run-id-fraction",
    ),
    pytest.param(_column("runs", "seed", -1), "runs.parquet", "'seed' has negative", id="seed-negative"),
    pytest.param(_column("runs", "n_frames", -1), "runs.parquet", "'n_frames'", id="n-frames-negative"),
    pytest.param(_column("runs", "kind", 3.5), "runs.parquet", "'kind' must hold text", id="kind-float"),
    pytest.param(
        _drop("runs", "collision_frame"), "runs.parquet", "collision_frame", id="runs-missing-column"
    ),
    pytest.param(
        _column("frames", "d_m", lambda d: d["d_m"].astype(str)), "frames.parquet", "'d_m'", id="d-m-text"
    ),
    pytest.param(_row3("frames", "d_m", np.inf), "frames.parquet", "'d_m' has infinite", id="d-m-inf"),
    pytest.param(_row3("frames", "theta_rad", -np.inf), "frames.parquet", "'theta_rad'", id="theta-inf"),
    pytest.param(
        _column("frames", "v_mps", True), "frames.parquet", "'v_mps' must hold numbers", id="v-bool"
    ),
    pytest.param(_column("frames", "mode", 1), "frames.parquet", "'mode' must hold text", id="mode-int"),
    pytest.param(
        _column("frames", "ego_id", 0), "frames.parquet", "'ego_id' must hold text", id="ego-id-int"
    ),
    pytest.param(
        _column("frames", "frame", lambda d: d["frame"] + 0.5),
        "frames.parquet",
        "'frame'",
        id="frame-fraction",
    ),
    pytest.param(
        _column("frames", "frame", lambda d: d["frame"] - 1000),
        "frames.parquet",
        "'frame'",
        id="frame-negative",
    ),
    pytest.param(_row3("frames", "frame", np.nan), "frames.parquet", "'frame'", id="frame-nan"),
    pytest.param(_row3("frames", "time_s", np.inf), "frames.parquet", "'time_s'", id="time-inf"),
    pytest.param(_column("frames", "v2v_age_s", -1.0), "frames.parquet", "'v2v_age_s'", id="age-negative"),
    pytest.param(_drop("frames", "mode"), "frames.parquet", "'mode'", id="frames-missing-column"),
    pytest.param(_truncate(RUNS_FILE), "runs.parquet", "not a readable Parquet", id="runs-truncated"),
    pytest.param(_truncate(FRAMES_FILE), "frames.parquet", "not a readable Parquet", id="frames-truncated"),
    pytest.param(_as_csv("runs"), "runs.parquet", "not a readable Parquet", id="runs-csv-renamed"),
    pytest.param(_as_csv("frames"), "frames.parquet", "not a readable Parquet", id="frames-csv-renamed"),
]


@pytest.mark.parametrize(("edit", "file", "expected"), TABLE_CASES)
def test_score_refuses_a_mistyped_table(
    base: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: Edit, file: str, expected: str
) -> None:
    data = _copy(base, tmp_path, "data")
    edit(data)
    out = tmp_path / "scores.parquet"
    argv = ["score", "--model", base / "model", "--data", data, "--out", out]
    refuses(argv, capsys, victims=(data, base / "model"), contains=(file, expected))
    assert not out.exists()


@pytest.mark.parametrize(
    ("edit", "file", "expected"),
    [
        pytest.param(
            _column("runs", "collision_frame", "soon"), "runs.parquet", "'collision_frame'", id="cf-word"
        ),
        pytest.param(
            _column("frames", "d_m", lambda d: d["d_m"].astype(str)), "frames.parquet", "'d_m'", id="d-m-text"
        ),
        pytest.param(_as_csv("frames"), "frames.parquet", "not a readable Parquet", id="frames-csv-renamed"),
    ],
)
def test_train_refuses_a_mistyped_table_before_training(
    base: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: Edit, file: str, expected: str
) -> None:
    data = _copy(base, tmp_path, "data")
    edit(data)
    out = tmp_path / "m"
    argv = ["train", "--data", data, "--out", out, "--folds", "2", *FAST_TRAIN]
    refuses(argv, capsys, victims=(data,), contains=(file, expected))
    assert not out.exists()


@pytest.mark.parametrize("twin", ["--data", "--reference"])
def test_evaluate_refuses_a_mistyped_table(
    base: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], twin: str
) -> None:
    bad = _copy(base, tmp_path, "data")
    _column("runs", "collision_frame", "soon")(bad)
    folders = {"--data": base / "data", "--reference": base / "data", twin: bad}
    argv = ["evaluate", "--model", base / "model", *(a for k, v in folders.items() for a in (k, v))]
    refuses(argv, capsys, victims=(bad, base / "model"), contains=("runs.parquet", "'collision_frame'"))


# ---------------------------------------------------------------- report: summary.csv


def _study_folder(root: Path, summary: pd.DataFrame) -> Path:
    """A finished study folder as far as ``report`` reads before it writes: the manifest, summary.csv."""
    root.mkdir()
    manifest = {"study": {"name": "hostile"}, "cells": [], "seed": 0, "sweep_keys": ["v2v.penetration"]}
    (root / "manifest.json").write_text(json.dumps(manifest))
    summary.to_csv(root / "summary.csv", index=False)
    return root


SUMMARY = {
    "cell": ["c000", "c001"],
    "network": ["cross4", "cross4"],
    "v2v.penetration": ["none", 1.0],
    "runs": [4, 4],
    "collision_share": [0.5, 0.25],
    "detection_rate": [0.5, 1.0],
    "model": ["lstm", "lstm"],
}


@pytest.mark.parametrize(
    ("column", "value"),
    [("detection_rate", "high"), ("runs", "four"), ("collision_share", "1/2"), ("detection_rate", "True")],
)
def test_report_refuses_text_in_a_numeric_summary_column(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], column: str, value: str
) -> None:
    summary = pd.DataFrame(SUMMARY)
    summary[column] = summary[column].astype(object)
    summary.loc[1, column] = value
    folder = _study_folder(tmp_path / "study", summary)
    refuses(["report", folder], capsys, victims=(folder,), contains=("summary.csv", repr(column)))


def test_report_reads_text_in_a_swept_column(tmp_path: Path) -> None:
    """A swept key may hold text (its values are the sweep's): only the metric columns must be numbers."""
    from sightline.studies.results import StudyResults

    folder = _study_folder(tmp_path / "study", pd.DataFrame(SUMMARY))
    assert StudyResults(folder).summary["v2v.penetration"].tolist() == ["none", "1.0"]


# ---------------------------------------------------------------- study run --resume: the chunks

STUDY = """\
name: hostile
seed: 3
networks: [cross4]
runs: 4
perception: los
model: {kinds: [lstm], train_runs: 4}
evaluation: {twins: false}
execution: {workers: 1, chunk_runs: 2}
"""


def _chunk_runs(ids: list[int]) -> pd.DataFrame:
    n = len(ids)
    return pd.DataFrame(
        {
            "run_id": np.array(ids, dtype=np.int64),
            "seed": np.arange(n, dtype=np.int64),
            "network": ["cross4"] * n,
            "kind": ["safe"] * n,
            "collision": [False] * n,
            "collision_time_s": [np.nan] * n,
            "collision_frame": [-1] * n,
            "n_frames": [2] * n,
            "status": ["ok"] * n,
        }
    )


def _chunk_frames(ids: list[int]) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "run_id": np.array(ids, dtype=np.int64),
            "frame": np.zeros(len(ids), dtype=np.int64),
            "time_s": np.zeros(len(ids)),
            "ego_id": ["v0"] * len(ids),
            "target_id": ["v1"] * len(ids),
        }
    )


def _chunk_case(case: str, runs_path: Path, frames_path: Path) -> None:
    """Chunk 1 of the cell (runs 2, 3) as ``case`` leaves it."""
    runs, frames = _chunk_runs([2, 3]), _chunk_frames([2, 3])
    if case == "runs-truncated":
        runs.to_parquet(runs_path)
        runs_path.write_bytes(runs_path.read_bytes()[:300])
    elif case == "runs-csv-renamed":
        runs.to_csv(runs_path, index=False)
    elif case == "frames-truncated":
        runs.to_parquet(runs_path)
        frames.to_parquet(frames_path)
        frames_path.write_bytes(frames_path.read_bytes()[:100])
        return
    elif case == "frames-missing":
        runs.to_parquet(runs_path)
        return
    elif case == "foreign-runs":
        _chunk_runs([7, 8]).to_parquet(runs_path)
    elif case == "missing-key-column":
        runs.drop(columns=["status"]).to_parquet(runs_path)
    elif case == "run-id-text":
        runs.assign(run_id=["2", "3"]).to_parquet(runs_path)
    elif case == "foreign-frames":
        runs.to_parquet(runs_path)
        _chunk_frames([9]).to_parquet(frames_path)
        return
    frames.to_parquet(frames_path)


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("case", "expected"),
    [
        ("runs-truncated", "runs.parquet: not a readable Parquet file"),
        ("runs-csv-renamed", "runs.parquet: not a readable Parquet file"),
        ("frames-truncated", "frames.parquet: not a readable Parquet file"),
        ("frames-missing", "frames.parquet: not found"),
        ("foreign-runs", "holds other runs than this study's chunk 1"),
        ("missing-key-column", "missing column 'status'"),
        ("run-id-text", "'run_id' must hold whole numbers"),
        ("foreign-frames", "frames of runs its chunk does not have"),
    ],
)
def test_resume_refuses_a_chunk_it_did_not_write(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, expected: str
) -> None:
    """``--resume`` checks every chunk it would continue from, before any worker starts: a truncated or
    foreign one is named (with what to do), and nothing in the study folder changes."""
    from sightline.studies.api import Study
    from sightline.studies.runner import plan_datasets, study_digest
    from sightline.studies.storage import StudyDir

    path = tmp_path / "hostile.yaml"
    path.write_text(STUDY)
    study = Study.load(path)
    datasets, _ = plan_datasets(study, list(study.cells))
    cell = next(d for d in datasets if not d.id.startswith("train_"))
    out = tmp_path / "out"
    store = StudyDir(out)
    digest_ = study_digest(study, study.execution.chunk_runs)
    store.write_manifest({"study": {"name": study.name}, "study_digest": digest_, "cells": [], "seed": 3})
    good_frames, good_runs = store.chunk_paths(cell.id, "main", 0)
    good_frames.parent.mkdir(parents=True)
    _chunk_frames([0, 1]).to_parquet(good_frames)
    _chunk_runs([0, 1]).to_parquet(good_runs)
    frames_path, runs_path = store.chunk_paths(cell.id, "main", 1)
    _chunk_case(case, runs_path, frames_path)
    (out / ".lock").touch()  # the lock file the run opens; the harness compares everything else
    argv = ["study", "run", path, "--out", out, "--resume", "--no-progress"]
    line = refuses(argv, capsys, victims=(out,), contains=(expected, "--force"))
    assert "main-00001" in line


# ---------------------------------------------------------------- train: only its own folders go


def _sibling(kind: str, path: Path, victim: Path) -> None:
    if kind == "folder":
        path.mkdir()
        (path / "notes.txt").write_text("mine")
    else:
        path.symlink_to(victim, target_is_directory=True)


@pytest.mark.parametrize("kind", ["folder", "symlink"])
@pytest.mark.parametrize("suffix", [".partial", ".replaced"])
@pytest.mark.parametrize("existing", [False, True], ids=["new", "replacing"])
def test_saving_a_model_folder_leaves_its_siblings_alone(
    base: Path, tmp_path: Path, kind: str, suffix: str, existing: bool
) -> None:
    """``M.partial`` / ``M.replaced`` beside the model folder ``M`` (a user's folder with a file in it, or
    a symlink to a victim folder) are never removed, emptied or followed, whether ``M`` is new or
    replaced; nothing of the save is left beside ``M``."""
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("keep")
    out = tmp_path / "M"
    model = load_model(base / "model")
    if existing:
        save_model_folder(model, None, out)
    sibling = tmp_path / f"M{suffix}"
    _sibling(kind, sibling, victim)
    before = {p: digest(p) for p in (sibling, victim)}
    save_model_folder(model, None, out)
    assert {p: digest(p) for p in (sibling, victim)} == before
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["M", f"M{suffix}", "victim"])
    assert (out.stat().st_mode & 0o777) == (victim.stat().st_mode & 0o777)


def test_train_leaves_partial_and_replaced_siblings_alone(
    base: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The command end to end, both siblings symlinks to victim folders, the model folder replaced
    (``--force``): exit 0, the victims and the links as they were."""
    victims = []
    for name in ("a", "b"):
        victim = tmp_path / name
        victim.mkdir()
        (victim / "keep.txt").write_text(name)
        victims.append(victim)
    out = tmp_path / "M"
    (tmp_path / "M.partial").symlink_to(victims[0], target_is_directory=True)
    (tmp_path / "M.replaced").symlink_to(victims[1], target_is_directory=True)
    watched = [tmp_path / "M.partial", tmp_path / "M.replaced", *victims]
    before = [digest(p) for p in watched]
    argv = ["train", "--data", base / "data", "--out", out, "--folds", "2", *FAST_TRAIN]
    for force in ([], ["--force"]):
        assert main([str(a) for a in [*argv, *force]]) == 0, capsys.readouterr().err
        assert [digest(p) for p in watched] == before
        assert {"model.pt", "config.json", "cv_table.csv"} <= {p.name for p in out.iterdir()}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["M", "M.partial", "M.replaced", "a", "b"]


def test_a_model_folder_holding_a_folder_is_not_replaced(base: Path, tmp_path: Path) -> None:
    """A folder named like a model file (``model.pt/``) is not a model file: the folder is not ours."""
    from sightline.models.errors import ArtifactError

    out = tmp_path / "M"
    model = load_model(base / "model")
    save_model_folder(model, None, out)
    (out / "model.pt").unlink()
    (out / "model.pt").mkdir()
    (out / "model.pt" / "mine.txt").write_text("mine")
    before = digest(out)
    with pytest.raises(ArtifactError, match=r"model\.pt"):
        save_model_folder(model, None, out)
    assert digest(out) == before


def test_columns_without_values_have_nothing_to_check() -> None:
    """What the writers legitimately produce stays readable: an empty frames chunk (every run of it
    failed) and plan columns where the runs failed (missing values, of any dtype)."""
    from sightline.core.errors import DataError
    from sightline.core.tables import GT_FRAME_COLUMNS, check_columns

    check_columns(pd.DataFrame(columns=list(GT_FRAME_COLUMNS)), "frames.parquet")
    failed = pd.DataFrame(
        {
            "route_pair": [np.nan, "a"],
            "v0_depart_pos_m": [None, None],
            "occlusion_enabled": [True, None],
            "collision_frame": [3.0, np.nan],
        }
    )
    check_columns(failed, "runs.parquet")
    with pytest.raises(DataError, match="'collision_frame' must hold whole numbers"):
        check_columns(failed.assign(collision_frame=[3.5, np.nan]), "runs.parquet")
