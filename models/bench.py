"""``sightline bench scoring``: streaming scorer vs re-running every prefix, and pair-steps per second."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pandas as pd
import torch

from models.config import build_config
from models.dataset import Normalizer, TrackSet, make_batch, n_channels
from models.nets import build_net
from models.streaming import StreamingScorer
from models.training import TrainedModel, seeded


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
    )


def bench_scoring(
    model: str = "lstm", n_tracks: int = 1024, n_frames: int = 100, prefix_tracks: int = 64, seed: int = 0
) -> dict[str, Any]:
    """Timings on this CPU (torch threads as configured by the caller).

    ``streaming_s`` / ``rerun_s``: scoring ``prefix_tracks`` tracks for ``n_frames`` frames with the
    streaming scorer vs re-running the model on every prefix X_1:t (t = 1..T) at every frame;
    ``speedup``; ``rerun_scorer_s`` / ``speedup_scorer``: the re-run through the package's full-sequence
    path (padding + normalising each prefix, as :func:`models.scoring.score_tracks` does).
    ``pair_steps_per_s``: streaming steps batched over ``n_tracks`` live tracks.
    """
    tm = _model(model, seed)
    out: dict[str, Any] = {
        "model": model,
        "n_frames": n_frames,
        "prefix_tracks": prefix_tracks,
        "n_tracks": n_tracks,
        "torch_threads": torch.get_num_threads(),
    }

    def stream(x: np.ndarray) -> tuple[float, np.ndarray]:
        scorer = StreamingScorer(tm, capacity=x.shape[0])
        slots = scorer.open(list(range(x.shape[0])))
        probs = np.zeros(x.shape[:2])
        t0 = time.perf_counter()
        for t in range(x.shape[1]):
            probs[:, t] = scorer.step_slots(slots, x[:, t])
        return time.perf_counter() - t0, probs

    x_small = _inputs(prefix_tracks, n_frames, seed)
    stream(x_small[:, :5])
    out["streaming_s"], p_stream = stream(x_small)
    held = x_small.copy()
    for t in range(1, n_frames):
        held[:, t] = np.where(np.isnan(held[:, t]), held[:, t - 1], held[:, t])
    p_rerun = np.zeros(x_small.shape[:2])
    t0 = time.perf_counter()
    with torch.inference_mode():
        for t in range(1, n_frames + 1):
            xn = np.nan_to_num((held[:, :t] - tm.normalizer.mean) / tm.normalizer.std, nan=0.0)
            p_rerun[:, t - 1] = torch.sigmoid(tm.net(torch.from_numpy(xn.astype(np.float32)))[:, -1]).numpy()
    out["rerun_s"] = time.perf_counter() - t0
    tracks = _trackset(tm, held)
    starts = tracks.offsets[:-1]
    t0 = time.perf_counter()
    with torch.inference_mode():
        for t in range(1, n_frames + 1):
            tm.net(make_batch(tracks, starts, starts + t, tm.normalizer).x)
    out["rerun_scorer_s"] = time.perf_counter() - t0
    out["speedup_scorer"] = out["rerun_scorer_s"] / out["streaming_s"]
    out["max_abs_diff"] = float(np.nanmax(np.abs(p_stream - p_rerun)))
    out["speedup"] = out["rerun_s"] / out["streaming_s"]
    x_big = _inputs(n_tracks, n_frames, seed + 1)
    stream(x_big[:, :5])
    big_s, _ = stream(x_big)
    out["batched_s"] = big_s
    out["pair_steps_per_s"] = n_tracks * n_frames / big_s
    return out
