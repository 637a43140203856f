"""The co-simulation loop: plan a run, drive it in SUMO, check collisions twice, record sensor frames.

``simulate`` runs many runs, in this process (``workers=1``) or in a pool of worker processes (one
libsumo simulation each). Run ``i`` draws only from ``SeedSequence(seed, spawn_key=(i,))``, so the
tables do not depend on the worker count.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely

from sightline.core.pool import process_pool
from sightline.core.tables import GT_ROW_KEYS, EncounterKind, RowBatch, RunKind
from sightline.cosim.buildings import corner_buildings
from sightline.cosim.config import SimulateConfig
from sightline.cosim.conflicts import ConflictArea, Measures, conflict_area, ssm_measures
from sightline.cosim.driver import distance_travelled
from sightline.cosim.errors import NetworkError, SimulationError
from sightline.cosim.networks import Network, NetworkSource, load_network, resolve_network
from sightline.cosim.parked import KerbMap, StaticVehicle, blocks, sample_static
from sightline.cosim.paths import LanePath, PathPair, conflicting_pairs, enumerate_paths
from sightline.cosim.perception import add_intent_ttc
from sightline.cosim.scenario import RunPlan, sample_run
from sightline.cosim.session import StepState, SumoSession, VehicleSpec
from sightline.cosim.streams import run_generators
from sightline.sensors.geometry import (
    Footprints,
    box_corners,
    range_bearing,
    world_to_ego,
)
from sightline.sensors.snapshot import Snapshot

log = logging.getLogger(__name__)


def sumo_step_s(config: SimulateConfig) -> float:
    """SUMO counts time in whole milliseconds: the sensor period / k rounded to 1 ms (7.4 Hz, k=5: 27 ms)."""
    return max(0.001, round(config.sim.dt_s, 3))


PART_S: dict[str, float] = {"sumo": 0.0, "sensing": 0.0, "planning": 0.0}
"""Seconds (``time.perf_counter``: a few hundred ns a reading, where the process CPU clock costs
microseconds) this process spent in SUMO (reset, insertion, speed commands, steps), in the sensor
pipelines (construction, V2V steps, frames, intent TTC) and in planning runs, since the last
:func:`take_part_seconds`; a task scales them to its CPU seconds (:func:`studies.executors.execute_task`)."""


def take_part_seconds() -> dict[str, float]:
    """:data:`PART_S` since the last call, and reset it."""
    out = dict(PART_S)
    for name in PART_S:
        PART_S[name] = 0.0
    return out


@dataclass
class RunResult:
    """One run's row for ``runs.parquet`` and its frame rows for ``frames.parquet``."""

    run: dict[str, Any]
    frames: list[dict[str, Any]] = field(default_factory=list)


@dataclass
class SimContext:
    """What every run of a ``simulate`` call shares: network, path pairs, config."""

    network: Network
    pairs: list[PathPair]
    config: SimulateConfig
    seed: int
    sensing: bool = True
    _areas: dict[tuple[tuple[str, ...], tuple[str, ...]], ConflictArea | None] = field(
        default_factory=dict, repr=False
    )
    _kerbs: KerbMap | None = field(default=None, repr=False)

    def kerbs(self) -> KerbMap:
        """The network's lanes and obstacles as the parked-vehicle sampler needs them, built once."""
        if self._kerbs is None:
            self._kerbs = KerbMap(self.network)
        return self._kerbs

    def conflict_area(self, plan: RunPlan) -> ConflictArea | None:
        """The SSM conflict area of the plan's pair for its vehicles' order (:meth:`area`)."""
        return self.area(plan.pair, (plan.vehicles[0].path, plan.vehicles[1].path))

    def area(self, pair: PathPair, paths: tuple[LanePath, LanePath]) -> ConflictArea | None:
        """:func:`~cosim.conflicts.conflict_area` of ``pair`` for vehicles on ``paths`` and the scenario's
        vehicle size, computed once per pair and order (the sampler and the run's SSM measures share it).
        Keyed by the paths' lanes: a path's ``id`` names only its first and last lane, and on a real
        street grid two paths between the same lanes differ in between (helsinki_kamppi has 24 such
        ids), so an id key gave a run the area of whichever such pair this process met first."""
        key = (paths[0].lanes, paths[1].lanes)
        if key not in self._areas:
            veh = self.config.scenario.vehicle
            self._areas[key] = conflict_area(pair, paths, veh.length_m, veh.width_m)
        return self._areas[key]

    @staticmethod
    def create(src: NetworkSource, config: SimulateConfig, seed: int, sensing: bool = True) -> SimContext:
        """Load the network with the buildings ``config.occlusion`` asks for and derive its path pairs."""
        network = load_network(src)
        occ = config.occlusion
        if occ.buildings == "generated":
            network = dataclasses.replace(
                network, footprints=corner_buildings(network, occ.setback_m, occ.size_m)
            )
        pairs = network_pairs(network, config.scenario.vehicle.width_m)
        check_encounters(src, pairs, config.scenario.encounters)
        return SimContext(network, pairs, config, seed, sensing)

    def session(self) -> SumoSession:
        v = self.config.scenario.vehicle
        return SumoSession(self.network.net_file, sumo_step_s(self.config), v.length_m, v.width_m, v.height_m)


_PAIRS: dict[tuple[str, int, float], list[PathPair]] = {}


def network_pairs(network: Network, contact_m: float) -> list[PathPair]:
    """:func:`cosim.paths.conflicting_pairs` of the network's lane paths, derived once per process for
    each built ``.net.xml`` (path and modification time) and vehicle width: a study worker builds a
    context for every cell and twin variant, and on cross4 each derivation costs about 0.6 s. The
    pairs depend on the lanes only, never on the buildings, so every variant shares them."""
    key = (str(network.net_file), network.net_file.stat().st_mtime_ns, float(contact_m))
    if key not in _PAIRS:
        if len(_PAIRS) >= 8:
            _PAIRS.clear()
        _PAIRS[key] = conflicting_pairs(enumerate_paths(network), contact_m=contact_m)
    return _PAIRS[key]


def derived_pairs() -> dict[tuple[str, int, float], list[PathPair]]:
    """The pairs this process has derived (:func:`network_pairs`'s cache, by key): a study's parent
    hands them to its local workers (:func:`seed_pairs`) so no worker derives them again."""
    return dict(_PAIRS)


def seed_pairs(derived: dict[tuple[str, int, float], list[PathPair]]) -> None:
    """Fill :func:`network_pairs`'s cache with pairs another process on this machine derived
    (:func:`derived_pairs`); the key holds the ``.net.xml`` path and modification time, so a rebuilt
    network is derived anew."""
    _PAIRS.update(derived)


def check_encounters(src: NetworkSource, pairs: Sequence[PathPair], encounters: Sequence[str]) -> None:
    """A network must give lane-path pairs of the encounter kinds a run draws; else one clear
    :class:`NetworkError` before any run (every run would fail to plan)."""
    if any(p.kind in encounters for p in pairs):
        return
    found: list[str] = sorted({p.kind for p in pairs if p.kind != EncounterKind.FOLLOWING}) or ["none"]
    raise NetworkError(
        f"{src.folder}: no conflicting lane paths of the kinds scenario.encounters asks for "
        f"({', '.join(encounters)}); crossing/merging kinds this network has: {', '.join(found)}"
    )


def _plan_row(plan: RunPlan) -> dict[str, Any]:
    row: dict[str, Any] = {
        "planned_kind": plan.planned_kind,
        "route_pair": plan.pair.id,
        "encounter": plan.pair.kind,
    }
    for veh in plan.vehicles:
        p = veh.params
        row.update(
            {
                f"{veh.id}_route": veh.path.id,
                f"{veh.id}_depart_pos_m": veh.depart_pos_m,
                f"{veh.id}_v_init_mps": p.v_init_mps,
                f"{veh.id}_v_max_mps": p.v_max_mps,
                f"{veh.id}_a_mu_mps2": p.a_mu_mps2,
                f"{veh.id}_sigma_a_mps2": p.sigma_a_mps2,
                f"{veh.id}_brake_time_s": veh.brake.start_s if veh.brake else float("nan"),
                f"{veh.id}_brake_decel_mps2": veh.brake.decel_mps2 if veh.brake else float("nan"),
            }
        )
    return row


def _gt_rows(
    frames: Sequence[tuple[int, StepState]], conflicts: dict[int, tuple[float, float]] | None = None
) -> list[dict[str, Any]]:
    """Ground-truth rows of several frames, one per (frame, ordered (ego, target) pair), in order; keys
    :data:`core.tables.GT_ROW_KEYS`. ``conflicts`` maps a frame to the pair's (TTC s, DRAC m/s2).

    The relative geometry is ``sensors.geometry.world_to_ego`` + ``range_bearing`` (eqs. 5-7) computed
    for all rows at once: the same element-wise operations, so the same values as frame by frame.
    """
    keys = [
        (frame, st, e, t)
        for frame, st in frames
        for e in range(len(st.ids))
        for t in range(len(st.ids))
        if t != e
    ]
    if not keys:
        return []
    nan_pair = (math.nan, math.nan)
    conflicts = conflicts or {}
    ex, ey, eh, tx, ty = (
        np.array(vals)
        for vals in zip(
            *[(st.x_m[e], st.y_m[e], st.heading_rad[e], st.x_m[t], st.y_m[t]) for _, st, e, t in keys],
            strict=True,
        )
    )
    bx, by = world_to_ego(ex, ey, eh, tx, ty)
    d, theta = range_bearing(bx, by)
    # values in the order of core.tables.GT_ROW_KEYS: key columns, ego pose, target pose, eq. 7
    return [
        dict(
            zip(
                GT_ROW_KEYS,
                (
                    frame,
                    st.time_s,
                    st.ids[e],
                    st.ids[t],
                    st.x_m[e],
                    st.y_m[e],
                    st.heading_rad[e],
                    st.speed_mps[e],
                    st.x_m[t],
                    st.y_m[t],
                    st.heading_rad[t],
                    st.speed_mps[t],
                    dk,
                    tk,
                    *conflicts.get(frame, nan_pair),
                ),
                strict=True,
            )
        )
        for (frame, st, e, t), dk, tk in zip(keys, d.tolist(), theta.tolist(), strict=True)
    ]


def plan_run(ctx: SimContext, rngs: dict[str, np.random.Generator]) -> RunPlan:
    """The plan of a run from its generators (:func:`run_generators`): the one call of the sampler
    that ``simulate``, the export (re-planning a recorded run) and the benchmark share."""
    cfg = ctx.config
    return sample_run(
        ctx.pairs,
        cfg.scenario,
        cfg.sim,
        sumo_step_s(cfg),
        rngs["scenario"],
        rngs["driver"],
        ctx.network.footprints,
        cfg.conflicts,
        ctx.area,
    )


MAX_BLOCKED_RESAMPLES = 20
"""Encounters planned again, at most, when parked or waiting vehicles block the planned one."""


@dataclass(frozen=True)
class Scene:
    """A run's plan and its parked and waiting vehicles (:mod:`cosim.parked`); ``resamples``: how many
    planned encounters the static vehicles blocked before this one."""

    plan: RunPlan
    static: tuple[StaticVehicle, ...] = ()
    resamples: int = 0


def plan_scene(ctx: SimContext, rngs: dict[str, np.random.Generator]) -> Scene:
    """The run's :func:`plan_run` and, with ``scenario.parked`` on, its static vehicles drawn from the
    ``parked`` stream. A static vehicle reaching into either path's corridor (half the car's width plus
    2 cm either side of the centre line) blocks the encounter: it is planned again from the same
    generators (their next draws), up to :data:`MAX_BLOCKED_RESAMPLES` times, and counted; past that
    the run fails to plan (a ValueError, recorded in its ``status``). Simulate, the export and the
    renderer share this one call."""
    plan = plan_run(ctx, rngs)
    parked = ctx.config.scenario.parked
    if not parked.active:
        return Scene(plan)
    half_m = 0.5 * ctx.config.scenario.vehicle.width_m + 0.02
    length = ctx.config.scenario.vehicle.length_m
    for resamples in range(MAX_BLOCKED_RESAMPLES + 1):
        area = ctx.conflict_area(plan)
        p0, p1 = (v.path for v in plan.vehicles)
        s0 = 0.5 * (area.entry_m[0] + area.exit_m[0]) if area is not None else p0.length_m / 2
        x, y = p0.locate_xy(np.array([s0]))
        clear: dict[str, list[tuple[float, float]]] = {}
        for v in plan.vehicles:
            clear.setdefault(v.path.lanes[0], []).append((v.depart_pos_m - length, v.depart_pos_m))
        static = sample_static(
            parked, ctx.kerbs(), (float(x[0]), float(y[0])), (p0.lanes, p1.lanes), rngs["parked"], clear
        )
        if not blocks(static, (p0.xy_m, p1.xy_m), half_m):
            return Scene(plan, static, resamples)
        plan = plan_run(ctx, rngs)
    raise ValueError(
        f"parked or waiting vehicles blocked all {MAX_BLOCKED_RESAMPLES + 1} encounters planned "
        "(lower scenario.parked.waiting_share or density_per_100m)"
    )


def _scene_row(scene: Scene, cfg: SimulateConfig) -> dict[str, Any]:
    """The run row's static-vehicle columns (:data:`core.tables.RUN_SCENE_COLUMNS`), only where
    ``scenario.parked`` is on."""
    if not cfg.scenario.parked.active:
        return {}
    parked = sum(v.parking for v in scene.static)
    return {
        "parked_vehicles": parked,
        "waiting_vehicles": len(scene.static) - parked,
        "blocked_resamples": scene.resamples,
    }


def simulate_run(ctx: SimContext, session: SumoSession, run_id: int) -> RunResult:
    """Plan and drive one run in an open session; errors are recorded in ``status``, not raised."""
    return simulate_variants([ctx], session, run_id)[0]


def trajectory_key(ctx: SimContext) -> tuple[Any, ...]:
    """What a run's plan and SUMO trajectory depend on: the network and its buildings as placed (the
    reactive driver's view), the seed and the scenario, sim and conflict sections. Contexts with the
    same key differ only in what their sensors perceive (``occlusion.enabled``, ``sensors``, ``v2v``):
    :func:`simulate_variants` drives their runs once."""
    cfg = ctx.config
    occ = cfg.occlusion
    return (
        str(ctx.network.net_file),
        ctx.network.footprints.edges.tobytes(),
        ctx.seed,
        cfg.sim.model_dump_json(),
        cfg.scenario.model_dump_json(),
        cfg.conflicts.model_dump_json(),
        (occ.buildings, occ.setback_m, occ.size_m),
    )


def simulate_variants(ctxs: Sequence[SimContext], session: SumoSession, run_id: int) -> list[RunResult]:
    """Run ``run_id`` of each of ``ctxs`` (perception variants of one run: one :func:`trajectory_key`),
    planned and driven in SUMO once, each variant's sensor pipeline fed the same states; the results
    are those of :func:`simulate_run` per context. Errors are recorded in ``status``, not raised: a
    planning or SUMO error in every variant's row, a pipeline's error in its variant's only."""
    keys = {trajectory_key(c) for c in ctxs}
    if len(keys) != 1:
        raise ValueError(f"simulate_variants: {len(ctxs)} contexts of {len(keys)} different trajectories")
    ctx = ctxs[0]
    cfg = ctx.config
    rngs = run_generators(ctx.seed, run_id)
    dt = sumo_step_s(cfg)
    k = cfg.sim.substeps
    base = {"run_id": run_id, "seed": ctx.seed, "network": ctx.network.name}
    t0 = time.perf_counter()
    try:
        scene = plan_scene(ctx, rngs)
    except ValueError as exc:
        PART_S["planning"] += time.perf_counter() - t0
        status = f"error: planning failed: {exc}"
        return [RunResult({**base, **_empty_outcome(), "status": status}) for _ in ctxs]
    t1 = time.perf_counter()
    PART_S["planning"] += t1 - t0
    plan = scene.plan
    plan_row = {**_plan_row(plan), **_scene_row(scene, cfg)}
    rows = []
    pipelines: list[Any] = []
    for n, c in enumerate(ctxs):
        row = {**base, **plan_row}
        pipeline = None
        if c.sensing:
            from sightline.sensors.pipeline import SensorPipeline

            own = rngs if n == 0 else run_generators(c.seed, run_id)
            footprints = c.network.footprints if c.config.occlusion.enabled else Footprints()
            ids = [v.id for v in plan.vehicles]
            sc = c.config
            pipeline = SensorPipeline(sc.sensors, sc.v2v, footprints, ids, own["sensors"], own["v2v"])
            row["occlusion_enabled"] = c.config.occlusion.enabled
            for vid, eq in pipeline.equipped.items():
                row[f"{vid}_v2v_equipped"] = eq
        rows.append(row)
        pipelines.append(pipeline)
    if any(p is not None for p in pipelines):
        PART_S["sensing"] += time.perf_counter() - t1
    try:
        outcome, per_variant = _drive(ctxs, session, scene, pipelines, dt, k)
    except Exception as exc:
        log.warning("run %d failed: %s", run_id, exc)
        status = f"error: {_detail(exc)}"
        return [RunResult({**row, **_empty_outcome(), "status": status}) for row in rows]
    out = []
    for row, got in zip(rows, per_variant, strict=True):
        if isinstance(got, Exception):
            log.warning("run %d failed: %s", run_id, got)
            out.append(RunResult({**row, **_empty_outcome(), "status": f"error: {_detail(got)}"}))
            continue
        for fr in got:
            fr["run_id"] = run_id
        out.append(RunResult({**row, **outcome, "status": "ok"}, got))
    return out


def _detail(exc: Exception) -> str:
    return " ".join(f"{type(exc).__name__}: {exc}".split())[:300]


def _empty_outcome() -> dict[str, Any]:
    return {
        "kind": "",
        "collision": False,
        "collision_time_s": float("nan"),
        "collision_frame": -1,
        "n_frames": 0,
        "sumo_collision": False,
        "geom_collision": False,
        "min_gap_m": float("nan"),
        "min_ttc_s": float("nan"),
        "pet_s": float("nan"),
        "max_drac_mps2": float("nan"),
    }


def _drive(
    ctxs: Sequence[SimContext],
    session: SumoSession,
    scene: Scene,
    pipelines: Sequence[Any],
    dt: float,
    k: int,
) -> tuple[dict[str, Any], list[list[dict[str, Any]] | Exception]]:
    """Insert the plan's vehicles (then the scene's static ones), drive the run once
    (:func:`_step_run`), then measure it: the run row's outcome columns (shared) and each variant's
    frame rows (ground truth, its sensor columns, intent TTC), or the exception its pipeline raised."""
    ctx = ctxs[0]
    cfg = ctx.config
    t0 = time.perf_counter()
    session.reset()
    plan = scene.plan
    session.insert(
        [VehicleSpec(v.id, v.path.edges, v.path.depart_lane, v.depart_pos_m) for v in plan.vehicles]
    )
    if scene.static:
        session.place_static(scene.static)
    state = session.step()
    PART_S["sumo"] += time.perf_counter() - t0
    if len(state.ids) != 2:
        raise SimulationError(f"insertion failed, vehicles present: {state.ids}")
    sees_static = [c.config.occlusion.enabled for c in ctxs]
    drive = _step_run(cfg, session, plan, pipelines, state, dt, k, sees_static)
    s_m, v_mps = _trajectories(plan, drive.last_step + 1, dt)
    measures = _conflict_measures(ctx, plan, s_m, v_mps, dt)
    by_frame = {
        f: (float(measures.ttc_s[f * k]), float(measures.drac_mps2[f * k])) for f, _ in drive.frame_states
    }
    # ground-truth rows of all frames at once; the sensor columns, when any, row by row beside them
    gt = _gt_rows(drive.frame_states, by_frame)
    out: list[list[dict[str, Any]] | Exception] = []
    for n, (c, pipeline) in enumerate(zip(ctxs, pipelines, strict=True)):
        failed = drive.failures.get(n)
        if failed is not None:
            out.append(failed)
            continue
        # the last variant extends the ground-truth rows in place, the others copies (same key order)
        frames = gt if n == len(ctxs) - 1 else [dict(r) for r in gt]
        if pipeline is not None:
            t0 = time.perf_counter()
            try:
                for b, e in zip(frames, drive.extras[n], strict=True):
                    b.update(e)
                add_intent_ttc(
                    frames, plan, c.conflict_area(plan), (s_m, v_mps), dt, c.config.scenario.vehicle.length_m
                )
            except Exception as exc:
                out.append(exc)
                continue
            finally:
                PART_S["sensing"] += time.perf_counter() - t0
        out.append(frames)
    return _outcome(drive, measures, cfg, len({f["frame"] for f in gt}), dt, k), out


@dataclass
class _Drive:
    """What the step loop of one run saw (:func:`_step_run`)."""

    last_step: int
    """Index of the last step driven (0 when none was)."""
    frame_states: list[tuple[int, StepState]]
    """(frame, state) of each sensor frame with both vehicles present."""
    extras: list[list[dict[str, Any]]]
    """Per pipeline, its sensor columns of those frames' rows, in their order (empty without one)."""
    failures: dict[int, Exception]
    """Pipeline index -> the exception it raised (it was fed nothing after that)."""
    sumo_hit_step: int
    """First step SUMO reported a collision, -1 if none."""
    geom_hit_step: int
    """First step the boxes overlapped (shapely), -1 if none."""
    min_gap_m: float
    """Smallest box separation seen (inf if never measured)."""
    hit_time_s: float
    """SUMO time of the collision step, NaN if none."""


def _step_run(
    cfg: SimulateConfig,
    session: SumoSession,
    plan: RunPlan,
    pipelines: Sequence[Any],
    state: StepState,
    dt: float,
    k: int,
    sees_static: Sequence[bool] = (),
) -> _Drive:
    """Drive the inserted vehicles with the plan's speed commands from ``state`` on: each step checks
    the gap (cheap bounds first, shapely only where they cannot decide) and SUMO's collisions, feeds
    each pipeline its V2V steps and every ``k``-th step's frame; stops at a collision, when both have
    cleared the conflict zone, when a vehicle has left, or after ``sim.max_duration_s``. A pipeline
    that raises is recorded in :attr:`_Drive.failures` and fed nothing more; the others go on. A
    pipeline whose ``sees_static`` entry is False (a twin without occlusion) gets the snapshots without
    the parked and waiting vehicles."""
    length = cfg.scenario.vehicle.length_m
    near_m = cfg.scenario.near_miss_gap_m
    last = {v.id: v.clear_after_m for v in plan.vehicles}
    departs = {v.id: v.depart_pos_m for v in plan.vehicles}
    n_max = min(len(plan.vehicles[0].speeds_mps), round(cfg.sim.max_duration_s / dt))
    commands = [(v.id, v.speeds_mps.tolist()) for v in plan.vehicles]
    tracked = {v.id for v in plan.vehicles}
    gaps = _GapCheck.of(session.length_m, session.width_m, near_m)
    live = [(p, i) for i, p in enumerate(pipelines) if p is not None]
    stepped = [(p, i) for p, i in live if p.uses_sim_steps]
    hides = list(sees_static) or [True] * len(pipelines)
    frame_states: list[tuple[int, StepState]] = []
    extras: list[list[dict[str, Any]]] = [[] for _ in pipelines]
    failures: dict[int, Exception] = {}
    sumo_hit_step = -1
    geom_hit_step = -1
    min_gap = float("inf")
    hit_time_s = float("nan")
    n = 0
    sumo_s = sensing_s = 0.0
    clock = time.perf_counter
    for n in range(n_max):
        present = state.ids
        t0 = clock()
        session.set_speeds({vid: speeds[n] for vid, speeds in commands if vid in present})
        # speeds and arc positions are read only where used: frames (rows, the end check), V2V steps
        due = []
        if stepped:
            t_next = round(state.time_s + dt, 3)
            due = [(p, i) for p, i in stepped if i not in failures and p.needs_step(t_next, present)]
        state = session.step(bool(due) or n % k == 0)
        sumo_s += clock() - t0
        if len(state.ids) == 2:
            gap, overlap = gaps.gap(state, min_gap)
            if overlap and geom_hit_step < 0:
                geom_hit_step = n
            if gap < min_gap:
                min_gap = gap
        if state.sumo_collisions and any(
            a not in tracked or b not in tracked for a, b in state.sumo_collisions
        ):
            raise SimulationError(f"step {n}: SUMO reports a collision with a parked or waiting vehicle: "
                                  f"{state.sumo_collisions}")  # fmt: skip
        if state.sumo_collisions and sumo_hit_step < 0:
            sumo_hit_step = n
            hit_time_s = state.time_s
        if due:
            t0 = clock()
            for p, i in due:
                try:
                    p.on_sim_step(state.snapshot if hides[i] else state.tracked_snapshot)
                except Exception as exc:
                    failures[i] = exc
            sensing_s += clock() - t0
        if n % k == 0:
            frame = n // k
            if len(state.ids) == 2:
                t0 = clock()
                for p, i in live:
                    if i in failures:
                        continue
                    try:
                        snap = state.snapshot if hides[i] else state.tracked_snapshot
                        extras[i].extend(p.on_frame(snap, frame))
                    except Exception as exc:
                        failures[i] = exc
                sensing_s += clock() - t0
                frame_states.append((frame, state))
            if sumo_hit_step >= 0 or _cleared(state, departs, last, length) or len(state.ids) < 2:
                break
    PART_S["sumo"] += sumo_s
    PART_S["sensing"] += sensing_s
    return _Drive(n, frame_states, extras, failures, sumo_hit_step, geom_hit_step, min_gap, hit_time_s)


@dataclass(frozen=True)
class _GapCheck:
    """The per-step gap of a run's two boxes, computed only as far as the run's results need it."""

    length_m: float
    width_m: float
    near_m: float
    diag_m: float
    """The boxes' diagonal, as :func:`_geometry` computes it from the snapshot sizes."""
    far_m: float
    """Centre distance beyond which the boxes can neither touch nor be a near miss."""

    @classmethod
    def of(cls, length_m: float, width_m: float, near_m: float) -> _GapCheck:
        half_diag = [float(np.hypot(length_m, width_m))] * 2
        diag = (half_diag[0] + half_diag[1]) / 2
        return cls(length_m, width_m, near_m, diag, diag + near_m)

    def gap(self, state: StepState, min_gap: float) -> tuple[float, bool]:
        """(gap, overlap) of this step: the centre distance less the diagonal when the boxes are far
        apart; ``min_gap`` when a cheap bound proves them no closer than that (shapely could change
        neither result); else :func:`_geometry`'s exact separation and overlap."""
        xs, ys = state.x_m, state.y_m
        centre = math.hypot(xs[1] - xs[0], ys[1] - ys[0])
        if centre > self.far_m:
            return centre - self.diag_m, False
        if _separation_bound(state, self.length_m, self.width_m) > max(min_gap, 0.0) + SKIP_MARGIN_M:
            return min_gap, False
        return _geometry(state.snapshot, self.near_m)


def _outcome(
    drive: _Drive, measures: Measures, cfg: SimulateConfig, n_frames: int, dt: float, k: int
) -> dict[str, Any]:
    """The run row's outcome columns: the kind (a SUMO collision, else a near miss by the SSM
    thresholds, else safe), when it collided, how close the boxes came and the SSM measures."""
    collided = drive.sumo_hit_step >= 0
    kind = (
        RunKind.COLLISION
        if collided
        else (RunKind.NEAR_MISS if _is_near_miss(measures, cfg) else RunKind.SAFE)
    )
    return {
        "kind": kind,
        "collision": collided,
        "collision_time_s": drive.hit_time_s,
        "collision_frame": (drive.sumo_hit_step + k - 1) // k if collided else -1,
        "n_frames": n_frames,
        "sumo_collision": collided,
        "geom_collision": drive.geom_hit_step >= 0,
        "min_gap_m": 0.0 if drive.geom_hit_step >= 0 else drive.min_gap_m,
        "duration_s": (drive.last_step + 1) * dt,
        "min_ttc_s": measures.min_ttc_s,
        "pet_s": measures.pet_s,
        "max_drac_mps2": measures.max_drac_mps2,
    }


def _trajectories(plan: RunPlan, n_steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(front arc positions, speeds), each (2, ``n_steps``), of the plan's vehicles in the states after
    insertion: SUMO moves each car by exactly its commanded speed times the step (speed mode 32), so
    the front's arc position is the departure position plus ``dt * cumsum(v)`` (checked against
    ``getDistance`` in test_conflicts). State ``n`` is the one SUMO reports at ``(n + 1) * dt``."""
    v = np.stack([p.speeds_mps[:n_steps] for p in plan.vehicles])
    s = np.stack([p.depart_pos_m + distance_travelled(p.speeds_mps[:n_steps], dt) for p in plan.vehicles])
    return s, v


def _conflict_measures(ctx: SimContext, plan: RunPlan, s: np.ndarray, v: np.ndarray, dt: float) -> Measures:
    """SSM measures of the states of :func:`_trajectories` (``s``, ``v`` (2, N))."""
    veh = ctx.config.scenario.vehicle
    n_steps = s.shape[1]
    time_s = (np.arange(n_steps, dtype=np.float64) + 1.0) * dt
    area = ctx.conflict_area(plan)
    if area is None:
        nan = np.full(n_steps, np.nan)
        return Measures(nan, nan, math.nan)
    return ssm_measures(area, s, v, time_s, veh.length_m)


def _is_near_miss(m: Measures, cfg: SimulateConfig) -> bool:
    """Any SSM measure past its threshold (:meth:`cosim.config.ConflictConfig.crossed`)."""
    return cfg.conflicts.crossed(m.min_ttc_s, m.pet_s, m.max_drac_mps2)


SKIP_MARGIN_M = 1e-6


def _separation_bound(state: StepState, length_m: float, width_m: float) -> float:
    """Separating-axis bound on the distance between the two boxes of ``state`` (m; <= 0 if they may touch).

    The largest gap between the boxes' projections on their four edge normals: the projection onto a
    unit axis shortens every distance, so a positive value is a lower bound on the true distance.
    """
    xs, ys, hs = state.x_m, state.y_m, state.heading_rad
    dx, dy = xs[1] - xs[0], ys[1] - ys[0]
    c0, s0, c1, s1 = math.cos(hs[0]), math.sin(hs[0]), math.cos(hs[1]), math.sin(hs[1])
    half_l, half_w = 0.5 * length_m, 0.5 * width_m
    best = -math.inf
    for ux, uy in ((c0, s0), (-s0, c0), (c1, s1), (-s1, c1)):
        ra = half_l * abs(c0 * ux + s0 * uy) + half_w * abs(-s0 * ux + c0 * uy)
        rb = half_l * abs(c1 * ux + s1 * uy) + half_w * abs(-s1 * ux + c1 * uy)
        best = max(best, abs(dx * ux + dy * uy) - ra - rb)
    return best


def _geometry(snap: Snapshot, near_m: float) -> tuple[float, bool]:
    """Shapely check of the two boxes (the snapshot's first two, its tracked vehicles): (distance m,
    overlap).

    Boxes whose centres are farther apart than a diagonal plus ``near_m`` can neither touch nor be a near
    miss; for them the centre distance minus the diagonal (a lower bound) is returned without shapely.
    """
    diag = (
        float(np.hypot(snap.length_m[0], snap.width_m[0]) + np.hypot(snap.length_m[1], snap.width_m[1])) / 2
    )
    centre = float(np.hypot(snap.x_m[1] - snap.x_m[0], snap.y_m[1] - snap.y_m[0]))
    if centre > diag + near_m:
        return centre - diag, False
    corners = box_corners(
        snap.x_m[:2], snap.y_m[:2], snap.heading_rad[:2], snap.length_m[:2], snap.width_m[:2]
    )
    # shapely intersection / distance of the two boxes (the tests' boxes_overlap / boxes_distance)
    box_a, box_b = shapely.polygons(corners)  # one call; the same rings as shapely.Polygon per box
    overlap = bool(shapely.intersects(box_a, box_b))
    return (0.0 if overlap else float(shapely.distance(box_a, box_b))), overlap


def _cleared(state: StepState, departs: dict[str, float], last: dict[str, float], length: float) -> bool:
    """Both rear ends past the last point of their conflict zone (or the vehicle has left)."""
    for vid, s_last in last.items():
        if vid in state.arrived or vid not in state.distance_m:
            continue
        if departs[vid] + state.distance_m[vid] - length <= s_last:
            return False
    return True


# ---------------------------------------------------------------- batches of runs


class WorkerRuntime:
    """What one process keeps between tasks: its one libsumo session (libsumo allows one simulation
    per process), reopened only when the network, the step or the vehicle size changes, and the run
    contexts it built (network, buildings, path pairs), by network, simulate config, seed and sensing.
    Every executor's worker uses the process's :data:`RUNTIME` (``simulate``'s pool and a study's
    local or Ray workers alike); the results of a run depend only on (seed, run id), never on what the
    process ran before."""

    MAX_CONTEXTS = 32

    def __init__(self) -> None:
        self._session: SumoSession | None = None
        self._session_key: tuple[Any, ...] | None = None
        self._contexts: dict[tuple[str, str, int, bool], SimContext] = {}
        self.current: SimContext | None = None
        """The context a ``simulate`` pool worker was started for (:meth:`start`)."""

    def context(self, src: NetworkSource, config: SimulateConfig, seed: int, sensing: bool) -> SimContext:
        """The run context of ``config`` on ``src`` (:meth:`SimContext.create`), built once per process."""
        key = (str(src.folder), config.model_dump_json(), seed, sensing)
        if key not in self._contexts:
            if len(self._contexts) >= self.MAX_CONTEXTS:
                self._contexts.clear()
            self._contexts[key] = SimContext.create(src, config, seed, sensing)
        return self._contexts[key]

    def session(self, ctx: SimContext) -> SumoSession:
        """The process's open session, reopened for ``ctx`` if its network, step or vehicle differ."""
        key = (str(ctx.network.net_file), sumo_step_s(ctx.config), ctx.config.scenario.vehicle)
        if self._session is None or self._session_key != key:
            self.close()
            session = ctx.session()
            session.__enter__()
            self._session, self._session_key = session, key
        return self._session

    def start(self, src: NetworkSource, config: SimulateConfig, seed: int, sensing: bool) -> None:
        """Open the context and session a ``simulate`` pool worker serves (its initializer)."""
        self.current = self.context(src, config, seed, sensing)
        self.session(self.current)

    def runs(self, run_ids: Sequence[int]) -> list[RunResult]:
        """Runs ``run_ids`` of the context :meth:`start` opened."""
        assert self.current is not None, "start() first"
        ctx = self.current
        return [simulate_run(ctx, self.session(ctx), i) for i in run_ids]

    def simulator(self, network: str | NetworkSource, seed: int) -> BoundSimulator:
        """This runtime as a :class:`cosim.perception.Simulator` for runs of ``network`` (a name or
        folder, :func:`cosim.networks.resolve_network`, or a resolved source) with ``seed``."""
        src = network if isinstance(network, NetworkSource) else resolve_network(network)
        return BoundSimulator(self, src, seed)

    def close(self) -> None:
        """Close the session (which removes its state file); contexts stay cached."""
        session, self._session, self._session_key = self._session, None, None
        if session is not None:
            session.__exit__(None, None, None)


@dataclass(frozen=True)
class BoundSimulator:
    """:class:`cosim.perception.Simulator` over a :class:`WorkerRuntime`, for one network and seed."""

    runtime: WorkerRuntime
    src: NetworkSource
    seed: int

    def runner(self, config: SimulateConfig, sensing: bool) -> Callable[[int], RunResult]:
        ctx = self.runtime.context(self.src, config, self.seed, sensing)
        session = self.runtime.session(ctx)
        return lambda run_id: simulate_run(ctx, session, run_id)

    def variants_runner(
        self, configs: Sequence[SimulateConfig], sensing: bool
    ) -> Callable[[int], list[RunResult]] | None:
        """run id -> the :class:`RunResult` of each of ``configs`` (:func:`simulate_variants`: planned
        and driven once), or None when their runs do not share one trajectory (:func:`trajectory_key`)."""
        ctxs = [self.runtime.context(self.src, cfg, self.seed, sensing) for cfg in configs]
        if len({trajectory_key(c) for c in ctxs}) != 1:
            return None
        session = self.runtime.session(ctxs[0])
        return lambda run_id: simulate_variants(ctxs, session, run_id)

    def footprints(self, config: SimulateConfig) -> Footprints:
        return self.runtime.context(self.src, config, self.seed, False).network.footprints


RUNTIME = WorkerRuntime()
"""This process's runtime (empty until a worker uses it)."""


def _worker_init(src: NetworkSource, config: SimulateConfig, seed: int, sensing: bool) -> None:
    RUNTIME.start(src, config, seed, sensing)


def _worker_runs(run_ids: Sequence[int]) -> RowBatch:
    """A pool worker's chunk of runs, returned as Arrow tables (:class:`core.tables.RowBatch`)."""
    try:
        results = RUNTIME.runs(run_ids)
    except Exception:
        raise RuntimeError(traceback.format_exc()) from None
    return RowBatch.from_rows([r.run for r in results], [f for r in results for f in r.frames])


def _results(batch: RowBatch) -> list[RunResult]:
    """The runs of a pool worker's :class:`~core.tables.RowBatch`, each with its own frame rows."""
    by_run: dict[int, list[dict[str, Any]]] = {}
    for frame in batch.frame_rows():
        by_run.setdefault(int(frame["run_id"]), []).append(frame)
    return [RunResult(run, by_run.get(int(run["run_id"]), [])) for run in batch.run_rows()]


def iter_runs(
    src: NetworkSource,
    config: SimulateConfig,
    seed: int,
    run_ids: Sequence[int],
    workers: int = 1,
    sensing: bool = True,
    chunk: int = 4,
) -> Iterator[RunResult]:
    """Yield the results of ``run_ids`` (in completion order for ``workers > 1``)."""
    if workers <= 1:
        ctx = SimContext.create(src, config, seed, sensing)
        with ctx.session() as session:
            for i in run_ids:
                yield simulate_run(ctx, session, i)
        return
    chunks = [list(run_ids[i : i + chunk]) for i in range(0, len(run_ids), chunk)]
    with process_pool(workers, _worker_init, (src, config, seed, sensing)) as pool:
        for batch in pool.map(_worker_runs, chunks):
            yield from _results(batch)


def simulate(
    src: NetworkSource,
    config: SimulateConfig,
    n_runs: int,
    seed: int,
    workers: int = 1,
    sensing: bool = True,
    progress: Callable[[int], None] | None = None,
    first_run_id: int = 0,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Simulate runs ``first_run_id .. first_run_id + n_runs - 1``; returns (run rows, frame rows), sorted."""
    runs: list[dict[str, Any]] = []
    frames: list[dict[str, Any]] = []
    ids = list(range(first_run_id, first_run_id + n_runs))
    for result in iter_runs(src, config, seed, ids, workers, sensing):
        runs.append(result.run)
        frames.extend(result.frames)
        if progress is not None:
            progress(1)
    runs.sort(key=lambda r: r["run_id"])
    frames.sort(key=lambda f: (f["run_id"], f["frame"], f["ego_id"], f["target_id"]))
    return runs, frames
