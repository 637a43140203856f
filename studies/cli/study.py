"""`sightline study init|reference|list|validate|run`, `sightline report` and `sightline bench study`
(registered by :mod:`studies.cli`). Heavy imports (torch, libsumo, ray, matplotlib) happen inside the
commands."""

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
    from sightline.studies.schema import read_study_yaml, shipped_studies

    for name, path in shipped_studies().items():
        data = read_study_yaml(path)
        text = " ".join(str(data.get("description", "")).split()) if isinstance(data, dict) else ""
        typer.echo(f"{name:18s} {text}")


@study_app.command("init")
def init_cmd(
    path: Annotated[Path, typer.Argument(help="Study file to write.")] = Path("study.yaml"),
    network: Annotated[
        str, typer.Option("--network", "-n", help="Network name (`sightline nets list`) or folder.")
    ] = "cross4",
    force: Annotated[bool, typer.Option("--force", help="Replace an existing file.")] = False,
) -> None:
    """Write a commented starting study (V2V penetration 0, 0.5, 1 on one network) to edit and run."""
    from sightline.studies.template import write_study_template

    written = write_study_template(path, network, force)
    typer.echo(f"wrote {written}; check it with `sightline study validate {written}`")


@study_app.command("reference")
def reference_cmd() -> None:
    """Print the study file reference (every key, its default, unit, allowed values, whether it can be
    swept; the study folder's outputs) as Markdown: docs/study-reference.md."""
    from sightline.studies.reference import reference_markdown

    sys.stdout.write(reference_markdown())


@study_app.command("validate")
def validate_cmd(file: StudyArg) -> None:
    """Check a study file; prints every problem as `path.to.field: expected ..., got X` and exits 2."""
    from sightline.studies.schema import read_study_yaml, study_problems

    study, problems = study_problems(read_study_yaml(file))
    if study is None:
        for line in problems:
            print(f"error: {file}: {line}", file=sys.stderr)
        raise typer.Exit(2)
    cells = study.cells
    section = study.base.model
    trained_on = "".join(f", train_set {k}={v}" for k, v in section.train_set.items())
    typer.echo(
        f"{file}: ok — study {study.name!r}, {len(cells)} cells x {study.runs} runs on "
        f"{', '.join(study.networks)}; models {', '.join(section.kinds)} "
        f"(retrain {section.retrain}{trained_on})"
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

    from sightline.studies.api import Study
    from sightline.studies.runner import run_study

    t0 = time.perf_counter()
    root = run_study(Study.load(file), out, executor, workers, address, resume, show_progress=progress)
    typer.echo(f"summary: {root / 'summary.csv'}")
    typer.echo(f"study finished in {time.perf_counter() - t0:.1f} s")
    typer.echo(f"report: {root / 'report.html'}")


def report_cmd(folder: Annotated[Path, typer.Argument(help="Study folder written by `study run`.")]) -> None:
    """Write report.md and a self-contained report.html (figures in figures/) for a study folder."""
    from sightline.studies.report import write_report

    typer.echo(f"report: {write_report(folder)}")


def bench_study_cmd(
    network: Annotated[str, typer.Option("--network", "-n")] = "cross4",
    runs: Annotated[
        int,
        typer.Option(
            "--runs",
            min=8,
            help="Runs per cell of the built-in study (and its training set) and of the one-cell benchmark.",
        ),
    ] = 200,
    seed: Annotated[int, typer.Option("--seed", min=0)] = 0,
    chunk: Annotated[int, typer.Option("--chunk", min=1, help="Runs per task.")] = 8,
    perception: Annotated[str, typer.Option("--perception", help="auto | pipeline | los")] = "auto",
    study_file: Annotated[
        Path | None,
        typer.Option(
            "--study", help="Study to time (default: a small built-in one with --runs runs per cell)."
        ),
    ] = None,
    workers: Annotated[
        int, typer.Option("--workers", min=0, help="Workers of the second pass (0: all cores, at least 2).")
    ] = 0,
    cell_only: Annotated[
        bool, typer.Option("--cell-only", help="Only the one-cell simulate + score benchmark.")
    ] = False,
) -> None:
    """A small study run twice, with 1 worker and with all workers: the speed-up per phase and overall
    (the last line), then one cell simulated + stream-scored with 1 and 2 workers."""
    import os

    from sightline.studies.bench import bench_cell, bench_study_phases
    from sightline.studies.phases import PHASES

    if not cell_only:
        n = workers or max(2, os.cpu_count() or 2)
        r2 = bench_study_phases(study_file, runs, n)
        one, many = r2[1], r2[n]
        typer.echo(f"study {study_file or 'bench_study (built in)'}: 1 worker vs {n} workers")
        typer.echo(f"{'phase':16}{'1 worker s':>12}{f'{n} workers s':>14}{'speed-up':>10}{'cpu/wall':>10}")
        for name in PHASES:
            if name in one["phases"] and name in many["phases"]:
                a, b = one["phases"][name], many["phases"][name]
                ratio = a["wall_s"] / b["wall_s"] if b["wall_s"] > 0 else float("nan")
                busy = b["cpu_s"] / b["wall_s"] if b["wall_s"] > 0 else float("nan")
                typer.echo(f"{name:16}{a['wall_s']:12.2f}{b['wall_s']:14.2f}{ratio:9.2f}x{busy:10.2f}")
        rest = [r["wall_s"] - sum(p["wall_s"] for p in r["phases"].values()) for r in (one, many)]
        typer.echo(f"{'other':16}{rest[0]:12.2f}{rest[1]:14.2f}   (process start-up, checks, manifest)")
        typer.echo(f"summaries identical: {r2['identical']}")
        typer.echo(
            f"overall: {one['wall_s']:.1f} s / {many['wall_s']:.1f} s = "
            f"{one['wall_s'] / many['wall_s']:.2f}x (target >= 1.7x on 2 cores)"
        )
        if cell_only is False and study_file is not None:
            return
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
