"""`sightline render`: bird's-eye view of one simulated run (roads, buildings, FOV, LiDAR, V2V, mode);
the work is :func:`cosim.replay.render_run`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def render_cmd(
    data: Annotated[Path, typer.Argument(help="Folder written by `sightline simulate`.")],
    run_id: Annotated[int, typer.Option("--run-id", help="Run to draw.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output .mp4, .gif or .png (contact sheet).")],
    ego: Annotated[str, typer.Option("--ego", help="Vehicle whose sensors are drawn.")] = "v0",
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --out file.")] = False,
) -> None:
    """Bird's-eye view of a run: roads, buildings, vehicles, camera FOV, LiDAR hits, V2V link and mode."""
    from sightline.core.outputs import check_output_file
    from sightline.cosim.replay import render_run

    check_output_file(out, force)
    path = render_run(data, run_id, out, ego)
    typer.echo(f"wrote {path}")


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add `render`."""
    app.command("render")(render_cmd)
