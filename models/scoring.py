"""Full-sequence scoring: prefix-level predictions on windows and per-frame probabilities on tracks."""

from __future__ import annotations

import numpy as np
import pandas as pd
import torch

from sightline.core.tables import SCORE_COLUMNS, TRACK_SCORE_COLUMNS
from sightline.models.dataset import Normalizer, TrackSet, build_tracks, make_batch, window_batch
from sightline.models.errors import ModelsError
from sightline.models.nets import CausalNet
from sightline.models.tables import MODES, DataFolder, validate_tables
from sightline.models.training import TrainedModel


def _forward(net: CausalNet, x: torch.Tensor) -> np.ndarray:
    with torch.inference_mode():
        return torch.sigmoid(net(x)).numpy()


def check_finite(probability: np.ndarray, keys: pd.DataFrame | None = None) -> None:
    """Refuse (:class:`ModelsError`) probabilities that are not all finite: the net overflowed on these
    inputs (weights or ``normalization.json`` far out of range), and no score or metric may come from
    them. ``keys``: the rows' ``run_id``/``frame`` (same order), to name the first one."""
    bad = ~np.isfinite(probability)
    if not bad.any():
        return
    first = int(np.flatnonzero(bad)[0])
    where = ""
    if keys is not None and {"run_id", "frame"} <= set(keys.columns):
        row = keys.iloc[first]
        where = f" (first: run {row['run_id']}, frame {row['frame']})"
    raise ModelsError(
        f"the model's collision probability is not a number on {int(bad.sum())} of {len(probability)} "
        f"frames{where}: its weights or normalization.json overflow on these inputs"
    )


def predict_windows(
    net: CausalNet, tracks: TrackSet, windows: pd.DataFrame, normalizer: Normalizer, batch_size: int = 512
) -> tuple[np.ndarray, np.ndarray]:
    """Prefix samples of ``windows``: labels and probabilities, each (n_prefixes,), one per supervised
    step (prefix length >= ``min_prefix``), in window order."""
    ys: list[np.ndarray] = []
    ps: list[np.ndarray] = []
    for lo in range(0, len(windows), batch_size):
        b = window_batch(tracks, windows.iloc[lo : lo + batch_size], normalizer)
        prob = _forward(net, b.x)
        m = b.mask.numpy() > 0
        ys.append(b.y.numpy()[m])
        ps.append(prob[m])
        check_finite(prob[m])
    if not ys:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(ys), np.concatenate(ps)


def score_tracks(
    net: CausalNet,
    tracks: TrackSet,
    normalizer: Normalizer,
    track_ids: np.ndarray | None = None,
    batch_size: int = 256,
) -> pd.DataFrame:
    """Probability at every frame of whole tracks (the model run from each track's first frame).

    Returns :data:`core.tables.TRACK_SCORE_COLUMNS` (``run_id, frame, ego_id, target_id, probability,
    mode, step``; ``step`` = 1-based prefix length), rows in track then frame order.
    """
    ids = np.arange(tracks.n_tracks) if track_ids is None else np.asarray(track_ids, dtype=np.int64)
    lengths = tracks.offsets[ids + 1] - tracks.offsets[ids]
    order = ids[np.argsort(lengths, kind="stable")]
    prob = np.zeros(len(tracks.frame), dtype=np.float64)
    for lo in range(0, len(order), batch_size):
        chunk = order[lo : lo + batch_size]
        starts, stops = tracks.offsets[chunk], tracks.offsets[chunk + 1]
        p = _forward(net, make_batch(tracks, starts, stops, normalizer).x)
        for b, (a, e) in enumerate(zip(starts, stops, strict=True)):
            prob[a:e] = p[b, : e - a]
    parts: list[np.ndarray] = [np.arange(tracks.offsets[i], tracks.offsets[i + 1]) for i in ids]
    rows = np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, dtype=np.int64)
    track_of_row = np.repeat(ids, lengths)
    step = rows - tracks.offsets[track_of_row] + 1
    keys = tracks.keys.iloc[track_of_row]
    values = (
        keys["run_id"].to_numpy(),
        tracks.frame[rows],
        keys["ego_id"].to_numpy(),
        keys["target_id"].to_numpy(),
        prob[rows],
        np.asarray(MODES, dtype=object)[tracks.mode[rows]],
        step,
    )
    out = pd.DataFrame(dict(zip(TRACK_SCORE_COLUMNS, values, strict=True)))
    check_finite(out["probability"].to_numpy(), out)
    return out


def score_frames(
    model: TrainedModel,
    frames: pd.DataFrame | DataFolder,
    runs: pd.DataFrame | None = None,
    frame_dt_s: float | None = None,
) -> pd.DataFrame:
    """The ``scores.parquet`` table for ``frames`` (all of its (run, ego, target) tracks; with ``runs``
    only ok runs): :data:`core.tables.SCORE_COLUMNS` (``run_id, frame, ego_id, target_id, probability,
    mode``). Tables in memory are validated with ``frame_dt_s`` (see
    :func:`models.tables.validate_tables`)."""
    if isinstance(frames, DataFolder):
        data = frames
    else:
        if runs is None:
            ids = frames["run_id"].unique()
            runs = pd.DataFrame({"run_id": ids, "collision": False, "collision_frame": -1, "status": "ok"})
        data = validate_tables(runs, frames, frame_dt_s=frame_dt_s)
    tracks = build_tracks(data, model.config.data)
    out = score_tracks(model.net, tracks, model.normalizer)
    return out[list(SCORE_COLUMNS)]
