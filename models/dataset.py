"""Per-track feature sequences, training windows and padded batches.

One **track** is the frame-ordered rows of one (run, ego, target) pair. Its per-frame input is eq. (11)
``[d_m, theta_rad, psi_rad, v_mps]`` (optionally angles as sin/cos, the mode one-hot, the V2V
message age and the ego's own speed). Missing values (mode ``none``, and psi/v on a track's first
frame) are handled by **holding** the track's last observed value per channel; a channel not yet
observed is 0 after normalisation (the training mean). With ``mode_onehot`` the model also sees that
the frame is unobserved.

Training and prefix-level evaluation use one **window** per track (see
:class:`models.config.WindowConfig`); run-level metrics and scoring apply the model to whole tracks.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import torch

from sightline.core.tables import (
    FEATURE_COLUMNS,
    GT_GEOMETRY_COLUMNS,
    GT_MOTION_COLUMNS,
    INTENT_COLUMNS,
    Mode,
)
from sightline.models.config import DataConfig
from sightline.models.errors import DataTableError, ModelsError
from sightline.models.tables import MODES, DataFolder

MODE_CODES = {m: i for i, m in enumerate(MODES)}

FEATURE_SOURCES: dict[str, tuple[str, ...]] = {
    "fused": FEATURE_COLUMNS,
    "gt": (*GT_GEOMETRY_COLUMNS, *GT_MOTION_COLUMNS),
}
"""Frame columns of eq. (11)'s four features per ``data.features`` (the oracle reads the truth, with
every frame observed)."""

INV_TTC_CAP_HZ = 10.0
"""Cap of the ``v2v_inv_ttc_hz`` channel (``data.v2v_ttc``): a TTC under 0.1 s (one frame is 0.135 s)
counts as 0.1 s, so a TTC of 0 (already in the conflict area) stays finite."""


def channel_names(cfg: DataConfig) -> list[str]:
    """Names of the model's input channels, in order."""
    names = ["d_m", "theta_rad", "psi_rad", "v_mps"]
    if cfg.angles == "sincos":
        names = ["d_m", "sin_theta", "cos_theta", "sin_psi", "cos_psi", "v_mps"]
    if cfg.mode_onehot:
        names += [f"mode_{m}" for m in MODES]
    if cfg.message_age:
        names.append("v2v_age_s")
    if cfg.v2v_ttc:
        names += ["v2v_inv_ttc_hz", "v2v_ttc_known"]
    if cfg.ego_speed:
        names.append("ego_speed_mps")
    return names


def n_channels(cfg: DataConfig) -> int:
    """Number of model input channels for ``cfg``."""
    return len(channel_names(cfg))


def n_held(cfg: DataConfig) -> int:
    """Number of leading channels that are held through missing frames (the kinematic features)."""
    return 6 if cfg.angles == "sincos" else 4


def raw_channels(
    d: np.ndarray,
    theta: np.ndarray,
    psi: np.ndarray,
    v: np.ndarray,
    mode: np.ndarray,
    age: np.ndarray,
    cfg: DataConfig,
    ego_speed: np.ndarray | None = None,
    v2v_ttc: np.ndarray | None = None,
) -> np.ndarray:
    """Unfilled channels, shape (n, C): kinematic ones NaN where not observed, extras always finite.

    ``mode``: int codes (0 ego, 1 coop, 2 none); ``age``: message age in s (NaN → 0); ``ego_speed``:
    the ego's speed in m/s (needed when ``cfg.ego_speed``); ``v2v_ttc``: the ``v2v_ttc_s`` column
    (needed when ``cfg.v2v_ttc``).
    """
    none = mode == MODE_CODES[Mode.NONE]
    d, theta, psi, v = (np.where(none, np.nan, a.astype(np.float64)) for a in (d, theta, psi, v))
    cols: list[np.ndarray]
    if cfg.angles == "sincos":
        cols = [d, np.sin(theta), np.cos(theta), np.sin(psi), np.cos(psi), v]
    else:
        cols = [d, theta, psi, v]
    if cfg.mode_onehot:
        cols += [(mode == i).astype(np.float64) for i in range(len(MODES))]
    if cfg.message_age:
        cols.append(np.nan_to_num(age.astype(np.float64), nan=0.0))
    if cfg.v2v_ttc:
        if v2v_ttc is None:
            raise ModelsError("data.v2v_ttc: the V2V intent TTC (v2v_ttc_s) is needed for every frame")
        cols += list(intent_channels(np.asarray(v2v_ttc, dtype=np.float64)))
    if cfg.ego_speed:
        if ego_speed is None:
            raise ModelsError("data.ego_speed: the ego's speed (ego_speed_mps) is needed for every frame")
        cols.append(np.asarray(ego_speed, dtype=np.float64))
    return np.stack(cols, axis=1)


def intent_channels(ttc_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(v2v_inv_ttc_hz, v2v_ttc_known)`` from the ``v2v_ttc_s`` column (n,) (NaN: no usable message;
    ``inf``: a message, and no collision predicted): 1 / TTC capped at :data:`INV_TTC_CAP_HZ` (0 for
    ``inf`` and NaN), and 1 where a message gave the value."""
    known = ~np.isnan(ttc_s)
    safe = np.where(known, np.maximum(ttc_s, 1.0 / INV_TTC_CAP_HZ), np.inf)
    return 1.0 / safe, known.astype(np.float64)


FrameInputs = tuple[
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray | None,
    np.ndarray | None,
]
"""``(d, theta, psi, v, mode codes, age, ego speed or None, V2V intent TTC or None)`` per frame row, as
:func:`raw_channels` takes them."""


def frame_inputs(frames: pd.DataFrame, cfg: DataConfig) -> FrameInputs:
    """The per-row inputs of :func:`raw_channels` from frame rows: eq. (11)'s features from the columns
    ``cfg.features`` names (:data:`FEATURE_SOURCES`; the oracle's rows all count as observed, mode
    ``ego``), the V2V message age (0 where absent), with ``cfg.ego_speed`` ``ego_speed_mps`` and with
    ``cfg.v2v_ttc`` ``v2v_ttc_s``.
    Training (:func:`build_tracks`) and scoring read the frames through this one function."""
    columns = FEATURE_SOURCES[cfg.features]
    (intent,) = INTENT_COLUMNS
    extra = {"v2v_age_s": cfg.message_age, "ego_speed_mps": cfg.ego_speed, intent: cfg.v2v_ttc}
    needed = [*columns, *(c for c, on in extra.items() if on)]
    missing = [c for c in needed if c not in frames.columns]
    if missing:
        why = {
            "v2v_age_s": "data.message_age",
            "ego_speed_mps": "data.ego_speed",
            intent: "data.v2v_ttc",
        }.get(
            missing[0], f"data.features={cfg.features}; ground-truth motion is written by a sensed simulate"
        )
        raise DataTableError(f"frames.parquet: missing column {missing[0]!r} (needed by {why})")
    n = len(frames)
    mode: np.ndarray = (
        np.full(n, MODE_CODES[Mode.EGO], dtype=np.int8)
        if cfg.features == "gt"
        else frames["mode"].astype(str).map(MODE_CODES).to_numpy(dtype=np.int8)
    )
    age = (
        frames["v2v_age_s"].fillna(0.0).to_numpy(dtype=np.float64)
        if "v2v_age_s" in frames.columns
        else np.zeros(n)
    )
    d, theta, psi, v = (frames[c].to_numpy(dtype=np.float64) for c in columns)
    speed = frames["ego_speed_mps"].to_numpy(dtype=np.float64) if cfg.ego_speed else None
    ttc = frames[intent].to_numpy(dtype=np.float64) if cfg.v2v_ttc else None
    return d, theta, psi, v, mode, age, speed, ttc


MIN_STD = 1e-6
"""Smallest std a normaliser divides by: a fitted channel that varies less gets 1, and a
``normalization.json`` std below it is refused."""


@dataclass(frozen=True)
class Normalizer:
    """Per-channel ``(x - mean) / std``; NaN (never observed) becomes 0. Fitted on training rows only."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray) -> Normalizer:
        """Fit on held (but not zero-filled) rows ``x`` of shape (n, C); NaN ignored."""
        with np.errstate(all="ignore"):
            mean = np.nanmean(x, axis=0) if len(x) else np.zeros(x.shape[1])
            std = np.nanstd(x, axis=0) if len(x) else np.ones(x.shape[1])
        mean = np.nan_to_num(mean, nan=0.0)
        std = np.where(~np.isfinite(std) | (std < MIN_STD), 1.0, std)
        return cls(mean=mean.astype(np.float64), std=std.astype(np.float64))

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Normalised float32 copy of ``x`` (n, C) with NaN → 0 (a value beyond float32 becomes inf, and
        what the net makes of it is checked by :func:`models.scoring.check_finite`)."""
        with np.errstate(over="ignore"):
            return np.nan_to_num((x - self.mean) / self.std, nan=0.0).astype(np.float32)

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict (``mean``, ``std`` lists)."""
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_json(cls, data: dict[str, Any], n: int) -> Normalizer:
        """Inverse of :meth:`to_json`; raises ``ValueError`` unless both lists have length ``n``, every mean
        is finite and every std finite and at least :data:`MIN_STD`."""
        mean = np.asarray(data["mean"], dtype=np.float64)
        std = np.asarray(data["std"], dtype=np.float64)
        shaped = mean.shape == (n,) and std.shape == (n,)
        if not shaped or not np.all(np.isfinite(mean) & np.isfinite(std) & (std >= MIN_STD)):
            raise ValueError(f"expected {n} finite means and {n} finite stds of at least {MIN_STD:g}")
        return cls(mean=mean, std=std)

    def dumps(self) -> str:
        """JSON text of :meth:`to_json`."""
        return json.dumps(self.to_json())


@dataclass(frozen=True)
class TrackSet:
    """All tracks of a data folder, rows concatenated in (run, ego, target, frame) order.

    ``keys``: one row per track (run_id, ego_id, target_id, collision, collision_frame); ``offsets``
    (n_tracks + 1,) row bounds; ``held`` (n_rows, C) channels after holding (NaN before the first
    observation); ``frame``, ``mode`` (codes), ``gt_d_m`` per row; ``time_to_collision_s`` per row
    (collision frame - frame, times ``frame_dt_s``; NaN on non-collision runs); ``label`` per row (0/1
    by :class:`models.config.LabelConfig`); ``frame_dt_s``: the data's frame period
    (:attr:`models.tables.DataFolder.frame_dt_s`).
    """

    keys: pd.DataFrame
    offsets: np.ndarray
    held: np.ndarray
    frame: np.ndarray
    mode: np.ndarray
    gt_d_m: np.ndarray
    time_to_collision_s: np.ndarray
    label: np.ndarray
    cfg: DataConfig
    frame_dt_s: float

    @property
    def n_tracks(self) -> int:
        """Number of tracks."""
        return len(self.keys)


def hold_forward(raw: np.ndarray, track: np.ndarray, n_hold: int) -> np.ndarray:
    """Forward-fill NaN in the first ``n_hold`` channels of ``raw`` (n, C) within each ``track`` id."""
    out = raw.copy()
    if n_hold and len(raw):
        filled = pd.DataFrame(raw[:, :n_hold]).groupby(track, sort=False).ffill().to_numpy()
        out[:, :n_hold] = filled
    return out


def build_tracks(data: DataFolder, cfg: DataConfig) -> TrackSet:
    """Split the folder's frames into tracks and compute held channels, labels and times to collision
    (in seconds of the data's frame period, ``data.frame_dt_s``)."""
    frames = data.frames
    runs = data.runs.set_index("run_id")
    frames = frames[frames["run_id"].isin(runs.index)]
    track = frames.groupby(["run_id", "ego_id", "target_id"], sort=False).ngroup().to_numpy()
    if len(track) and np.any(np.diff(track) < 0):
        raise ModelsError("frames must be sorted by (run_id, ego_id, target_id, frame)")
    starts = np.flatnonzero(np.r_[True, np.diff(track) != 0]) if len(track) else np.zeros(0, dtype=np.int64)
    offsets = np.r_[starts, len(track)].astype(np.int64)
    keys = frames.iloc[starts][["run_id", "ego_id", "target_id"]].reset_index(drop=True)
    keys["collision"] = runs.loc[keys["run_id"], "collision"].to_numpy(dtype=bool)
    keys["collision_frame"] = runs.loc[keys["run_id"], "collision_frame"].to_numpy(dtype=np.int64)
    d, theta, psi, v, mode, age, speed, ttc_s = frame_inputs(frames, cfg)
    raw = raw_channels(d, theta, psi, v, mode, age, cfg, speed, ttc_s)
    held = hold_forward(raw, track, n_held(cfg))
    frame = frames["frame"].to_numpy(dtype=np.int64)
    row_collision = keys["collision"].to_numpy()[track] if len(track) else np.zeros(0, dtype=bool)
    row_cf = keys["collision_frame"].to_numpy()[track] if len(track) else np.zeros(0, dtype=np.int64)
    ttc = np.where(row_collision & (row_cf >= 0), (row_cf - frame) * data.frame_dt_s, np.nan)
    if cfg.label.kind == "run":
        label = row_collision.astype(np.float32)
    else:
        label = (row_collision & (ttc >= 0) & (ttc <= cfg.label.horizon_s)).astype(np.float32)
    return TrackSet(
        keys=keys,
        offsets=offsets,
        held=held,
        frame=frame,
        mode=mode,
        gt_d_m=frames["gt_d_m"].to_numpy(dtype=np.float64),
        time_to_collision_s=ttc,
        label=label,
        cfg=cfg,
        frame_dt_s=data.frame_dt_s,
    )


def track_stop(tracks: TrackSet, i: int) -> int:
    """Exclusive row bound of track ``i`` for evaluation: collision tracks end at the collision frame."""
    lo, hi = int(tracks.offsets[i]), int(tracks.offsets[i + 1])
    cf = int(tracks.keys["collision_frame"].iat[i])
    if bool(tracks.keys["collision"].iat[i]) and cf >= 0:
        hi = lo + int(np.searchsorted(tracks.frame[lo:hi], cf, side="right"))
    return hi


def make_windows(tracks: TrackSet, track_ids: np.ndarray | None = None) -> pd.DataFrame:
    """One window per track: columns ``track, first, start, stop`` (global rows: the sequence fed to
    the model is ``[first, stop)``, the supervised window ``[start, stop)``), ``run_id``, ``collision``.
    Tracks with fewer than ``min_prefix`` frames in their sequence are dropped."""
    cfg = tracks.cfg
    ids = np.arange(tracks.n_tracks) if track_ids is None else np.asarray(track_ids)
    rows: list[tuple[int, int, int, int]] = []
    for i in (int(v) for v in ids):
        lo = int(tracks.offsets[i])
        stop = track_stop(tracks, i)
        if stop <= lo:
            continue
        if cfg.window.anchor == "full":
            start = lo
        else:
            end = stop - 1
            if cfg.window.anchor == "event" and not bool(tracks.keys["collision"].iat[i]):
                gd = tracks.gt_d_m[lo:stop]
                if np.any(np.isfinite(gd)):
                    end = lo + int(np.nanargmin(gd))
            stop = end + 1
            start = max(lo, stop - cfg.window.length)
        first = lo if cfg.window.warmup == "track" else start
        if stop - first >= cfg.min_prefix:
            rows.append((i, first, start, stop))
    out = pd.DataFrame(rows, columns=["track", "first", "start", "stop"], dtype=np.int64)
    out["run_id"] = tracks.keys["run_id"].to_numpy()[out["track"].to_numpy()]
    out["collision"] = tracks.keys["collision"].to_numpy()[out["track"].to_numpy()]
    return out


def split_folds(
    windows: pd.DataFrame, n_folds: int, seed: int, setting: str | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``StratifiedGroupKFold`` over sequences (``windows`` rows), groups = run_id, y = collision.
    Returns (train_index, test_index) pairs into ``windows``; too few runs of a class is a
    :class:`ModelsError` naming ``setting`` (default ``eval.folds=<n_folds>``)."""
    from sklearn.model_selection import StratifiedGroupKFold

    per_run = windows.groupby("run_id")["collision"].first()
    counts = per_run.value_counts()
    if len(counts) < 2 or int(counts.min()) < n_folds:
        raise ModelsError(
            f"{setting or f'eval.folds={n_folds}'} needs at least {n_folds} collision and {n_folds} "
            f"non-collision runs (have {int(counts.get(True, 0))} and {int(counts.get(False, 0))})"
        )
    y = windows["collision"].to_numpy().astype(int)
    groups = windows["run_id"].to_numpy()
    digest = hashlib.blake2b(y.tobytes() + groups.dtype.str.encode() + groups.tobytes()).digest()
    key = (n_folds, seed, digest)
    if groups.dtype.kind in "biu" and key in _SPLITS:
        return list(_SPLITS[key])
    sgkf = StratifiedGroupKFold(n_splits=n_folds, shuffle=True, random_state=seed)
    folds = []
    for tr, te in sgkf.split(np.zeros(len(y)), y, groups):
        tr.setflags(write=False)
        te.setflags(write=False)
        folds.append((tr, te))
    if groups.dtype.kind in "biu":  # the bytes of other run ids (objects) would not name them
        if len(_SPLITS) >= SPLIT_CACHE_SIZE:
            _SPLITS.pop(next(iter(_SPLITS)))
        _SPLITS[key] = folds
    return list(folds)


SPLIT_CACHE_SIZE = 16
"""Splits :func:`split_folds` keeps per process, oldest out first: every fold of every model kind and
variant of a study's training set splits the same windows (the folds, then each fold's validation
runs), a third of a second each time; the split depends on nothing but the labels, runs, fold count
and seed, so a kept one is the one sklearn would give again."""
_SPLITS: dict[tuple[int, int, bytes], list[tuple[np.ndarray, np.ndarray]]] = {}


def validation_split(windows: pd.DataFrame, share: float, seed: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(training, validation) windows for early stopping: the validation runs are the first fold of
    ``round(1 / share)`` :func:`split_folds` folds (grouped by run, stratified by collision), so no run
    has sequences on both sides; ``share`` 0 gives all windows and an empty validation set."""
    if share <= 0:
        return windows, windows.iloc[:0]
    n_folds = max(2, round(1 / share))
    setting = (
        f"train.val_share={share:g} (to train on every run: train.val_share=0 with "
        "eval.operating_point=fixed)"
    )
    tr, va = split_folds(windows, n_folds, seed, setting)[0]
    return windows.iloc[tr].reset_index(drop=True), windows.iloc[va].reset_index(drop=True)


def window_rows(windows: pd.DataFrame) -> np.ndarray:
    """All global row indices of the sequences of ``windows`` (``first`` to ``stop``)."""
    if len(windows) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.concatenate([np.arange(a, b) for a, b in zip(windows["first"], windows["stop"], strict=True)])


@dataclass(frozen=True)
class Batch:
    """Padded batch. ``x`` (B, T, C) float32 normalised; ``y`` (B, T) labels; ``mask`` (B, T) 1 on
    supervised steps (valid and prefix length >= ``min_prefix``); ``valid`` (B, T) 1 on real steps;
    ``tta_s`` (B, T) seconds to the collision (NaN if none); ``lengths`` (B,)."""

    x: torch.Tensor
    y: torch.Tensor
    mask: torch.Tensor
    valid: torch.Tensor
    tta_s: torch.Tensor
    lengths: torch.Tensor


def make_batch(
    tracks: TrackSet,
    starts: np.ndarray,
    stops: np.ndarray,
    normalizer: Normalizer,
    flipped: np.ndarray | None = None,
    supervise_from: np.ndarray | None = None,
) -> Batch:
    """Pad the row ranges ``[starts[b], stops[b])`` into a :class:`Batch`.

    ``flipped`` (B,) bool: sequences whose labels are all set to 0 (label flipping).
    ``supervise_from`` (B,) global rows: steps before it are fed but not supervised (warm-up).
    """
    lengths = (np.asarray(stops) - np.asarray(starts)).astype(np.int64)
    B, T, C = len(lengths), int(lengths.max()) if len(lengths) else 0, tracks.held.shape[1]
    x = np.zeros((B, T, C), dtype=np.float32)
    y = np.zeros((B, T), dtype=np.float32)
    valid = np.zeros((B, T), dtype=np.float32)
    tta = np.full((B, T), np.nan, dtype=np.float32)
    for b, (a, e) in enumerate(zip(starts, stops, strict=True)):
        n = int(e - a)
        x[b, :n] = normalizer.apply(tracks.held[a:e])
        y[b, :n] = 0.0 if flipped is not None and flipped[b] else tracks.label[a:e]
        valid[b, :n] = 1.0
        tta[b, :n] = tracks.time_to_collision_s[a:e]
    mask = valid.copy()
    mask[:, : tracks.cfg.min_prefix - 1] = 0.0
    if supervise_from is not None:
        offset = (np.asarray(supervise_from) - np.asarray(starts))[:, None]
        mask[np.arange(T)[None, :] < offset] = 0.0
    return Batch(
        x=torch.from_numpy(x),
        y=torch.from_numpy(y),
        mask=torch.from_numpy(mask),
        valid=torch.from_numpy(valid),
        tta_s=torch.from_numpy(tta),
        lengths=torch.from_numpy(lengths),
    )


def flip_labels(windows: pd.DataFrame, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Bool (n_windows,): a random ``round(fraction * n_collision)`` of the collision windows, to be
    relabelled as non-collision."""
    flipped = np.zeros(len(windows), dtype=bool)
    pos = np.flatnonzero(windows["collision"].to_numpy())
    n_flip = round(fraction * len(pos))
    if n_flip:
        flipped[rng.choice(pos, size=n_flip, replace=False)] = True
    return flipped


def window_batch(
    tracks: TrackSet, windows: pd.DataFrame, normalizer: Normalizer, flipped: np.ndarray | None = None
) -> Batch:
    """:func:`make_batch` of the sequences of ``windows``, supervised on the window frames."""
    return make_batch(
        tracks,
        windows["first"].to_numpy(),
        windows["stop"].to_numpy(),
        normalizer,
        flipped=flipped,
        supervise_from=windows["start"].to_numpy(),
    )
