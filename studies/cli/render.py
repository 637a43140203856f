"""`sightline render`: one simulated run, as a figure of key frames and its risk trace
(:func:`studies.run_figure.run_figure`, ``.png``) or as every frame animated
(:func:`cosim.replay.render_run`, ``.mp4`` / ``.gif``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sightline.models.config import DataConfig, EvalConfig

DEFAULT_THRESHOLD = float(EvalConfig.model_fields["threshold"].default)
DEFAULT_MIN_PREFIX = int(DataConfig.model_fields["min_prefix"].default)


def render_cmd(
    data: Annotated[Path, typer.Argument(help="Folder written by `sightline simulate`.")],
    run_id: Annotated[int, typer.Option("--run-id", help="Run to draw.")],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            help=".png, 2400 px wide: key frames (start, first camera/LiDAR sight, first V2V message, "
            "first warning, collision or closest approach) with a legend and scale bar, over the risk trace; "
            ".mp4 or .gif: every frame animated.",
        ),
    ],
    ego: Annotated[str, typer.Option("--ego", help="Vehicle whose sensors are drawn.")] = "v0",
    scores: Annotated[
        Path | None,
        typer.Option("--scores", help="scores.parquet of `sightline score` on DATA: the .png's risk trace."),
    ] = None,
    scores_model: Annotated[
        str | None,
        typer.Option("--scores-model", help="Model whose rows to draw, where --scores holds several."),
    ] = None,
    threshold: Annotated[
        float,
        typer.Option(
            "--threshold", min=0.0, max=1.0, help="Decision threshold (the model's eval.threshold)."
        ),
    ] = DEFAULT_THRESHOLD,
    min_prefix: Annotated[
        int,
        typer.Option(
            "--min-prefix", min=1, help="Shortest prefix that may warn (the model's data.min_prefix)."
        ),
    ] = DEFAULT_MIN_PREFIX,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --out file.")] = False,
) -> None:
    """Draw one run: a .png of its key frames (roads, buildings, vehicles, camera FOV, LiDAR hits and
    range, V2V link; legend, scale bar in metres) over its risk trace (with --scores: the run's collision
    probability, threshold, alarm state and first warning as the metrics count them; without: the true
    distance), or every frame as an .mp4/.gif."""
    from sightline.core.outputs import OutputError, check_output_file
    from sightline.sensors.errors import RenderError
    from sightline.sensors.render import WRITERS

    check_output_file(out, force)
    suffix = out.suffix.lower()
    if suffix not in WRITERS:
        raise OutputError(f"--out {out}: unknown format {suffix or '(none)'!r} (expected .png, .mp4 or .gif)")
    if suffix != ".png" and (scores is not None or scores_model is not None):
        raise RenderError(f"--scores: drawn in a .png only (--out {out} is the every-frame animation)")
    if scores is None and scores_model is not None:
        raise RenderError("--scores-model: needs --scores")
    if suffix != ".png":
        from sightline.cosim.replay import render_run

        typer.echo(f"wrote {render_run(data, run_id, out, ego)}")
        return
    from sightline.cosim.replay import open_run_scene
    from sightline.studies.run_figure import read_scores, risk_trace, run_figure, run_scores, write_run_png

    table = read_scores(scores, scores_model) if scores is not None else None
    scene = open_run_scene(data, run_id, ego)
    trace = None
    if scores is not None and table is not None:
        trace = risk_trace(run_scores(table, scene, scores), scene, threshold, min_prefix)
    typer.echo(f"wrote {write_run_png(run_figure(scene, trace), out)}")


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add `render`."""
    app.command("render")(render_cmd)
