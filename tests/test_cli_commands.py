"""Every shipped command is tested: the command tree of ``sightline``, walked from the typer app, against
the tests that run each command for real on tiny inputs and expect exit code 0. A command with no test
(a new one, say) fails :func:`test_every_command_has_a_test`.

Commands whose end-to-end test lives beside their library (``simulate`` in test_cosim_sumo, ``study
run`` in test_study_run, ...) are named in :data:`ELSEWHERE`, and
:func:`test_the_tests_named_elsewhere_run_their_command` checks that each named test still exists and
calls ``main`` with the command's words. The others run here, each test registered for its command
with :func:`runs`.
"""

from __future__ import annotations

import ast
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import pytest
import typer

from sightline.studies.cli import app, main

TESTS = Path(__file__).resolve().parent

ELSEWHERE: dict[str, str] = {
    "simulate": "test_cosim_sumo.py::test_determinism_across_workers",
    "export-sumo": "test_cosim_sumo.py::test_export_sumo_round_trip",
    "replay": "test_replay_sumo.py::test_exported_run_replays_exactly_in_sumo",
    "train": "test_models_artifact_cli.py::test_cli_train_score_evaluate",
    "evaluate": "test_models_artifact_cli.py::test_cli_train_score_evaluate",
    "score": "test_models_artifact_cli.py::test_cli_train_score_evaluate",
    "report": "test_study_run.py::test_layout_summary_and_report",
    "study run": "test_study_run.py::test_table_i_puts_each_model_beside_its_oracle",
    "study init": "test_study_reference.py::test_study_init_writes_a_study_that_validates",
    "study reference": "test_study_reference.py::test_committed_reference_is_the_generated_one",
    "nets import-osm": "test_osm_import.py::test_import_rebuilds_the_shipped_real_map_network",
}
"""Command -> ``file::test`` of another module that runs it (exit code 0) on real inputs."""

HERE: dict[str, list[str]] = {}
"""Command -> the tests of this module that run it (filled by :func:`runs`)."""

F = TypeVar("F", bound=Callable[..., Any])


def runs(command: str) -> Callable[[F], F]:
    """Register the decorated test as a test of ``command`` (its words joined by spaces)."""

    def register(test: F) -> F:
        HERE.setdefault(command, []).append(test.__name__)
        return test

    return register


def shipped_commands() -> list[str]:
    """Every leaf command of the ``sightline`` app (``bench study``, ``nets list``, ...), groups walked."""

    def walk(command: Any, path: tuple[str, ...]) -> Iterator[str]:
        children = getattr(command, "commands", None)
        if children is None:
            yield " ".join(path)
            return
        for name, child in children.items():
            yield from walk(child, (*path, name))

    return sorted(walk(typer.main.get_command(app), ()))


def test_every_command_has_a_test() -> None:
    shipped = set(shipped_commands())
    assert {"simulate", "bench study", "nets list", "study run"} <= shipped  # the walk reaches the leaves
    tested = set(HERE) | set(ELSEWHERE)
    assert not shipped - tested, (
        f"commands without a test: {sorted(shipped - tested)}; add one to tests/test_cli_commands.py "
        "(decorated with @runs(COMMAND)) or name the test that runs it in ELSEWHERE"
    )
    assert not tested - shipped, (
        f"tests registered for commands that do not exist: {sorted(tested - shipped)}"
    )


@pytest.mark.parametrize("command", sorted(ELSEWHERE))
def test_the_tests_named_elsewhere_run_their_command(command: str) -> None:
    """The test named for ``command`` exists, holds the command's words as strings, calls ``main`` and
    compares something with 0 (its exit code)."""
    file, name = ELSEWHERE[command].split("::")
    tree = ast.parse((TESTS / file).read_text())
    test = next((n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == name), None)
    assert test is not None, f"{ELSEWHERE[command]}: no such test (it runs `sightline {command}`)"
    nodes = list(ast.walk(test))
    words = {n.value for n in nodes if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    assert set(command.split()) <= words, f"{ELSEWHERE[command]} does not run `sightline {command}`"
    assert any(
        isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "main" for n in nodes
    )
    assert any(
        isinstance(n, ast.Compare)
        and isinstance(n.ops[0], ast.Eq)
        and isinstance(n.comparators[0], ast.Constant)
        and n.comparators[0].value == 0
        for n in nodes
    ), f"{ELSEWHERE[command]} never expects exit code 0"


@runs("nets list")
def test_nets_list(capsys: pytest.CaptureFixture[str]) -> None:
    from sightline.cosim.networks import available_networks

    assert main(["nets", "list"]) == 0
    out = capsys.readouterr().out
    names = available_networks()
    assert {"cross4", "straight", "tjunction"} <= set(names)
    assert all(name in out for name in names)


def test_nets_list_prints_descriptions_as_text(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Regression: rich read "[crossing]" in paper_occlusion's description as markup and dropped it."""
    import types

    from sightline.cosim import networks
    from sightline.studies.cli import nets

    text = "use scenario.encounters [crossing]; [bold]not bold[/bold]"
    meta = types.SimpleNamespace(scale=0.1, description=text)
    monkeypatch.setattr(nets, "available_networks", lambda: ["odd[net]"])
    monkeypatch.setattr(nets, "resolve_network", lambda name: types.SimpleNamespace(meta=meta, polygons=None))
    monkeypatch.setattr(networks, "load_footprints", lambda path: [])
    monkeypatch.setenv("COLUMNS", "200")
    assert main(["nets", "list"]) == 0
    out = capsys.readouterr().out
    assert text in out and "odd[net]" in out


@runs("nets build")
@pytest.mark.sumo
def test_nets_build(net_copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from sightline.cosim.networks import resolve_network

    assert main(["nets", "build", str(net_copy)]) == 0
    name, path = capsys.readouterr().out.strip().split(": ", 1)
    assert name == resolve_network(str(net_copy)).name
    assert Path(path).parent == net_copy / ".build" and Path(path).suffixes[-2:] == [".net", ".xml"]
    assert "<net " in Path(path).read_text()


@runs("study list")
def test_study_list(capsys: pytest.CaptureFixture[str]) -> None:
    from sightline.studies.schema import shipped_studies

    assert main(["study", "list"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines() if line.strip()]
    assert listed == list(shipped_studies()) and "quickstart" in listed


@runs("study validate")
def test_study_validate_every_shipped_study(capsys: pytest.CaptureFixture[str]) -> None:
    from sightline.studies.schema import shipped_studies

    for name in shipped_studies():
        assert main(["study", "validate", name]) == 0, capsys.readouterr().err
        assert capsys.readouterr().out.startswith(f"{name}: ok")


@runs("render")
@pytest.mark.sumo
def test_render_a_run_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A simulated run's .png is one bounded figure (key frames over the trace), not a sheet of every
    frame (regression: a 65-frame cross4 run gave a 3200 x 11526 px contact sheet)."""
    import cv2

    data = tmp_path / "d"
    assert main(["simulate", "-n", "straight", "--runs", "1", "--out", str(data)]) == 0
    png = tmp_path / "run0.png"
    capsys.readouterr()
    assert main(["render", str(data), "--run-id", "0", "--out", str(png)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {png}"
    image = cv2.imread(str(png))
    assert image is not None and image.std() > 0
    assert image.shape[1] == 2400 and 600 < image.shape[0] <= 2400


@runs("bench simulate")
@runs("bench sensors")
@pytest.mark.sumo
@pytest.mark.parametrize("command", ["simulate", pytest.param("sensors", marks=pytest.mark.slow)])
def test_bench_simulate_and_sensors(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    figures = tmp_path / "bench.json"
    argv = ["bench", command, "-n", "straight", "--runs", "2", "--repeat", "1", "--json", str(figures)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    got = json.loads(figures.read_text())
    assert got["runs"] == 2 and got["failed_runs"] == 0 and got["sensing"] == (command == "sensors")
    assert got["sim_steps"] > 0 and got["simulate_s"] > 0 and got["reference_s"] > 0
    assert ("sensor frames:" in out) == (command == "sensors")
    assert "ratio simulate/bare:" in out and out.splitlines()[-1].startswith("by CPU time:")


@runs("bench scoring")
@pytest.mark.slow
def test_bench_scoring(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    figures = tmp_path / "scoring.json"
    argv = [
        "bench",
        "scoring",
        "--tracks",
        "8",
        "--frames",
        "10",
        "--prefix-tracks",
        "4",
        "--json",
        str(figures),
    ]
    assert main(argv) == 0
    got = json.loads(figures.read_text())
    assert got["max_abs_diff"] < 1e-4 and got["pair_steps_per_s"] > 0 and got["streaming_s"] > 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("ratio: streaming is")


def test_the_bench_study_is_a_valid_study() -> None:
    """Regression: the built-in study trained at penetration 1 and scored penetration 0 and ego-only
    twins, which the study validation refuses, so `sightline bench study` failed at once. It keeps
    what the bench times: two cells, twins, two kinds cross-validated."""
    import yaml

    from sightline.studies.bench import BENCH_STUDY
    from sightline.studies.schema import CellConfig, study_problems

    study, problems = study_problems(yaml.safe_load(BENCH_STUDY.format(runs=8)))
    assert problems == [] and study is not None
    model = CellConfig.model_validate(study.base_cell_dict()).model
    assert study.runs == 8 and model.train_runs == 8 and len(study.sweep.points()) == 2
    assert study.evaluation.twins and model.kinds == ("lstm", "gru") and model.cv_folds == 3


TINY_BENCH_STUDY = """\
name: tiny_bench
seed: 1
networks: [tjunction]
runs: 4
perception: los
model:
  kinds: [lstm]
  train_runs: 4
  train_set: {{v2v.penetration: 0.5}}
  config:
    data: {{mode_onehot: true}}
    model: {{hidden: 4}}
    train: {{epochs: 1, val_share: 0}}
    eval: {{operating_point: fixed}}
evaluation: {{bootstrap: 5}}
execution: {{chunk_runs: 2}}
sweep: {{grid: {{v2v.penetration: [0.0, 1.0]}}}}
"""
"""Stands in for :data:`studies.bench.BENCH_STUDY` (4 runs per cell whatever ``--runs`` says, whose
minimum of 8 is for the one-cell benchmark)."""


@runs("bench study")
@pytest.mark.sumo
@pytest.mark.slow
def test_bench_study(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """The whole command as a user runs it (the built-in study, made tiny, as two `study run`
    processes, then the one-cell benchmark)."""
    from sightline.studies import bench

    monkeypatch.setattr(bench, "BENCH_STUDY", TINY_BENCH_STUDY)
    argv = ["bench", "study", "--workers", "2", "--runs", "8", "-n", "tjunction", "--chunk", "4"]
    assert main([*argv, "--perception", "los"]) == 0
    out = capsys.readouterr().out
    phases = {line.split()[0] for line in out.splitlines() if line.strip()}
    assert {"simulate", "train", "score", "evaluate", "report", "other"} <= phases
    assert "summaries identical: True" in out and "overall:" in out
    assert "network tjunction, 8 runs, perception los, tables identical: True" in out
    assert out.splitlines()[-1].startswith("ratio 1 worker / 2 workers:")


@runs("bench scale")
@pytest.mark.sumo
@pytest.mark.slow
def test_bench_scale(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The whole command at two tiny sizes: each size a `study run` process, its figures printed and
    saved (time per run, peak RSS of the study process and of its workers, bytes per run)."""
    import json

    out = tmp_path / "scale.json"
    argv = ["bench", "scale", "--sizes", "20,40", "--epochs", "1", "--workers", "2", "--json", str(out)]
    assert main(argv) == 0
    figures = json.loads(out.read_text())
    assert [r["runs"] for r in figures["results"]] == [20, 40]
    for row in figures["results"]:
        assert row["wall_s"] > 0 and row["bytes_per_run"] > 0 and row["parent_peak_rss_mb"] > 0
        assert len(row["worker_peak_rss_mb"]) >= 1
    assert figures["time_per_run_ratio"] > 0 and "40" in capsys.readouterr().out


@pytest.mark.sumo
@pytest.mark.slow
def test_bench_scale_study_trains_streamed_above_the_bound(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Above ``SIGHTLINE_STREAM_ABOVE_RUNS`` the study consolidates its training set and its cell chunk by
    chunk, trains streamed (:mod:`models.streamed`) and scores the cell piece by piece: the same data
    fingerprint, so the same model folder key, the same tables, and scores, per-run rows and summary
    equal to the in-memory study's to float tolerance."""
    import pandas as pd
    import pyarrow.parquet as pq

    from sightline.studies.bench import bench_scale_one

    folders = {}
    for bound in ("100000", "10"):
        monkeypatch.setenv("SIGHTLINE_STREAM_ABOVE_RUNS", bound)
        root = tmp_path / f"bound_{bound}"
        root.mkdir()
        bench_scale_one(20, 1, 1, root / "study")
        (folder,) = (root / "study" / "models").iterdir()
        folders[bound] = folder
    assert folders["10"].name == folders["100000"].name
    meta = [json.loads((f / "meta.json").read_text()) for f in folders.values()]
    assert meta[0]["fingerprint"] == meta[1]["fingerprint"] and meta[0]["history"] == meta[1]["history"]
    ops = [m["fit_info"]["operating_threshold"] for m in meta]
    assert ops[1] == pytest.approx(ops[0], abs=1e-5)
    summaries = [pd.read_csv(f.parent.parent / "summary.csv") for f in folders.values()]
    pd.testing.assert_frame_equal(summaries[1], summaries[0], rtol=1e-4)
    cells = [f.parent.parent / "cells" / "c000_cross4" for f in folders.values()]
    train = [f.parent.parent / "train" / "train_c000_cross4" for f in folders.values()]
    groups = [pq.ParquetFile(c / "frames.parquet").num_row_groups for c in (*cells, *train)]
    assert groups == [1, 2, 1, 2]  # streamed: one row group per chunk of 16 runs
    for name in ("per_run_lstm.parquet", "frames.parquet", "runs.parquet"):
        tables = [pd.read_parquet(c / name) for c in cells]
        pd.testing.assert_frame_equal(tables[1], tables[0], check_dtype=False, rtol=1e-4)
    scores = [pd.read_parquet(c / "scores.parquet") for c in cells]
    pd.testing.assert_frame_equal(scores[1], scores[0], check_dtype=False, rtol=1e-4)


def test_version_names_the_package_sumo_torch_and_python(capsys: pytest.CaptureFixture[str]) -> None:
    """``sightline --version``: the package, libsumo and the SUMO binaries (one release), torch, Python."""
    import importlib.metadata
    import platform

    assert main(["--version"]) == 0
    lines = dict(line.rsplit(" ", 1) for line in capsys.readouterr().out.strip().splitlines())
    release = importlib.metadata.version("libsumo")
    assert lines["sightline"] == importlib.metadata.version("sightline")
    assert lines["libsumo"] == lines["sumo (binary)"] == lines["netconvert (binary)"] == release
    assert (
        lines["torch"] == importlib.metadata.version("torch") and lines["python"] == platform.python_version()
    )


def test_bench_scale_sees_the_study_process_tree_and_its_peak_rss(tmp_path: Path) -> None:
    """`bench scale` reads per-process peaks from /proc: a child of a child is found, its VmHWM is at
    least the memory it touched; sizes parse as listed."""
    import os
    import subprocess
    import sys
    import time

    from sightline.studies.bench import _children, _peak_rss_kb, parse_sizes

    code = (
        "import subprocess, sys; subprocess.run([sys.executable, '-c', 'b = bytearray(64 << 20); input()'])"
    )
    outer = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE)
    try:
        found: set[int] = set()
        for _ in range(100):
            found = _children(outer.pid)
            peak = max((_peak_rss_kb(p) or (0, ""))[0] for p in found) if found else 0
            if peak > 64 * 1024:
                break
            time.sleep(0.1)
        assert len(found) == 1 and peak > 64 * 1024
        assert (_peak_rss_kb(os.getpid()) or (0, ""))[0] > 0
    finally:
        outer.communicate(b"\n", timeout=30)
    assert _peak_rss_kb(outer.pid) is None and parse_sizes("1000,4000") == (1000, 4000)
