"""`sightline study validate|run`, `sightline report` and `sightline bench study` (registered by
:mod:`studies.cli`). Heavy imports (torch, libsumo, ray, matplotlib) happen inside the commands."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

study_app = typer.Typer(
    help="Validate and run YAML studies (sweeps, batch simulation, training, reports).", no_args_is_help=True
)


StudyArg = Annotated[
    Path, typer.Argument(help="Study YAML file, or the name of a shipped study (`sightline study list`).")
]


@study_app.command("list")
def list_cmd() -> None:
    """The studies shipped with Sightline (run one by name: `sightline study run quickstart`)."""
    from studies.schema import read_study_yaml, shipped_studies

    for name, path in shipped_studies().items():
        data = read_study_yaml(path)
        text = " ".join(str(data.get("description", "")).split()) if isinstance(data, dict) else ""
        typer.echo(f"{name:18s} {text}")


@study_app.command("validate")
def validate_cmd(file: StudyArg) -> None:
    """Check a study file; prints every problem as `path.to.field: expected ..., got X` and exits 2."""
    from studies.schema import read_study_yaml, study_problems
    from studies.sweep import expand_cells

    study, problems = study_problems(read_study_yaml(file))
    if study is None:
        for line in problems:
            print(f"error: {file}: {line}", file=sys.stderr)
        raise typer.Exit(2)
    cells = expand_cells(study)
    typer.echo(
        f"{file}: ok — study {study.name!r}, {len(cells)} cells x {study.runs} runs on "
        f"{', '.join(study.networks)}; models {', '.join(cells[0].config.model.kinds)} "
        f"(retrain {cells[0].config.model.retrain})"
    )


@study_app.command("run")
def run_cmd(
    file: StudyArg,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Study folder (default studies_out/NAME).")
    ] = None,
    executor: Annotated[
        str | None, typer.Option("--executor", help="local | ray (default: the study's).")
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", min=1, help="Worker processes / Ray CPUs.")
    ] = None,
    address: Annotated[
        str | None, typer.Option("--address", help="Ray cluster: auto or HOST:PORT (default: a local Ray).")
    ] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue a killed study in --out.")] = False,
    progress: Annotated[bool, typer.Option(help="Show the progress bar.")] = True,
) -> None:
    """Run a study: simulate every cell, train, stream-score, evaluate, write summary.csv and the report."""
    import time

    from studies.runner import run_study

    t0 = time.perf_counter()
    root = run_study(file, out, executor, workers, address, resume, show_progress=progress)
    typer.echo(f"summary: {root / 'summary.csv'}")
    typer.echo(f"study finished in {time.perf_counter() - t0:.1f} s")
    typer.echo(f"report: {root / 'report.html'}")


def report_cmd(folder: Annotated[Path, typer.Argument(help="Study folder written by `study run`.")]) -> None:
    """Write report.md and a self-contained report.html (figures in figures/) for a study folder."""
    from studies.report import write_report

    typer.echo(f"report: {write_report(folder)}")


def bench_study_cmd(
    network: Annotated[str, typer.Option("--network", "-n")] = "cross4",
    runs: Annotated[
        int, typer.Option("--runs", min=2, help="Runs in the cell (the issue's figure: 1000).")
    ] = 200,
    seed: Annotated[int, typer.Option("--seed", min=0)] = 0,
    chunk: Annotated[int, typer.Option("--chunk", min=1, help="Runs per task.")] = 8,
    perception: Annotated[str, typer.Option("--perception", help="auto | pipeline | los")] = "auto",
    study_file: Annotated[
        Path | None, typer.Option("--study", help="Also time this study end to end (e.g. paper_replication).")
    ] = None,
) -> None:
    """One cell simulated + stream-scored with 1 and 2 local workers; the ratio is the last line."""
    from studies.bench import bench_cell, bench_study_file

    if study_file is not None:
        wall = bench_study_file(study_file)
        typer.echo(f"{study_file}: end to end {wall:.1f} s with the study's executor settings")
    r = bench_cell(network, runs, seed, chunk, perception)
    for w in (1, 2):
        typer.echo(
            f"{w} worker{'s' if w > 1 else ' '}: simulate {r[f'sim_{w}_s']:7.2f} s "
            f"+ score {r['score_s']:5.2f} s "
            f"= {r[f'total_{w}_s']:7.2f} s ({runs / r[f'total_{w}_s']:.1f} runs/s)"
        )
    typer.echo(
        f"network {network}, {runs} runs, perception {r['perception']}, tables identical: {r['identical']}"
    )
    typer.echo(f"ratio 1 worker / 2 workers: {r['ratio']:.2f}x (target >= 1.7x)")


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add `study validate|run`, `report` and `bench study`."""
    app.add_typer(study_app, name="study")
    app.command("report")(report_cmd)
    bench.command("study")(bench_study_cmd)
