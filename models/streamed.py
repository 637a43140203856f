"""Training on a data folder too large to hold whole: the final fit streamed from its Parquet tables.

:func:`fit_final_streamed` gives the model :func:`models.evaluation.fit_final` gives (the same
windows, validation split, label flips and batch order), reading ``frames.parquet`` row group by row
group instead of loading it, so a process's memory does not grow with the training set beyond its
per-sequence index (one row of ints per training window, about 1 kB per run):

1. **Window store.** One pass over the frames, in pieces of whole runs (:func:`run_pieces`), builds
   each piece's tracks and windows (:func:`models.dataset.build_tracks`,
   :func:`models.dataset.make_windows`) and appends every window's sequence rows (held channels,
   label, seconds to the collision; float64) to a flat file in a scratch folder; only the window
   index (``first, start, stop`` rows of that file, ``run_id``, ``collision``) stays in memory.
2. **Normaliser.** Per-channel mean and std over the training windows' rows in two passes over the
   file (sum, then squared deviations from the mean), NaN ignored as :meth:`Normalizer.fit` does.
3. **Batches.** :func:`models.training.epoch_batches` over the window lengths with the fit's seeded
   generator, exactly as in memory; each batch's rows are read from the file (``pread``: page cache,
   not the process's resident set) and padded by :func:`models.dataset.make_batch`, so every batch
   holds the same numbers as the in-memory path's. The validation loss is the masked BCE summed over
   batches of the held-out windows.
4. **Operating point** (``eval.operating_point: held_out``): the held-out runs' whole tracks scored
   piece by piece; only their run scores are kept.

Batch order is seeded by ``train.seed`` alone, so the weights do not depend on the worker count.
Against the in-memory fit the one difference is float rounding of the normaliser's moments (summed in
pieces, not in one pairwise sum) and of the validation loss (summed per batch), so the weights agree
to float tolerance, not bit for bit: :data:`models.pieces.STREAM_ABOVE_RUNS` keeps every smaller
training set, every
shipped study's included, on the in-memory path.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from torch import Tensor

from sightline.models.config import TrainConfig
from sightline.models.dataset import (
    MIN_STD,
    Batch,
    Normalizer,
    TrackSet,
    build_tracks,
    flip_labels,
    make_batch,
    make_windows,
    n_channels,
    validation_split,
)
from sightline.models.errors import ModelsError
from sightline.models.pieces import parquet_pieces
from sightline.models.tables import FRAMES_FILE, RUNS_FILE, DataFolder, validate_tables


def streams(config: TrainConfig) -> bool:
    """Whether :func:`fit_final_streamed` fits ``config``: a net trained by gradient steps (not the
    closed-form ``ttc`` baseline) whose operating point does not need the cross-validation; the others
    train in memory at any size."""
    from sightline.models.config import ModelKind

    return config.model.name != ModelKind.TTC and config.eval.operating_point != "cv"


def run_pieces(
    folder: Path, runs: pd.DataFrame, frame_dt_s: float, piece_rows: int | None = None
) -> Iterator[DataFolder]:
    """The validated frames of ``folder/frames.parquet`` (sorted by run id, as a data folder's are) in
    pieces of whole runs (:func:`parquet_pieces`), each a :class:`DataFolder` of its ok runs (``runs``:
    the folder's runs table); pieces without ok-run frames are skipped."""
    ok = runs[runs["status"].astype(str) == "ok"]
    for frames in parquet_pieces(Path(folder) / FRAMES_FILE, piece_rows=piece_rows):
        piece = _piece(frames, ok, frame_dt_s, folder)
        if piece is not None:
            yield piece


def _piece(frames: pd.DataFrame, ok: pd.DataFrame, frame_dt_s: float, folder: Path) -> DataFolder | None:
    ids = frames["run_id"].unique()
    runs = ok[ok["run_id"].isin(ids)]
    if len(runs) == 0:
        return None
    frames = frames[frames["run_id"].isin(runs["run_id"])].reset_index(drop=True)
    return validate_tables(runs.reset_index(drop=True), frames, str(folder), frame_dt_s)


@dataclass
class WindowStore:
    """The training windows' sequence rows in a flat float64 file (``C`` held channels, label, seconds
    to the collision per row) and their index (``windows``: ``first, start, stop`` rows of the file,
    ``run_id``, ``collision``)."""

    path: Path
    n_channels: int
    windows: pd.DataFrame
    cfg: Any
    runs: pd.DataFrame
    """The validated runs of the folder (ok runs with frames)."""

    @property
    def row_bytes(self) -> int:
        return 8 * (self.n_channels + 2)

    def rows(self, lo: int, hi: int) -> np.ndarray:
        """Rows ``[lo, hi)`` of the file, shape (hi - lo, C + 2)."""
        width = self.n_channels + 2
        fd = os.open(self.path, os.O_RDONLY)
        try:
            raw = os.pread(fd, (hi - lo) * self.row_bytes, lo * self.row_bytes)
        finally:
            os.close(fd)
        return np.frombuffer(raw, dtype=np.float64).reshape(hi - lo, width)

    def batch(self, windows: pd.DataFrame, normalizer: Normalizer, flipped: np.ndarray | None) -> Batch:
        """:func:`models.dataset.window_batch` of ``windows`` (rows of :attr:`windows`), read from the
        file."""
        first, start, stop = (windows[c].to_numpy() for c in ("first", "start", "stop"))
        parts = [self.rows(int(a), int(b)) for a, b in zip(first, stop, strict=True)]
        data = np.concatenate(parts) if parts else np.zeros((0, self.n_channels + 2))
        lengths = stop - first
        lo = np.r_[0, np.cumsum(lengths)[:-1]].astype(np.int64)
        c = self.n_channels
        local = TrackSet(
            keys=pd.DataFrame(),
            offsets=np.zeros(1, dtype=np.int64),
            held=data[:, :c],
            frame=np.zeros(0, dtype=np.int64),
            mode=np.zeros(0, dtype=np.int8),
            gt_d_m=np.zeros(0),
            time_to_collision_s=data[:, c + 1],
            label=data[:, c].astype(np.float32),
            cfg=self.cfg,
            frame_dt_s=float("nan"),
        )
        return make_batch(local, lo, lo + lengths, normalizer, flipped, lo + (start - first))


def build_store(
    folder: Path, runs: pd.DataFrame, frame_dt_s: float, cfg: TrainConfig, scratch: Path
) -> WindowStore:
    """Step 1 of the module docstring: the :class:`WindowStore` of ``folder`` under ``cfg.data``."""
    path = scratch / "windows.f64"
    c = n_channels(cfg.data)
    index: list[pd.DataFrame] = []
    kept: list[pd.DataFrame] = []
    base = 0
    with open(path, "wb") as out:
        for piece in run_pieces(folder, runs, frame_dt_s):
            kept.append(piece.runs)
            tracks = build_tracks(piece, cfg.data)
            windows = make_windows(tracks)
            if len(windows) == 0:
                continue
            first, stop = windows["first"].to_numpy(), windows["stop"].to_numpy()
            rows = np.concatenate([np.arange(a, b) for a, b in zip(first, stop, strict=True)])
            block = np.column_stack([tracks.held[rows], tracks.label[rows], tracks.time_to_collision_s[rows]])
            out.write(np.ascontiguousarray(block, dtype=np.float64).tobytes())
            lengths = stop - first
            new_first = base + np.r_[0, np.cumsum(lengths)[:-1]]
            index.append(
                pd.DataFrame(
                    {
                        "first": new_first.astype(np.int64),
                        "start": (new_first + windows["start"].to_numpy() - first).astype(np.int64),
                        "stop": (new_first + lengths).astype(np.int64),
                        "run_id": windows["run_id"].to_numpy(),
                        "collision": windows["collision"].to_numpy(dtype=bool),
                    }
                )
            )
            base += int(lengths.sum())
    cols = ["first", "start", "stop", "run_id", "collision"]
    table = pd.concat(index, ignore_index=True) if index else pd.DataFrame(columns=cols)
    if not kept:
        raise ModelsError(f"{folder}/{RUNS_FILE}: no completed run with frames")
    return WindowStore(path, c, table, cfg.data, pd.concat(kept, ignore_index=True))


def streamed_normalizer(store: WindowStore, windows: pd.DataFrame, block: int = 4096) -> Normalizer:
    """Step 2 of the module docstring: :meth:`Normalizer.fit` over the rows of ``windows``."""
    c = store.n_channels

    def blocks() -> Iterator[np.ndarray]:
        for lo in range(0, len(windows), block):
            part = windows.iloc[lo : lo + block]
            yield np.concatenate(
                [store.rows(int(a), int(b))[:, :c] for a, b in zip(part["first"], part["stop"], strict=True)]
            )

    count, total = np.zeros(c), np.zeros(c)
    for x in blocks():
        count += np.sum(~np.isnan(x), axis=0)
        total += np.nansum(x, axis=0)
    with np.errstate(all="ignore"):
        mean = total / count
    sq = np.zeros(c)
    for x in blocks():
        sq += np.nansum((x - mean) ** 2, axis=0)
    with np.errstate(all="ignore"):
        std = np.sqrt(sq / count)
    mean = np.nan_to_num(mean, nan=0.0)
    std = np.where(~np.isfinite(std) | (std < MIN_STD), 1.0, std)
    return Normalizer(mean=mean.astype(np.float64), std=std.astype(np.float64))


class StreamedBatches:
    """The training (or validation) windows of a :class:`WindowStore` as a batch source for
    :func:`models.training.fit_net`: ``lengths`` per sequence, :meth:`subset` one minibatch, :meth:`loss`
    the validation loss (batch by batch)."""

    def __init__(
        self, store: WindowStore, windows: pd.DataFrame, normalizer: Normalizer, flipped: np.ndarray
    ) -> None:
        self.store, self.windows, self.normalizer, self.flipped = store, windows, normalizer, flipped
        self.lengths = torch.from_numpy(
            (windows["stop"] - windows["first"]).to_numpy(dtype=np.int64, copy=True)
        )

    def subset(self, idx: np.ndarray) -> Batch:
        return self.store.batch(self.windows.iloc[idx], self.normalizer, self.flipped[idx])

    def loss(self, net: Any, cfg: TrainConfig, block: int = 512) -> float:
        """:func:`models.training.prefix_loss` of ``net`` over all these sequences (eval mode, no
        gradient): weighted sums per block of sequences of similar length, divided at the end."""
        from torch.nn import functional as fn

        from sightline.models.training import forward_by_length, step_weights

        order = np.argsort(self.lengths.numpy(), kind="stable")
        num, den = 0.0, 0.0
        net.eval()
        with torch.no_grad():
            for lo in range(0, len(order), block):
                sub = self.subset(order[lo : lo + block])
                logits = forward_by_length(net, sub)
                pw = None if cfg.train.pos_weight is None else torch.tensor(cfg.train.pos_weight)
                loss = fn.binary_cross_entropy_with_logits(logits, sub.y, reduction="none", pos_weight=pw)
                w: Tensor = step_weights(sub, cfg.train.earliness_tau_s)
                num += float((loss * w).sum())
                den += float(w.sum())
        net.train()
        return num / max(den, 1e-12)


def data_fingerprint(folder: Path, runs: pd.DataFrame) -> str:
    """:func:`models.tables.fingerprint` of the folder's validated tables, the frames hashed piece by
    piece (the same digest: the frames' row hashes in order, after the same column header)."""
    from sightline.models.tables import FRAMES_OPTIONAL, FRAMES_REQUIRED, RUNS_REQUIRED

    digest = hashlib.sha256()
    present = [c for c in RUNS_REQUIRED if c in runs.columns]
    digest.update(",".join(present).encode())
    digest.update(pd.util.hash_pandas_object(runs[present], index=False).to_numpy().tobytes())
    header = False
    for piece in run_pieces(folder, runs, _frame_dt(folder)):
        cols = [c for c in (*FRAMES_REQUIRED, *FRAMES_OPTIONAL) if c in piece.frames.columns]
        if not header:
            digest.update(",".join(cols).encode())
            header = True
        digest.update(pd.util.hash_pandas_object(piece.frames[cols], index=False).to_numpy().tobytes())
    return digest.hexdigest()


def _frame_dt(folder: Path) -> float:
    from sightline.core.tables import read_meta

    return float(read_meta(Path(folder)).frame_dt_s)


def raw_runs(folder: Path) -> pd.DataFrame:
    """A data folder's ``runs.parquet`` (the columns the models read), not yet validated."""
    from sightline.core.tables import read_table
    from sightline.models.tables import RUNS_OPTIONAL, RUNS_REQUIRED

    return read_table(Path(folder) / RUNS_FILE, RUNS_REQUIRED, RUNS_OPTIONAL)


def folder_runs(folder: Path) -> tuple[pd.DataFrame, float]:
    """The validated runs of a data folder (ok runs with frames, as :func:`models.tables.validate_tables`
    keeps them) and its frame period, from one streamed pass over its frames."""
    frame_dt_s = _frame_dt(folder)
    kept = [piece.runs for piece in run_pieces(folder, raw_runs(folder), frame_dt_s)]
    if not kept:
        raise ModelsError(f"{folder}/{RUNS_FILE}: no completed run with frames")
    return pd.concat(kept, ignore_index=True), frame_dt_s


def fit_final_streamed(
    folder: Path, config: TrainConfig, progress: Callable[[int, float], None] | None = None
) -> Any:
    """:func:`models.evaluation.fit_final` of the data folder ``folder``, streamed (the module
    docstring); ``eval.operating_point`` ``fixed`` or ``held_out`` (``cv`` needs the cross-validation,
    which is not streamed). Returns the :class:`models.training.TrainedModel`."""
    from sightline.models.evaluation import _curves, operating_point_of
    from sightline.models.metrics import run_scores, with_near_miss
    from sightline.models.nets import TTCNet, build_net
    from sightline.models.training import TrainedModel, fit_net, held_out_share, seeded

    cfg = config
    if cfg.eval.operating_point == "cv":
        raise ModelsError("eval.operating_point: cv needs the cross-validation, which is not streamed")
    folder = Path(folder)
    frame_dt_s = _frame_dt(folder)
    with tempfile.TemporaryDirectory(prefix="sightline-windows-") as tmp:
        store = build_store(folder, raw_runs(folder), frame_dt_s, cfg, Path(tmp))
        runs = store.runs
        if len(store.windows) == 0:
            raise ModelsError("no training sequences (every track is shorter than data.min_prefix)")
        train, held = validation_split(store.windows, held_out_share(cfg), cfg.train.seed)
        normalizer = streamed_normalizer(store, train)
        flipped = flip_labels(train, cfg.train.label_flip, np.random.default_rng([cfg.train.seed, 1]))
        source = StreamedBatches(store, train, normalizer, flipped)
        val = None
        if len(held):
            val_flipped = flip_labels(held, cfg.train.label_flip, np.random.default_rng([cfg.train.seed, 2]))
            val = StreamedBatches(store, held, normalizer, val_flipped)
        with seeded(cfg.train.seed, cfg.train.num_threads):
            net = build_net(cfg.model, cfg.data)
            if isinstance(net, TTCNet):
                raise ModelsError("the ttc baseline is fitted in memory (its fit is not streamed)")
            info: dict[str, Any] = {"n_sequences": len(train), "n_flipped": int(flipped.sum())}
            if val is not None:
                info["n_val_sequences"] = len(held)
            history, stopping = fit_net(net, source, cfg, progress, val)
            info.update(stopping)
    net.eval()
    model = TrainedModel(
        config=cfg,
        net=net,
        normalizer=normalizer,
        fingerprint=data_fingerprint(folder, runs),
        history=history,
        fit_info=info,
        versions={"torch": torch.__version__},
    )
    if cfg.eval.operating_point == "held_out":
        if len(held) == 0:
            raise ModelsError(
                "eval.operating_point: held_out needs training runs held out (train.val_share > 0)"
            )
        held_ids = held["run_id"].unique()
        parts = []
        for piece in run_pieces(folder, runs, frame_dt_s):
            ids = piece.runs["run_id"][piece.runs["run_id"].isin(held_ids)].to_numpy()
            if len(ids):
                curves = _curves(net, normalizer, build_tracks(piece, cfg.data), piece.runs, cfg, ids)
                parts.append(with_near_miss(run_scores(curves, piece.runs), piece.runs))
        model.fit_info.update(operating_point_of(pd.concat(parts, ignore_index=True), cfg, "held_out"))
    return model
