"""Reading a Parquet table of frames or scores in pieces of whole runs, so that what is computed per run
(tracks, run curves, first sights, channel sums) never needs the whole table in memory. Free of torch:
the study's process (the report) reads through it too."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

PIECE_ROWS = 8192
"""About how many rows one piece of :func:`parquet_pieces` reads at a time (about 80 runs of frames)."""


STREAM_ABOVE_RUNS = 2000
"""Training sets (and study cells) of more runs than this are trained on (and scored) streamed from
their tables; those up to it are loaded whole, as before, so their results stay byte-identical (the
largest shipped study trains on 1200 runs). The environment variable ``SIGHTLINE_STREAM_ABOVE_RUNS``
(a whole number) overrides it: how ``bench scale`` measures the streamed path at small sizes."""


def stream_above_runs() -> int:
    """:data:`STREAM_ABOVE_RUNS`, or ``SIGHTLINE_STREAM_ABOVE_RUNS`` where set; a value that is not a
    whole number is a one-line :class:`~core.errors.ConfigError` (``study run`` checks it first)."""
    from sightline.core.errors import ConfigError

    text = os.environ.get("SIGHTLINE_STREAM_ABOVE_RUNS", "").strip()
    if not text:
        return STREAM_ABOVE_RUNS
    if not text.isdigit():
        raise ConfigError(f"SIGHTLINE_STREAM_ABOVE_RUNS: expected a whole number of runs, got {text!r}")
    return int(text)


def parquet_pieces(
    path: Path,
    columns: list[str] | None = None,
    where: Callable[[pd.DataFrame], pd.DataFrame] | None = None,
    piece_rows: int | None = None,
) -> Iterator[pd.DataFrame]:
    """The rows of the Parquet table ``path`` (``columns``; rows ``where`` keeps, applied per batch) in
    pieces of whole runs of about ``piece_rows`` rows (default :data:`PIECE_ROWS`), in file order: every
    table a run's rows follow one another in (frames, scores of one model, ...) is read without holding
    more than a piece. A table whose run ids decrease somewhere (one written by hand; a study's and
    ``simulate``'s never do) comes whole, as one piece."""
    import pyarrow.parquet as pq

    file = pq.ParquetFile(Path(path))
    if not _runs_in_order(
        file, piece_rows or PIECE_ROWS, columns if where is not None else ["run_id"], where
    ):
        whole = file.read(columns=columns).to_pandas()
        yield where(whole) if where is not None else whole
        return
    carry: pd.DataFrame | None = None
    for batch in file.iter_batches(batch_size=piece_rows or PIECE_ROWS, columns=columns):
        part = batch.to_pandas()
        part = where(part) if where is not None else part
        part = part if carry is None else pd.concat([carry, part], ignore_index=True)
        if len(part) == 0:
            continue
        ids = part["run_id"].to_numpy()
        last = ids[-1]
        carry = part[ids == last].reset_index(drop=True)
        if len(carry) < len(part):
            yield part[ids != last].reset_index(drop=True)
    if carry is not None and len(carry):
        yield carry


def _runs_in_order(
    file: Any,
    batch_rows: int,
    columns: list[str] | None,
    where: Callable[[pd.DataFrame], pd.DataFrame] | None,
) -> bool:
    """Whether the ``run_id`` column of the Parquet ``file`` (of the rows ``where`` keeps) never
    decreases (read one batch at a time)."""
    last = None
    for batch in file.iter_batches(batch_size=batch_rows, columns=columns):
        part = batch.to_pandas()
        ids = (where(part) if where is not None else part)["run_id"].to_numpy()
        if len(ids) == 0:
            continue
        if (last is not None and ids[0] < last) or np.any(np.diff(ids) < 0):
            return False
        last = ids[-1]
    return True
