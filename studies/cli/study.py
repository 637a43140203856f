"""`sightline study init|reference|list|validate|run`, `sightline report` and `sightline bench
study|scale` (registered by :mod:`studies.cli`). Heavy imports (torch, libsumo, ray, matplotlib)
happen inside the commands."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from sightline.studies.cli.sim import MAX_RUNS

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
    resume: Annotated[
        bool,
        typer.Option(
            "--resume",
            help="Continue the study in --out where it stopped (a finished one: says so, exit code 0).",
        ),
    ] = False,
    force: Annotated[
        bool, typer.Option("--force", help="Remove the study in --out and run this one there from the start.")
    ] = False,
    progress: Annotated[
        bool, typer.Option(help="Show progress: a bar on a terminal, timestamped lines otherwise.")
    ] = True,
) -> None:
    """Run a study: simulate every cell, train, stream-score, evaluate, write summary.csv and the report;
    then print the Answer (answer.csv), the wall time (the report's "Where the time went" adds up to
    it) and the report's path."""
    import json
    import time

    from sightline.studies.api import Study
    from sightline.studies.runner import run_study
    from sightline.studies.storage import StudyFinished

    t0 = time.perf_counter()
    study = Study.load(file)
    try:
        root = run_study(
            study,
            out,
            executor,
            workers,
            address,
            resume,
            show_progress=progress,
            force=force,
            source=str(file),
            started=t0,
        )
    except StudyFinished as done:
        typer.echo(str(done))
        return
    typer.echo(f"summary: {root / 'summary.csv'}")
    print_answer(root)
    wall_s = json.loads((root / "manifest.json").read_text()).get("wall_s_last_session")
    if isinstance(wall_s, int | float):
        typer.echo(f"study finished in {wall_s:.1f} s (the report's 'Where the time went' adds up to it)")
    typer.echo(f"report: {root / 'report.html'}")


ANSWER_ROWS_MAX = 60
"""The most rows of the Answer printed at the end of `study run` (answer.csv holds them all)."""
ANSWER_LOG_WIDTH = 120
"""The Answer's width when the output is not a terminal."""


def answer_rows(table: Any) -> tuple[Any, int]:
    """The rows of ``answer.csv`` (``table``) printed at the end of `study run`: every metric pooled
    over all encounters and the warning time per encounter kind; if that is more than
    :data:`ANSWER_ROWS_MAX` rows, the pooled rows only, then the pooled warning time only (cut at
    the limit). Returns them, in file order, and how many of the file's rows are left out."""
    from sightline.studies.answer import ALL_ENCOUNTERS

    pooled = table["encounter"] == ALL_ENCOUNTERS
    warning = table["metric"] == "warning_s"
    for keep in (pooled | warning, pooled, pooled & warning):
        if keep.sum() <= ANSWER_ROWS_MAX:
            break
    rows = table[keep].head(ANSWER_ROWS_MAX)
    return rows, len(table) - len(rows)


def print_answer(root: Path) -> None:
    """The study's Answer (``answer.csv``, written with the report), one table per comparison (what
    changes, where, over how many runs): per encounter and metric the two sides, the effect with its
    95% CI, and whether the CI excludes 0 (:func:`answer_rows` picks the rows)."""
    import pandas as pd
    from rich import box
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from sightline.studies.answer import ANSWER_FILE, COMPARISON_KEY, answer_sentences, repeated_comparisons
    from sightline.studies.glossary import header

    path = root / ANSWER_FILE
    if not path.is_file():
        typer.echo("Answer: no comparisons (one cell and no twins)")
        return
    answer = pd.read_csv(path)
    repeats = repeated_comparisons(answer)
    rows, left_out = answer_rows(answer)
    console = Console(highlight=False)
    if not console.is_terminal:  # a log file has no width: never wrap a row
        console = Console(width=ANSWER_LOG_WIDTH, highlight=False)
    console.print("[bold]Answer[/bold]: paired effects, 95% CI; sig.: the CI excludes 0")
    for line in answer_sentences(answer):
        console.print(f"- {escape(line)}")
    for (name, network, a, b), group in rows.groupby(COMPARISON_KEY, sort=False):
        if (name, network, a, b) in repeats:
            first = repeats[(name, network, a, b)]
            same = escape(f"{name} on {network}: the same numbers as {first[0]} on {first[1]}")
            console.print(f"\n{same}")
            continue
        runs = int(group["n_runs"].max())
        console.print()
        console.print(f"[bold]{escape(f'{name} on {network}: {a} -> {b}')}[/bold] ({runs} runs)")
        table = Table(box=box.SIMPLE_HEAD, show_edge=False)
        for column in ("encounter", "metric", "from -> to", "effect [95% CI]", "sig."):
            numbers = column in ("from -> to", "effect [95% CI]")
            table.add_column(column, justify="right" if numbers else "left", no_wrap=numbers)
        for r in group.to_dict("records"):
            significant = str(r["significant"]).lower() == "true"
            table.add_row(
                escape(str(r["encounter"])),
                escape(header(str(r["metric"]))),
                f"{r['from_value']:.2f} -> {r['to_value']:.2f}",
                f"{r['effect']:+.2f} [{r['lo']:+.2f}, {r['hi']:+.2f}]",
                "[bold]yes[/bold]" if significant else "no",
            )
        console.print(table)
    if left_out:
        console.print(f"({left_out} more rows in {escape(str(path))})")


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
            max=MAX_RUNS,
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


def bench_scale_cmd(
    sizes: Annotated[
        str, typer.Option("--sizes", help="Runs per study (and per training set), comma-separated.")
    ] = "1000,4000,16000",
    workers: Annotated[int, typer.Option("--workers", min=1, help="Worker processes.")] = 2,
    epochs: Annotated[int, typer.Option("--epochs", min=1, help="Training epochs (the most).")] = 5,
    json_file: Annotated[Path | None, typer.Option("--json", help="Save the figures as JSON.")] = None,
    keep: Annotated[
        Path | None, typer.Option("--keep", help="Run the studies under this new folder and keep them.")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --json file.")] = False,
) -> None:
    """One small study (one cell, an LSTM trained on as many runs) at each of --sizes runs: wall time,
    runs/s, peak RSS of the study process and of each worker, bytes on disk per run; the last lines
    compare the largest size with the smallest (1.00x time per run: linear)."""
    import json

    from sightline.core.errors import SightlineError
    from sightline.core.outputs import check_output_dir, check_output_file
    from sightline.core.writing import atomic_write_text
    from sightline.studies.bench import bench_scale, parse_sizes

    try:
        runs = parse_sizes(sizes)
    except ValueError as exc:
        raise SightlineError(f"--sizes: {exc}") from None
    if json_file is not None:
        check_output_file(json_file, force, "--json")
    if keep is not None:
        check_output_dir(keep, False, "--keep", keep_files=True)
        if keep.is_dir() and any(keep.iterdir()):
            raise SightlineError(f"--keep {keep}: holds files, expected a new or empty folder")
        keep.mkdir(parents=True, exist_ok=True)
    r = bench_scale(runs, workers, epochs, keep)
    typer.echo(f"bench_scale study on cross4, {workers} workers, LSTM {epochs} epochs (at most)")
    typer.echo(
        f"{'runs':>7}{'wall s':>9}{'runs/s':>8}{'parent MB':>11}  {'worker peak MB':<22}{'bytes/run':>10}"
    )
    for row in r["results"]:
        peaks = " ".join(f"{w['peak_rss_mb']:.0f}" for w in row["worker_peak_rss_mb"])
        typer.echo(
            f"{row['runs']:7d}{row['wall_s']:9.1f}{row['runs_per_s']:8.2f}{row['parent_peak_rss_mb']:11.0f}  "
            f"{peaks:<22}{row['bytes_per_run']:10.0f}"
        )
    typer.echo(f"runs/s counts the cell's and the training set's runs ({2} x runs simulated per study)")
    typer.echo(
        f"largest / smallest: time per run {r['time_per_run_ratio']:.2f}x (linear within 15%: <= 1.15x), "
        f"peak RSS parent {r['parent_rss_ratio']:.2f}x, largest worker {r['worker_rss_ratio']:.2f}x "
        "(flat: <= 1.5x)"
    )
    if json_file is not None:
        atomic_write_text(json_file, json.dumps(r, indent=2) + "\n")


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add `study validate|run`, `report`, `bench study` and `bench scale`."""
    app.add_typer(study_app, name="study")
    app.command("report")(report_cmd)
    bench.command("study")(bench_study_cmd)
    bench.command("scale")(bench_scale_cmd)
