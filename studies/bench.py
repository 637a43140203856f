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
