"""`sightline simulate`, `export-sumo`, `replay` and `sightline bench simulate|sensors`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

MAX_RUNS = 1_000_000
"""Most runs one ``simulate`` or benchmark call takes: every row is held in memory until the end."""

NetworkOpt = Annotated[str, typer.Option("--network", "-n", help="Network name (sumo_nets/) or folder path.")]
ConfigOpt = Annotated[Path | None, typer.Option("--config", help="YAML file with config sections.")]
SetOpt = Annotated[
    list[str] | None, typer.Option("--set", help="Override any config value: dotted.key=value (YAML value).")
]


def simulate_cmd(
    network: NetworkOpt,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (runs.parquet, frames.parquet).")],
    runs: Annotated[int, typer.Option("--runs", min=1, max=MAX_RUNS, help="Number of runs.")] = 10,
    seed: Annotated[
        int, typer.Option("--seed", min=0, max=2**63 - 1, help="Seed; run i uses SeedSequence(seed, (i,)).")
    ] = 0,
    workers: Annotated[int, typer.Option("--workers", min=1, help="Worker processes (one SUMO each).")] = 1,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    sensors: Annotated[
        bool, typer.Option(help="Synthesize camera/LiDAR/V2V (off: ground truth only).")
    ] = True,
    force: Annotated[bool, typer.Option("--force", help="Replace the files of an existing --out.")] = False,
) -> None:
    """Simulate stochastic two-vehicle encounters in SUMO and write runs.parquet and frames.parquet."""
    from sightline.cosim.simulate_job import run_simulate_job

    run_simulate_job(network, out, runs, seed, workers, config, set_ or [], sensors, force)


def export_sumo_cmd(
    data: Annotated[Path, typer.Argument(help="Folder written by `sightline simulate`.")],
    run_id: Annotated[int, typer.Option("--run-id", min=0, help="Run to export.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="New or empty folder for the SUMO scenario.")],
    force: Annotated[bool, typer.Option("--force", help="Write into a folder that holds files.")] = False,
) -> None:
    """Write the run as a SUMO scenario that `sightline replay` (or the folder's replay.py) drives in
    sumo or sumo-gui exactly as it ran: network, buildings, .sumocfg, routes, gui settings, the
    recorded frames as FCD and the per-step speed commands."""
    from sightline.core.outputs import check_output_dir
    from sightline.cosim.export import export_run

    check_output_dir(out, force)
    cfg = export_run(data, run_id, out, force)
    folder = cfg.parent
    typer.echo(
        f"wrote {folder} (replay: sightline replay {folder} --gui, or python {folder / 'replay.py'} --gui)"
    )


def replay_cmd(
    folder: Annotated[Path, typer.Argument(help="Folder written by `sightline export-sumo`.")],
    gui: Annotated[bool, typer.Option("--gui", help="Run sumo-gui (follows the ego).")] = False,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="New folder for SUMO's collision and FCD outputs.")
    ] = None,
    track: Annotated[str | None, typer.Option("--track", help="Vehicle the GUI view follows.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace the files in an existing --out.")] = False,
) -> None:
    """Replay an exported run in SUMO's own binary through TraCI, with the recorded speed commands,
    vehicle type, speed mode and lane-change mode; prints SUMO's collision and the largest distance to
    the recorded frames."""
    from sightline.core.outputs import OutputError, check_output_dir
    from sightline.cosim import traci_replay
    from sightline.cosim.errors import DataError
    from sightline.cosim.replay_spec import load_replay_spec

    created = out is not None and not out.exists() and not out.is_symlink()
    if out is not None:
        check_output_dir(out, force)
    spec = load_replay_spec(folder)
    ids = [v.id for v in spec.vehicles]
    if track is not None and track not in ids:
        raise DataError(f"--track {track!r}: not a vehicle of {folder / 'replay.json'} ({', '.join(ids)})")
    if out is not None:
        for name in traci_replay.output_names(spec.run_id):
            if (out / name).is_dir() and not (out / name).is_symlink():
                raise OutputError(f"--out {out}: {name} is a folder there, expected a file or nothing")
        out.mkdir(parents=True, exist_ok=True)
    try:
        result = traci_replay.replay(folder, gui, out, track=track, spec=spec.as_replay_dict())
    except traci_replay.ReplayError as exc:
        if created and out is not None and not any(out.iterdir()):
            out.rmdir()  # made by this call and still empty
        raise DataError(str(exc)) from None
    typer.echo(traci_replay.summary(result))


def _bench(
    network: str,
    runs: int,
    seed: int,
    sensing: bool,
    json_file: Path | None,
    sets: list[str],
    repeat: int,
    force: bool,
) -> None:
    from sightline.core.outputs import check_output_file
    from sightline.core.writing import atomic_write_text
    from sightline.cosim.bench import bench_simulate
    from sightline.cosim.config import load_simulate_config
    from sightline.cosim.networks import resolve_network

    if json_file is not None:
        check_output_file(json_file, force, "--json")
    cfg = load_simulate_config(None, sets)
    result = bench_simulate(resolve_network(network), cfg, runs, seed, sensing, repeat)
    label = "with sensors" if sensing else "ground truth only"
    typer.echo(
        f"network {result.network}, {result.runs} runs, {result.sim_steps} SUMO steps, {label}, "
        f"best of {repeat} passes"
    )
    typer.echo(f"simulate:       {result.simulate_runs_per_s:8.2f} runs/s ({result.simulate_s:.2f} s)")
    typer.echo(f"bare libsumo:   {result.reference_runs_per_s:8.2f} runs/s ({result.reference_s:.2f} s)")
    if sensing:
        frames = result.sim_steps / max(1, cfg.sim.substeps)
        extra = max(0.0, result.simulate_s - result.reference_s)
        typer.echo(
            f"sensor frames:  {frames:.0f}; overhead beyond the bare loop {1e3 * extra / frames:.3f} ms/frame"
        )
    typer.echo(f"ratio simulate/bare: {result.ratio:.3f}")
    typer.echo(
        f"by CPU time:         {result.cpu_ratio:.3f} "
        f"({result.simulate_cpu_s:.2f} s against {result.reference_cpu_s:.2f} s)"
    )
    if json_file is not None:
        atomic_write_text(json_file, json.dumps(result.as_dict(), indent=2) + "\n")
    if result.failed_runs:
        typer.echo(
            f"error: {result.failed_runs} of {result.runs} runs failed; the figures are not valid", err=True
        )
        raise typer.Exit(1)


BenchNetworkOpt = Annotated[str, typer.Option("--network", "-n")]
BenchRunsOpt = Annotated[
    int, typer.Option("--runs", min=1, max=MAX_RUNS, help="Runs per pass (200: a stable mix of run lengths).")
]
BenchSeedOpt = Annotated[int, typer.Option("--seed", min=0)]
BenchJsonOpt = Annotated[Path | None, typer.Option("--json", help="Save the figures as JSON.")]
BenchRepeatOpt = Annotated[int, typer.Option("--repeat", min=1, help="Timed passes; the fastest counts.")]
BenchForceOpt = Annotated[bool, typer.Option("--force", help="Replace an existing --json file.")]


def bench_simulate_cmd(
    network: BenchNetworkOpt = "cross4",
    runs: BenchRunsOpt = 200,
    seed: BenchSeedOpt = 0,
    json_file: BenchJsonOpt = None,
    repeat: BenchRepeatOpt = 3,
    set_: SetOpt = None,
    force: BenchForceOpt = False,
) -> None:
    """simulate (ground truth only) runs/s beside a bare libsumo loop; the ratio is the last line."""
    _bench(network, runs, seed, False, json_file, set_ or [], repeat, force)


def bench_sensors_cmd(
    network: BenchNetworkOpt = "cross4",
    runs: BenchRunsOpt = 200,
    seed: BenchSeedOpt = 0,
    json_file: BenchJsonOpt = None,
    repeat: BenchRepeatOpt = 3,
    set_: SetOpt = None,
    force: BenchForceOpt = False,
) -> None:
    """simulate with sensors runs/s beside the bare libsumo loop, and the sensor cost per frame."""
    _bench(network, runs, seed, True, json_file, set_ or [], repeat, force)


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add simulate, export-sumo and the simulate/sensors benchmarks."""
    app.command("simulate")(simulate_cmd)
    app.command("export-sumo")(export_sumo_cmd)
    app.command("replay")(replay_cmd)
    bench.command("simulate")(bench_simulate_cmd)
    bench.command("sensors")(bench_sensors_cmd)
