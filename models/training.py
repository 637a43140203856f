"""Training: per-step masked BCE over padded prefixes, the TTC fit, and :func:`train_model`."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import pandas as pd
import torch
from torch import Tensor
from torch.nn import functional as fn

from sightline.models.config import ModelKind, TrainConfig
from sightline.models.dataset import (
    Batch,
    Normalizer,
    TrackSet,
    build_tracks,
    flip_labels,
    make_windows,
    validation_split,
    window_batch,
    window_rows,
)
from sightline.models.errors import ModelsError
from sightline.models.nets import CausalNet, TTCNet, build_net
from sightline.models.tables import DataFolder, fingerprint, validate_tables


@contextlib.contextmanager
def torch_threads(num_threads: int) -> Iterator[None]:
    """``num_threads`` torch CPU threads inside, the previous count after: results of a model then do
    not depend on the process it runs in (a pool worker or the parent)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(num_threads)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _set_deterministic(mode: bool) -> None:
    """``torch.use_deterministic_algorithms(mode)`` without its import of ``torch._inductor`` (to set
    Inductor's own flag): these models are never compiled, and that import costs 3 s or more in every
    process that trains (each training task of a study's pool). Same ATen switch; the public call
    where this torch lacks it or Inductor is loaded anyway."""
    setter = getattr(torch._C, "_set_deterministic_algorithms", None)
    if setter is None or "torch._inductor" in sys.modules:
        torch.use_deterministic_algorithms(mode)
    else:
        setter(mode, warn_only=False)


@contextlib.contextmanager
def seeded(seed: int, num_threads: int = 1) -> Iterator[None]:
    """Seed torch, force deterministic algorithms and ``num_threads`` CPU threads; restore after.

    Deterministic mode would also fill every new uninitialised tensor with NaN (a debugging aid that
    changes no result of code that writes before it reads): off inside, since it was a fifth of an
    LSTM epoch (oneDNN's RNN workspaces) and a fourteenth of a TCN one."""
    deterministic = torch.are_deterministic_algorithms_enabled()
    fill = torch._C._get_deterministic_fill_uninitialized_memory()
    torch.manual_seed(seed)
    _set_deterministic(True)
    torch._C._set_deterministic_fill_uninitialized_memory(False)
    try:
        with torch_threads(num_threads):
            yield
    finally:
        torch._C._set_deterministic_fill_uninitialized_memory(fill)
        _set_deterministic(deterministic)


def step_weights(batch: Batch, earliness_tau_s: float | None) -> Tensor:
    """Loss weight per step (B, T): the supervision mask, times ``exp(-max(0, t_c - t) / tau)`` on
    positive steps when ``earliness_tau_s`` is set."""
    w = batch.mask
    if earliness_tau_s is not None:
        tta = torch.nan_to_num(batch.tta_s, nan=0.0).clamp_min(0.0)
        early = torch.where(batch.y > 0.5, torch.exp(-tta / earliness_tau_s), torch.ones_like(tta))
        w = w * early
    return w


def prefix_loss(
    logits: Tensor, batch: Batch, earliness_tau_s: float | None = None, pos_weight: float | None = None
) -> Tensor:
    """Weighted mean BCE over all supervised steps: equals the mean over the separate prefixes
    ``X_1:t`` (t >= min_prefix) of ``BCE(f(X_1:t), y_t)`` because the nets are causal."""
    pw = None if pos_weight is None else torch.tensor(pos_weight)
    loss = fn.binary_cross_entropy_with_logits(logits, batch.y, reduction="none", pos_weight=pw)
    w = step_weights(batch, earliness_tau_s)
    return (loss * w).sum() / w.sum().clamp_min(1e-12)


def _subset(batch: Batch, idx: np.ndarray) -> Batch:
    t = torch.from_numpy(idx)
    n = int(batch.lengths[t].max())
    return Batch(
        x=batch.x[t, :n],
        y=batch.y[t, :n],
        mask=batch.mask[t, :n],
        valid=batch.valid[t, :n],
        tta_s=batch.tta_s[t, :n],
        lengths=batch.lengths[t],
    )


RECURRENT_KINDS = frozenset({ModelKind.LSTM.value, ModelKind.GRU.value})
"""Model kinds whose nets step through time (``train.batching: recurrent`` sorts their batches by length)."""


def batching_of(cfg: TrainConfig) -> str:
    """The batching ``cfg.train.batching`` means for ``cfg.model.name``: ``random`` or ``length``."""
    mode = cfg.train.batching
    if mode == "recurrent":
        return "length" if cfg.model.name in RECURRENT_KINDS else "random"
    return mode


def epoch_batches(
    lengths: np.ndarray, batch_size: int, batching: str, rng: np.random.Generator
) -> list[np.ndarray]:
    """The batches (sequence indices) of one epoch, ``train.batching``: ``random`` cuts a permutation
    into runs of ``batch_size``; ``length`` sorts the permutation by sequence length (stable, so equal
    lengths stay in random order), cuts it and permutes the batches, so each batch pads to little."""
    n = len(lengths)
    order = rng.permutation(n)
    if batching == "length":
        order = order[np.argsort(lengths[order], kind="stable")]
    batches = [order[lo : lo + batch_size] for lo in range(0, n, batch_size)]
    if batching == "length":
        batches = [batches[i] for i in rng.permutation(len(batches))]
    return batches


class BatchSource(Protocol):
    """Training sequences :func:`fit_net` takes in place of one padded :class:`Batch` (the streamed fit,
    :class:`models.streamed.StreamedBatches`): ``lengths`` per sequence, ``subset(idx)`` the padded
    minibatch of sequences ``idx`` (what ``_subset`` of the whole batch gives), ``loss(net, cfg)`` the
    :func:`prefix_loss` over all of them in eval mode."""

    lengths: Tensor

    def subset(self, idx: np.ndarray) -> Batch: ...

    def loss(self, net: CausalNet, cfg: TrainConfig) -> float: ...


def fit_net(
    net: CausalNet,
    batch: Batch | BatchSource,
    cfg: TrainConfig,
    progress: Callable[[int, float], None] | None = None,
    val: Batch | BatchSource | None = None,
) -> tuple[list[float], dict[str, Any]]:
    """Adam on :func:`prefix_loss` over shuffled minibatches of ``batch``; returns the mean training
    loss per epoch and, with a validation batch ``val``, ``val_loss`` (per epoch), ``best_epoch``
    (1-based) and ``best_val_loss``: training stops after ``cfg.train.patience`` epochs without a new
    best validation loss, and ``net`` ends with the weights of the best epoch. Call inside
    :func:`seeded` for reproducibility."""
    opt = torch.optim.Adam(net.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay)
    rng = np.random.default_rng(cfg.train.seed)
    history: list[float] = []
    val_loss: list[float] = []
    best, best_state = -1, None
    net.train()
    for epoch in range(cfg.train.epochs):
        total, count = 0.0, 0
        for idx in epoch_batches(batch.lengths.numpy(), cfg.train.batch_size, batching_of(cfg), rng):
            sub = _subset(batch, idx) if isinstance(batch, Batch) else batch.subset(idx)
            opt.zero_grad()
            loss = prefix_loss(net(sub.x), sub, cfg.train.earliness_tau_s, cfg.train.pos_weight)
            loss.backward()
            if cfg.train.grad_clip is not None:
                torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.train.grad_clip)
            opt.step()
            total += loss.item() * len(sub.lengths)
            count += len(sub.lengths)
        history.append(total / max(count, 1))
        if progress is not None:
            progress(epoch, history[-1])
        if val is not None:
            val_loss.append(_loss_of(net, val, cfg) if isinstance(val, Batch) else val.loss(net, cfg))
            if best < 0 or val_loss[-1] < val_loss[best]:
                best, best_state = epoch, {k: t.detach().clone() for k, t in net.state_dict().items()}
            elif epoch - best >= cfg.train.patience:
                break
    if best_state is not None:
        net.load_state_dict(best_state)
    net.eval()
    if val is None:
        return history, {}
    return history, {"val_loss": val_loss, "best_epoch": best + 1, "best_val_loss": val_loss[best]}


def _loss_of(net: CausalNet, batch: Batch, cfg: TrainConfig) -> float:
    """:func:`prefix_loss` of ``net`` on the whole ``batch`` in eval mode (no dropout, no gradient),
    the logits from :func:`forward_by_length` (the loss of one ``net(batch.x)``, a third of the work)."""
    net.eval()
    with torch.no_grad():
        logits = forward_by_length(net, batch)
        loss = prefix_loss(logits, batch, cfg.train.earliness_tau_s, cfg.train.pos_weight).item()
    net.train()
    return float(loss)


def forward_by_length(net: CausalNet, batch: Batch, chunk: int = 128) -> Tensor:
    """Logits (B, T) of ``batch`` computed in chunks of ``chunk`` sequences of similar length, each
    chunk cut to its longest sequence, so few padded steps are computed (those past it get 0). The nets
    are causal and each row of a batch is computed on its own, so every real step's logit is the one
    ``net(batch.x)`` gives, and so is a loss masked to the real steps: to float rounding (a GEMM over
    other rows may round an ulp apart; the paper_replication fits measured came out bit for bit the
    same). Call without gradients (in eval)."""
    lengths = batch.lengths.numpy()
    out = torch.zeros(batch.x.shape[:2], dtype=batch.x.dtype)
    order = np.argsort(lengths, kind="stable")
    for lo in range(0, len(order), chunk):
        idx = torch.from_numpy(order[lo : lo + chunk])
        n = int(lengths[order[lo : lo + chunk]].max())
        out[idx, :n] = net(batch.x[idx, :n])
    return out


def fit_ttc(net: TTCNet, batch: Batch, normalizer: Normalizer) -> dict[str, float]:
    """Fit the TTC baseline on the supervised steps of ``batch``: a 1-D logistic regression of the label
    on the box TTC (:meth:`models.nets.TTCNet.time_to_conflict`).

    Returns ``coef``, ``intercept`` and ``threshold_s``, the TTC below which it warns (probability 0.5).
    """
    from sklearn.linear_model import LogisticRegression

    net.mean.copy_(torch.from_numpy(normalizer.mean).float())
    net.std.copy_(torch.from_numpy(normalizer.std).float())
    m = batch.mask > 0
    y = batch.y[m].numpy().astype(int)
    if len(np.unique(y)) < 2:
        raise ModelsError("ttc: training data needs both collision and non-collision sequences")
    with torch.no_grad():
        q = net.time_to_conflict(batch.x)[m].numpy().astype(np.float64)[:, None]
    lr = LogisticRegression(C=1e4, max_iter=1000).fit(q, y)
    coef, intercept = float(lr.coef_[0, 0]), float(lr.intercept_[0])
    net.coef.fill_(coef)
    net.intercept.fill_(intercept)
    threshold = -intercept / coef if coef != 0 else float("nan")
    return {"coef": coef, "intercept": intercept, "threshold_s": threshold}


@dataclass
class TrainedModel:
    """A fitted model in memory (what a model folder stores)."""

    config: TrainConfig
    net: CausalNet
    normalizer: Normalizer
    fingerprint: str
    history: list[float] = field(default_factory=list)
    fit_info: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    versions: dict[str, str | None] = field(default_factory=dict)

    @property
    def threshold(self) -> float:
        """The decision threshold of this model (``probability >= threshold`` warns): with
        ``eval.operating_point: held_out`` (or ``cv``) the one chosen on its held-out training runs (or
        its cross-validation test folds) (``fit_info["operating_threshold"]``), else
        ``eval.threshold``."""
        if self.config.eval.operating_point in ("held_out", "cv"):
            if "operating_threshold" not in self.fit_info:
                raise ModelsError(
                    f"eval.operating_point is {self.config.eval.operating_point} but the model records "
                    "no operating_threshold (train it with models.evaluation.fit_final)"
                )
            return float(self.fit_info["operating_threshold"])
        return self.config.eval.threshold


def held_out_share(cfg: TrainConfig) -> float:
    """The share of the training runs kept out of the fit (:func:`models.dataset.validation_split`):
    ``train.val_share``, for early stopping and for an ``eval.operating_point`` of ``held_out``; the
    closed-form ``ttc`` fit has nothing to stop early, so it holds runs out only for the latter."""
    ttc = cfg.model.name == ModelKind.TTC
    return 0.0 if ttc and cfg.eval.operating_point != "held_out" else cfg.train.val_share


def fit_on_tracks(
    tracks: TrackSet,
    windows: pd.DataFrame,
    cfg: TrainConfig,
    progress: Callable[[int, float], None] | None = None,
) -> tuple[CausalNet, Normalizer, list[float], dict[str, Any]]:
    """Fit normaliser and net on ``windows`` of ``tracks`` (training data only), with label flipping."""
    if len(windows) == 0:
        raise ModelsError("no training sequences (every track is shorter than data.min_prefix)")
    windows, held_out = validation_split(windows, held_out_share(cfg), cfg.train.seed)
    normalizer = Normalizer.fit(tracks.held[window_rows(windows)])
    flipped = flip_labels(windows, cfg.train.label_flip, np.random.default_rng([cfg.train.seed, 1]))
    batch = window_batch(tracks, windows, normalizer, flipped)
    val = None
    if len(held_out):  # held-out runs are training data: their labels are as noisy as the rest
        val_flipped = flip_labels(held_out, cfg.train.label_flip, np.random.default_rng([cfg.train.seed, 2]))
        val = window_batch(tracks, held_out, normalizer, val_flipped)
    with seeded(cfg.train.seed, cfg.train.num_threads):
        net = build_net(cfg.model, cfg.data)
        info: dict[str, Any] = {"n_sequences": len(windows), "n_flipped": int(flipped.sum())}
        if val is not None:
            info["n_val_sequences"] = len(held_out)
        if isinstance(net, TTCNet):
            info.update(fit_ttc(net, batch, normalizer))
            history: list[float] = []
        else:
            history, stopping = fit_net(net, batch, cfg, progress, val)
            info.update(stopping)
    net.eval()
    return net, normalizer, history, info


def train_model(
    frames: pd.DataFrame | DataFolder,
    runs: pd.DataFrame | None = None,
    config: TrainConfig | None = None,
    progress: Callable[[int, float], None] | None = None,
    prepared: tuple[TrackSet, pd.DataFrame] | None = None,
) -> TrainedModel:
    """Train ``config.model.name`` on all ok runs of the tables (or a loaded :class:`DataFolder`).

    ``frames``/``runs``: the ``frames.parquet`` / ``runs.parquet`` tables; ``prepared``: the tracks of
    the folder under ``config.data`` and their windows when the caller has them (the same as built
    here). Returns a :class:`TrainedModel` (save it with :func:`models.artifact.save_model`).
    """
    cfg = config or TrainConfig()
    data = frames if isinstance(frames, DataFolder) else _validate(frames, runs)
    if prepared is None:
        tracks = build_tracks(data, cfg.data)
        prepared = tracks, make_windows(tracks)
    tracks, windows = prepared
    net, normalizer, history, info = fit_on_tracks(tracks, windows, cfg, progress)
    return TrainedModel(
        config=cfg,
        net=net,
        normalizer=normalizer,
        fingerprint=fingerprint(data.runs, data.frames),
        history=history,
        fit_info=info,
        versions={"torch": torch.__version__},
    )


def _validate(frames: pd.DataFrame, runs: pd.DataFrame | None) -> DataFolder:
    if runs is None:
        raise ModelsError("train_model needs the runs table with the frames table")
    return validate_tables(runs, frames)
