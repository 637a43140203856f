"""``sightline bench study``: one cell simulated and stream-scored with 1 and 2 local workers.

Both timings run the same tasks (chunks of runs) through :class:`~studies.executors.LocalExecutor`;
the 2-worker pool is started (and its workers warmed by one task each) before timing so the figure
compares steady-state throughput. Scoring uses a 1-epoch LSTM trained on the cell's first runs
(training is not timed): the streaming scorer runs once in this process and is added to both totals.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any


def _frames(results: list[Any]) -> tuple[Any, Any]:
    from sightline.cosim.storage import frames_frame, runs_frame
    from sightline.studies.schema import Twin

    runs, frames = [], []
    for res in results:
        batch = res[Twin.MAIN]
        runs.extend(batch.run_rows())
        frames.extend(batch.frame_rows())
    return runs_frame(runs), frames_frame(frames)


def bench_cell(network: str, runs: int, seed: int, chunk: int, perception: str) -> dict[str, Any]:
    """Timings (s) of simulating ``runs`` runs with 1 and 2 workers, scoring time, and the ratio."""
    from sightline.cosim.perception import resolve_perception
    from sightline.models.config import build_config
    from sightline.models.tables import validate_tables
    from sightline.models.training import train_model
    from sightline.studies.evaluate import stream_scores
    from sightline.studies.executors import LocalExecutor, SimTask
    from sightline.studies.schema import CellConfig, Twin

    cfg = CellConfig()
    kind = resolve_perception(perception)
    ids = list(range(runs))
    tasks = [
        SimTask("bench", k, network, {Twin.MAIN: cfg}, seed, tuple(ids[lo : lo + chunk]), kind)
        for k, lo in enumerate(range(0, runs, chunk))
    ]
    out: dict[str, Any] = {"perception": kind}
    tables = {}
    for workers in (1, 2):
        ex = LocalExecutor(workers)
        warm = [
            SimTask("warm", i, network, {Twin.MAIN: cfg}, seed, (runs + i,), kind) for i in range(workers)
        ]
        list(ex.map(warm))
        t0 = time.perf_counter()
        results = [r for _, r in sorted(ex.map(tasks), key=lambda tr: tr[0].chunk)]
        out[f"sim_{workers}_s"] = time.perf_counter() - t0
        ex.close()
        tables[workers] = _frames(results)
    runs_df, frames_df = tables[1]
    out["identical"] = bool(
        runs_df.drop(columns=["duration_s"], errors="ignore").equals(
            tables[2][0].drop(columns=["duration_s"], errors="ignore")
        )
    )
    data = validate_tables(runs_df, frames_df)
    whole_fit = {"train": {"epochs": 1, "val_share": 0}, "eval": {"operating_point": "fixed"}}
    model = train_model(data, config=build_config(whole_fit))
    t0 = time.perf_counter()
    stream_scores(model, data.frames)
    out["score_s"] = time.perf_counter() - t0
    for w in (1, 2):
        out[f"total_{w}_s"] = out[f"sim_{w}_s"] + out["score_s"]
    out["ratio"] = out["total_1_s"] / out["total_2_s"]
    return out


BENCH_STUDY = """\
name: bench_study
description: the study `sightline bench study` times (2 cells, twins, two kinds cross-validated)
seed: 5
networks: [cross4]
runs: {runs}
model:
  kinds: [lstm, gru]
  train_runs: {runs}
  train_set: {{v2v.penetration: 0.7}}
  cv_folds: 3
  config: {{data: {{mode_onehot: true}}, model: {{hidden: 16}}, train: {{epochs: 8, batch_size: 32}}}}
evaluation: {{twins: true, bootstrap: 50}}
execution: {{chunk_runs: 8}}
sweep: {{grid: {{v2v.penetration: [0.0, 1.0]}}}}
"""


def bench_study_phases(path: Path | None, runs: int, workers: int) -> dict[Any, Any]:
    """Run a study (``path``, else :data:`BENCH_STUDY` with ``runs`` runs per cell) twice in temporary
    folders, with 1 worker and with ``workers``, each as its own ``sightline study run`` process (so
    both pay the same start-up, as a user's run does); returns each run's phases (wall/CPU seconds
    from its manifest), its wall time and whether the summaries are byte-identical."""
    import json
    import subprocess
    import sys
    import tempfile

    from sightline.core.writing import atomic_write_text

    out: dict[Any, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        study = path
        if study is None:
            study = Path(tmp) / "bench_study.yaml"
            atomic_write_text(study, BENCH_STUDY.format(runs=runs))
        summaries = {}
        for w in (1, workers):
            root = Path(tmp) / f"w{w}"
            cmd = [
                sys.executable,
                "-m",
                "sightline.studies.cli",
                "study",
                "run",
                str(study),
                "--out",
                str(root),
            ]
            t0 = time.perf_counter()
            done = subprocess.run(
                [*cmd, "--workers", str(w), "--no-progress"], capture_output=True, text=True, check=False
            )
            wall = time.perf_counter() - t0
            if done.returncode != 0:
                raise RuntimeError(
                    f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr.strip()[-2000:]}"
                )
            manifest = json.loads((root / "manifest.json").read_text())
            out[w] = {"wall_s": wall, "phases": manifest.get("phases_last_session", {})}
            summaries[w] = (root / "summary.csv").read_bytes()
        out["identical"] = summaries[1] == summaries[workers]
    return out


BENCH_SCALE = """\
name: bench_scale
description: the study `sightline bench scale` runs at each size (one cell, an LSTM trained on as many runs)
seed: 11
networks: [cross4]
runs: {runs}
scenario: {{collision_share: 0.40}}
occlusion: {{enabled: true, buildings: network}}
v2v: {{penetration: 1.0}}
model:
  kinds: [lstm]
  retrain: per_cell
  train_runs: {runs}
  config: {{train: {{epochs: {epochs}}}}}
evaluation: {{twins: false, bootstrap: 50}}
execution: {{chunk_runs: 16}}
"""


MIN_SCALE_RUNS = 20
"""The fewest runs ``bench scale`` takes: the training set's held-out quarter needs at least 4 runs of
each class, and at the study's collision share of 0.4 fewer than 20 runs may not hold them."""


def parse_sizes(text: str) -> tuple[int, ...]:
    """``--sizes`` of ``sightline bench scale``: comma-separated run counts, each at least
    :data:`MIN_SCALE_RUNS`; ``ValueError`` otherwise."""
    try:
        sizes = tuple(int(part) for part in text.split(","))
    except ValueError:
        sizes = ()
    if not sizes or min(sizes) < MIN_SCALE_RUNS:
        raise ValueError(
            f"expected comma-separated run counts of at least {MIN_SCALE_RUNS} (e.g. 1000,4000,16000), "
            f"got {text!r}"
        )
    return sizes


def _children(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from ``/proc/*/stat``)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat[stat.rindex(")") + 2 :].split()[1])
    found: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier} - found
        found |= frontier
    return found


def _peak_rss_kb(pid: int) -> tuple[int, str] | None:
    """``VmHWM`` (peak resident set, kB) and the command of ``pid``, or ``None`` once it is gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return None
    for line in status.splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]), cmd.strip()
    return None


def _disk_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file() and not p.is_symlink())


def bench_scale_one(runs: int, workers: int, epochs: int, root: Path, poll_s: float = 0.2) -> dict[str, Any]:
    """Run :data:`BENCH_SCALE` with ``runs`` runs (and as many training runs) into ``root`` as its own
    ``sightline study run`` process with ``workers`` workers. Returns its wall time, the phases of its
    manifest, runs/s (cell and training runs simulated, per wall second), the peak RSS of the study
    process and of each of its pool workers (``VmHWM``, read every ``poll_s`` seconds while it lives: a
    process's last ``poll_s`` before it exits is not seen), the largest of the whole process tree
    (``ru_maxrss`` from ``wait4``: exact), the bytes the study folder holds and those per simulated
    run."""
    import json
    import os
    import subprocess
    import sys

    from sightline.core.writing import atomic_write_text

    study = root.parent / f"{root.name}.yaml"
    atomic_write_text(study, BENCH_SCALE.format(runs=runs, epochs=epochs))
    cmd = [sys.executable, "-m", "sightline.studies.cli", "study", "run", str(study), "--out", str(root)]
    cmd += ["--workers", str(workers), "--no-progress"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peaks: dict[int, tuple[int, str]] = {}
    while True:
        done, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if done:
            break
        for pid in {proc.pid, *_children(proc.pid)}:
            seen = _peak_rss_kb(pid)
            if seen is not None and seen[0] >= peaks.get(pid, (0, ""))[0]:
                peaks[pid] = seen
        time.sleep(poll_s)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode(errors="replace") if proc.stderr is not None else ""
    if proc.returncode != 0:
        from sightline.core.errors import SightlineError

        last = err.strip().splitlines()[-1] if err.strip() else f"exit code {proc.returncode}"
        raise SightlineError(f"bench scale: the {runs}-run study failed: {last.removeprefix('error: ')}")
    manifest = json.loads((root / "manifest.json").read_text())
    simulated = 2 * runs
    disk = _disk_bytes(root)
    workers_mb = [
        {"pid": pid, "peak_rss_mb": kb / 1024}
        for pid, (kb, cmd_line) in sorted(peaks.items())
        if "spawn_main" in cmd_line  # the pool's workers (core.pool), not its resource tracker
    ]
    return {
        "runs": runs,
        "simulated_runs": simulated,
        "workers": workers,
        "wall_s": wall,
        "runs_per_s": simulated / wall,
        "phases": manifest.get("phases_last_session", {}),
        "parent_peak_rss_mb": peaks.get(proc.pid, (0, ""))[0] / 1024,
        "tree_peak_rss_mb": usage.ru_maxrss / 1024,
        "worker_peak_rss_mb": workers_mb,
        "disk_bytes": disk,
        "bytes_per_run": disk / simulated,
    }


def bench_scale(
    sizes: tuple[int, ...], workers: int, epochs: int, keep: Path | None = None
) -> dict[str, Any]:
    """:func:`bench_scale_one` at each of ``sizes`` (in a temporary folder, or under ``keep``), and the
    ratios of the largest to the smallest: seconds per run (1.0 = linear) and the peak RSS of the study
    process and of its largest worker."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        base = keep if keep is not None else Path(tmp)
        rows = [bench_scale_one(n, workers, epochs, base / f"scale_{n}") for n in sizes]
    first, last = rows[0], rows[-1]

    def biggest(row: dict[str, Any]) -> float:
        return max((w["peak_rss_mb"] for w in row["worker_peak_rss_mb"]), default=float("nan"))

    return {
        "sizes": list(sizes),
        "workers": workers,
        "epochs": epochs,
        "results": rows,
        "time_per_run_ratio": (last["wall_s"] / last["runs"]) / (first["wall_s"] / first["runs"]),
        "parent_rss_ratio": last["parent_peak_rss_mb"] / first["parent_peak_rss_mb"],
        "worker_rss_ratio": biggest(last) / biggest(first),
    }
