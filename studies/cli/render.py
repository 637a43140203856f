"""`sightline render`: bird's-eye view of one simulated run (roads, buildings, FOV, LiDAR, V2V, mode)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def render_run(data: Path, run_id: int, out: Path, ego: str = "v0", width_px: int = 800) -> Path:
    """Redraw run ``run_id`` of data folder ``data`` from its frames; LiDAR hits are recomputed noise-free.

    Vehicle states come from ``frames.parquet``; the network, buildings and sensor config from the
    folder's ``meta.json``, so the picture shows what the sensors could see at each frame.
    """
    import numpy as np

    from cosim.config import SimulateConfig
    from cosim.errors import DataError
    from cosim.networks import load_network, resolve_network
    from cosim.storage import read_table
    from sensors.geometry import Footprints
    from sensors.pipeline import scan_world
    from sensors.render import LinkState, View, draw_frame, write_frames
    from sensors.snapshot import Snapshot

    meta_file = data / "meta.json"
    if not meta_file.is_file():
        raise DataError(f"{meta_file}: not found (expected a folder written by `sightline simulate`)")
    meta = json.loads(meta_file.read_text())
    config = SimulateConfig.model_validate(meta["config"])
    frames = read_table(data, "frames", ["run_id", "frame", "ego_id", "target_id", "ego_x_m", "tgt_x_m"])
    frames = frames[(frames["run_id"] == run_id) & (frames["ego_id"] == ego)]
    if frames.empty:
        raise DataError(f"{data / 'frames.parquet'}: no frames for run_id {run_id} with ego {ego}")
    network = load_network(resolve_network(meta.get("network_folder") or meta["network"]))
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
        snap = Snapshot.build(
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
                config.sensors.camera,
                str(rec["ego_id"]),
                hits,
                links,
                mode,
                title,
            )
        )
    return write_frames(out, images, fps=1.0 / float(meta.get("frame_dt_s", 0.135)))


def render_cmd(
    data: Annotated[Path, typer.Argument(help="Folder written by `sightline simulate`.")],
    run_id: Annotated[int, typer.Option("--run-id", help="Run to draw.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output .mp4, .gif or .png (contact sheet).")],
    ego: Annotated[str, typer.Option("--ego", help="Vehicle whose sensors are drawn.")] = "v0",
) -> None:
    """Bird's-eye view of a run: roads, buildings, vehicles, camera FOV, LiDAR hits, V2V link and mode."""
    path = render_run(data, run_id, out, ego)
    typer.echo(f"wrote {path}")


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add `render`."""
    app.command("render")(render_cmd)
