"""How a run's frames get their sensed features (``d_m, theta_rad, psi_rad, v_mps, mode``): the one
perception interface, :class:`Perception`, and its registry :data:`PERCEPTIONS`.

A perception turns a chunk of runs (:class:`PerceptionTask`) into the run and frame rows of each of the
task's perception variants (the cell itself and its twins: the same trajectories with buildings or V2V
off). Every perception gives the ego both kinds of perception the paper compares: **ego-only** (its own
sensors, blocked by buildings; mode ``ego``) and **cooperative** (the other vehicle's V2V messages where
the ego's sensors miss it; mode ``coop``), fused per frame; a twin with ``v2v.penetration`` 0 is the
ego-only case.

- ``pipeline`` (:class:`PipelinePerception`): the sensor pipeline of :mod:`sensors` (camera, LiDAR,
  association, fusion, the V2V channel) run inside the co-simulation loop with ``sensing=True``; the
  variants of a run share its plan and SUMO trajectory, so the run is planned and driven once and each
  variant's pipeline is fed the same states (:func:`cosim.runner.simulate_variants`); with intent
  sharing, the V2V intent TTC (:func:`add_intent_ttc`) is added to each sensed row in the same run.
- ``los`` (:class:`LineOfSightPerception`): an ideal line-of-sight sensor on ground truth; each run is
  simulated once (ground truth only) and perceived per variant by :func:`perceive_los`. The ego sees
  the target when the segment between their body centres crosses no building edge and the range is at
  most ``sensors.cameras``' longest ``max_range_m``; its ``cam_status`` (:data:`core.tables.CAM_STATUSES`)
  is ``detected``, else ``out_of_range`` beyond that range, else ``occluded_building`` (range first, as
  the pipeline's detection chain orders its reasons; no field of view, no other-vehicle occlusion).
  Otherwise, a V2V message fills in (mode ``coop``) when the target is equipped (probability
  ``v2v.penetration``, :func:`sensors.v2v.draw_equipment` once per vehicle from the run's ``v2v``
  stream), the ego is equipped or ``v2v.receiver_must_be_equipped`` is false, and the message is not
  lost (probability ``v2v.channel.loss``, one draw per frame and ordered pair). Features are the
  ground-truth values (eq. 7 and the relative motion of ARCHITECTURE.md, by :mod:`sensors.geometry`),
  NaN on mode ``none``. Path loss, shadowing, latency, sensor noise and the intent TTC need
  ``pipeline``.

``auto`` resolves to ``pipeline`` when :mod:`sensors.pipeline` is importable, else ``los``.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pandas as pd

from sightline.core import tables
from sightline.core.errors import ConfigError
from sightline.core.tables import INTENT_COLUMNS, CamStatus, Mode
from sightline.cosim.config import SimulateConfig
from sightline.cosim.conflicts import ConflictArea, constant_speed_ttc
from sightline.cosim.scenario import RunPlan
from sightline.cosim.streams import run_generators
from sightline.sensors.geometry import Footprints, range_bearing, relative_motion, world_to_ego
from sightline.sensors.v2v import draw_equipment

LOS_COLUMNS = tables.LOS_COLUMNS
"""The columns ``los`` adds to the ground-truth rows, in order (:data:`core.tables.LOS_COLUMNS`)."""

Rows = list[dict[str, Any]]
VariantTables = dict[str, tuple[Rows, Rows]]
"""variant -> (run rows, frame rows)."""


def resolve_perception(name: str) -> str:
    """``auto`` -> ``pipeline`` if :mod:`sensors.pipeline` exists, else ``los``; others unchanged."""
    if name != "auto":
        return name
    try:
        return "pipeline" if importlib.util.find_spec("sightline.sensors.pipeline") is not None else "los"
    except ModuleNotFoundError:
        return "los"


class Simulator(Protocol):
    """What a perception gets from the process's runtime (:class:`cosim.runner.WorkerRuntime`): its
    cached SUMO contexts and its one session."""

    def runner(self, config: SimulateConfig, sensing: bool) -> Callable[[int], Any]:
        """run id -> :class:`cosim.runner.RunResult` of that run of ``config``, with the sensor pipeline
        when ``sensing``."""
        ...

    def variants_runner(
        self, configs: Sequence[SimulateConfig], sensing: bool
    ) -> Callable[[int], list[Any]] | None:
        """run id -> the :class:`cosim.runner.RunResult` of each of ``configs``, the run driven once for
        all (they differ only in what the sensors perceive), or None when their runs do not share one
        trajectory (then each config is run on its own, :meth:`runner`)."""
        ...

    def footprints(self, config: SimulateConfig) -> Footprints:
        """The buildings of ``config``'s network as its ``occlusion`` section places them."""
        ...


@dataclass(frozen=True)
class PerceptionTask:
    """One chunk of runs to perceive: ``variants`` maps each perception variant to its simulate config
    (``main`` first; validated once, by the study), run ``i`` draws from
    :func:`cosim.streams.run_generators` ``(seed, i)``."""

    variants: Mapping[str, SimulateConfig]
    seed: int
    run_ids: tuple[int, ...]
    simulator: Simulator

    @property
    def main(self) -> SimulateConfig:
        return next(iter(self.variants.values()))


class Perception(Protocol):
    """How a task's frames get their sensed features, ego-only and cooperative (module docstring)."""

    name: str

    def perceive(self, task: PerceptionTask) -> VariantTables:
        """The (run rows, frame rows) of each of ``task``'s variants; a run whose perception fails is
        recorded in its ``status``, never raised."""
        ...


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
    frames: list[dict[str, Any]], config: SimulateConfig, footprints: Footprints, rng_v2v: np.random.Generator
) -> list[dict[str, Any]]:
    """Add the ``los`` sensed columns to one run's ground-truth frame rows (see the module docstring).

    ``config`` is the variant's simulate config; ``rng_v2v`` the run's ``v2v`` generator.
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


def add_intent_ttc(
    rows: list[dict[str, Any]],
    plan: RunPlan,
    area: ConflictArea | None,
    trajectories: tuple[np.ndarray, np.ndarray],
    dt: float,
    length_m: float,
) -> None:
    """Add :data:`core.tables.INTENT_COLUMNS` to each sensed row: the SSM TTC the ego computes when V2V
    broadcasts carry the sender's route and its progress along it (intent sharing; the paper's
    messages carry kinematics only). The ego knows its own route, arc position and speed; the sender's
    arc position is the message's moved on at the message's speed for the message's age
    (:func:`cosim.conflicts.constant_speed_ttc`). ``inf`` where the message predicts no collision, NaN
    without a usable message (``coop_d_m`` NaN) or without a conflict area."""
    (column,) = INTENT_COLUMNS
    if area is None:
        for row in rows:
            row[column] = math.nan
        return
    s_m, v_mps = trajectories
    last = s_m.shape[1] - 1
    index = {veh.id: i for i, veh in enumerate(plan.vehicles)}
    used = []
    pos = np.zeros((2, len(rows)))
    speed = np.zeros((2, len(rows)))
    for j, row in enumerate(rows):
        if not math.isfinite(float(row["coop_d_m"])):
            continue
        age = float(row["v2v_age_s"])
        e, t = index[row["ego_id"]], index[row["target_id"]]
        now = min(max(round(row["time_s"] / dt) - 1, 0), last)
        sent = min(max(round((row["time_s"] - age) / dt) - 1, 0), last)
        pos[e, j], speed[e, j] = s_m[e, now], v_mps[e, now]
        pos[t, j], speed[t, j] = s_m[t, sent] + v_mps[t, sent] * age, v_mps[t, sent]
        used.append(j)
    ttc = np.full(len(rows), math.nan)
    if used:
        found = constant_speed_ttc(area, pos[:, used], speed[:, used], length_m)
        ttc[used] = np.where(np.isnan(found), math.inf, found)
    for row, value in zip(rows, ttc.tolist(), strict=True):
        row[column] = value


class PipelinePerception:
    """``pipeline``: every variant perceived with the sensor pipeline on (camera, LiDAR, association,
    fusion and the V2V channel inside the run loop; the intent TTC where messages carry routes), each
    run driven once for all variants when they share its trajectory (always for a cell's twins)."""

    name = "pipeline"

    def perceive(self, task: PerceptionTask) -> VariantTables:
        together = task.simulator.variants_runner(list(task.variants.values()), True)
        if together is not None:  # the twins share the run's plan and SUMO trajectory
            shared: VariantTables = {variant: ([], []) for variant in task.variants}
            for i in task.run_ids:
                for (run_rows, frame_rows), res in zip(shared.values(), together(i), strict=True):
                    run_rows.append(res.run)
                    frame_rows.extend(res.frames)
            return shared
        out: VariantTables = {}
        for variant, cfg in task.variants.items():
            simulate = task.simulator.runner(cfg, True)
            runs: Rows = []
            frames: Rows = []
            for i in task.run_ids:
                res = simulate(i)
                runs.append(res.run)
                frames.extend(res.frames)
            out[variant] = (runs, frames)
        return out


class LineOfSightPerception:
    """``los``: each run simulated once without sensors, then :func:`perceive_los` per variant."""

    name = "los"

    def perceive(self, task: PerceptionTask) -> VariantTables:
        simulate = task.simulator.runner(task.main, False)
        results = [simulate(i) for i in task.run_ids]
        out: VariantTables = {}
        for variant, cfg in task.variants.items():
            footprints = task.simulator.footprints(cfg)
            runs: Rows = []
            frames: Rows = []
            for res in results:
                run = {**res.run, "occlusion_enabled": cfg.occlusion.enabled}
                rows = [] if run["status"] != "ok" else [dict(f) for f in res.frames]
                try:
                    rng = run_generators(task.seed, int(run["run_id"]))["v2v"]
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


PERCEPTIONS: dict[str, Perception] = {p.name: p for p in (PipelinePerception(), LineOfSightPerception())}
"""Resolved perception name -> the perception (``auto`` picks one of them)."""


def perception(name: str) -> Perception:
    """The registered perception of ``name`` (``auto`` resolved first); an unknown name is a
    :class:`ConfigError` listing the valid ones."""
    found = PERCEPTIONS.get(resolve_perception(name))
    if found is None:
        valid = ", ".join(["auto", *sorted(PERCEPTIONS)])
        raise ConfigError(f"perception {name!r}: unknown perception; valid: {valid}")
    return found
