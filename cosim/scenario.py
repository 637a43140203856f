"""Scenario sampler: picks a conflicting path pair and plans a two-vehicle encounter of a chosen kind.

For each run (all draws from the run's own generators):
    1. the planned kind is drawn: collision with probability ``collision_share``, near miss with
       ``near_miss_share``, safe otherwise;
    2. a conflicting path pair is drawn uniformly (this sets both approach directions, i.e. the
       orientations), and which vehicle takes which path;
    3. each vehicle's eq. (1) parameters and per-frame accelerations are drawn, giving its exact speed
       profile (see :mod:`cosim.driver`);
    4. vehicle 0's start is uniform along its first lane; vehicle 1's start is uniform among the
       positions on its first lane for which the predicted encounter (oriented boxes moved along the
       lane centre lines with those profiles) has the planned kind: boxes overlapping by >= 4 cm for a
       collision, staying > ``near_miss_gap_m`` apart for a safe run. A near miss starts from a
       collision geometry and makes one vehicle brake and yield, leaving a gap in (5 cm,
       ``near_miss_gap_m``): with ``near_miss_mechanism: random_brake`` the onset is drawn uniformly
       among those that do; with ``reactive`` its driver notices the conflict at the first step where
       the other car is in sight of it (no building footprint across the centre-to-centre line) and the
       encounter's SSM TTC (:mod:`cosim.conflicts`) is below ``perceive_ttc_s``, and brakes after a
       drawn ``reaction_time_s``; draws that do not leave such a gap are redrawn. On crossing and
       merging pairs, every kind needs both fronts to reach the conflict zone no earlier than
       ``approach_min_s``: were only collisions held to it, a long approach (a corner hiding both cars
       for long) would tell the kind.
       If no try gives the planned kind, the first try's safe-gap candidate is planned as a safe run.
The label is whatever SUMO then reports; the plan only steers the mix of kinds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache, partial

import numpy as np
from numpy.typing import NDArray

from sightline.core.tables import EncounterKind, RunKind
from sightline.cosim.config import ConflictConfig, ScenarioConfig, SimConfig
from sightline.cosim.conflicts import ConflictArea, conflict_area, ssm_measures
from sightline.cosim.driver import (
    BrakePlan,
    DriverParams,
    ProfileBuilder,
    brake_profiles,
    distance_travelled,
    draw_frame_accelerations,
)
from sightline.cosim.encounter_kernels import predict_rows
from sightline.cosim.paths import LanePath, PathPair
from sightline.sensors.geometry import Footprints

FloatArray = NDArray[np.float64]

N_CANDIDATES = 80
PREFIX_STEPS = 300
BRAKE_PREFIX_STEPS = 400
COLLISION_MARGIN_M = 0.04
END_MARGIN_M = 0.5
MAX_TRIES = 60
REACTION_DRAWS = 12
"""Reaction times drawn per reactive near-miss try (the first that leaves a near-miss gap is used)."""


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle of a planned run."""

    id: str
    path: LanePath
    depart_pos_m: float
    params: DriverParams
    speeds_mps: FloatArray
    brake: BrakePlan | None
    clear_after_m: float
    """Arc position the rear end must pass to be clear of the conflict zone."""


@dataclass(frozen=True)
class RunPlan:
    """A planned run: the pair, the planned kind and both vehicles (speeds per SUMO step)."""

    pair: PathPair
    planned_kind: RunKind
    vehicles: tuple[VehiclePlan, VehiclePlan]
    predicted_gap_m: float


def _centres(
    path: LanePath, s_front: FloatArray, length_m: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Body centres as SUMO reports them: heading along the chord from the rear to the front bumper."""
    s_front = np.asarray(s_front)
    # front and rear located in one call (element-wise, so the same values as two calls)
    xy = path.locate_xy(np.stack((s_front, s_front - length_m)))
    xf, xr = xy[0]
    yf, yr = xy[1]
    h = np.arctan2(yf - yr, xf - xr)
    return xf - 0.5 * length_m * np.cos(h), yf - 0.5 * length_m * np.sin(h), h


AreaLookup = Callable[[PathPair, tuple[LanePath, LanePath]], ConflictArea | None]
"""The conflict area of a pair for vehicles on ``paths`` (its paths in either order), for the vehicle size
of the scenario: :func:`~cosim.conflicts.conflict_area`, maybe cached."""


@dataclass(frozen=True)
class _Prediction:
    gap_m: FloatArray
    """(C,) smallest separation until the predicted end of each candidate run (a vehicle really leaving)."""
    robust_gap_m: FloatArray
    """(C,) the same, but contact near a path end (where SUMO may remove the vehicle first) is ignored."""
    t_closest_s: FloatArray
    """(C,) time of that smallest separation."""


def _predict(
    pair: PathPair,
    s_a: FloatArray,
    s_b: FloatArray,
    paths: tuple[LanePath, LanePath],
    cfg: ScenarioConfig,
    dt_s: float,
    prune: bool = True,
) -> _Prediction:
    """Predicted encounter for trajectories ``s_a`` (C, N) or (N,) and ``s_b`` (C, N) of front positions.

    With ``prune``, box pairs that :meth:`PathPair.front_distance_bound` proves farther apart than every
    threshold the sampler applies count as infinitely far: every decision is the same as without
    pruning, and so is every gap that lies below those thresholds (a larger gap may come out larger).
    """
    pred = _predict_within(pair, s_a, s_b, paths, cfg, dt_s, prune, need_end=False)
    if pred is None:  # pragma: no cover - need_end=False always predicts
        raise RuntimeError("prediction without an end")
    return pred


def _predict_within(
    pair: PathPair,
    s_a: FloatArray,
    s_b: FloatArray,
    paths: tuple[LanePath, LanePath],
    cfg: ScenarioConfig,
    dt_s: float,
    prune: bool = True,
    need_end: bool = True,
) -> _Prediction | None:
    """:func:`_predict`; with ``need_end``, None unless every row ends within the given steps (then the
    result equals that of any longer trajectories with the same beginning).

    Both minima stop at a row's first end (leaving comes no later than arriving), so the steps after
    the last row's first end cannot matter, and only steps where vehicle a's box overlaps its near zone
    can bring the boxes close. Contact counts for a planned collision only before either vehicle nears
    its path end (robust); the closest approach of a planned safe run counts until a vehicle really
    leaves (conservative). One compiled loop does it (:func:`cosim.encounter_kernels.predict_rows`).
    """
    length, width = cfg.vehicle.length_m, cfg.vehicle.width_m
    last_a, last_b = zone_ends(pair, paths)
    (near_lo, near_hi), _ = _ordered(pair.near_m, pair, paths)
    ends = np.array(
        [paths[0].length_m, paths[1].length_m, END_MARGIN_M, last_a, last_b, near_lo, near_hi],
        dtype=np.float64,
    )
    diag = float(np.hypot(length, width))
    reach = length + diag + prune_separation_m(cfg) if prune else np.inf
    table, in_order, inv_cell = pair.front_bound_table(paths)
    sa2, sb2 = _rows(s_a), _rows(s_b)
    if sa2.shape[1] != sb2.shape[1]:  # one side a single step (or column) for every step of the other
        n = np.broadcast_shapes(sa2.shape, sb2.shape)[1]
        sa2 = np.ascontiguousarray(np.broadcast_to(sa2, (sa2.shape[0], n)))
        sb2 = np.ascontiguousarray(np.broadcast_to(sb2, (sb2.shape[0], n)))
    ok, gap, hit_gap, t_idx = predict_rows(
        sa2,
        sb2,
        ends,
        need_end,
        # the bound table is float32, and numpy compares it with the reach in float32
        (table, in_order, inv_cell, np.float32(reach)),
        paths[0].arc_grid,
        paths[1].arc_grid,
        (length, width, diag),
    )
    if not ok:
        return None
    return _Prediction(gap, hit_gap, np.asarray(t_idx * dt_s, dtype=np.float64))


def _rows(s_m: FloatArray) -> FloatArray:
    """``s_m`` (N,) or (R, N) as the C-contiguous float64 (R, N) array the compiled loop reads (a view
    or the array itself when it already is one)."""
    return np.ascontiguousarray(np.atleast_2d(s_m), dtype=np.float64)


def _exact_gap(
    pred: _Prediction,
    pick: int,
    pair: PathPair,
    s_a: FloatArray,
    s_b: FloatArray,
    paths: tuple[LanePath, LanePath],
    cfg: ScenarioConfig,
    dt_s: float,
) -> tuple[float, float]:
    """Gap and closest-approach time of candidate ``pick`` as an unpruned prediction gives them.

    A pruned gap up to :func:`prune_separation_m` is exact already (so is its time); a larger one
    may be an overestimate and is recomputed for that candidate alone.
    """
    if pred.gap_m[pick] <= prune_separation_m(cfg):
        return float(pred.gap_m[pick]), float(pred.t_closest_s[pick])
    exact = _predict(pair, s_a, s_b[pick], paths, cfg, dt_s, prune=False)
    return float(exact.gap_m[0]), float(exact.t_closest_s[0])


def _start_gap(
    pair: PathPair, s_a: FloatArray, s_b: FloatArray, paths: tuple[LanePath, LanePath], cfg: ScenarioConfig
) -> FloatArray:
    """``_predict(...).gap_m`` of a single step (``s_a`` (1,), ``s_b`` (C, 1)): the pruned separation at
    the start (``inf`` where pruned, or where vehicle a's box is outside its near zone)."""
    return _predict(pair, np.atleast_2d(s_a), np.atleast_2d(s_b), paths, cfg, 1.0).gap_m


def prune_separation_m(cfg: ScenarioConfig) -> float:
    """Separations above this are never compared by the sampler (safe: gap > near_miss_gap_m + 0.05)."""
    return max(cfg.near_miss_gap_m + 0.05, 0.1) + 0.05


def _ordered(
    zones: tuple[tuple[float, float], tuple[float, float]], pair: PathPair, paths: tuple[LanePath, LanePath]
) -> tuple[tuple[float, float], tuple[float, float]]:
    """A pair's per-path zones in the order of ``paths`` (the pair's paths, in either order)."""
    return zones if paths[0] is pair.a else (zones[1], zones[0])


def zone_ends(pair: PathPair, paths: tuple[LanePath, LanePath]) -> tuple[float, float]:
    """Last arc position of the conflict zone on each of ``paths``."""
    za, zb = _ordered(pair.conflict_m, pair, paths)
    return za[1], zb[1]


def _late_arrival(
    pair: PathPair,
    paths: tuple[LanePath, LanePath],
    s_a: FloatArray,
    s_b: FloatArray,
    approach_min_s: float,
    dt_s: float,
) -> NDArray[np.bool_]:
    """(C,) whether both fronts reach the conflict zone no earlier than ``approach_min_s``.

    ``s_a`` (N,) and ``s_b`` (C, N) are front positions per SUMO step; a front that never reaches the
    zone within the N steps counts as late. Applied to every planned kind, so how long an approach
    lasts (and so how long a corner hides a car) says nothing about the kind. ``following`` pairs share
    the zone from the start: there the closest-approach time alone applies (to collisions).
    """
    if pair.kind == EncounterKind.FOLLOWING:
        return np.ones(len(s_b), dtype=bool)
    (start_a, _), (start_b, _) = _ordered(pair.conflict_m, pair, paths)
    first = int(np.ceil(approach_min_s / dt_s - 1e-9))
    early_a = bool((np.atleast_2d(s_a)[0, :first] >= start_a).any())
    if early_a:
        return np.zeros(len(s_b), dtype=bool)
    return np.logical_not(np.any(s_b[:, :first] >= start_b, axis=1))


def _draw_params(cfg: ScenarioConfig, rng: np.random.Generator) -> DriverParams:
    v_max = cfg.v_max_mps.sample(rng)
    return DriverParams(
        v_max_mps=v_max,
        a_mu_mps2=cfg.a_mu_mps2.sample(rng),
        sigma_a_mps2=cfg.sigma_a_mps2.sample(rng),
        v_init_mps=cfg.v_init_fraction.sample(rng) * v_max,
    )


@lru_cache(maxsize=256)
def _candidate_starts(lo_m: float, hi_m: float) -> FloatArray:
    """The :data:`N_CANDIDATES` evenly spaced start positions of the second vehicle in ``[lo_m, hi_m]``
    (read-only; the same few ranges recur in every run of a network)."""
    cand = np.linspace(lo_m, hi_m, N_CANDIDATES)
    cand.setflags(write=False)
    return cand


def _start_range(path: LanePath, length_m: float) -> tuple[float, float]:
    return length_m + 0.05, path.first_lane_length_m - 0.05


def sample_run(
    pairs: list[PathPair],
    scenario: ScenarioConfig,
    sim: SimConfig,
    dt_s: float,
    scenario_rng: np.random.Generator,
    driver_rng: np.random.Generator,
    footprints: Footprints | None = None,
    conflicts: ConflictConfig | None = None,
    areas: AreaLookup | None = None,
) -> RunPlan:
    """Plan one run (see the module docstring). ``dt_s`` is the SUMO step actually used;
    ``footprints``: the buildings that hide the cars from each other's driver, ``conflicts``: the
    near-miss rule the braked encounter must meet (both for ``reactive`` near misses; None: open
    ground, the default rule); ``areas``: where the conflict areas of the pairs come from (a cache
    such as :meth:`cosim.runner.SimContext.area`; None: :func:`~cosim.conflicts.conflict_area`
    computed here).

    Each of up to :data:`MAX_TRIES` tries draws a pair, both drivers and the starts
    (:func:`_draw_try`), predicts every candidate start of the second vehicle (:func:`_predict_draw`),
    keeps those that give the planned kind (:func:`_classify`) and plans one of them
    (:func:`_plan_pick`); if no try gives the planned kind, the first try's safe candidate is planned."""
    usable = [p for p in pairs if p.kind in scenario.encounters]
    if not usable:
        raise ValueError(f"no conflicting path pair of kinds {', '.join(scenario.encounters)}")
    u = scenario_rng.random()
    planned = (
        RunKind.COLLISION
        if u < scenario.collision_share
        else (RunKind.NEAR_MISS if u < scenario.collision_share + scenario.near_miss_share else RunKind.SAFE)
    )
    n_steps = int(np.ceil(sim.max_duration_s / dt_s)) + 1
    setting = _Sampling(scenario, sim, dt_s, n_steps, (footprints, conflicts, areas))
    fallback: Callable[[], RunPlan] | None = None
    for _ in range(MAX_TRIES):
        draw = _draw_try(usable, setting, scenario_rng, driver_rng)
        if draw is None:
            continue
        cands = _predict_draw(draw, setting)
        if cands is None:  # pragma: no cover - the full horizon always predicts
            continue
        collide, safe, apart = _classify(draw, cands, setting, planned, fallback is None)
        ok = np.flatnonzero(safe if planned == RunKind.SAFE else collide)
        if len(ok) == 0:
            if fallback is None and np.any(apart):
                pick = int(scenario_rng.choice(np.flatnonzero(apart)))
                # built only if no try succeeds (it draws nothing more, so the draws are unchanged)
                fallback = partial(_fallback_plan, draw, cands, pick, setting)
            continue
        plan = _plan_pick(draw, cands, int(scenario_rng.choice(ok)), planned, setting, scenario_rng)
        if plan is not None:
            return plan
    if fallback is not None:
        return fallback()
    raise ValueError("could not plan an encounter on this network: no path pair gives a valid start")


@dataclass(frozen=True)
class _Sampling:
    """What every try of one :func:`sample_run` call shares."""

    scenario: ScenarioConfig
    sim: SimConfig
    dt_s: float
    n_steps: int
    """SUMO steps of the full horizon (``sim.max_duration_s``, rounded up, and one more)."""
    world: tuple[Footprints | None, ConflictConfig | None, AreaLookup | None]
    """For ``reactive`` near misses: the buildings, the near-miss rule (None: the default) and the
    conflict areas' source (None: computed)."""


@dataclass(frozen=True)
class _Draw:
    """One try's draws: the pair in path order, both drivers, the first vehicle's start and the
    second's candidate starts."""

    pair: PathPair
    paths: tuple[LanePath, LanePath]
    params: tuple[DriverParams, DriverParams]
    eps: tuple[FloatArray, ...]
    """Each driver's per-frame acceleration noise."""
    builders: list[ProfileBuilder]
    """Each driver's speed profile, computed as far as asked."""
    s0: float
    cand: FloatArray
    """(C,) candidate start positions of the second vehicle."""


@dataclass(frozen=True)
class _Candidates:
    """The predicted encounters of a try's candidates: front positions ``s_a`` (N,) and ``s_b`` (C, N)
    over the steps the prediction needed, and the prediction."""

    s_a: FloatArray
    s_b: FloatArray
    pred: _Prediction


@dataclass(frozen=True)
class _Encounter:
    """The picked candidate of a try over the full horizon: what a near-miss planner brakes one vehicle
    of."""

    pair: PathPair
    paths: tuple[LanePath, LanePath]
    starts: tuple[float, float]
    params: tuple[DriverParams, DriverParams]
    eps: tuple[FloatArray, ...]
    speeds: list[FloatArray]
    travel: list[FloatArray]
    """Distance travelled by each front per step (:func:`~cosim.driver.distance_travelled`)."""


def _draw_try(
    usable: list[PathPair],
    setting: _Sampling,
    scenario_rng: np.random.Generator,
    driver_rng: np.random.Generator,
) -> _Draw | None:
    """Draw a try's pair, path order, drivers and first start; None when a path's first lane is too
    short for a start."""
    scenario, sim, dt_s, n_steps = setting.scenario, setting.sim, setting.dt_s, setting.n_steps
    n_frames = n_steps // sim.substeps + 2
    length = scenario.vehicle.length_m
    pair = usable[int(scenario_rng.integers(len(usable)))]
    paths = (pair.a, pair.b) if scenario_rng.random() < 0.5 else (pair.b, pair.a)
    params = (_draw_params(scenario, driver_rng), _draw_params(scenario, driver_rng))
    eps = tuple(draw_frame_accelerations(p, n_frames, driver_rng) for p in params)
    builders = [ProfileBuilder(p, e, n_steps, dt_s, sim.substeps) for p, e in zip(params, eps, strict=True)]
    lo0, hi0 = _start_range(paths[0], length)
    lo1, hi1 = _start_range(paths[1], length)
    if hi0 <= lo0 or hi1 <= lo1:
        return None
    s0 = float(scenario_rng.uniform(lo0, hi0))
    return _Draw(pair, paths, params, eps, builders, s0, _candidate_starts(lo1, hi1))


def _predict_draw(draw: _Draw, setting: _Sampling) -> _Candidates | None:
    """Predict every candidate's encounter; the speed profiles are computed only as far as some
    candidate's prediction still runs (None only if even the full horizon does not end it)."""
    dt_s, n_steps = setting.dt_s, setting.n_steps
    for m in (PREFIX_STEPS, n_steps):
        speeds = [b.prefix(m) for b in draw.builders]
        travel = [distance_travelled(v, dt_s) for v in speeds]
        s_a = draw.s0 + travel[0]
        s_b = draw.cand[:, None] + travel[1][None, :]
        predicted = _predict_within(
            draw.pair, s_a, s_b, draw.paths, setting.scenario, dt_s, need_end=m < n_steps
        )
        if predicted is not None:
            return _Candidates(s_a, s_b, predicted)
    return None


def _classify(
    draw: _Draw, cands: _Candidates, setting: _Sampling, planned: RunKind, need_fallback: bool
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """(collide, safe, apart) per candidate: a robust collision after a late arrival, a late arrival
    with a safe gap, a safe gap (what the fallback needs); all with a valid start (checked only when
    some candidate could be used: the planned kind's, or a fallback while ``need_fallback``)."""
    scenario, pred = setting.scenario, cands.pred
    late = _late_arrival(draw.pair, draw.paths, cands.s_a, cands.s_b, scenario.approach_min_s, setting.dt_s)
    collide = late & (pred.t_closest_s >= scenario.approach_min_s) & (pred.robust_gap_m < -COLLISION_MARGIN_M)
    # the fallback (used only if no try gives the planned kind) needs a safe gap, not a late arrival
    apart = pred.gap_m > scenario.near_miss_gap_m + 0.05
    safe = late & apart
    # the start check only matters when some candidate could be used
    safe_run = planned == RunKind.SAFE
    if (collide.any() and not safe_run) or (apart.any() and (safe_run or need_fallback)):
        start_ok = _start_gap(draw.pair, cands.s_a[:1], cands.s_b[:, :1], draw.paths, scenario) > 0.1
        collide &= start_ok
        safe &= start_ok
        apart &= start_ok
    return collide, safe, apart


def _plan_pick(
    draw: _Draw, cands: _Candidates, pick: int, planned: RunKind, setting: _Sampling, rng: np.random.Generator
) -> RunPlan | None:
    """The plan of candidate ``pick``: its full-horizon speeds and, for a near miss, one vehicle's
    brake (None when no brake gives one: the try fails)."""
    scenario, dt_s = setting.scenario, setting.dt_s
    starts = (draw.s0, float(draw.cand[pick]))
    gap, t_closest = _exact_gap(cands.pred, pick, draw.pair, cands.s_a, cands.s_b, draw.paths, scenario, dt_s)
    speeds = [b.prefix(setting.n_steps) for b in draw.builders]
    travel = [distance_travelled(v, dt_s) for v in speeds]
    brake: BrakePlan | None = None
    yielding = -1
    if planned == RunKind.NEAR_MISS:
        yielding = int(rng.integers(2))
        enc = _Encounter(draw.pair, draw.paths, starts, draw.params, draw.eps, speeds, travel)
        if scenario.near_miss_mechanism == "reactive":
            found = _plan_reaction(enc, yielding, setting, rng)
        else:
            found = _plan_brake(enc, yielding, t_closest, setting, rng)
        if found is None:
            return None
        brake, speeds[yielding], gap = found
    return _plan(draw, planned, starts, speeds, brake, yielding, gap)


def _fallback_plan(draw: _Draw, cands: _Candidates, pick: int, setting: _Sampling) -> RunPlan:
    """The safe plan a non-safe run falls back to when every try fails (computed only then)."""
    speeds = [b.prefix(setting.n_steps) for b in draw.builders]
    gap = _exact_gap(
        cands.pred, pick, draw.pair, cands.s_a, cands.s_b, draw.paths, setting.scenario, setting.dt_s
    )[0]
    return _plan(draw, RunKind.SAFE, (draw.s0, float(draw.cand[pick])), speeds, None, -1, gap)


def _plan_brake(
    enc: _Encounter, yielding: int, horizon_s: float, setting: _Sampling, rng: np.random.Generator
) -> tuple[BrakePlan, FloatArray, float] | None:
    """A brake onset for vehicle ``yielding`` leaving a gap in (5 cm, near_miss_gap_m), or None."""
    pair, paths, starts, params, eps = enc.pair, enc.paths, enc.starts, enc.params, enc.eps
    cfg, sim, dt_s = setting.scenario, setting.sim, setting.dt_s
    decel = cfg.brake_decel_mps2.sample(rng)
    pause = cfg.brake_pause_s.sample(rng)
    onsets = np.arange(0.0, horizon_s, 3 * dt_s)
    base = enc.speeds[yielding]
    other = 1 - yielding
    n_steps = len(base)
    # profiles only as long as some onset's prediction still runs (a prefix of a profile is exact)
    for m in (BRAKE_PREFIX_STEPS, n_steps):
        m = min(m, n_steps)
        profiles = brake_profiles(
            params[yielding], eps[yielding], base[:m], dt_s, sim.substeps, onsets, decel, pause
        )
        s_y = starts[yielding] + np.cumsum(profiles, axis=1) * dt_s
        s_o = starts[other] + enc.travel[other][:m]  # one row, broadcast against the J onsets
        s_a, s_b = (s_y, s_o) if yielding == 0 else (s_o, s_y)
        predicted = _predict_within(pair, s_a, s_b, paths, cfg, dt_s, need_end=m < n_steps)
        if predicted is not None:
            break
    if predicted is None:  # pragma: no cover - the full horizon always predicts
        return None
    pred = predicted
    ok = np.flatnonzero((pred.gap_m > 0.05) & (pred.gap_m < cfg.near_miss_gap_m - 0.03))
    if len(ok) == 0:
        return None
    pick = int(rng.choice(ok))
    gap = float(pred.gap_m[pick])  # below near_miss_gap_m, so unaffected by pruning
    speed = brake_profiles(
        params[yielding], eps[yielding], base, dt_s, sim.substeps, onsets[pick : pick + 1], decel, pause
    )[0]
    return BrakePlan(float(onsets[pick]), decel, pause), speed, gap


def notice_step(
    area: ConflictArea,
    paths: tuple[LanePath, LanePath],
    s_m: FloatArray,
    v_mps: FloatArray,
    cfg: ScenarioConfig,
    dt_s: float,
    footprints: Footprints | None,
) -> int | None:
    """The first step at which a driver notices the conflict (``area``, :func:`cosim.conflicts.conflict_area`
    of ``paths``) of the encounter ``s_m``, ``v_mps`` ((2, N) front positions and speeds per step): the
    other car is in sight (no building edge crosses the line between the body centres) and the SSM TTC
    is below ``cfg.perceive_ttc_s``; None if never."""
    length = cfg.vehicle.length_m
    time_s = (np.arange(s_m.shape[1], dtype=np.float64) + 1.0) * dt_s
    ttc = ssm_measures(area, s_m, v_mps, time_s, length).ttc_s
    steps = np.flatnonzero(np.nan_to_num(ttc, nan=np.inf) < cfg.perceive_ttc_s)
    if len(steps) and footprints is not None and len(footprints):
        xa, ya, _ = _centres(paths[0], s_m[0, steps], length)
        xb, yb, _ = _centres(paths[1], s_m[1, steps], length)
        seen = ~footprints.blocked(np.stack([xa, ya], axis=1), np.stack([xb, yb], axis=1))
        steps = steps[seen]
    return int(steps[0]) if len(steps) else None


def _plan_reaction(
    enc: _Encounter, yielding: int, setting: _Sampling, rng: np.random.Generator
) -> tuple[BrakePlan, FloatArray, float] | None:
    """``reactive`` near miss: vehicle ``yielding`` brakes ``reaction_time_s`` after its driver notices
    the conflict (:func:`notice_step`, behind the ``setting.world``'s buildings); the first of
    :data:`REACTION_DRAWS` reaction draws whose braked encounter keeps the boxes more than 5 cm apart
    and crosses the near-miss rule (the world's :class:`~cosim.config.ConflictConfig`) is used;
    None if none does (or the conflict is never noticed)."""
    pair, paths, starts, params, eps = enc.pair, enc.paths, enc.starts, enc.params, enc.eps
    speeds, travel = enc.speeds, enc.travel
    cfg, sim, dt_s = setting.scenario, setting.sim, setting.dt_s
    footprints, conflicts, areas = setting.world
    rule = conflicts or ConflictConfig()
    decel = cfg.brake_decel_mps2.sample(rng)
    pause = cfg.brake_pause_s.sample(rng)
    reactions = np.array([cfg.reaction_time_s.sample(rng) for _ in range(REACTION_DRAWS)])
    area = (
        areas(pair, paths)
        if areas is not None
        else conflict_area(pair, paths, cfg.vehicle.length_m, cfg.vehicle.width_m)
    )
    if area is None:
        return None
    s = np.stack([starts[0] + travel[0], starts[1] + travel[1]])
    k = notice_step(area, paths, s, np.stack(speeds), cfg, dt_s, footprints)
    if k is None:
        return None
    onsets = (k + 1) * dt_s + reactions  # the noticed state is the one after step k
    other = 1 - yielding
    profiles = brake_profiles(
        params[yielding], eps[yielding], speeds[yielding], dt_s, sim.substeps, onsets, decel, pause
    )
    s_y = starts[yielding] + np.cumsum(profiles, axis=1) * dt_s
    s_o = starts[other] + travel[other]
    s_a, s_b = (s_y, s_o) if yielding == 0 else (s_o, s_y)
    pred = _predict(pair, s_a, s_b, paths, cfg, dt_s)
    time_s = (np.arange(len(s_o), dtype=np.float64) + 1.0) * dt_s
    for j in np.flatnonzero(pred.gap_m > 0.05):
        pos = (s_y[j], s_o) if yielding == 0 else (s_o, s_y[j])
        vel = (profiles[j], speeds[other]) if yielding == 0 else (speeds[other], profiles[j])
        m = ssm_measures(area, np.stack(pos), np.stack(vel), time_s, cfg.vehicle.length_m)
        if rule.crossed(m.min_ttc_s, m.pet_s, m.max_drac_mps2):
            return BrakePlan(float(onsets[j]), decel, pause), profiles[j], float(pred.gap_m[j])
    return None


def _plan(
    draw: _Draw,
    planned: RunKind,
    starts: tuple[float, float],
    speeds: list[FloatArray],
    brake: BrakePlan | None,
    yielding: int,
    gap: float,
) -> RunPlan:
    """The run plan of a try's pair, paths and drivers with these starts and speeds (``brake`` applies
    to vehicle ``yielding``, -1: none); ``gap``: the predicted closest approach."""
    pair, paths, params = draw.pair, draw.paths, draw.params
    ends = zone_ends(pair, paths)
    vehicles = tuple(
        VehiclePlan(
            f"v{i}", paths[i], starts[i], params[i], speeds[i], brake if i == yielding else None, ends[i]
        )
        for i in range(2)
    )
    return RunPlan(pair, planned, (vehicles[0], vehicles[1]), gap)
