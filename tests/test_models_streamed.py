"""The streamed final fit (:mod:`models.streamed`) against the in-memory one, and the streamed
consolidation of a study's chunks."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import sightline.models.pieces as pieces
import sightline.models.streamed as streamed
from sightline.core.errors import ConfigError
from sightline.models.config import TrainConfig
from sightline.models.evaluation import fit_final
from sightline.models.tables import fingerprint, load_data_folder
from tests.synthetic import write_synthetic_folder


@pytest.mark.parametrize("piece_rows", [300, 10_000])
def test_streamed_fit_matches_in_memory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, piece_rows: int
) -> None:
    """Same windows, split, normaliser, batch order: the same weights and operating point; the
    validation loss is summed per batch (float rounding only)."""
    folder = write_synthetic_folder(tmp_path / "data", n_runs=48, seed=5, error_runs=2)
    cfg = TrainConfig.model_validate({"model": {"name": "lstm"}, "train": {"epochs": 2, "label_flip": 0.2}})
    whole = fit_final(load_data_folder(folder), cfg)
    monkeypatch.setattr(pieces, "PIECE_ROWS", piece_rows)
    part = streamed.fit_final_streamed(folder, cfg)
    assert part.fingerprint == whole.fingerprint
    assert part.history == whole.history
    np.testing.assert_allclose(part.normalizer.mean, whole.normalizer.mean, rtol=1e-12)
    np.testing.assert_allclose(part.normalizer.std, whole.normalizer.std, rtol=1e-12)
    for a, b in zip(part.net.state_dict().values(), whole.net.state_dict().values(), strict=True):
        np.testing.assert_allclose(a.numpy(), b.numpy(), rtol=0, atol=1e-6)
    np.testing.assert_allclose(part.fit_info.pop("val_loss"), whole.fit_info.pop("val_loss"), rtol=1e-5)
    np.testing.assert_allclose(
        part.fit_info.pop("best_val_loss"), whole.fit_info.pop("best_val_loss"), rtol=1e-5
    )
    assert part.fit_info == pytest.approx(whole.fit_info)


def test_streamed_fit_refuses_cv(tmp_path: Path) -> None:
    folder = write_synthetic_folder(tmp_path / "data", n_runs=24, seed=1)
    cfg = TrainConfig.model_validate({"model": {"name": "lstm"}, "eval": {"operating_point": "cv"}})
    with pytest.raises(streamed.ModelsError, match="cv"):
        streamed.fit_final_streamed(folder, cfg)


def test_stream_bound_from_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SIGHTLINE_STREAM_ABOVE_RUNS", raising=False)
    assert pieces.stream_above_runs() == pieces.STREAM_ABOVE_RUNS
    monkeypatch.setenv("SIGHTLINE_STREAM_ABOVE_RUNS", "40")
    assert pieces.stream_above_runs() == 40
    monkeypatch.setenv("SIGHTLINE_STREAM_ABOVE_RUNS", "many")
    with pytest.raises(ConfigError, match="SIGHTLINE_STREAM_ABOVE_RUNS: expected a whole number"):
        pieces.stream_above_runs()


def test_a_bad_stream_bound_is_refused_before_a_study_starts(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.hostile import refuses

    monkeypatch.setenv("SIGHTLINE_STREAM_ABOVE_RUNS", "-3")
    out = tmp_path / "out"
    refuses(
        ["study", "run", "quickstart", "--out", str(out)], capsys, contains=("SIGHTLINE_STREAM_ABOVE_RUNS",)
    )
    assert not out.exists()


def test_consolidate_streamed_matches_whole(tmp_path: Path) -> None:
    """Chunk files consolidated chunk by chunk hold the frames :meth:`StudyDir.consolidate` holds, and
    the folder's fingerprint hashed piece by piece is the in-memory one."""
    from sightline.core.tables import read_meta
    from sightline.studies.storage import StudyDir
    from tests.synthetic import synthetic_tables

    runs, frames = synthetic_tables(n_runs=30, seed=2)
    meta = read_meta(write_synthetic_folder(tmp_path / "syn", n_runs=30, seed=2))
    stores = [StudyDir(tmp_path / name) for name in ("whole", "streamed")]
    for store in stores:
        for k, lo in enumerate(range(0, 30, 8)):
            ids = list(range(lo, min(lo + 8, 30)))
            store.write_chunk(
                "c000",
                "main",
                k,
                runs[runs["run_id"].isin(ids)].to_dict("records"),
                frames[frames["run_id"].isin(ids)].to_dict("records"),
            )
    whole_runs, whole_frames = stores[0].consolidate("c000", "main", 4, meta)
    part_runs = stores[1].consolidate_streamed("c000", "main", 4, meta)
    pd.testing.assert_frame_equal(part_runs, whole_runs)
    folder = stores[1].variant_dir("c000", "main")
    pd.testing.assert_frame_equal(pd.read_parquet(folder / "frames.parquet"), whole_frames, check_dtype=False)
    data = load_data_folder(stores[0].variant_dir("c000", "main"))
    assert streamed.data_fingerprint(folder, streamed.folder_runs(folder)[0]) == fingerprint(
        data.runs, data.frames
    )


@pytest.mark.parametrize("order", ["sorted", "two models", "unsorted"])
def test_parquet_pieces_hold_whole_runs(tmp_path: Path, order: str) -> None:
    """Pieces of whole runs, in file order, whose union is the table (the rows ``where`` keeps); a table
    whose run ids decrease comes whole."""
    rng = np.random.default_rng(0)
    ids = np.sort(rng.integers(0, 40, 500))
    table = pd.DataFrame({"run_id": ids, "frame": np.arange(500), "model": "a"})
    if order == "two models":
        table = pd.concat([table, table.assign(model="b")], ignore_index=True)
    if order == "unsorted":
        table = table.iloc[::-1].reset_index(drop=True)
    table.to_parquet(tmp_path / "t.parquet", row_group_size=64)
    where = (lambda t: t[t["model"] == "b"]) if order == "two models" else None
    parts = list(pieces.parquet_pieces(tmp_path / "t.parquet", where=where, piece_rows=50))
    expected = table if where is None else where(table).reset_index(drop=True)
    pd.testing.assert_frame_equal(pd.concat(parts, ignore_index=True), expected)
    if order == "unsorted":
        assert len(parts) == 1
    else:
        assert len(parts) > 3
        runs = [set(p["run_id"]) for p in parts]
        assert all(not (a & b) for a, b in itertools.pairwise(runs))


def test_the_report_reads_pieces_without_torch(tmp_path: Path) -> None:
    """The study's process reads its per-frame tables piece by piece (first-warning times and first
    sights, the V2V channel's per-run rows, through :mod:`models.pieces`) without loading torch (the
    workers do): its memory stays that of pandas, pyarrow and matplotlib."""
    import subprocess
    import sys

    folder = write_synthetic_folder(tmp_path / "data", n_runs=12, seed=4, v2v=True)
    code = f"""
import sys
from pathlib import Path
import pandas as pd
from sightline.studies.answer import _channel_per_run
from sightline.studies.runs_table import _frame_facts
folder = Path({str(folder)!r})
runs = pd.read_parquet(folder / "runs.parquet")
per_run = pd.DataFrame({{"run_id": runs["run_id"], "f_first": 3}})
times, sight = _frame_facts(folder / "frames.parquet", [per_run])
_channel_per_run(runs, folder / "frames.parquet")
assert len(times) and len(sight)
print("torch" in sys.modules)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_only_gradient_nets_without_cv_stream() -> None:
    """The ``ttc`` baseline (closed form) and a ``cv`` operating point train in memory at any size."""
    make = TrainConfig.model_validate
    assert streamed.streams(make({"model": {"name": "lstm"}}))
    assert not streamed.streams(make({"model": {"name": "ttc"}}))
    assert not streamed.streams(make({"model": {"name": "gru"}, "eval": {"operating_point": "cv"}}))
