"""The ``simulate`` job: resolve inputs, run the batch with a progress bar, write the data folder."""

from __future__ import annotations

import functools
import importlib.metadata
import logging
import platform
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from sightline.core.outputs import check_output_dir
from sightline.core.tables import DataMeta, RunKind
from sightline.cosim.config import SimulateConfig, load_simulate_config
from sightline.cosim.networks import NetworkSource, resolve_network
from sightline.cosim.runner import SimContext, simulate, sumo_step_s
from sightline.cosim.storage import frames_frame, runs_frame, write_data_folder

log = logging.getLogger(__name__)


def package_versions() -> dict[str, str]:
    """Versions of the packages that shape results (SUMO included); read once per process (a study
    writes one ``meta.json`` per cell and variant), a fresh dict each call."""
    return dict(_package_versions())


@functools.cache
def _package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in ("sightline", "eclipse-sumo", "libsumo", "numpy", "shapely", "torch", "pandas", "pyarrow"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return out


def data_meta(src: NetworkSource, config: SimulateConfig, runs: int, seed: int, sensing: bool) -> DataMeta:
    """Self-description of a data folder (``meta.json``, :class:`core.tables.DataMeta`): the frame
    period is SUMO's step (whole milliseconds) times the substeps."""
    return DataMeta(
        network=src.name,
        network_folder=str(src.folder),
        runs=runs,
        seed=seed,
        sensing=sensing,
        sumo_step_s=sumo_step_s(config),
        frame_dt_s=sumo_step_s(config) * config.sim.substeps,
        config=config.model_dump(mode="json"),
        versions=package_versions(),
    )


def run_simulate_job(
    network: str,
    out: Path,
    runs: int,
    seed: int,
    workers: int,
    config_file: Path | None,
    sets: list[str],
    sensing: bool = True,
    force: bool = False,
) -> tuple[int, int]:
    """Validate everything first (so bad input writes nothing, and an existing ``out`` with files is
    refused unless ``force``), then simulate and write the tables."""
    src = resolve_network(network)
    config = load_simulate_config(config_file, sets)
    check_output_dir(out, force)
    SimContext.create(src, config, seed, sensing)  # the network's paths and pairs, checked before any run
    with Progress(
        TextColumn("[bold]simulate[/bold] " + src.name),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        transient=True,
    ) as bar:
        task = bar.add_task("runs", total=runs)
        run_rows, frame_rows = simulate(
            src, config, runs, seed, workers, sensing, progress=lambda n: bar.advance(task, n)
        )
    runs_df = runs_frame(run_rows)
    frames_df = frames_frame(frame_rows)
    write_data_folder(out, runs_df, frames_df, data_meta(src, config, runs, seed, sensing))
    ok = runs_df[runs_df["status"] == "ok"]
    disagree = ok[ok["sumo_collision"] != ok["geom_collision"]] if len(ok) else ok
    for rid in disagree["run_id"].tolist():
        log.warning("run %d: SUMO and geometric collision checks disagree", rid)
    counts = ok["kind"].value_counts().to_dict() if len(ok) else {}
    share = float(ok["collision"].mean()) if len(ok) else float("nan")
    print(
        f"{len(runs_df)} runs on {src.name} -> {out}: "
        + ", ".join(f"{k} {counts.get(k, 0)}" for k in reversed(RunKind))
        + f"; collision share {share:.3f}; {len(runs_df) - len(ok)} failed; "
        + f"SUMO/geometry agree on {len(ok) - len(disagree)}/{len(ok)} runs; {len(frames_df)} frame rows"
    )
    return len(runs_df), len(frames_df)
