"""SSM measures (cosim/conflicts.py): analytic cases on hand-built paths, the planned arc positions
against SUMO's odometer, and the measures against SUMO's own SSM device driven through TraCI."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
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
def test_measures_match_sumo_ssm_device_in_the_sumo_binary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Runs replayed in the ``sumo`` binary (TraCI, the run's own speed commands) with SSM on both cars:
    wherever SSM logs a minimum TTC or a PET for a run without a planned brake, ours is within one
    step of it (collision runs: that, or both under 0.1 s, at contact). Runs with a planned brake are
    compared on TTC within two steps only: SSM extrapolates the yielding car's deceleration into its estimated
    arrival, and once that car waits, SSM's traced distance to the area (it subtracts the last step's
    travel from the last stored distance) puts its entry up to 0.3 m early, so its PET differs."""
    import traci

    import sightline.cosim.session as session_mod
    from sightline.cosim.config import SimulateConfig
    from sightline.cosim.networks import resolve_network
    from sightline.cosim.runner import SimContext, simulate_run, sumo_step_s

    monkeypatch.setattr(session_mod, "_libsumo", lambda: traci)
    cfg = SimulateConfig()
    v = cfg.scenario.vehicle
    dt = sumo_step_s(cfg)
    compared = {"ttc": 0, "pet": 0}
    for net, seed, runs in (("cross4", 7, 24), ("tjunction", 3, 16)):
        ctx = SimContext.create(resolve_network(net), cfg, seed, sensing=False)
        for run in range(runs):
            out = tmp_path / f"{net}-{run}.xml"
            extra = ["--device.ssm.probability", "1", "--device.ssm.file", str(out)]
            extra += ["--device.ssm.measures", "TTC DRAC PET", "--device.ssm.range", "100"]
            with session_mod.SumoSession(
                ctx.network.net_file, dt, v.length_m, v.width_m, v.height_m, extra
            ) as s:
                row = simulate_run(ctx, s, run).run
            assert row["status"] == "ok"
            conflicts = list(ET.parse(out).getroot())
            ttc = [x for c in conflicts if (x := _logged(c, "minTTC")) is not None]
            pet = [x for c in conflicts if (x := _logged(c, "PET")) is not None]
            braked = any(not math.isnan(row[f"v{i}_brake_time_s"]) for i in (0, 1))
            if ttc:
                compared["ttc"] += 1
                tol = (2 if braked else 1) * dt + 1e-6
                close = abs(min(ttc) - row["min_ttc_s"]) <= tol
                at_contact = row["collision"] and min(ttc) < 0.1 and row["min_ttc_s"] < 0.1
                assert close or at_contact, (net, run, min(ttc), row["min_ttc_s"])
            if pet and not braked:
                compared["pet"] += 1
                assert abs(min(pet) - row["pet_s"]) <= dt + 1e-6, (net, run, min(pet), row["pet_s"])
    assert compared["ttc"] >= 15 and compared["pet"] >= 1, compared


def _logged(conflict: ET.Element, tag: str) -> float | None:
    """The value SSM logged under ``tag`` for one conflict, None where it logged none ("NA")."""
    el = conflict.find(tag)
    value = None if el is None else el.get("value")
    return None if value in (None, "NA") else float(str(value))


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
