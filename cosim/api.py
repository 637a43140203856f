"""``sightline.simulate``: a batch of SUMO runs from Python, as pandas frames (and, optionally, the data
folder ``sightline simulate`` writes).

The same code as the command: :func:`cosim.runner.simulate` for the runs, :mod:`cosim.storage` for the
table layout (:mod:`core.tables`), :func:`cosim.simulate_job.data_meta` for ``meta.json``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from sightline.core.config import apply_overrides, validate
from sightline.core.outputs import check_output_dir
from sightline.core.tables import DataMeta
from sightline.cosim.config import SimulateConfig
from sightline.cosim.networks import resolve_network
from sightline.cosim.runner import SimContext
from sightline.cosim.runner import simulate as simulate_rows
from sightline.cosim.simulate_job import data_meta
from sightline.cosim.storage import frames_frame, runs_frame, write_data_folder


@dataclass(frozen=True)
class SimulationResult:
    """The tables of one ``simulate`` call.

    ``runs``: one row per run (:data:`core.tables.RUN_COLUMNS`); ``frames``: one row per (run, sensor
    frame, ego, target) (:data:`core.tables.FRAME_LAYOUTS`); ``meta``: the data folder's self-description
    (frame period ``meta.frame_dt_s`` in s, the resolved config, versions); ``folder``: where the
    tables were written, or None.
    """

    runs: pd.DataFrame
    frames: pd.DataFrame
    meta: DataMeta
    folder: Path | None = None


def _config(config: SimulateConfig | Mapping[str, Any] | None, sets: Sequence[str]) -> SimulateConfig:
    """A :class:`SimulateConfig` from an object, a mapping (validated once) or the defaults, with
    ``dotted.key=value`` overrides (``--set``) applied."""
    if isinstance(config, SimulateConfig) and not sets:
        return config
    data: dict[str, Any] = (
        config.model_dump(mode="json") if isinstance(config, SimulateConfig) else dict(config or {})
    )
    return validate(SimulateConfig, apply_overrides(data, list(sets), SimulateConfig), "simulate config")


def simulate(
    network: str | Path,
    runs: int,
    *,
    seed: int = 0,
    config: SimulateConfig | Mapping[str, Any] | None = None,
    sets: Sequence[str] = (),
    workers: int = 1,
    sensing: bool = True,
    out: Path | str | None = None,
    force: bool = False,
) -> SimulationResult:
    """Simulate ``runs`` stochastic two-vehicle encounters on ``network`` (a shipped name such as
    ``"cross4"`` or a network folder) and return their tables; same seed, same tables, for any
    ``workers``. ``sensing=False`` records ground truth only. With ``out`` the data folder is written
    too (refused if it holds files, unless ``force``). Bad input raises a one-line
    :class:`~sightline.core.errors.ConfigError` (or ``NetworkError``) before any run starts."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ValueError(f"runs: expected a positive whole number, got {runs!r}")
    src = resolve_network(str(network))
    cfg = _config(config, sets)
    folder = Path(out) if out is not None else None
    if folder is not None:
        check_output_dir(folder, force)
    SimContext.create(src, cfg, seed, sensing)  # paths and pairs checked before any run
    run_rows, frame_rows = simulate_rows(src, cfg, runs, seed, workers, sensing)
    meta = data_meta(src, cfg, runs, seed, sensing)
    result = SimulationResult(runs_frame(run_rows), frames_frame(frame_rows), meta, folder)
    if folder is not None:
        write_data_folder(folder, result.runs, result.frames, meta)
    return result
