"""How a study's frames get their sensed features (``d_m, theta_rad, psi_rad, v_mps, mode``).

Registry :data:`PERCEPTIONS`: name -> function that, given a task's :class:`PerceptionContext`,
returns the (run rows, frame rows) of each of its perception variants (:func:`perception`).

- ``pipeline``: the sensor pipeline of :mod:`sensors` (camera, LiDAR, fusion, V2V channel), run inside
  :func:`cosim.runner.simulate_run` with ``sensing=True``, once per variant.
- ``los``: an ideal line-of-sight sensor on ground truth; each run is simulated once (ground truth
  only) and perceived per variant by :func:`perceive_los`. The ego sees the target when the segment
  between their body centres crosses no building edge and the range is at most
  ``sensors.cameras``' longest ``max_range_m``; its ``cam_status`` (:data:`core.tables.CAM_STATUSES`) is
  ``detected``, else ``out_of_range`` beyond that range, else ``occluded_building`` (range first, as
  the pipeline's detection chain orders its reasons; no field of view, no other-vehicle occlusion).
  Otherwise, a V2V message fills in (mode ``coop``) when the target is
  equipped (probability ``v2v.penetration``, :func:`sensors.v2v.draw_equipment` once per vehicle from
  the run's ``v2v`` stream), the ego is equipped or ``v2v.receiver_must_be_equipped`` is false, and the
  message is not lost (probability ``v2v.channel.loss``, one draw per frame and ordered pair). Features
  are the ground-truth values (eq. 7 and the relative motion of ARCHITECTURE.md, by
  :mod:`sensors.geometry`), NaN on mode ``none``. Path loss, shadowing, latency and sensor noise need
  ``pipeline``.

``auto`` resolves to ``pipeline`` when :mod:`sensors.pipeline` is importable, else ``los``.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pandas as pd

from sightline.core import tables
from sightline.core.errors import ConfigError
from sightline.core.tables import CamStatus, Mode
from sightline.sensors.geometry import Footprints, range_bearing, relative_motion, world_to_ego
from sightline.sensors.v2v import draw_equipment

LOS_COLUMNS = tables.LOS_COLUMNS
"""The columns ``los`` adds to the ground-truth rows, in order (:data:`core.tables.LOS_COLUMNS`)."""


def resolve_perception(name: str) -> str:
    """``auto`` -> ``pipeline`` if :mod:`sensors.pipeline` exists, else ``los``; others unchanged."""
    if name != "auto":
        return name
    try:
        return "pipeline" if importlib.util.find_spec("sightline.sensors.pipeline") is not None else "los"
    except ModuleNotFoundError:
        return "los"


def track_motion(frames: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per row: target centre in the ego body frame (b_x, b_y, m; :func:`sensors.geometry.world_to_ego`)
    and, from consecutive frames of the same (ego, target) track, ``psi`` (rad) and ``v`` (m/s) of
    :func:`sensors.geometry.relative_motion`; NaN on a track's first frame. ``frames`` must be sorted by
    (ego_id, target_id, frame)."""
    bx, by = world_to_ego(
        frames["ego_x_m"].to_numpy(),
        frames["ego_y_m"].to_numpy(),
        frames["ego_heading_rad"].to_numpy(),
        frames["tgt_x_m"].to_numpy(),
        frames["tgt_y_m"].to_numpy(),
    )
    same = (frames["ego_id"].to_numpy()[1:] == frames["ego_id"].to_numpy()[:-1]) & (
        frames["target_id"].to_numpy()[1:] == frames["target_id"].to_numpy()[:-1]
    )
    step_psi, step_v = relative_motion(bx[:-1], by[:-1], bx[1:], by[1:], np.diff(frames["time_s"].to_numpy()))
    v = np.full(len(bx), np.nan)
    psi = np.full(len(bx), np.nan)
    v[1:] = np.where(same, step_v, np.nan)
    psi[1:] = np.where(same, step_psi, np.nan)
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
    bx, by, psi, v = track_motion(df)
    d, theta = range_bearing(bx, by)
    fp = footprints if config.occlusion.enabled else Footprints()
    ego_xy = df[["ego_x_m", "ego_y_m"]].to_numpy()
    tgt_xy = df[["tgt_x_m", "tgt_y_m"]].to_numpy()
    in_range = d <= config.sensors.max_camera_range_m
    blocked = fp.blocked(ego_xy, tgt_xy)
    visible = in_range & ~blocked
    vehicles = sorted(set(df["ego_id"]) | set(df["target_id"]))
    equipped = draw_equipment(vehicles, config.v2v.penetration, rng_v2v)
    order = np.lexsort((df["target_id"].to_numpy(), df["ego_id"].to_numpy(), df["frame"].to_numpy()))
    draws = np.empty(len(df))
    draws[order] = rng_v2v.random(len(df))
    sender = df["target_id"].map(equipped).to_numpy(dtype=bool)
    receiver = df["ego_id"].map(equipped).to_numpy(dtype=bool) | (not config.v2v.receiver_must_be_equipped)
    received = sender & receiver & (draws >= config.v2v.channel.loss)
    mode = np.where(visible, Mode.EGO.value, np.where(received, Mode.COOP.value, Mode.NONE.value))
    seen = mode != Mode.NONE
    df["gt_psi_rad"] = psi
    df["gt_v_mps"] = v
    df["d_m"] = np.where(seen, d, np.nan)
    df["theta_rad"] = np.where(seen, theta, np.nan)
    df["psi_rad"] = np.where(seen, psi, np.nan)
    df["v_mps"] = np.where(seen, v, np.nan)
    df["mode"] = mode
    df["v2v_age_s"] = 0.0
    unseen = np.where(in_range, CamStatus.OCCLUDED_BUILDING.value, CamStatus.OUT_OF_RANGE.value)
    df["cam_status"] = np.where(visible, CamStatus.DETECTED.value, unseen)
    df["v2v_equipped_ego"] = df["ego_id"].map(equipped).astype(bool)
    return df.to_dict(orient="records")  # type: ignore[return-value]


Rows = list[dict[str, Any]]
VariantTables = dict[str, tuple[Rows, Rows]]
"""variant -> (run rows, frame rows)."""


class Simulator(Protocol):
    """What a perception gets from the executor: the process's cached SUMO contexts and session."""

    def runner(self, config: Any, sensing: bool) -> Callable[[int], Any]:
        """run id -> :class:`cosim.runner.RunResult` of that run of ``config`` (a CellConfig), with the
        sensor pipeline when ``sensing``."""
        ...

    def footprints(self, config: Any) -> Footprints:
        """The buildings of ``config``'s network as its ``occlusion`` section places them."""
        ...


@dataclass(frozen=True)
class PerceptionContext:
    """One chunk of runs to perceive: ``config`` is the dataset's CellConfig, ``variants`` each variant's
    CellConfig (in the task's order), run ``i`` draws from ``cosim.runner.run_generators(seed, i)``."""

    config: Any
    variants: dict[str, Any]
    seed: int
    run_ids: tuple[int, ...]
    simulator: Simulator


def perceive_pipeline_task(ctx: PerceptionContext) -> VariantTables:
    """``pipeline``: every variant simulated with the sensor pipeline on."""
    out: VariantTables = {}
    for variant, cfg in ctx.variants.items():
        simulate = ctx.simulator.runner(cfg, True)
        runs: Rows = []
        frames: Rows = []
        for i in ctx.run_ids:
            res = simulate(i)
            runs.append(res.run)
            frames.extend(res.frames)
        out[variant] = (runs, frames)
    return out


def perceive_los_task(ctx: PerceptionContext) -> VariantTables:
    """``los``: each run simulated once without sensors, then :func:`perceive_los` per variant; a run
    whose perception fails is recorded in its ``status`` like a simulation failure."""
    from sightline.cosim.runner import run_generators

    simulate = ctx.simulator.runner(ctx.config, False)
    results = [simulate(i) for i in ctx.run_ids]
    out: VariantTables = {}
    for variant, cfg in ctx.variants.items():
        footprints = ctx.simulator.footprints(cfg)
        runs: Rows = []
        frames: Rows = []
        for res in results:
            run = {**res.run, "occlusion_enabled": cfg.occlusion.enabled}
            rows = [] if run["status"] != "ok" else [dict(f) for f in res.frames]
            try:
                rng = run_generators(ctx.seed, int(run["run_id"]))["v2v"]
                perceived = perceive_los(rows, cfg, footprints, rng)
            except Exception as exc:  # recorded like a simulation failure
                run["status"] = f"error: perception failed: {type(exc).__name__}: {exc}"[:300]
                perceived = []
            for vid in ("v0", "v1"):
                eq = [r["v2v_equipped_ego"] for r in perceived if r["ego_id"] == vid]
                run[f"{vid}_v2v_equipped"] = bool(eq[0]) if eq else False
            for r in perceived:
                r.pop("v2v_equipped_ego", None)
            runs.append(run)
            frames.extend(perceived)
        out[variant] = (runs, frames)
    return out


PerceptionFn = Callable[[PerceptionContext], VariantTables]
PERCEPTIONS: dict[str, PerceptionFn] = {"pipeline": perceive_pipeline_task, "los": perceive_los_task}
"""Resolved perception name -> what produces a task's tables (``auto`` picks one of them)."""


def perception(name: str) -> PerceptionFn:
    """The registered perception of ``name`` (``auto`` resolved first); an unknown name is a
    :class:`ConfigError` listing the valid ones."""
    fn = PERCEPTIONS.get(resolve_perception(name))
    if fn is None:
        valid = ", ".join(["auto", *sorted(PERCEPTIONS)])
        raise ConfigError(f"perception {name!r}: unknown perception; valid: {valid}")
    return fn
