"""`sightline` commands: models (registered by :mod:`studies.cli`).

``train`` (k-fold table, then the final model folder), ``evaluate``, ``score`` and ``bench scoring``;
thin wrappers over :mod:`models`. Heavy imports (torch, sklearn) happen inside the commands.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from sightline.core.outputs import check_output_dir, check_output_file
from sightline.core.writing import atomic_path, atomic_write_text


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return "-" if math.isnan(value) else f"{value:.3f}"
    return str(value)


def _print_table(title: str, frame: Any) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for col in frame.columns:
        table.add_column(str(col), justify="left" if col == "metric" else "right")
    for row in frame.itertuples(index=False):
        table.add_row(*(_fmt(v) for v in row))
    Console(width=max(120, 16 * len(frame.columns))).print(table)


def _write_json(path: Path, data: Any) -> None:
    atomic_write_text(
        path, json.dumps(data, indent=2, default=lambda v: v.item() if hasattr(v, "item") else str(v)) + "\n"
    )


def train(
    data: Annotated[Path, typer.Option("--data", help="Data folder with runs.parquet and frames.parquet.")],
    out: Annotated[Path, typer.Option("--out", help="Model folder to write.")],
    model: Annotated[str, typer.Option("--model", help="lstm | gru | tcn | ttc")] = "lstm",
    folds: Annotated[int, typer.Option("--folds", help="Cross-validation folds (grouped by run).")] = 5,
    sets: Annotated[
        list[str] | None, typer.Option("--set", help="Override a config key: a.b=value (YAML).")
    ] = None,
    label_flip: Annotated[
        float | None,
        typer.Option("--label-flip", help="Fraction of collision training sequences relabelled."),
    ] = None,
    seed: Annotated[
        int | None, typer.Option("--seed", min=0, max=2**63 - 1, help="Seed for folds, init and shuffling.")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing model folder.")] = False,
) -> None:
    """Cross-validate a model (prints the fold table like the paper's Table I), then train it on all
    data and save the model folder (with the k-fold files: cv_table.csv, cv_folds.csv, cv_per_run.csv,
    cv.json, cv_reliability.csv, cv_tta_fa.csv)."""
    check_output_dir(out, force)
    from sightline.models.artifact import save_model_folder, train_validated
    from sightline.models.config import build_config
    from sightline.models.tables import load_data_folder, sumo_version

    base: dict[str, Any] = {"model": {"name": model}, "eval": {"folds": folds}}
    if label_flip is not None:
        base["train"] = {"label_flip": label_flip}
    if seed is not None:
        base.setdefault("train", {})["seed"] = seed
    cfg = build_config(base, sets)
    folder = load_data_folder(data)
    typer.echo(f"{cfg.model.name}: {len(folder.runs)} runs, {int(folder.runs['collision'].sum())} collisions")
    final, cv = train_validated(folder, cfg, cfg.eval.folds, progress=typer.echo)
    assert cv is not None  # folds were given
    _print_table(f"{cfg.eval.folds}-fold validation: {cfg.model.name}", cv.table)
    final.versions["sumo"] = sumo_version(folder)
    save_model_folder(final, cv, out)
    typer.echo(f"model saved to {out}")


def evaluate(
    model: Annotated[Path, typer.Option("--model", help="Model folder from `sightline train`.")],
    data: Annotated[Path, typer.Option("--data", help="Data folder to evaluate on (e.g. occluded runs).")],
    reference: Annotated[
        Path | None, typer.Option("--reference", help="Twin data folder without buildings.")
    ] = None,
    v2v: Annotated[Path | None, typer.Option("--v2v", help="Twin data folder: occluded with V2V.")] = None,
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Also write the figures to this JSON file.")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --json file.")] = False,
) -> None:
    """Prefix- and run-level metrics of a trained model; with --reference the warning time lost
    (WTL = TTA(reference) - TTA(data)), with --v2v also the time recovered by V2V."""
    import pandas as pd

    if json_out is not None:
        check_output_file(json_out, force, "--json")
    from sightline.models.artifact import load_model
    from sightline.models.evaluation import evaluate_model
    from sightline.models.tables import load_data_folder

    tm = load_model(model)
    ref = load_data_folder(reference) if reference is not None else None
    vv = load_data_folder(v2v) if v2v is not None else None
    if vv is not None and ref is None:
        from sightline.models.errors import ModelsError

        raise ModelsError("--v2v needs --reference (the twin runs without buildings)")
    result = evaluate_model(tm, load_data_folder(data), ref, vv)
    metrics = result["metrics"]
    _print_table(
        f"evaluation: {data}", pd.DataFrame({"metric": list(metrics), "value": list(metrics.values())})
    )
    if result["wtl"] is not None:
        s = result["wtl_summary"]
        _print_table("warning time lost (s)", pd.DataFrame({"metric": list(s), "value": list(s.values())}))
    if json_out is not None:
        _write_json(json_out, {"metrics": metrics, "wtl": result["wtl_summary"]})


def score(
    model: Annotated[Path, typer.Option("--model", help="Model folder from `sightline train`.")],
    data: Annotated[Path, typer.Option("--data", help="Data folder to score.")],
    out: Annotated[Path, typer.Option("--out", help="Output scores.parquet.")],
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --out file.")] = False,
) -> None:
    """Collision probability at every frame of every (run, ego, target) track: writes
    run_id, frame, ego_id, target_id, probability, mode."""
    check_output_file(out, force)
    from sightline.models.artifact import load_model
    from sightline.models.scoring import score_frames
    from sightline.models.tables import load_data_folder

    scores = score_frames(load_model(model), load_data_folder(data))
    with atomic_path(out) as tmp:
        scores.to_parquet(tmp, index=False)
    typer.echo(f"{len(scores)} scores written to {out}")


def bench_scoring_cmd(
    model: Annotated[
        str, typer.Option("--model", help="lstm | gru | tcn | ttc (untrained weights).")
    ] = "lstm",
    tracks: Annotated[int, typer.Option("--tracks", help="Live tracks for the pair-steps figure.")] = 1024,
    frames: Annotated[int, typer.Option("--frames", help="Frames per track (T).")] = 100,
    prefix_tracks: Annotated[
        int, typer.Option("--prefix-tracks", help="Tracks for streaming vs re-run.")
    ] = 64,
    threads: Annotated[int, typer.Option("--threads", help="torch CPU threads.")] = 1,
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Save the figures to this JSON file.")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --json file.")] = False,
) -> None:
    """Streaming scorer vs re-running every prefix at T frames, and pair-steps per second (printed)."""
    if json_out is not None:
        check_output_file(json_out, force, "--json")
    import torch

    from sightline.models.bench import bench_scoring

    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        r = bench_scoring(model, n_tracks=tracks, n_frames=frames, prefix_tracks=prefix_tracks)
    finally:
        torch.set_num_threads(previous)
    typer.echo(f"model {r['model']}, torch threads {r['torch_threads']}, T = {frames} frames")
    typer.echo(f"streaming, {prefix_tracks} tracks:            {r['streaming_s'] * 1e3:9.1f} ms")
    typer.echo(f"re-run every prefix (net only):     {r['rerun_s'] * 1e3:9.1f} ms")
    typer.echo(f"re-run every prefix (full scorer):  {r['rerun_scorer_s'] * 1e3:9.1f} ms")
    typer.echo(f"max |streaming - re-run|:           {r['max_abs_diff']:.2e}")
    typer.echo(
        f"batched over {tracks} tracks:          {r['pair_steps_per_s']:,.0f} pair-steps/s (target 1e6)"
    )
    typer.echo(
        f"ratio: streaming is {r['speedup']:.1f}x faster than re-running the net on every prefix, "
        f"{r['speedup_scorer']:.1f}x than re-running the full scorer (target 50x)"
    )
    if json_out is not None:
        _write_json(json_out, r)


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add this module's commands to the main app and the `bench` group."""
    app.command("train")(train)
    app.command("evaluate")(evaluate)
    app.command("score")(score)
    bench.command("scoring")(bench_scoring_cmd)
