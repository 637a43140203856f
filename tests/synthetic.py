"""Synthetic ``runs``/``frames`` tables with the simulate schema, for the tests (no SUMO).

Two vehicles approach a crossing at right angles (v0 eastbound on y = 0, v1 northbound on x = 0),
with arrival-time offsets drawn per kind (collision / near miss / safe) and noisy accelerations. Per
frame and ordered pair the fused features follow ARCHITECTURE.md (eq. 7 range/bearing, psi/v from the
frame-to-frame displacement in the ego frame) with Gaussian noise. With ``occlusion`` the target is
unseen (mode none, or coop with ``v2v``) while both vehicles are farther than ``occlusion_radius_m``
from the crossing. Run ``i`` draws from ``SeedSequence(seed, spawn_key=(i,))`` (children: scenario,
sensors), so occluded/non-occluded twins share trajectories. Frames are ``frame_dt_s`` apart (default
0.135 s, the default simulate config's period: 27 ms SUMO step x 5); :func:`write_synthetic_folder`
records it in ``meta.json`` like a simulated folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sightline.core.tables import FRAMES_FILE, RUNS_FILE, DataMeta, write_meta
from sightline.core.writing import atomic_path

FRAME_DT_S = 0.135
"""Default frame period (s) of the synthetic tables."""
COLLISION_GAP_M = 2.5
WHOLE_FIT = ("train.val_share=0", "eval.operating_point=fixed")
"""``--set`` overrides that train on every run and decide at the fixed ``eval.threshold``: the tests'
tiny tables have too few runs to hold out a quarter for the default operating point."""


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


def _trajectories(
    rng: np.random.Generator, kind: str, n_frames: int, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (2, n, 2) and speeds (2, n) of both vehicles at the sensor frames ``dt`` apart."""
    v = rng.uniform(6.0, 12.0, size=2)
    t_arrive0 = rng.uniform(2.5, 5.0)
    offset = {
        "collision": rng.uniform(-0.12, 0.12),
        "near_miss": rng.uniform(0.45, 1.0),
        "safe": rng.uniform(1.5, 3.5),
    }
    t_arrive1 = t_arrive0 + offset[kind] * rng.choice([-1.0, 1.0])
    start = np.array([v[0] * t_arrive0, v[1] * max(t_arrive1, 0.8)])
    accel = rng.normal(0.0, 0.3, size=(2, n_frames))
    if kind == "near_miss" and rng.random() < 0.5:
        braker = int(rng.integers(2))
        accel[braker, int(n_frames * 0.3) :] -= rng.uniform(1.0, 3.0)
    speed = np.clip(v[:, None] + np.cumsum(accel * dt, axis=1), 0.0, None)
    travelled = np.cumsum(speed * dt, axis=1) - speed[:, :1] * dt
    s = travelled - start[:, None]
    pos = np.zeros((2, n_frames, 2))
    pos[0, :, 0] = s[0]
    pos[1, :, 1] = s[1]
    return pos, speed


def synthetic_tables(
    n_runs: int = 60,
    seed: int = 0,
    occlusion: bool = False,
    v2v: bool = False,
    n_frames: int = 50,
    collision_fraction: float = 0.4,
    noise_d_m: float = 0.3,
    noise_theta_rad: float = 0.02,
    dropout: float = 0.03,
    occlusion_radius_m: float = 15.0,
    error_runs: int = 0,
    frame_dt_s: float = FRAME_DT_S,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(runs, frames)`` tables; ``error_runs`` extra runs get ``status = "error: ..."`` and no frames."""
    run_rows = []
    frame_parts = []
    ids = ("v0", "v1")
    for i in range(n_runs + error_runs):
        sc, sens = np.random.SeedSequence(seed, spawn_key=(i,)).spawn(2)
        rng = np.random.default_rng(sc)
        srng = np.random.default_rng(sens)
        u = rng.random()
        kind = (
            "collision"
            if u < collision_fraction
            else ("near_miss" if u < collision_fraction + 0.3 else "safe")
        )
        pos, speed = _trajectories(rng, kind, n_frames, frame_dt_s)
        gap = np.hypot(*(pos[0] - pos[1]).T)
        hit = np.flatnonzero(gap < COLLISION_GAP_M)
        collision = len(hit) > 0
        cf = int(hit[0]) if collision else -1
        n = cf + 1 if collision else n_frames
        status = "ok" if i < n_runs else "error: synthetic failure"
        run_rows.append(
            {
                "run_id": np.int64(i),
                "seed": seed,
                "network": "synthetic",
                "kind": "collision" if collision else ("near_miss" if gap.min() < 8.0 else "safe"),
                "planned_kind": kind,
                "collision": collision,
                "collision_time_s": cf * frame_dt_s if collision else np.nan,
                "collision_frame": np.int64(cf),
                "n_frames": n,
                "status": status,
                "min_gap_m": float(gap[:n].min()),
                "occlusion_enabled": occlusion,
                "v0_v2v_equipped": v2v,
                "v1_v2v_equipped": v2v,
            }
        )
        if status != "ok":
            continue
        heading = np.array([0.0, np.pi / 2])
        frames_idx = np.arange(n)
        near = np.hypot(*pos[:, :n].transpose(2, 0, 1)).max(axis=0) <= occlusion_radius_m
        for e, t in ((0, 1), (1, 0)):
            ch, sh = np.cos(heading[e]), np.sin(heading[e])
            rel = pos[t, :n] - pos[e, :n]
            bx, by = ch * rel[:, 0] + sh * rel[:, 1], -sh * rel[:, 0] + ch * rel[:, 1]
            nbx = bx + srng.normal(0, noise_d_m, n)
            nby = by + srng.normal(0, noise_d_m, n)
            gt_d, gt_th = np.hypot(bx, by), np.arctan2(-by, bx)
            d = np.hypot(nbx, nby)
            th = _wrap(np.arctan2(-nby, nbx) + srng.normal(0, noise_theta_rad, n))
            dbx, dby = np.diff(nbx, prepend=np.nan), np.diff(nby, prepend=np.nan)
            gdbx, gdby = np.diff(bx, prepend=np.nan), np.diff(by, prepend=np.nan)
            mode = np.full(n, "ego", dtype=object)
            if occlusion:
                mode[~near] = "coop" if v2v else "none"
            mode[(srng.random(n) < dropout) & (mode == "ego")] = "none"
            none = mode == "none"
            psi = np.arctan2(-dby, dbx)
            vv = np.hypot(dbx, dby) / frame_dt_s
            frame_parts.append(
                pd.DataFrame(
                    {
                        "run_id": np.int64(i),
                        "frame": frames_idx.astype(np.int64),
                        "time_s": frames_idx * frame_dt_s,
                        "ego_id": ids[e],
                        "target_id": ids[t],
                        "ego_x_m": pos[e, :n, 0],
                        "ego_y_m": pos[e, :n, 1],
                        "ego_heading_rad": heading[e],
                        "ego_speed_mps": speed[e, :n],
                        "tgt_x_m": pos[t, :n, 0],
                        "tgt_y_m": pos[t, :n, 1],
                        "tgt_heading_rad": heading[t],
                        "tgt_speed_mps": speed[t, :n],
                        "gt_d_m": gt_d,
                        "gt_theta_rad": gt_th,
                        "gt_psi_rad": np.arctan2(-gdby, gdbx),
                        "gt_v_mps": np.hypot(gdbx, gdby) / frame_dt_s,
                        "mode": mode.astype(str),
                        "d_m": np.where(none, np.nan, d),
                        "theta_rad": np.where(none, np.nan, th),
                        "psi_rad": np.where(none, np.nan, psi),
                        "v_mps": np.where(none, np.nan, vv),
                        "v2v_age_s": np.where(mode == "coop", srng.uniform(0.0, 0.1, n), np.nan),
                    }
                )
            )
    runs = pd.DataFrame(run_rows)
    frames = pd.concat(frame_parts, ignore_index=True)
    return runs, frames


def write_synthetic_folder(path: str | Path, **kwargs: Any) -> Path:
    """Write ``runs.parquet``, ``frames.parquet`` of :func:`synthetic_tables` (``kwargs``) and their
    ``meta.json`` (network ``synthetic``, no SUMO: one step per frame) into ``path``."""
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)
    runs, frames = synthetic_tables(**kwargs)
    for table, name in ((runs, RUNS_FILE), (frames, FRAMES_FILE)):
        with atomic_path(out / name) as tmp:
            table.to_parquet(tmp, index=False)
    dt = float(kwargs.get("frame_dt_s", FRAME_DT_S))
    meta = DataMeta(
        network="synthetic",
        network_folder="",
        runs=len(runs),
        seed=int(kwargs.get("seed", 0)),
        sensing=False,
        sumo_step_s=dt,
        frame_dt_s=dt,
        config={},
        versions={},
    )
    write_meta(meta, out)
    return out
