"""SSM measures (cosim/conflicts.py): analytic cases on hand-built paths, the planned arc positions
against SUMO's odometer, and the measures against SUMO's own SSM device driven through TraCI."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from sightline.core.qcar import QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.cosim.conflicts import conflict_area, ssm_measures
from sightline.cosim.paths import LanePath, PathPair

L_M, W_M = QCAR_LENGTH_M, QCAR_WIDTH_M


def _straight(name: str, start: tuple[float, float], heading_rad: float, length_m: float) -> LanePath:
    s = np.linspace(0.0, length_m, int(length_m / 0.02) + 1)
    xy = np.stack([start[0] + s * math.cos(heading_rad), start[1] + s * math.sin(heading_rad)], axis=1)
    return LanePath(
        name, (name,), (name,), 0, s, xy, np.full(len(s), heading_rad), length_m, lane_starts_m=(0.0,)
    )


def _pair(a: LanePath, b: LanePath, kind: str) -> PathPair:
    whole = ((0.0, a.length_m), (0.0, b.length_m))
    return PathPair(a, b, kind, whole, whole)


def test_perpendicular_crossing_area_ttc_and_pet_analytic() -> None:
    # a eastbound along y=0 from x=-10, b northbound along x=0 from y=-10: they cross at arc 10 on both
    a = _straight("a", (-10.0, 0.0), 0.0, 20.0)
    b = _straight("b", (0.0, -10.0), math.pi / 2, 20.0)
    area = conflict_area(_pair(a, b, "crossing"), (a, b), L_M, W_M)
    assert area is not None and area.kind == "crossing"
    np.testing.assert_allclose(area.entry_m, (10.0 - W_M / 2,) * 2, atol=1e-9)
    np.testing.assert_allclose(area.exit_m, (10.0 + W_M / 2 + L_M,) * 2, atol=1e-9)
    # constant 1 m/s; a 2.0 m, b 2.2 m before their entries: a leads, b enters (2.2 s) before a has left
    # (2.0 + W + L = 2.617 s), so a collision is predicted and TTC is b's time to the entry
    entry = area.entry_m[0]
    t = np.array([0.0, 0.1])
    s = np.array([[entry - 2.0, entry - 1.9], [entry - 2.2, entry - 2.1]])
    v = np.ones((2, 2))
    m = ssm_measures(area, s, v, t, L_M)
    np.testing.assert_allclose(m.ttc_s, [2.2, 2.1], atol=1e-12)
    # b 3.0 m back: a has left at 2.617 s, b enters at 3.0 s: no TTC, PET 3.0 - 2.617 from the positions
    dt = 0.01
    t = np.arange(0, 600, dtype=np.float64) * dt
    s = np.stack([entry - 2.0 + t, entry - 3.0 + t])
    m = ssm_measures(area, s, np.ones_like(s), t, L_M)
    assert np.isnan(m.ttc_s).all()
    assert m.pet_s == pytest.approx(3.0 - (2.0 + W_M + L_M), abs=1e-9)


def test_oblique_crossing_area_from_the_lanes_geometry() -> None:
    """Regression (issue 28): the area was half a car width either side of the centre lines' crossing
    whatever the angle; SUMO (``MSLink`` with ``MSDevice_SSM``) starts it at the foe lane's border with
    a margin growing at shallow angles: entry = crossing - w_lane (2 / sin a - 1) / 2 + (w_lane - w) / 2,
    exit = entry + w + L. At 45 degrees in 0.35 m lanes that is 0.241 m before the crossing, not 0.096."""
    lane_w = 0.35
    for angle_deg in (90.0, 45.0, 30.0):
        a = dataclasses.replace(_straight("a", (-10.0, 0.0), 0.0, 20.0), lane_widths_m=(lane_w,))
        th = math.radians(angle_deg)
        b = _straight("b", (-10.0 * math.cos(th), -10.0 * math.sin(th)), th, 20.0)
        b = dataclasses.replace(b, lane_widths_m=(lane_w,))
        area = conflict_area(_pair(a, b, "crossing"), (a, b), L_M, W_M)
        assert area is not None
        want = 10.0 - 0.5 * lane_w * (2.0 / math.sin(th) - 1.0) + 0.5 * (lane_w - W_M)
        np.testing.assert_allclose(area.entry_m, (want, want), atol=1e-6)
        np.testing.assert_allclose(area.exit_m, (want + W_M + L_M,) * 2, atol=1e-6)
    assert want < 10.0 - W_M / 2 - 0.1  # the 30 degree case: well before the half-width area


def test_crossing_entry_stays_on_the_lane_where_the_centre_lines_cross() -> None:
    """Regression: on tjunction a left turn crosses the straight 0.12 m into its second internal lane
    (after the internal junction); SUMO keeps the conflict on that lane, so the entry is that lane's
    start plus (w_lane - w) / 2, not the angle's margin before the crossing."""
    lane_w = 0.35
    a = _straight("a", (-10.0, 0.0), 0.0, 20.0)
    a = dataclasses.replace(a, lanes=("a1", "a2"), lane_starts_m=(0.0, 9.88), lane_widths_m=(lane_w,) * 2)
    th = math.radians(45.0)
    b = _straight("b", (-10.0 * math.cos(th), -10.0 * math.sin(th)), th, 20.0)
    b = dataclasses.replace(b, lane_widths_m=(lane_w,))
    area = conflict_area(_pair(a, b, "crossing"), (a, b), L_M, W_M)
    assert area is not None
    assert area.entry_m[0] == pytest.approx(9.88 + 0.5 * (lane_w - W_M), abs=1e-6)
    assert area.entry_m[1] == pytest.approx(
        10.0 - 0.5 * lane_w * (2.0 / math.sin(th) - 1.0) + 0.5 * (lane_w - W_M), abs=1e-6
    )


def test_crossing_pair_onto_a_common_lane_is_a_merge() -> None:
    """Regression: on helsinki_kamppi the path finder calls two paths that join a common lane at a
    cluster junction a crossing; their centre lines meet where they join (at a zero angle), and SSM
    treats the pair as merging. The area is the merge at the common lane's start on both paths."""
    a = _straight("a", (-10.0, 0.0), 0.0, 20.0)
    a = dataclasses.replace(a, lanes=("a1", "c"), lane_starts_m=(0.0, 10.0))
    b = _straight("b", (-10.0, 0.0), 0.0, 20.0)
    b = dataclasses.replace(b, lanes=("b1", "c"), lane_starts_m=(0.0, 10.0))
    area = conflict_area(_pair(a, b, "crossing"), (a, b), L_M, W_M)
    assert area is not None and area.kind == "merging"
    assert area.entry_m == (10.0, 10.0) and area.exit_m == (10.0 + L_M, 10.0 + L_M)


def test_following_ttc_and_drac_analytic() -> None:
    a = _straight("a", (0.0, 0.0), 0.0, 30.0)
    area = conflict_area(_pair(a, a, "following"), (a, a), L_M, W_M)
    assert area is not None and area.kind == "following"
    s = np.array([[5.0], [3.0]])
    v = np.array([[1.0], [2.0]])
    m = ssm_measures(area, s, v, np.zeros(1), L_M)
    gap = 5.0 - L_M - 3.0
    assert m.ttc_s[0] == pytest.approx(gap / 1.0)
    assert m.drac_mps2[0] == pytest.approx(0.5 * 1.0**2 / gap)
    # the leader faster: no TTC, no deceleration needed
    m = ssm_measures(area, s, v[::-1], np.zeros(1), L_M)
    assert np.isnan(m.ttc_s[0]) and m.drac_mps2[0] == 0.0


def test_adjacent_opposite_lanes_never_conflict() -> None:
    """Regression: a head-on pass in adjacent lanes (centres 0.34 m apart, boxes 0.148 m apart) was
    labelled a near miss by the box-gap rule; the lanes never cross, so there is no conflict area."""
    a = _straight("a", (-10.0, -0.17), 0.0, 20.0)
    b = _straight("b", (10.0, 0.17), math.pi, 20.0)
    assert conflict_area(_pair(a, b, "crossing"), (a, b), L_M, W_M) is None


@pytest.mark.sumo
def test_planned_arc_positions_are_sumos_odometer() -> None:
    """The runner derives the measures from the planned speeds: the front's arc position after step n
    is the departure position plus ``dt * cumsum(v)[n]``; SUMO's ``getDistance`` says the same."""
    from sightline.cosim.config import SimulateConfig
    from sightline.cosim.driver import distance_travelled
    from sightline.cosim.networks import resolve_network
    from sightline.cosim.runner import SimContext, run_generators, sumo_step_s
    from sightline.cosim.scenario import sample_run
    from sightline.cosim.session import VehicleSpec

    cfg = SimulateConfig()
    ctx = SimContext.create(resolve_network("cross4"), cfg, 7, sensing=False)
    dt = sumo_step_s(cfg)
    with ctx.session() as session:
        for run in range(4):
            rngs = run_generators(7, run)
            plan = sample_run(ctx.pairs, cfg.scenario, cfg.sim, dt, rngs["scenario"], rngs["driver"])
            session.reset()
            session.insert(
                [VehicleSpec(p.id, p.path.edges, p.path.depart_lane, p.depart_pos_m) for p in plan.vehicles]
            )
            session.step()
            travel = {p.id: p.depart_pos_m + distance_travelled(p.speeds_mps, dt) for p in plan.vehicles}
            for n in range(60):
                session.set_speeds({p.id: p.speeds_mps[n] for p in plan.vehicles})
                state = session.step()
                for vid, odo in state.distance_m.items():
                    depart = next(p.depart_pos_m for p in plan.vehicles if p.id == vid)
                    assert abs(depart + odo - travel[vid][n]) < 1e-6, (run, n, vid)


@pytest.mark.sumo
def test_measures_match_sumo_ssm_device_in_the_sumo_binary(tmp_path: Path) -> None:
    """Runs replayed in the ``sumo`` binary (TraCI, the run's own speed commands) with SSM on both cars
    (tests/ssm_replay.py): default-config runs of cross4 and tjunction (every encounter kind) and
    crossing-only safe runs, which give turning (oblique, about 45 degrees) crossings with PETs near
    1 s. On every encounter kind (following, merging, straight and turning crossings) each step's TTC
    that both log is within one SUMO step of SSM's, except at contact (both under 0.1 s, or SSM's 0 once
    SUMO has detected the collision a step or two before the fronts reach the area) and, in runs
    with a planned brake, within two steps (SSM extrapolates the yielding car's deceleration from its
    traced distance); every PET both log is within one step; every run's label is SSM's."""
    from sightline.cosim.config import SimulateConfig

    from .ssm_replay import replay

    crossings = SimulateConfig.model_validate(
        {"scenario": {"encounters": ["crossing"], "collision_share": 0.0, "near_miss_share": 0.0}}
    )
    records = replay("cross4", 7, 16, tmp_path) + replay("tjunction", 3, 12, tmp_path)
    records += replay("cross4", 11, 8, tmp_path, config=crossings)
    records += replay("tjunction", 11, 8, tmp_path, config=crossings)
    assert all(r["status"] == "ok" for r in records)
    steps: dict[str, int] = {}
    for r in records:
        assert r["kind"] == r["ssm_kind"], (r["net"], r["seed"], r["run"], r["kind"], r["ssm_kind"])
        tol = (2 if r["braked"] else 1) * r["dt_s"] + 1e-6
        for t, theirs, ours in r["ttc_pairs"]:
            at_contact = (theirs < 0.1 and ours < 0.1) or (theirs == 0.0 and r["kind"] == "collision")
            assert abs(theirs - ours) <= tol or at_contact, (
                r["net"],
                r["run"],
                r["encounter"],
                t,
                theirs,
                ours,
            )
        steps[r["encounter"]] = steps.get(r["encounter"], 0) + len(r["ttc_pairs"])
        if math.isfinite(r["ssm_pet_s"]) and math.isfinite(r["pet_s"]):
            assert abs(r["ssm_pet_s"] - r["pet_s"]) <= r["dt_s"] + 1e-6, (r["net"], r["run"], r["pet_s"])
    assert all(steps.get(k, 0) >= 100 for k in ("following", "merging", "crossing", "turning")), steps
    near_1s = [
        r
        for r in records
        if r["encounter"] == "turning" and math.isfinite(r["ssm_pet_s"]) and 0.5 <= r["pet_s"] <= 1.5
    ]
    assert len(near_1s) >= 3, [r["pet_s"] for r in records if r["encounter"] == "turning"]


def test_merging_ttc_at_the_merge_point_then_following() -> None:
    """Merging: a collision at the merge point is predicted when the follower arrives before the
    leader's rear has passed it (TTC = its time to the point); once both are past it, the following TTC
    on the common lane applies."""
    from sightline.cosim.conflicts import ConflictArea

    area = ConflictArea("merging", (10.0, 10.0), (10.0 + L_M, 10.0 + L_M))
    # leader 1.0 m before the merge point, follower 1.2 m, both 1 m/s: the leader's rear passes at
    # 1.425 s, the follower arrives at 1.2 s -> collision at the merge point, TTC 1.2 s
    m = ssm_measures(area, np.array([[9.0], [8.8]]), np.ones((2, 1)), np.zeros(1), L_M)
    assert m.ttc_s[0] == pytest.approx(1.2) and math.isnan(m.pet_s)
    # both past the point, follower 1 m/s faster and 0.5 m behind the leader's rear
    s = np.array([[12.0], [12.0 - L_M - 0.5]])
    m = ssm_measures(area, s, np.array([[1.0], [2.0]]), np.zeros(1), L_M)
    assert m.ttc_s[0] == pytest.approx(0.5)
    assert m.drac_mps2[0] == pytest.approx(0.5 * 1.0**2 / 0.5)


@pytest.mark.sumo
def test_near_miss_thresholds_are_config_keys() -> None:
    """The same runs: with the default thresholds some are near misses; with thresholds no measure can
    cross, none is, and collisions stay collisions."""
    from sightline.cosim.config import SimulateConfig
    from sightline.cosim.networks import resolve_network
    from sightline.cosim.runner import simulate

    strict = {"conflicts": {"near_miss_ttc_s": 1e-9, "near_miss_pet_s": 1e-9, "near_miss_drac_mps2": 1e9}}
    kinds = []
    for cfg in (SimulateConfig(), SimulateConfig.model_validate(strict)):
        runs, _ = simulate(resolve_network("cross4"), cfg, 30, seed=7, workers=1, sensing=False)
        kinds.append([r["kind"] for r in runs])
    default, none = kinds
    assert "near_miss" in default and "near_miss" not in none
    assert [k == "collision" for k in default] == [k == "collision" for k in none]


def test_constant_speed_ttc_analytic_and_equal_to_ssm_at_constant_speeds() -> None:
    """The V2V intent TTC of single state pairs: the crossing case above by hand, and on random
    constant-speed states the same values as :func:`ssm_measures` (which then extrapolates no
    deceleration) for crossing, following and merging areas."""
    from sightline.cosim.conflicts import ConflictArea, constant_speed_ttc

    a = _straight("a", (-10.0, 0.0), 0.0, 20.0)
    b = _straight("b", (0.0, -10.0), math.pi / 2, 20.0)
    area = conflict_area(_pair(a, b, "crossing"), (a, b), L_M, W_M)
    assert area is not None
    entry = area.entry_m[0]
    got = constant_speed_ttc(
        area, np.array([[entry - 2.0, entry - 2.0], [entry - 2.2, entry - 3.0]]), np.ones((2, 2)), L_M
    )
    assert got[0] == pytest.approx(2.2, abs=1e-12) and np.isnan(got[1])
    rng = np.random.default_rng(5)
    areas = [
        area,
        ConflictArea("following", (0.0, 0.0), (0.0, 0.0), shared_m=30.0),
        ConflictArea("merging", (8.0, 9.0), (8.0 + L_M, 9.0 + L_M)),
    ]
    for ar in areas:
        s = rng.uniform(0.0, 12.0, size=(2, 1000))
        v = rng.uniform(0.0, 2.0, size=(2, 1000))
        want = np.array(
            [
                ssm_measures(
                    ar,
                    np.repeat(s[:, j : j + 1], 2, 1),
                    np.repeat(v[:, j : j + 1], 2, 1),
                    np.array([0.1, 0.2]),
                    L_M,
                ).ttc_s[1]
                for j in range(1000)
            ]
        )
        got = constant_speed_ttc(ar, s, v, L_M)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
        np.testing.assert_allclose(got[np.isfinite(got)], want[np.isfinite(want)], rtol=0, atol=1e-12)
        assert np.isfinite(got).sum() > 10, f"{ar.kind}: too few predicted collisions to compare"


def test_v2v_intent_ttc_is_the_ground_truth_ttc_on_the_ideal_channel() -> None:
    """On the ideal channel (every message fresh) the TTC the ego computes from the target's message
    along both routes is the pair's SSM TTC of that frame (``gt_ttc_s``), ``inf`` where SSM predicts no
    collision; without V2V (penetration 0) it is NaN on every row."""
    from sightline.cosim.config import SimulateConfig
    from sightline.cosim.networks import resolve_network
    from sightline.cosim.runner import simulate

    base = {"scenario": {"near_miss_share": 0.0, "collision_share": 0.5}}
    for penetration in (1.0, 0.0):
        cfg = SimulateConfig.model_validate({**base, "v2v": {"penetration": penetration}})
        _, frames = simulate(resolve_network("cross4"), cfg, 8, seed=3, workers=1, sensing=True)
        ttc = np.array([f["v2v_ttc_s"] for f in frames])
        gt = np.array([f["gt_ttc_s"] for f in frames])
        if penetration == 0.0:
            assert np.isnan(ttc).all()
            continue
        has = np.array([math.isfinite(f["coop_d_m"]) for f in frames])
        assert has.mean() > 0.9 and np.isfinite(gt[has]).sum() > 20
        np.testing.assert_allclose(ttc[has & np.isfinite(gt)], gt[has & np.isfinite(gt)], rtol=0, atol=1e-9)
        assert np.isinf(ttc[has & np.isnan(gt)]).all() and np.isnan(ttc[~has]).all()


def test_the_area_cache_tells_apart_paths_that_share_an_id() -> None:
    """Regression: a path's id named its first and last lane only, and helsinki_kamppi has pairs of
    paths between the same lanes by different streets; the area cache was keyed by id, so a run got the
    conflict area of whichever such pair its process had met first (a study's results depended on the
    worker's earlier chunks). The cache is keyed by lanes, and the ids are unique."""
    from sightline.cosim.config import SimulateConfig
    from sightline.cosim.networks import resolve_network
    from sightline.cosim.runner import SimContext

    ctx = SimContext.create(resolve_network("helsinki_kamppi"), SimulateConfig(), 0, False)
    by_lanes = {(p.a.lanes, p.b.lanes): p for p in ctx.pairs}

    def ends(x: PathPair) -> tuple[str, ...]:
        return (x.a.lanes[0], x.a.lanes[-1], x.b.lanes[0], x.b.lanes[-1])

    twins = [
        (p, q)
        for p in ctx.pairs
        for q in ctx.pairs
        if ends(p) == ends(q) and (p.a.lanes, p.b.lanes) < (q.a.lanes, q.b.lanes)
    ]
    assert twins and all(by_lanes[(p.a.lanes, p.b.lanes)] is p for p, _ in twins)
    ids = [p.id for p in ctx.pairs]
    assert len(set(ids)) == len(ids)  # and the ids now name one pair each (paths get ~2, ~3)
    veh = SimulateConfig().scenario.vehicle
    for p, q in twins[:6]:
        want = [conflict_area(x, (x.a, x.b), veh.length_m, veh.width_m) for x in (p, q)]
        for order in ((p, q), (q, p)):
            fresh = SimContext.create(resolve_network("helsinki_kamppi"), SimulateConfig(), 0, False)
            got = {id(x): fresh.area(x, (x.a, x.b)) for x in order}
            assert [got[id(p)], got[id(q)]] == want
