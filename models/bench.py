"""``sightline bench scoring``: streaming scorer vs re-running every prefix, and pair-steps per second."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pandas as pd
import torch

from sightline.models.config import build_config
from sightline.models.dataset import Normalizer, TrackSet, make_batch, n_channels
from sightline.models.nets import build_net
from sightline.models.streaming import StreamingScorer
from sightline.models.training import TrainedModel, seeded


def _model(name: str, seed: int) -> TrainedModel:
    cfg = build_config(sets=[f"model.name={name}", "data.angles=raw"])
    c = n_channels(cfg.data)
    with seeded(seed):
        net = build_net(cfg.model, cfg.data).eval()
    norm = Normalizer(mean=np.array([20.0, 0.0, 0.0, 8.0]), std=np.array([10.0, 1.0, 1.8, 4.0]))
    if len(norm.mean) != c:
        raise ValueError("bench uses the default 4 input channels")
    return TrainedModel(config=cfg, net=net, normalizer=norm, fingerprint="bench")


def _inputs(n_tracks: int, n_frames: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.stack(
        [
            rng.uniform(2, 60, (n_tracks, n_frames)),
            rng.uniform(-np.pi, np.pi, (n_tracks, n_frames)),
            rng.uniform(-np.pi, np.pi, (n_tracks, n_frames)),
            rng.uniform(0, 20, (n_tracks, n_frames)),
        ],
        axis=2,
    )
    x[rng.random((n_tracks, n_frames)) < 0.05] = np.nan
    return x


def _trackset(tm: TrainedModel, held: np.ndarray) -> TrackSet:
    n, T, _ = held.shape
    keys = pd.DataFrame(
        {"run_id": np.arange(n), "ego_id": "a", "target_id": "b", "collision": False, "collision_frame": -1}
    )
    rows = n * T
    return TrackSet(
        keys=keys,
        offsets=np.arange(n + 1) * T,
        held=held.reshape(rows, -1),
        frame=np.tile(np.arange(T), n),
        mode=np.zeros(rows, dtype=np.int8),
        gt_d_m=np.zeros(rows),
        time_to_collision_s=np.full(rows, np.nan),
        label=np.zeros(rows, dtype=np.float32),
        cfg=tm.config.data,
        frame_dt_s=float("nan"),  # no collisions: nothing is timed
    )


def bench_scoring(
    model: str = "lstm",
    n_tracks: int = 1024,
    n_frames: int = 100,
    prefix_tracks: int = 64,
    seed: int = 0,
    repeats: int = 3,
) -> dict[str, Any]:
    """Timings on this CPU (torch threads as configured by the caller), untrained ``model`` weights.

    Streaming (``streaming_s``): :class:`~models.streaming.StreamingScorer` fed ``prefix_tracks``
    tracks for ``n_frames`` frames, one batched :meth:`~StreamingScorer.step_slots` per frame (hold-last,
    normalisation and the net step all timed), giving every frame's probability.

    The baseline gives the same probabilities by re-running a full-sequence scorer on every prefix
    X_1:t, t = 1..T, each re-run batched over the same ``prefix_tracks`` tracks (T calls in all):

    - ``rerun_s`` (net only): the held inputs are filled forward once, untimed; per prefix only
      normalising X_1:t and one ``net(x)`` call + sigmoid of the last step are timed.
    - ``rerun_scorer_s`` (full scorer): per prefix the package's full-sequence path, as
      :func:`models.scoring.score_tracks` does it: :func:`models.dataset.make_batch` (pad + normalise)
      and ``sigmoid(net(x))`` to numpy.

    ``speedup`` = rerun_s / streaming_s and ``speedup_scorer`` = rerun_scorer_s / streaming_s. Each
    side is warmed up, then the three are timed in turn ``repeats`` times (interleaved, so a busy CPU
    hits all of them alike) and the fastest of each is kept. ``pair_steps_per_s``: streaming steps
    batched over ``n_tracks`` live tracks (all slots live: the in-place stepper path), fastest of
    ``repeats``. ``max_abs_diff``: streaming vs the net-only re-run probabilities.
    """
    tm = _model(model, seed)
    out: dict[str, Any] = {
        "model": model,
        "n_frames": n_frames,
        "prefix_tracks": prefix_tracks,
        "n_tracks": n_tracks,
        "torch_threads": torch.get_num_threads(),
        "repeats": repeats,
    }
    x_small = _inputs(prefix_tracks, n_frames, seed)
    held = _fill_forward(x_small)
    tracks = _trackset(tm, held)
    _stream_s(tm, x_small[:, :5])  # warm-up
    _rerun_net_s(tm, held, 5)
    _rerun_scorer_s(tm, tracks, 5)
    times: dict[str, list[float]] = {"streaming_s": [], "rerun_s": [], "rerun_scorer_s": []}
    for _ in range(max(1, repeats)):
        t_s, p_stream = _stream_s(tm, x_small)
        t_r, p_rerun = _rerun_net_s(tm, held, n_frames)
        times["streaming_s"].append(t_s)
        times["rerun_s"].append(t_r)
        times["rerun_scorer_s"].append(_rerun_scorer_s(tm, tracks, n_frames))
    out.update({k: min(v) for k, v in times.items()})
    out["speedup"] = out["rerun_s"] / out["streaming_s"]
    out["speedup_scorer"] = out["rerun_scorer_s"] / out["streaming_s"]
    out["max_abs_diff"] = float(np.nanmax(np.abs(p_stream - p_rerun)))
    x_big = _inputs(n_tracks, n_frames, seed + 1)
    _stream_s(tm, x_big[:, :5])  # warm-up
    big_s = min(_stream_s(tm, x_big)[0] for _ in range(max(1, repeats)))
    out["batched_s"] = big_s
    out["pair_steps_per_s"] = n_tracks * n_frames / big_s
    return out


def _fill_forward(x: np.ndarray) -> np.ndarray:
    """``x`` (tracks, frames, channels) with each missing (NaN) frame holding the track's previous
    frame, as the streaming scorer's hold-last does; frame 0 stays as it is."""
    held = x.copy()
    for t in range(1, x.shape[1]):
        held[:, t] = np.where(np.isnan(held[:, t]), held[:, t - 1], held[:, t])
    return held


def _stream_s(tm: TrainedModel, x: np.ndarray) -> tuple[float, np.ndarray]:
    """Streaming: one batched :meth:`StreamingScorer.step_slots` per frame of ``x`` (tracks, frames,
    channels), all tracks open from the start. Returns the seconds the steps took and every frame's
    probability (tracks, frames)."""
    scorer = StreamingScorer(tm, capacity=x.shape[0])
    slots = scorer.open(list(range(x.shape[0])))
    probs = np.zeros(x.shape[:2])
    t0 = time.perf_counter()
    for t in range(x.shape[1]):
        probs[:, t] = scorer.step_slots(slots, x[:, t])
    return time.perf_counter() - t0, probs


def _rerun_net_s(tm: TrainedModel, held: np.ndarray, stop: int) -> tuple[float, np.ndarray]:
    """Net-only re-run: for each prefix X_1:t of the filled-forward ``held``, t = 1..``stop``, normalise
    it and keep ``sigmoid`` of the net's last step. Returns the seconds taken and the probabilities
    (tracks, ``stop``)."""
    p = np.zeros((held.shape[0], stop))
    t0 = time.perf_counter()
    with torch.inference_mode():
        for t in range(1, stop + 1):
            xn = np.nan_to_num((held[:, :t] - tm.normalizer.mean) / tm.normalizer.std, nan=0.0)
            logits = tm.net(torch.from_numpy(xn.astype(np.float32)))[:, -1]
            p[:, t - 1] = torch.sigmoid(logits).numpy()
    return time.perf_counter() - t0, p


def _rerun_scorer_s(tm: TrainedModel, tracks: TrackSet, stop: int) -> float:
    """Full-scorer re-run: for each prefix t = 1..``stop`` of every track, the package's full-sequence
    path (:func:`models.dataset.make_batch`, then ``sigmoid(net(x))`` to numpy). Returns the seconds
    taken."""
    from sightline.models.scoring import _forward

    starts = tracks.offsets[:-1]
    t0 = time.perf_counter()
    for t in range(1, stop + 1):
        _forward(tm.net, make_batch(tracks, starts, starts + t, tm.normalizer).x)
    return time.perf_counter() - t0
