"""Replaying a recorded run from its data folder: the folder's simulate config and network, the
:class:`~sensors.snapshot.Snapshot` of each recorded frame, and the bird's-eye view of a run
(:class:`RunScene`, :func:`draw_run_frame`, :func:`render_run`: ``sightline render``) with the LiDAR
re-cast on those snapshots.

The folder is read by :func:`core.tables.open_data_folder` (the one reader); the drawing itself is
:mod:`sensors.render`'s.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
from pydantic import ValidationError

from sightline.core.config import format_validation_error
from sightline.core.tables import GT_BASE_COLUMNS, META_FILE, RUNS_FILE, DataFolderFiles, open_data_folder
from sightline.cosim.config import SimulateConfig, VehicleConfig
from sightline.cosim.errors import DataError
from sightline.cosim.networks import NetworkSource, resolve_network
from sightline.cosim.parked import StaticVehicle
from sightline.sensors.snapshot import Snapshot

if TYPE_CHECKING:
    from sightline.sensors.geometry import FloatArray, Footprints
    from sightline.sensors.render import Image, View


@dataclass(frozen=True)
class Recording:
    """A data folder with what replaying it needs: its tables and ``meta.json`` (``files``), the
    validated simulate config and the network source it was simulated on."""

    files: DataFolderFiles
    config: SimulateConfig
    source: NetworkSource


def open_recording(
    data: Path, runs_required: Sequence[str] = ("run_id",), frames_required: Sequence[str] = GT_BASE_COLUMNS
) -> Recording:
    """Read the data folder ``data`` (every column; the ``*_required`` ones must be there) and resolve
    its config and network from ``meta.json``. Problems are one-line :class:`DataError` naming the file."""
    files = open_data_folder(data, runs_required, frames_required)
    meta_file = Path(data) / META_FILE
    try:
        config = SimulateConfig.model_validate(files.meta.config)
    except ValidationError as exc:
        raise DataError(format_validation_error(exc, f"{meta_file}: config")) from None
    return Recording(files, config, resolve_network(files.meta.network_folder or files.meta.network))


def frame_snapshot(
    rec: Mapping[Any, Any], vehicle: VehicleConfig, static: Sequence[StaticVehicle] = ()
) -> Snapshot:
    """The :class:`Snapshot` (ego, target, then the run's ``static`` parked and waiting vehicles, which
    only hide) of one ``frames.parquet`` row."""
    return Snapshot.build(
        float(rec["time_s"]),
        [str(rec["ego_id"]), str(rec["target_id"]), *(v.id for v in static)],
        [rec["ego_x_m"], rec["tgt_x_m"], *(v.x_m for v in static)],
        [rec["ego_y_m"], rec["tgt_y_m"], *(v.y_m for v in static)],
        [rec["ego_heading_rad"], rec["tgt_heading_rad"], *(v.heading_rad for v in static)],
        [rec["ego_speed_mps"], rec["tgt_speed_mps"], *(0.0 for _ in static)],
        [vehicle.length_m] * 2 + [v.length_m for v in static],
        [vehicle.width_m] * 2 + [v.width_m for v in static],
        [vehicle.height_m] * 2 + [v.height_m for v in static],
        n_tracked=2,
    )


def run_static(recording: Recording, run: Mapping[Any, Any], data: Path) -> tuple[StaticVehicle, ...]:
    """The parked and waiting vehicles of a recorded run, drawn again from its seed
    (:func:`cosim.runner.plan_scene`; none unless the folder's ``scenario.parked`` is on); a count that
    differs from the run row's is a one-line :class:`DataError` (the folder's config does not make it)."""
    config = recording.config
    if not config.scenario.parked.active:
        return ()
    from sightline.cosim.runner import SimContext, plan_scene
    from sightline.cosim.streams import run_generators

    seed, run_id = int(run["seed"]), int(run["run_id"])
    static = plan_scene(
        SimContext.create(recording.source, config, seed), run_generators(seed, run_id)
    ).static
    want = [run.get(c) for c in ("parked_vehicles", "waiting_vehicles")]
    got = [sum(v.parking for v in static), sum(not v.parking for v in static)]
    if any(w is not None and w == w and int(w) != g for w, g in zip(want, got, strict=True)):
        raise DataError(
            f"{Path(data) / RUNS_FILE}: run_id {run_id} had {want[0]} parked and {want[1]} waiting vehicles, "
            f"its config and seed give {got[0]} and {got[1]}"
        )
    return static


RENDER_RUNS_REQUIRED = ("run_id", "collision", "collision_frame", "status")
"""``runs.parquet`` columns a replayed run's scene reads (every simulate run row has them)."""


VIEW_MAX_ASPECT = 2.0
"""A replayed run's window is at most twice as long as it is wide (either way)."""


@dataclass(frozen=True, eq=False)
class RunScene:
    """What drawing one run of the data folder ``data`` needs: its ``runs.parquet`` row (``run``), the
    drawn ego's frames (``frames``: its ``frames.parquet`` rows in frame order) and every (ego, target)
    pair's (``run_frames``), the folder's ``run_ids``, the fixed world window (``view``, a
    :class:`sensors.render.View` over both vehicles' tracks), the network's ``lanes`` and the
    ``footprints`` of its buildings (none when the run had no occlusion), the simulate ``config`` and
    the folder's ``frame_dt_s``."""

    run: Mapping[Any, Any]
    ego: str
    frames: pd.DataFrame
    run_frames: pd.DataFrame
    run_ids: tuple[int, ...]
    view: View
    lanes: Sequence[tuple[FloatArray, float]]
    footprints: Footprints
    config: SimulateConfig
    frame_dt_s: float
    data: Path
    static: tuple[StaticVehicle, ...] = ()
    """The run's parked and waiting vehicles (:func:`run_static`; none without occlusion)."""


def _id_list(ids: Iterable[Any]) -> str:
    """``0..5`` for consecutive ids, else the first few."""
    values = sorted(int(v) for v in ids)
    if not values:
        return "none"
    if values == list(range(values[0], values[-1] + 1)) and len(values) > 2:
        return f"{values[0]}..{values[-1]}"
    head = ", ".join(str(v) for v in values[:8])
    return head + (", ..." if len(values) > 8 else "")


def open_run_scene(data: Path, run_id: int, ego: str = "v0", width_px: int = 800) -> RunScene:
    """The :class:`RunScene` of run ``run_id`` seen from vehicle ``ego``. A run id the folder lacks, a
    failed run and an ego without frames are one-line :class:`DataError` naming the file."""
    import numpy as np

    from sightline.core.tables import FRAMES_FILE
    from sightline.cosim.networks import load_network
    from sightline.sensors.geometry import Footprints
    from sightline.sensors.render import View

    recording = open_recording(data, RENDER_RUNS_REQUIRED)
    runs, frames = recording.files.runs, recording.files.frames
    row = runs[runs["run_id"] == run_id]
    if row.empty:
        held = _id_list(runs["run_id"])
        raise DataError(f"{Path(data) / RUNS_FILE}: no run_id {run_id} (the folder holds run_id {held})")
    run = row.iloc[0].to_dict()
    of_run = frames[frames["run_id"] == run_id]
    if of_run.empty:
        why = f"it failed ({run['status']})" if str(run["status"]) != "ok" else "it has no frames"
        raise DataError(f"{Path(data) / FRAMES_FILE}: run_id {run_id} cannot be drawn: {why}")
    mine = of_run[of_run["ego_id"] == ego].sort_values("frame").reset_index(drop=True)
    if mine.empty:
        egos = ", ".join(sorted(str(v) for v in of_run["ego_id"].unique()))
        raise DataError(
            f"{Path(data) / FRAMES_FILE}: run_id {run_id} has no frames with --ego {ego} (egos: {egos})"
        )
    config = recording.config
    network = load_network(recording.source)
    footprints = network.footprints if config.occlusion.enabled else Footprints()
    track = np.vstack([mine[["ego_x_m", "ego_y_m"]].to_numpy(), mine[["tgt_x_m", "tgt_y_m"]].to_numpy()])
    view = View.fit(track, width_px=width_px, margin_m=2.0, max_aspect=VIEW_MAX_ASPECT)
    return RunScene(
        run,
        ego,
        mine,
        of_run.reset_index(drop=True),
        tuple(int(v) for v in runs["run_id"]),
        view,
        network.lane_polylines(),
        footprints,
        config,
        recording.files.frame_dt_s,
        Path(data),
        run_static(recording, run, Path(data)) if config.occlusion.enabled else (),
    )


def draw_run_frame(scene: RunScene, rec: Mapping[Any, Any], title: str | None = None) -> Image:
    """The bird's-eye image of one of ``scene.frames``' rows: vehicles from the row, LiDAR hits
    recomputed noise-free on its snapshot (:func:`sensors.pipeline.scan_world`), the ego's cameras'
    FOV and LiDAR range, the V2V link and the fusion mode. ``title`` (default: run, frame, time and
    distance) and the fusion mode are drawn top left; "" draws no label."""
    from sightline.sensors.pipeline import scan_world
    from sightline.sensors.render import LinkState, Overlay, draw_frame

    config = scene.config
    snap = frame_snapshot(rec, config.scenario.vehicle, scene.static)
    hits, _ = scan_world(config.sensors, snap, str(rec["ego_id"]), scene.footprints)
    mode = (str(rec.get("mode", "")) or None) if title != "" else None
    links = [
        LinkState(
            str(rec["ego_id"]),
            str(rec["target_id"]),
            bool(rec.get("v2v_equipped", False)),
            bool(rec.get("v2v_received", False)),
        )
    ]
    if title is None:
        title = (
            f"run {scene.run['run_id']} frame {rec['frame']} t={rec['time_s']:.2f}s d={rec['gt_d_m']:.2f}m"
        )
    overlay = Overlay(
        config.sensors.cameras, str(rec["ego_id"]), hits, links, mode, title, lidar=config.sensors.lidar
    )
    return draw_frame(scene.view, scene.lanes, scene.footprints, snap, overlay)


def render_run(data: Path, run_id: int, out: Path, ego: str = "v0", width_px: int = 800) -> Path:
    """Redraw every frame of run ``run_id`` of data folder ``data`` into a video (``.mp4``, ``.gif``,
    at the folder's frame rate) or a ``.png`` contact sheet of all frames; LiDAR hits are recomputed
    noise-free (:func:`draw_run_frame`).

    Vehicle states come from ``frames.parquet``; the network, buildings, sensor config and the frame
    period (the video's frame rate) from the folder's ``meta.json``, so the picture shows what the
    sensors could see at each frame.
    """
    from sightline.sensors.render import write_frames

    scene = open_run_scene(data, run_id, ego, width_px)
    images = [draw_run_frame(scene, rec) for rec in scene.frames.to_dict("records")]
    return write_frames(out, images, fps=1.0 / scene.frame_dt_s)
