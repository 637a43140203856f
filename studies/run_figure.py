"""The ``.png`` of ``sightline render``: one run as a few key frames and its risk trace, in one figure.

A run's every frame stacked into one sheet is tens of thousands of pixels tall and shows nothing at a
glance, so the picture holds only the frames where something happens (:func:`key_frames`: the start,
the ego's first camera and LiDAR sight of the target, its first V2V message, the model's first warning,
the collision or the closest approach), each a bird's-eye view (:func:`cosim.replay.draw_run_frame`)
with a scale bar in metres, one legend naming everything drawn, and under them the risk trace: the
run curve of the model's scores (:func:`models.metrics.run_curves`) against time with the threshold,
the alarm state shaded and the first warning as the run-level metrics define it
(:func:`models.metrics.run_level`'s ``f_first``), so the picture and the reported numbers agree. The
full-frame animation stays :func:`cosim.replay.render_run`'s (``.mp4``, ``.gif``).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from sightline.core.errors import DataError
from sightline.core.tables import (
    FRAMES_FILE,
    RUNS_FILE,
    SCORE_KEY_COLUMNS,
    CamStatus,
    LidarStatus,
    read_table,
)

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from sightline.cosim.replay import RunScene

PNG_DPI = 150
FIGURE_WIDTH_IN = 16.0
SCENE_COLUMNS = 3
LEGEND_COLUMN = 0.62
"""The legend column's width, in scene columns."""
TITLE_IN = 0.75
"""Room for a panel's title (two lines, or three over a narrow panel)."""
NBSP = "\u00a0"
TITLE_CHARS_PER_IN = 11.5
"""Characters of a 10 pt title per inch of panel (where it wraps)."""
SCENE_ROW_IN = (2.2, 6.0)
"""A row of key frames is as tall as its panels need, within these bounds (inches)."""
TRACE_ROW_IN = 3.4
MAX_PNG_SIDE_PX = 2400
"""The PNG's long side at most: 16 in at 150 dpi wide, at most two rows of key frames (6 events) and
the trace (2 x 6.0 + 3.4 + the title < 16 in) tall."""

SCENE_LEGEND_TITLE = "scene"
TRACE_LEGEND_TITLE = "risk trace"
SCALE_BAR_GID = "scale_bar"
ALARM_GID = "alarm"
FIRST_WARNING_GID = "first_warning"


@dataclass(frozen=True)
class RiskTrace:
    """One run's risk over time, as the run-level metrics see it.

    Attributes:
        frame, probability: the run curve (:func:`models.metrics.run_curves`: per frame the highest
            probability over the run's tracks, prefixes of at least ``min_prefix`` frames, cut at the
            collision frame).
        track_frame, track_probability: the drawn ego's own track, every prefix.
        threshold: the decision threshold.
        first_warning_frame: :func:`models.metrics.run_level`'s ``f_first`` (-1: never warned).
    """

    frame: np.ndarray
    probability: np.ndarray
    track_frame: np.ndarray
    track_probability: np.ndarray
    threshold: float
    min_prefix: int
    first_warning_frame: int

    def alarm(self) -> np.ndarray:
        """The decision at each frame of the run curve (:func:`models.metrics.decisions`)."""
        from sightline.models.metrics import decisions

        return decisions(self.probability, self.threshold)


def read_scores(path: Path, model: str | None = None) -> pd.DataFrame:
    """The scores file ``path``: ``sightline score``'s (:data:`core.tables.SCORE_COLUMNS`) or a
    study's (with ``model`` and ``step``), ``model``'s rows where it holds several models. A missing or
    unreadable file, missing columns and an unknown or unpicked model are one-line :class:`DataError`
    (checked before anything is drawn)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"--scores {path}: not found (expected a scores.parquet of `sightline score`)")
    try:
        scores = read_table(path, (*SCORE_KEY_COLUMNS, "probability"), ("step", "model"))
    except DataError as exc:
        raise DataError(f"--scores {exc}") from None
    return _one_model(scores, path, model)


def run_scores(scores: pd.DataFrame, scene: RunScene, path: Path) -> pd.DataFrame:
    """Run ``scene``'s rows of ``scores`` (:func:`read_scores` of ``path``): ``run_id, frame, ego_id,
    target_id, probability, step``.

    Without ``step`` (the 1-based prefix length) a row's is its place in its track, ``sightline score``
    scoring every track from its first frame. Scores that do not belong to the scene's data folder
    (run ids it lacks; the run's (frame, ego, target) keys not exactly its frames) or probabilities
    outside [0, 1] are a one-line :class:`DataError`.
    """
    foreign = sorted(set(scores["run_id"].astype(int)) - set(scene.run_ids))
    if foreign:
        raise DataError(
            f"--scores {path}: run_id {foreign[0]} is not in {scene.data / RUNS_FILE}: "
            "the scores are of another data folder"
        )
    run_id = int(scene.run["run_id"])
    mine = scores[scores["run_id"] == run_id].copy()
    if mine.empty:
        raise DataError(f"--scores {path}: no scores for run_id {run_id}")
    _check_keys(mine, scene, path)
    p = mine["probability"].to_numpy(dtype=np.float64)
    bad = ~((p >= 0.0) & (p <= 1.0))
    if bad.any():
        raise DataError(
            f"--scores {path}: probability {float(p[bad][0]):g} of run_id {run_id} is not in [0, 1] "
            "(expected collision probabilities)"
        )
    mine = mine.sort_values(["ego_id", "target_id", "frame"]).reset_index(drop=True)
    if "step" not in mine.columns:
        mine["step"] = mine.groupby(["ego_id", "target_id"], sort=False).cumcount().to_numpy() + 1
    return mine[[*SCORE_KEY_COLUMNS, "probability", "step"]]


def load_run_scores(path: Path, scene: RunScene, model: str | None = None) -> pd.DataFrame:
    """:func:`run_scores` of :func:`read_scores`: run ``scene``'s rows of the scores file ``path``."""
    return run_scores(read_scores(path, model), scene, path)


def _one_model(scores: pd.DataFrame, path: Path, model: str | None) -> pd.DataFrame:
    if "model" not in scores.columns:
        if model is not None:
            raise DataError(f"--scores-model {model}: {path} holds one model's scores (no 'model' column)")
        return scores
    kinds = sorted(str(v) for v in scores["model"].unique())
    if model is None:
        if len(kinds) > 1:
            raise DataError(
                f"--scores {path}: holds the scores of several models ({', '.join(kinds)}); "
                "pick one with --scores-model"
            )
        return scores
    if model not in kinds:
        raise DataError(f"--scores-model {model}: {path} has no scores of it (models: {', '.join(kinds)})")
    return scores[scores["model"].astype(str) == model]


def _check_keys(mine: pd.DataFrame, scene: RunScene, path: Path) -> None:
    cols = ["frame", "ego_id", "target_id"]
    if mine.duplicated(cols).any():
        row = mine[mine.duplicated(cols)].iloc[0]
        raise DataError(
            f"--scores {path}: run_id {scene.run['run_id']} frame {row['frame']} "
            f"{row['ego_id']}->{row['target_id']} is scored twice"
        )
    scored = set(mine[cols].itertuples(index=False, name=None))
    recorded = set(scene.run_frames[cols].itertuples(index=False, name=None))
    if scored != recorded:
        extra, missing = sorted(scored - recorded), sorted(recorded - scored)
        f, e, t = (extra or missing)[0]
        raise DataError(
            f"--scores {path}: run_id {scene.run['run_id']}'s scores do not match "
            f"{scene.data / FRAMES_FILE} ({len(extra)} scored frames not in it, {len(missing)} frames "
            f"without a score, e.g. frame {f} {e}->{t}): the scores are of another data folder"
        )


def risk_trace(scores: pd.DataFrame, scene: RunScene, threshold: float, min_prefix: int) -> RiskTrace:
    """The :class:`RiskTrace` of ``scores`` (:func:`load_run_scores`), with the metrics' own run curve
    and first-warning rule at ``threshold`` and ``min_prefix``."""
    from sightline.models.metrics import run_curves, run_level

    run = scene.run
    runs = pd.DataFrame(
        {
            "run_id": [int(run["run_id"])],
            "collision": [bool(run["collision"])],
            "collision_frame": [int(run["collision_frame"])],
        }
    )
    curves = run_curves(scores, runs, min_prefix)
    first = -1
    if len(curves):
        first = int(run_level(curves, runs, scene.frame_dt_s, threshold)["f_first"].iloc[0])
    track = scores[(scores["ego_id"] == scene.ego)].sort_values("frame")
    return RiskTrace(
        curves["frame"].to_numpy(dtype=np.int64),
        curves["probability"].to_numpy(dtype=np.float64),
        track["frame"].to_numpy(dtype=np.int64),
        track["probability"].to_numpy(dtype=np.float64),
        float(threshold),
        int(min_prefix),
        first,
    )


@dataclass(frozen=True)
class KeyFrame:
    """A frame drawn in the figure: its ``letter`` (panel and trace mark), ``frame`` and what happens
    there (``events``)."""

    letter: str
    frame: int
    events: tuple[str, ...]


def key_events(scene: RunScene, trace: RiskTrace | None) -> list[tuple[str, int | None]]:
    """``(event, frame)`` of the moments worth a picture, ``None`` for one that never happens: the
    first frame, the ego's first camera and LiDAR sight of the target and first V2V message (when the
    frames record them), the first warning (with a trace) and the collision frame, else the frame of
    closest approach (smallest ``gt_d_m``)."""
    f = scene.frames
    frames = f["frame"].to_numpy(dtype=np.int64)

    def first(mask: np.ndarray) -> int | None:
        hit = np.flatnonzero(mask)
        return int(frames[hit[0]]) if len(hit) else None

    events: list[tuple[str, int | None]] = [("start", int(frames[0]))]
    if "cam_status" in f.columns:
        events.append(("first camera sight", first((f["cam_status"] == CamStatus.DETECTED).to_numpy())))
    if "lidar_status" in f.columns:
        events.append(("first LiDAR sight", first((f["lidar_status"] == LidarStatus.DETECTED).to_numpy())))
    if "v2v_received" in f.columns:
        events.append(("first V2V message", first(f["v2v_received"].fillna(False).to_numpy(dtype=bool))))
    if trace is not None:
        events.append(
            ("first warning", trace.first_warning_frame if trace.first_warning_frame >= 0 else None)
        )
    cf = int(scene.run["collision_frame"])
    if bool(scene.run["collision"]) and cf >= 0:
        events.append(("collision", int(frames[np.searchsorted(frames, min(cf, int(frames[-1])), "left")])))
    else:
        events.append(("closest approach", int(frames[int(np.argmin(f["gt_d_m"].to_numpy()))])))
    return events


def key_frames(events: Sequence[tuple[str, int | None]]) -> list[KeyFrame]:
    """The frames of ``events`` that happen, in time order, one :class:`KeyFrame` (lettered A, B, ...)
    per frame holding every event there."""
    by_frame: dict[int, list[str]] = {}
    for name, frame in events:
        if frame is not None:
            by_frame.setdefault(frame, []).append(name)
    return [
        KeyFrame(chr(ord("A") + n), frame, tuple(by_frame[frame])) for n, frame in enumerate(sorted(by_frame))
    ]


def scale_bar_length_m(span_m: float) -> float:
    """A round length (1, 2 or 5 times a power of ten metres) of at most a fifth of ``span_m``."""
    target = max(span_m / 5.0, 1e-6)
    power = 10.0 ** math.floor(math.log10(target))
    return max(step * power for step in (1.0, 2.0, 5.0) if step * power <= target * (1 + 1e-9))


def run_figure(scene: RunScene, trace: RiskTrace | None = None) -> Figure:
    """The figure of one run: :func:`key_frames` as bird's-eye panels (a scale bar each), their legend,
    and under them the risk trace (with ``trace``; without, the true distance between the vehicles)
    against time since the first frame, with the collision or closest approach marked."""
    from matplotlib.figure import Figure

    events = key_events(scene, trace)
    keys = key_frames(events)
    rows = math.ceil(len(keys) / SCENE_COLUMNS)
    view = scene.view
    panel_in = FIGURE_WIDTH_IN / (SCENE_COLUMNS + LEGEND_COLUMN)
    row_in = min(max(panel_in * view.height_px / view.width_px + TITLE_IN, SCENE_ROW_IN[0]), SCENE_ROW_IN[1])
    image_in = min(panel_in, (row_in - TITLE_IN) * view.width_px / view.height_px)
    fig = Figure(
        figsize=(FIGURE_WIDTH_IN, rows * row_in + TRACE_ROW_IN + 0.4), dpi=PNG_DPI, layout="constrained"
    )
    grid = fig.add_gridspec(
        rows + 1,
        SCENE_COLUMNS + 1,
        width_ratios=[1.0] * SCENE_COLUMNS + [LEGEND_COLUMN],
        height_ratios=[row_in] * rows + [TRACE_ROW_IN],
    )
    by_frame = {int(r["frame"]): r for r in scene.frames.to_dict("records")}
    drawn = [by_frame[k.frame] for k in keys]
    for n, (key, rec) in enumerate(zip(keys, drawn, strict=True)):
        _scene_panel(fig.add_subplot(grid[n // SCENE_COLUMNS, n % SCENE_COLUMNS]), scene, key, rec, image_in)
    legend_ax = fig.add_subplot(grid[:rows, SCENE_COLUMNS])
    legend_ax.set_axis_off()
    legend_ax.legend(
        handles=_scene_handles(scene, drawn), title=SCENE_LEGEND_TITLE, loc="upper left", frameon=False
    )
    trace_ax = fig.add_subplot(grid[rows, :SCENE_COLUMNS])
    _trace_panel(trace_ax, scene, trace, keys)
    trace_legend = fig.add_subplot(grid[rows, SCENE_COLUMNS])
    trace_legend.set_axis_off()
    handles, labels = trace_ax.get_legend_handles_labels()
    trace_legend.legend(handles, labels, title=TRACE_LEGEND_TITLE, loc="upper left", frameon=False)
    run = scene.run
    what = ", ".join(str(run[c]) for c in ("kind", "encounter") if c in run and pd.notna(run[c]))
    never = [name for name, frame in events if frame is None]
    title = (
        f"{scene.data.name}: run {run['run_id']}"
        + (f" ({what})" if what else "")
        + f", seen from {scene.ego}"
    )
    if never:
        title += "; never: " + ", ".join(never)
    fig.suptitle(title, fontsize=13)
    return fig


def _time_s(frame: Any, scene: RunScene) -> float:
    return float(frame) * scene.frame_dt_s


def _scene_panel(ax: Axes, scene: RunScene, key: KeyFrame, rec: Mapping[Any, Any], width_in: float) -> None:
    """One key frame drawn in ``ax`` (``width_in`` wide: its title is wrapped to it), with a scale bar."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    from sightline.cosim.replay import draw_run_frame

    image = draw_run_frame(scene, rec, title="")
    ax.imshow(image[..., ::-1], extent=scene.view.extent_m, origin="upper", interpolation="antialiased")
    ax.set_xticks([])
    ax.set_yticks([])
    mode = str(rec.get("mode", "")) or "-"
    parts = (
        f"t = {_time_s(key.frame, scene):.2f} s:",
        f"frame {key.frame},",
        f"distance {float(rec['gt_d_m']):.2f} m,",
        f"mode {mode}",
    )
    keep = [part.replace(" ", NBSP) for part in parts]  # wrapped between quantities, not inside one
    title = f"{key.letter}  {keep[0]} {', '.join(key.events)}; {' '.join(keep[1:])}"
    ax.set_title(
        textwrap.fill(title, width=max(int(width_in * TITLE_CHARS_PER_IN), 20)), fontsize=10, loc="left"
    )
    x0, x1, y0, y1 = scene.view.extent_m
    length = scale_bar_length_m(x1 - x0)
    bar = AnchoredSizeBar(
        ax.transData,
        length,
        f"{length:g} m",
        "lower left",
        pad=0.5,
        borderpad=0.6,
        sep=4,
        frameon=True,
        size_vertical=(y1 - y0) / 120.0,
    )
    bar.set_gid(SCALE_BAR_GID)
    ax.add_artist(bar)


def _scene_handles(scene: RunScene, drawn: Sequence[Mapping[Any, Any]]) -> list[Artist]:
    """Legend handles of what the panels draw, in :mod:`sensors.render`'s colours."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from sightline.core.tables import Mode
    from sightline.sensors.render import (
        BACKGROUND_COLOUR,
        BUILDING_COLOUR,
        FOV_ALPHA,
        FOV_COLOUR,
        LIDAR_COLOUR,
        LIDAR_RANGE_COLOUR,
        MODE_COLOURS,
        ROAD_COLOUR,
        STATIC_COLOUR,
        V2V_EQUIPPED_COLOUR,
        VEHICLE_COLOURS,
        rgb,
    )

    target = str(scene.frames["target_id"].iloc[0])
    fov = tuple(
        round(FOV_ALPHA * c + (1 - FOV_ALPHA) * b) for c, b in zip(FOV_COLOUR, BACKGROUND_COLOUR, strict=True)
    )
    lidar = scene.config.sensors.lidar
    handles: list[Artist] = [
        Patch(color=rgb(VEHICLE_COLOURS[0]), label=f"ego {scene.ego} (its sensors drawn)"),
        Patch(color=rgb(VEHICLE_COLOURS[1]), label=f"other vehicle {target}"),
        Line2D([], [], color=rgb(ROAD_COLOUR), lw=6, label="road (lane, centre line white)"),
    ]
    if len(scene.footprints.polygons):
        handles.append(Patch(color=rgb(BUILDING_COLOUR), label="building"))
    if scene.static:
        handles.append(Patch(color=rgb(STATIC_COLOUR), label="parked / waiting vehicle"))
    if scene.config.sensors.cameras:
        handles.append(
            Patch(color=rgb((int(fov[0]), int(fov[1]), int(fov[2]))), label="camera field of view")
        )
    handles.append(
        Line2D(
            [], [], ls="", marker="o", ms=3, color=rgb(LIDAR_COLOUR), label="LiDAR hits (noise-free re-scan)"
        )
    )
    handles.append(
        Line2D(
            [],
            [],
            ls="",
            marker="o",
            ms=12,
            mfc="none",
            color=rgb(LIDAR_RANGE_COLOUR),
            label=f"LiDAR range ({lidar.max_range_m:g} m)",
        )
    )
    received = [bool(r.get("v2v_received", False)) for r in drawn]
    equipped = [bool(r.get("v2v_equipped", False)) for r in drawn]
    if any(received):
        handles.append(Line2D([], [], color=rgb(MODE_COLOURS[Mode.COOP]), lw=2, label="V2V message received"))
    if any(e and not r for e, r in zip(equipped, received, strict=True)):
        handles.append(
            Line2D(
                [], [], color=rgb(V2V_EQUIPPED_COLOUR), ls="--", label="V2V equipped, no message this frame"
            )
        )
    return handles


def _trace_panel(ax: Axes, scene: RunScene, trace: RiskTrace | None, keys: Sequence[KeyFrame]) -> None:
    dt = scene.frame_dt_s
    frames = scene.frames["frame"].to_numpy(dtype=np.int64)
    if trace is not None:
        _risk(ax, trace, dt)
    else:
        ax.plot(frames * dt, scene.frames["gt_d_m"].to_numpy(), color="black", label="true distance")
        ax.set_ylabel("distance between the vehicles (m)")
        ax.set_title("no --scores given: the true distance (pass --scores for the model's risk)", fontsize=10)
    cf = int(scene.run["collision_frame"])
    if bool(scene.run["collision"]) and cf >= 0:
        ax.axvline(cf * dt, color="crimson", lw=2, label=f"collision (t = {cf * dt:.2f} s)")
    else:
        closest = next(k for k in keys if "closest approach" in k.events)
        ax.axvline(closest.frame * dt, color="crimson", lw=1.5, ls=":", label="closest approach")
    for key in keys:
        ax.axvline(key.frame * dt, color="0.45", lw=0.6, ls=(0, (1, 3)))
        ax.text(
            key.frame * dt, 1.01, key.letter, transform=ax.get_xaxis_transform(), ha="center", va="bottom"
        )
    ax.set_xlim(0.0, (int(frames[-1]) + 1) * dt)
    ax.set_xlabel("time since the run's first frame (s)")
    ax.grid(alpha=0.3)


def _risk(ax: Axes, trace: RiskTrace, dt: float) -> None:
    ax.plot(
        trace.track_frame * dt,
        trace.track_probability,
        drawstyle="steps-post",
        color="tab:blue",
        lw=0.9,
        alpha=0.6,
        label="ego's track, every prefix",
    )
    ax.plot(
        trace.frame * dt,
        trace.probability,
        drawstyle="steps-post",
        color="black",
        lw=1.8,
        label=f"run risk: max over tracks, prefixes >= {trace.min_prefix} frames",
    )
    ax.axhline(trace.threshold, color="darkorange", ls="--", lw=1.2, label=f"threshold {trace.threshold:g}")
    for n, (a, b) in enumerate(_spans(trace.frame, trace.alarm())):
        span = ax.axvspan(
            a * dt,
            (b + 1) * dt,
            color="red",
            alpha=0.15,
            lw=0,
            label="alarm (risk >= threshold)" if n == 0 else None,
        )
        span.set_gid(ALARM_GID)
    if trace.first_warning_frame >= 0:
        t = trace.first_warning_frame * dt
        line = ax.axvline(t, color="tab:purple", lw=1.8, label=f"first warning (t = {t:.2f} s)")
        line.set_gid(FIRST_WARNING_GID)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("collision probability")


def _spans(frames: np.ndarray, on: np.ndarray) -> list[tuple[int, int]]:
    """``(first, last)`` frame of each run of consecutive frames where ``on`` holds."""
    spans: list[tuple[int, int]] = []
    for f, o in zip(frames.tolist(), on.tolist(), strict=True):
        if not o:
            continue
        if spans and spans[-1][1] == f - 1:
            spans[-1] = (spans[-1][0], f)
        else:
            spans.append((f, f))
    return spans


def write_run_png(fig: Figure, out: Path) -> Path:
    """Save ``fig`` to ``out`` as PNG at :data:`PNG_DPI` (through :func:`core.writing.atomic_path`)."""
    from sightline.core.writing import atomic_path

    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=PNG_DPI)
    return Path(out)
