"""Replaying a recorded run from its data folder: the folder's simulate config and network, the
:class:`~sensors.snapshot.Snapshot` of each recorded frame, and the bird's-eye view of a run
(``sightline render``) with the LiDAR re-cast on those snapshots.

The folder is read by :func:`core.tables.open_data_folder` (the one reader); the drawing itself is
:mod:`sensors.render`'s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from sightline.core.config import format_validation_error
from sightline.core.tables import GT_BASE_COLUMNS, META_FILE, DataFolderFiles, open_data_folder
from sightline.cosim.config import SimulateConfig, VehicleConfig
from sightline.cosim.errors import DataError
from sightline.cosim.networks import NetworkSource, resolve_network
from sightline.sensors.snapshot import Snapshot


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


def frame_snapshot(rec: Mapping[Any, Any], vehicle: VehicleConfig) -> Snapshot:
    """The two-vehicle :class:`Snapshot` (ego, target) of one ``frames.parquet`` row."""
    return Snapshot.build(
        float(rec["time_s"]),
        [str(rec["ego_id"]), str(rec["target_id"])],
        [rec["ego_x_m"], rec["tgt_x_m"]],
        [rec["ego_y_m"], rec["tgt_y_m"]],
        [rec["ego_heading_rad"], rec["tgt_heading_rad"]],
        [rec["ego_speed_mps"], rec["tgt_speed_mps"]],
        [vehicle.length_m] * 2,
        [vehicle.width_m] * 2,
        [vehicle.height_m] * 2,
    )


def render_run(data: Path, run_id: int, out: Path, ego: str = "v0", width_px: int = 800) -> Path:
    """Redraw run ``run_id`` of data folder ``data`` from its frames; LiDAR hits are recomputed noise-free.

    Vehicle states come from ``frames.parquet``; the network, buildings, sensor config and the frame
    period (the video's frame rate) from the folder's ``meta.json``, so the picture shows what the
    sensors could see at each frame.
    """
    import numpy as np

    from sightline.cosim.networks import load_network
    from sightline.sensors.geometry import Footprints
    from sightline.sensors.pipeline import scan_world
    from sightline.sensors.render import LinkState, Overlay, View, draw_frame, write_frames

    recording = open_recording(data)
    config = recording.config
    frames = recording.files.frames
    frames = frames[(frames["run_id"] == run_id) & (frames["ego_id"] == ego)]
    if frames.empty:
        raise DataError(f"{Path(data) / 'frames.parquet'}: no frames for run_id {run_id} with ego {ego}")
    network = load_network(recording.source)
    footprints = network.footprints if config.occlusion.enabled else Footprints()
    lanes = network.lane_polylines()
    track = (
        frames[["ego_x_m", "ego_y_m"]].to_numpy().tolist()
        + frames[["tgt_x_m", "tgt_y_m"]].to_numpy().tolist()
    )
    view = View.fit(np.array(track), width_px=width_px, margin_m=2.0)
    vehicle = config.scenario.vehicle
    images = []
    for rec in frames.sort_values("frame").to_dict("records"):
        snap = frame_snapshot(rec, vehicle)
        hits, _ = scan_world(config.sensors, snap, str(rec["ego_id"]), footprints)
        mode = str(rec.get("mode", "")) or None
        links = [
            LinkState(
                str(rec["ego_id"]),
                str(rec["target_id"]),
                bool(rec.get("v2v_equipped", False)),
                bool(rec.get("v2v_received", False)),
            )
        ]
        title = f"run {run_id} frame {rec['frame']} t={rec['time_s']:.2f}s d={rec['gt_d_m']:.2f}m"
        images.append(
            draw_frame(
                view,
                lanes,
                footprints,
                snap,
                Overlay(config.sensors.cameras, str(rec["ego_id"]), hits, links, mode, title),
            )
        )
    return write_frames(out, images, fps=1.0 / recording.files.frame_dt_s)
