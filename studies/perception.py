"""How a study's frames get their sensed features (``d_m, theta_rad, psi_rad, v_mps, mode``).

Registry :data:`PERCEPTIONS`:

- ``pipeline``: the sensor pipeline of :mod:`sensors` (camera, LiDAR, fusion, V2V channel), run inside
  :func:`cosim.runner.simulate_run` with ``sensing=True``.
- ``los``: an ideal line-of-sight sensor on ground truth. The ego sees the target when the segment
  between their body centres crosses no building edge and the range is at most
  ``sensors.camera.max_range_m``; otherwise, a V2V message fills in (mode ``coop``) when the target is
  equipped (probability ``v2v.penetration``, drawn once per vehicle from the run's ``v2v`` stream), the
  ego is equipped or ``v2v.receiver_must_be_equipped`` is false, and the message is not lost
  (probability ``v2v.channel.loss``, one draw per frame and ordered pair). Features are the
  ground-truth values (eq. 7 and the relative motion of ARCHITECTURE.md), NaN on mode ``none``.
  Path loss, shadowing, latency and sensor noise need ``pipeline``.

``auto`` resolves to ``pipeline`` when :mod:`sensors.pipeline` is importable, else ``los``.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from sensors.geometry import Footprints

LOS_COLUMNS = ("gt_psi_rad", "gt_v_mps", "d_m", "theta_rad", "psi_rad", "v_mps", "mode", "v2v_age_s")


def resolve_perception(name: str) -> str:
    """``auto`` -> ``pipeline`` if :mod:`sensors.pipeline` exists, else ``los``; others unchanged."""
    if name != "auto":
        return name
    try:
        return "pipeline" if importlib.util.find_spec("sensors.pipeline") is not None else "los"
    except ModuleNotFoundError:
        return "los"


def relative_motion(frames: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per row: target centre in the ego body frame (b_x, b_y, m) and, from consecutive frames of the
    same (ego, target) track, ``psi`` (rad, ARCHITECTURE.md sense) and ``v`` (m/s); NaN on a track's
    first frame. ``frames`` must be sorted by (ego_id, target_id, frame)."""
    h = frames["ego_heading_rad"].to_numpy()
    dx = frames["tgt_x_m"].to_numpy() - frames["ego_x_m"].to_numpy()
    dy = frames["tgt_y_m"].to_numpy() - frames["ego_y_m"].to_numpy()
    bx = np.cos(h) * dx + np.sin(h) * dy
    by = -np.sin(h) * dx + np.cos(h) * dy
    same = (frames["ego_id"].to_numpy()[1:] == frames["ego_id"].to_numpy()[:-1]) & (
        frames["target_id"].to_numpy()[1:] == frames["target_id"].to_numpy()[:-1]
    )
    dt = np.diff(frames["time_s"].to_numpy())
    dbx, dby = np.diff(bx), np.diff(by)
    ok = same & (dt > 0)
    v = np.full(len(bx), np.nan)
    psi = np.full(len(bx), np.nan)
    v[1:] = np.where(ok, np.hypot(dbx, dby) / np.where(dt > 0, dt, 1.0), np.nan)
    psi[1:] = np.where(ok, np.arctan2(-dby, dbx), np.nan)
    return bx, by, psi, v


def perceive_los(
    frames: list[dict[str, Any]], config: Any, footprints: Footprints, rng_v2v: np.random.Generator
) -> list[dict[str, Any]]:
    """Add the ``los`` sensed columns to one run's ground-truth frame rows (see the module docstring).

    ``config`` is a :class:`studies.schema.CellConfig`; ``rng_v2v`` the run's ``v2v`` generator.
    """
    if not frames:
        return []
    df = pd.DataFrame(frames).sort_values(["ego_id", "target_id", "frame"], kind="stable")
    df = df.reset_index(drop=True)
    bx, by, psi, v = relative_motion(df)
    d = np.hypot(bx, by)
    theta = np.arctan2(-by, bx)
    fp = footprints if config.occlusion.enabled else Footprints()
    ego_xy = df[["ego_x_m", "ego_y_m"]].to_numpy()
    tgt_xy = df[["tgt_x_m", "tgt_y_m"]].to_numpy()
    visible = (d <= config.sensors.camera.max_range_m) & ~fp.blocked(ego_xy, tgt_xy)
    vehicles = sorted(set(df["ego_id"]) | set(df["target_id"]))
    equipped = dict(zip(vehicles, rng_v2v.random(len(vehicles)) < config.v2v.penetration, strict=True))
    order = np.lexsort((df["target_id"].to_numpy(), df["ego_id"].to_numpy(), df["frame"].to_numpy()))
    draws = np.empty(len(df))
    draws[order] = rng_v2v.random(len(df))
    sender = df["target_id"].map(equipped).to_numpy(dtype=bool)
    receiver = df["ego_id"].map(equipped).to_numpy(dtype=bool) | (not config.v2v.receiver_must_be_equipped)
    received = sender & receiver & (draws >= config.v2v.channel.loss)
    mode = np.where(visible, "ego", np.where(received, "coop", "none"))
    seen = mode != "none"
    df["gt_psi_rad"] = psi
    df["gt_v_mps"] = v
    df["d_m"] = np.where(seen, d, np.nan)
    df["theta_rad"] = np.where(seen, theta, np.nan)
    df["psi_rad"] = np.where(seen, psi, np.nan)
    df["v_mps"] = np.where(seen, v, np.nan)
    df["mode"] = mode
    df["v2v_age_s"] = 0.0
    df["v2v_equipped_ego"] = df["ego_id"].map(equipped).astype(bool)
    return df.to_dict(orient="records")  # type: ignore[return-value]


PerceptionFn = Callable[..., list[dict[str, Any]]]
PERCEPTIONS: dict[str, str] = {
    "pipeline": "sensor pipeline inside the run loop (sensors.pipeline)",
    "los": "ideal line-of-sight sensor on ground truth with Bernoulli V2V",
}
"""Resolved perception names and what they do (``auto`` picks one of them)."""
