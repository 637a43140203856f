"""`sightline render`'s .png (studies.run_figure): key frames, legend, scale bar, the risk trace and its
alarm onset (the metrics' first warning), the size bound, and the one-line errors.

The run is built in code (no SUMO): v0 eastbound from x = -10 m, v1 westbound from x = +10 m, 1 m per
frame each, colliding at frame 8. v0's camera sees v1 from frame 3, its LiDAR from frame 2, V2V
messages arrive from frame 1. Scores: v0's track ``frame / 10``; v1's track 0.9 at its first frame
(prefix 1) and 0.1 after. At threshold 0.45 and min_prefix 2 the run curve is ``max(frame / 10, 0.1)``
on frames 1..8, so the first warning is frame 5 (frame 0's 0.9 is a prefix of 1, which may not warn).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd
import pytest

from sightline.core.errors import DataError
from sightline.core.tables import DataMeta, read_meta, write_meta
from sightline.cosim.config import SimulateConfig
from sightline.cosim.replay import RunScene
from sightline.sensors.geometry import Footprints
from sightline.sensors.render import View
from sightline.studies.cli import main
from sightline.studies.run_figure import (
    ALARM_GID,
    FIRST_WARNING_GID,
    SCALE_BAR_GID,
    SCENE_LEGEND_TITLE,
    TRACE_LEGEND_TITLE,
    key_events,
    key_frames,
    load_run_scores,
    risk_trace,
    run_figure,
    scale_bar_length_m,
    write_run_png,
)
from tests.synthetic import write_synthetic_folder

DT_S = 0.135
N_FRAMES = 9
COLLISION_FRAME = 8
THRESHOLD = 0.45
MIN_PREFIX = 2
FIRST_WARNING = 5


def _frames() -> pd.DataFrame:
    f = np.arange(N_FRAMES)
    x0, x1 = -10.0 + f, 10.0 - f
    rows = []
    for ego, tgt, ex, tx, eh, th in (("v0", "v1", x0, x1, 0.0, math.pi), ("v1", "v0", x1, x0, math.pi, 0.0)):
        rows.append(
            pd.DataFrame(
                {
                    "run_id": 0,
                    "frame": f,
                    "time_s": f * DT_S,
                    "ego_id": ego,
                    "target_id": tgt,
                    "ego_x_m": ex,
                    "ego_y_m": 0.0,
                    "ego_heading_rad": eh,
                    "ego_speed_mps": 1.0 / DT_S,
                    "tgt_x_m": tx,
                    "tgt_y_m": 0.0,
                    "tgt_heading_rad": th,
                    "tgt_speed_mps": 1.0 / DT_S,
                    "gt_d_m": np.abs(x1 - x0),
                    "gt_theta_rad": 0.0,
                    "cam_status": np.where(f >= 3, "detected", "out_of_range"),
                    "lidar_status": np.where(f >= 2, "detected", "out_of_range"),
                    "v2v_equipped": True,
                    "v2v_received": f >= 1,
                    "mode": np.where(f >= 3, "ego", "coop"),
                }
            )
        )
    return pd.concat(rows, ignore_index=True)


def _scene(run_ids: tuple[int, ...] = (0, 1)) -> RunScene:
    frames = _frames()
    run = {"run_id": 0, "collision": True, "collision_frame": COLLISION_FRAME, "kind": "collision"}
    view = View(x0_m=-12.5, y0_m=-5.0, px_per_m=32.0, width_px=800, height_px=320)
    lanes = [(np.array([[-12.5, 0.0], [12.5, 0.0]]), 0.4)]
    footprints = Footprints.from_polygons([[(2.0, 1.0), (4.0, 1.0), (4.0, 3.0), (2.0, 3.0)]])
    mine = frames[frames["ego_id"] == "v0"].reset_index(drop=True)
    return RunScene(
        run, "v0", mine, frames, run_ids, view, lanes, footprints, SimulateConfig(), DT_S, Path("d")
    )


def _scores() -> pd.DataFrame:
    """``sightline score``'s columns (no ``step``)."""
    f = np.arange(N_FRAMES)
    v0 = pd.DataFrame({"frame": f, "ego_id": "v0", "target_id": "v1", "probability": f / 10.0})
    v1 = pd.DataFrame(
        {"frame": f, "ego_id": "v1", "target_id": "v0", "probability": np.where(f == 0, 0.9, 0.1)}
    )
    out = pd.concat([v0, v1], ignore_index=True)
    out.insert(0, "run_id", 0)
    out["mode"] = "ego"
    return out


def _write(tmp_path: Path, scores: pd.DataFrame) -> Path:
    path = tmp_path / "scores.parquet"
    scores.to_parquet(path, index=False)
    return path


def _figure(tmp_path: Path) -> Any:
    scene = _scene()
    trace = risk_trace(load_run_scores(_write(tmp_path, _scores()), scene), scene, THRESHOLD, MIN_PREFIX)
    return run_figure(scene, trace), trace


def _legend_labels(fig: Any, title: str) -> list[str]:
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is not None and legend.get_title().get_text() == title:
            return [t.get_text() for t in legend.get_texts()]
    raise AssertionError(f"no legend titled {title!r}")


def test_key_frames_are_the_moments_of_the_run() -> None:
    keys = key_frames(key_events(_scene(), None))
    assert [(k.letter, k.frame, k.events) for k in keys] == [
        ("A", 0, ("start",)),
        ("B", 1, ("first V2V message",)),
        ("C", 2, ("first LiDAR sight",)),
        ("D", 3, ("first camera sight",)),
        ("E", COLLISION_FRAME, ("collision",)),
    ]


def test_scores_without_step_get_their_prefix_length(tmp_path: Path) -> None:
    scores = load_run_scores(_write(tmp_path, _scores()), _scene())
    assert (scores["step"] == scores["frame"] + 1).all()
    assert len(scores) == 2 * N_FRAMES


def test_alarm_onset_is_the_metrics_first_warning(tmp_path: Path) -> None:
    from sightline.models.metrics import run_curves, run_level

    fig, trace = _figure(tmp_path)
    assert trace.first_warning_frame == FIRST_WARNING
    scores = load_run_scores(_write(tmp_path, _scores()), _scene())
    runs = pd.DataFrame({"run_id": [0], "collision": [True], "collision_frame": [COLLISION_FRAME]})
    assert (
        run_level(run_curves(scores, runs, MIN_PREFIX), runs, DT_S, THRESHOLD)["f_first"].iloc[0]
        == FIRST_WARNING
    )
    assert trace.frame.tolist() == list(range(1, COLLISION_FRAME + 1))
    artists = [a for ax in fig.axes for a in [*ax.patches, *ax.lines]]
    spans = [a for a in artists if a.get_gid() == ALARM_GID]
    assert len(spans) == 1  # frames 5..8, one stretch
    start, end = spans[0].get_x(), spans[0].get_x() + spans[0].get_width()
    assert start == pytest.approx(FIRST_WARNING * DT_S) and end == pytest.approx((COLLISION_FRAME + 1) * DT_S)
    (line,) = [a for a in artists if a.get_gid() == FIRST_WARNING_GID]
    assert line.get_xdata()[0] == pytest.approx(FIRST_WARNING * DT_S)
    assert f"threshold {THRESHOLD:g}" in _legend_labels(fig, TRACE_LEGEND_TITLE)


def test_png_is_bounded_with_a_legend_and_a_scale_bar(tmp_path: Path) -> None:
    fig, _ = _figure(tmp_path)
    labels = _legend_labels(fig, SCENE_LEGEND_TITLE)
    for expected in (
        "ego v0",
        "other vehicle v1",
        "road",
        "building",
        "camera field of view",
        "LiDAR hits",
        "LiDAR range (12 m)",
        "V2V message received",
        "V2V equipped, no message",
    ):
        assert any(label.startswith(expected) for label in labels), (expected, labels)
    trace_labels = _legend_labels(fig, TRACE_LEGEND_TITLE)
    assert any(label.startswith("first warning") for label in trace_labels)
    assert any(label.startswith("collision") for label in trace_labels)
    bars = [a for ax in fig.axes for a in ax.artists if a.get_gid() == SCALE_BAR_GID]
    assert len(bars) == 6  # one per key frame: start, V2V, LiDAR, camera, warning, collision
    for bar in bars:
        assert bar.txt_label.get_text() == "5 m"  # a fifth of the 25 m wide view
        assert bar.size_bar.get_children()[0].get_width() == pytest.approx(5.0)
    png = write_run_png(fig, tmp_path / "run.png")
    image = cv2.imread(str(png))
    assert image is not None and max(image.shape[:2]) <= 2400 and min(image.shape[:2]) >= 800


def test_without_scores_the_trace_is_the_true_distance(tmp_path: Path) -> None:
    fig = run_figure(_scene())
    labels = _legend_labels(fig, TRACE_LEGEND_TITLE)
    assert labels[0] == "true distance" and not any(label.startswith("first warning") for label in labels)


@pytest.mark.parametrize(
    ("span_m", "length_m"), [(25.0, 5.0), (12.0, 2.0), (100.0, 20.0), (3.0, 0.5), (0.9, 0.1), (10.0, 2.0)]
)
def test_scale_bar_is_a_round_fifth(span_m: float, length_m: float) -> None:
    assert scale_bar_length_m(span_m) == pytest.approx(length_m)


def _broken(kind: str) -> pd.DataFrame:
    s = _scores()
    if kind == "foreign":
        extra = s.iloc[[0]].assign(run_id=7)
        return pd.concat([s, extra], ignore_index=True)
    if kind == "missing":
        return s.iloc[1:]
    if kind == "twice":
        return pd.concat([s, s.iloc[[3]]], ignore_index=True)
    if kind == "range":
        return s.assign(probability=s["probability"] * 2.0)
    if kind == "other_run":
        return s.assign(run_id=1)
    raise AssertionError(kind)


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("foreign", r"run_id 7 is not in d/runs\.parquet"),
        ("missing", r"do not match d/frames\.parquet \(0 scored frames not in it, 1 frames without a score"),
        ("twice", r"frame 3 v0->v1 is scored twice"),
        ("range", r"probability 1\.2 of run_id 0 is not in \[0, 1\]"),
        ("other_run", r"no scores for run_id 0"),
    ],
)
def test_scores_of_another_folder_are_refused(tmp_path: Path, kind: str, message: str) -> None:
    with pytest.raises(DataError, match=message):
        load_run_scores(_write(tmp_path, _broken(kind)), _scene())


def test_a_study_scores_file_needs_its_model_picked(tmp_path: Path) -> None:
    s = _scores()
    both = pd.concat([s.assign(model="lstm"), s.assign(model="ttc", probability=0.0)], ignore_index=True)
    path = _write(tmp_path, both)
    with pytest.raises(DataError, match=r"several models \(lstm, ttc\); pick one with --scores-model"):
        load_run_scores(path, _scene())
    with pytest.raises(DataError, match=r"--scores-model gru: .* \(models: lstm, ttc\)"):
        load_run_scores(path, _scene(), "gru")
    assert (load_run_scores(path, _scene(), "ttc")["probability"] == 0.0).all()
    with pytest.raises(DataError, match=r"--scores-model lstm: .*no 'model' column"):
        load_run_scores(_write(tmp_path, s), _scene(), "lstm")


@pytest.fixture()
def folder(tmp_path: Path) -> Path:
    """A synthetic data folder whose meta.json names a shipped network (no SUMO needed to refuse)."""
    data = write_synthetic_folder(tmp_path / "d", n_runs=2, n_frames=10)
    meta = read_meta(data)
    write_meta(DataMeta(**{**meta.model_dump(), "network": "straight"}), data)
    return data


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (
            ["--run-id", "99", "--out", "x.png"],
            r"runs\.parquet: no run_id 99 \(the folder holds run_id 0, 1\)",
        ),
        (["--run-id", "0", "--ego", "v9", "--out", "x.png"], r"no frames with --ego v9 \(egos: v0, v1\)"),
        (["--run-id", "0", "--out", "x.avi"], r"--out .*x\.avi: unknown format '\.avi'"),
        (["--run-id", "0", "--scores", "s.parquet", "--out", "x.gif"], r"--scores: drawn in a \.png only"),
        (["--run-id", "0", "--scores-model", "lstm", "--out", "x.png"], r"--scores-model: needs --scores"),
        (
            ["--run-id", "0", "--scores", "nope.parquet", "--out", "x.png"],
            r"--scores nope\.parquet: not found",
        ),
    ],
)
def test_render_refuses_in_one_line(
    folder: Path,
    extra: list[str],
    message: str,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import re

    monkeypatch.chdir(folder.parent)
    capsys.readouterr()
    assert main(["render", str(folder), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(message, err), err
    assert not list(folder.parent.glob("x.*"))
