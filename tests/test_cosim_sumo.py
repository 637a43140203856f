"""Real-SUMO tests of the co-simulation core on the shipped tiny networks."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from sightline.core.qcar import QCAR_WIDTH_M
from sightline.cosim import scenario
from sightline.cosim.config import SimulateConfig, load_simulate_config
from sightline.cosim.driver import DriverParams
from sightline.cosim.networks import build_network, load_network, resolve_network
from sightline.cosim.paths import conflicting_pairs, enumerate_paths
from sightline.cosim.runner import sumo_step_s
from sightline.cosim.session import SumoSession, VehicleSpec
from sightline.studies.cli import main
from tests.oracles import speed_profile

pytestmark = pytest.mark.sumo

Rows = tuple[list[dict[str, Any]], list[dict[str, Any]]]


def test_collision_share_within_five_points(cross4_gt_200: Rows) -> None:
    runs, _ = cross4_gt_200
    ok = [r for r in runs if r["status"] == "ok"]
    assert len(ok) == 200
    share = np.mean([r["collision"] for r in ok])
    assert abs(share - 0.40) <= 0.05


def test_all_kinds_present(cross4_gt_200: Rows) -> None:
    runs, _ = cross4_gt_200
    kinds = {r["kind"] for r in runs}
    assert kinds == {"safe", "near_miss", "collision"}
    near = [r for r in runs if r["kind"] == "near_miss"]
    # a near miss is a conflict measure past its threshold (ConflictConfig defaults), nothing else
    c = SimulateConfig().conflicts

    def past(r: dict[str, Any]) -> bool:
        return bool(r["min_ttc_s"] < c.near_miss_ttc_s or r["pet_s"] < c.near_miss_pet_s) or bool(
            r["max_drac_mps2"] > c.near_miss_drac_mps2
        )

    assert near and all(past(r) for r in near)
    assert not any(past(r) for r in runs if r["kind"] == "safe")
    assert any(r["planned_kind"] == "near_miss" and not np.isnan(r["v0_brake_time_s"]) for r in near) or any(
        not np.isnan(r["v1_brake_time_s"]) for r in near
    )


def test_sumo_and_geometry_agree(cross4_gt_200: Rows) -> None:
    runs, _ = cross4_gt_200
    agree = np.mean([r["sumo_collision"] == r["geom_collision"] for r in runs])
    assert agree >= 0.99


def test_frames_end_at_collision_frame(cross4_gt_200: Rows) -> None:
    runs, frames = cross4_gt_200
    df = pd.DataFrame(frames)
    for r in runs[:40]:
        last = df[df["run_id"] == r["run_id"]]["frame"].max()
        if r["collision"]:
            assert last == r["collision_frame"]
        assert r["n_frames"] == last + 1


def test_gt_relative_geometry(cross4_gt_200: Rows) -> None:
    _, frames = cross4_gt_200
    df = pd.DataFrame(frames[:2000])
    d = np.hypot(df["tgt_x_m"] - df["ego_x_m"], df["tgt_y_m"] - df["ego_y_m"])
    assert np.allclose(d, df["gt_d_m"])
    # two rows per frame, mirror images: same distance from both sides
    pair = df.groupby(["run_id", "frame"])["gt_d_m"].agg(["min", "max"])
    assert np.allclose(pair["min"], pair["max"])


def test_sumo_follows_eq1_analytic_speed() -> None:
    """A lone vehicle driven by eq. (1) with sigma_a = 0 follows the closed-form speed and position."""
    net = load_network(resolve_network("straight"))
    dt = 0.027
    params = DriverParams(v_max_mps=3.75, a_mu_mps2=0.25, sigma_a_mps2=0.0, v_init_mps=1.0)
    n = 300
    v = speed_profile(params, np.full(n, 0.25), n, dt, 5)
    t = np.arange(n) * dt
    with SumoSession(net.net_file, dt) as sim:
        sim.insert([VehicleSpec("v0", ("A2B",), 0, 1.0)])
        sim.step()
        speeds, dist = [], []
        for i in range(n):
            sim.set_speeds({"v0": float(v[i])})
            st = sim.step()
            speeds.append(st.snapshot.speed_mps[0])
            dist.append(st.distance_m["v0"])
    exact_v = 3.75 - (3.75 - 1.0) * np.exp(-0.25 * t / 3.75)
    exact_s = 3.75 * (t + dt) - (3.75 - 1.0) * 3.75 / 0.25 * (1 - np.exp(-0.25 * (t + dt) / 3.75))
    assert np.max(np.abs(np.array(speeds) - exact_v)) < 2e-3
    assert np.allclose(dist, np.cumsum(v) * dt, atol=1e-9)  # SUMO moves v * dt per step
    assert np.max(np.abs(np.array(dist) - exact_s)) < 0.015  # Euler error over 13 m, O(dt)


def test_paths_and_conflicts_from_geometry() -> None:
    net = load_network(resolve_network("cross4"))
    paths = enumerate_paths(net)
    assert len(paths) == 12  # 4 approaches x 3 exits, no U-turns
    pairs = conflicting_pairs(paths, QCAR_WIDTH_M)
    kinds = {p.kind for p in pairs}
    assert kinds == {"crossing", "merging", "following"}
    straight = enumerate_paths(load_network(resolve_network("straight")))
    # parallel lanes 0.35 m apart never conflict: only each lane with itself
    assert [p.kind for p in conflicting_pairs(straight, QCAR_WIDTH_M)] == ["following", "following"]


def test_determinism_across_workers(tmp_path: Path) -> None:
    args = ["simulate", "--network", "tjunction", "--runs", "6", "--seed", "11", "--no-sensors"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b"), "--workers", "2"]) == 0
    for table in ("runs", "frames"):
        a = pd.read_parquet(tmp_path / "a" / f"{table}.parquet")
        b = pd.read_parquet(tmp_path / "b" / f"{table}.parquet")
        pd.testing.assert_frame_equal(a, b)


def test_set_overrides_reach_the_config(tmp_path: Path) -> None:
    out = tmp_path / "o"
    code = main(
        ["simulate", "-n", "straight", "--runs", "3", "--out", str(out), "--no-sensors",
         "--set", "scenario.collision_share=1.0", "--set", "scenario.near_miss_share=0"]
    )  # fmt: skip
    assert code == 0
    runs = pd.read_parquet(out / "runs.parquet")
    assert set(runs["planned_kind"]) == {"collision"}


def test_build_is_cached_and_reproducible(net_copy: Path) -> None:
    src = resolve_network(str(net_copy))
    first = build_network(src)
    data = first.read_bytes()
    stamp = first.stat().st_mtime_ns
    assert build_network(src).stat().st_mtime_ns == stamp
    assert build_network(src, force=True).read_bytes() == data


def test_user_network_folder_by_path(net_copy: Path, tmp_path: Path) -> None:
    code = main(
        ["simulate", "-n", str(net_copy), "--runs", "2", "--out", str(tmp_path / "o"), "--no-sensors"]
    )
    assert code == 0
    assert len(pd.read_parquet(tmp_path / "o" / "runs.parquet")) == 2


def test_export_sumo_round_trip(tmp_path: Path) -> None:
    import sumolib

    data = tmp_path / "d"
    assert main(["simulate", "-n", "cross4", "--runs", "2", "--out", str(data), "--no-sensors"]) == 0
    assert main(["export-sumo", str(data), "--run-id", "1", "--out", str(tmp_path / "x")]) == 0
    frames = pd.read_parquet(data / "frames.parquet")
    steps = list(sumolib.xml.parse(str(tmp_path / "x" / "run1.fcd.xml"), "timestep"))
    assert len(steps) == frames[frames["run_id"] == 1]["frame"].nunique()
    assert (tmp_path / "x" / "run1.sumocfg").exists()


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def test_unknown_network_lists_available(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "-n", "nope", "--runs", "1", "--out", str(tmp_path / "o")]) == 2
    line = _one_error_line(capsys)
    assert "nope" in line and "cross4" in line and "tjunction" in line and "straight" in line
    assert not (tmp_path / "o").exists()


def test_folder_without_sources(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    assert main(["simulate", "-n", str(tmp_path / "empty"), "--runs", "1", "--out", str(tmp_path / "o")]) == 2
    assert "nod.xml" in _one_error_line(capsys)


def test_broken_xml(net_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (net_copy / "tjunction.edg.xml").write_text("<edges><edge id='x'</edges>")
    assert main(["simulate", "-n", str(net_copy), "--runs", "1", "--out", str(tmp_path / "o")]) == 2
    line = _one_error_line(capsys)
    assert "tjunction.edg.xml" in line and "broken XML" in line


@pytest.mark.parametrize(
    ("setting", "expected"),
    [
        ("scenario.nope=1", "scenario.nope"),
        ("scenario.collision_share=lots", "scenario.collision_share"),
        ("sim.substeps=0", "sim.substeps"),
        ("notasection=3", "notasection"),
        ("noequals", "noequals"),
    ],
)
def test_bad_set_values(
    setting: str, expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / "runs.parquet").write_bytes(b"keep me")
    assert main(["simulate", "-n", "cross4", "--runs", "1", "--out", str(out), "--set", setting]) == 2
    assert expected in _one_error_line(capsys)
    assert (out / "runs.parquet").read_bytes() == b"keep me"


def test_bad_config_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("scenario: [1, 2\n")
    assert (
        main(["simulate", "-n", "cross4", "--runs", "1", "--out", str(tmp_path / "o"), "--config", str(cfg)])
        == 2
    )
    assert "c.yaml" in _one_error_line(capsys)


def test_bad_cli_argument(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "-n", "cross4", "--runs", "-3", "--out", str(tmp_path / "o")]) == 2
    assert "--runs" in _one_error_line(capsys)


def test_default_config_round_trips() -> None:
    cfg = SimulateConfig()
    assert SimulateConfig.model_validate(cfg.model_dump()) == cfg


def test_front_distance_bound_is_a_lower_bound() -> None:
    rng = np.random.default_rng(8)
    for name in ("cross4", "tjunction", "straight"):
        pairs = conflicting_pairs(enumerate_paths(load_network(resolve_network(name))), QCAR_WIDTH_M)
        for pair in pairs:
            for paths in ((pair.a, pair.b), (pair.b, pair.a)):
                s0 = rng.uniform(-0.5, paths[0].length_m + 0.5, 400)
                s1 = rng.uniform(-0.5, paths[1].length_m + 0.5, 400)
                x0, y0 = paths[0].locate_xy(s0)
                x1, y1 = paths[1].locate_xy(s1)
                assert np.all(pair.front_distance_bound(paths, s0, s1) <= np.hypot(x1 - x0, y1 - y0))


def test_pruned_prediction_keeps_every_decision() -> None:
    """Pruning far box pairs changes no comparison the sampler makes (and no gap below the thresholds)."""
    cfg = SimulateConfig().scenario
    limit = scenario.prune_separation_m(cfg)
    rng = np.random.default_rng(9)
    travel = np.cumsum(np.full(400, 3.0 * 0.027))
    for name in ("cross4", "tjunction"):
        pairs = conflicting_pairs(enumerate_paths(load_network(resolve_network(name))), QCAR_WIDTH_M)
        for pair in pairs:
            paths = (pair.a, pair.b) if rng.random() < 0.5 else (pair.b, pair.a)
            s_a = rng.uniform(0.5, paths[0].first_lane_length_m) + travel * rng.uniform(0.5, 1.5)
            s_b = np.linspace(0.5, paths[1].first_lane_length_m, 40)[:, None] + travel[None, :]
            fast = scenario._predict(pair, s_a, s_b, paths, cfg, 0.027)
            full = scenario._predict(pair, s_a, s_b, paths, cfg, 0.027, prune=False)
            below = full.gap_m <= limit
            assert np.array_equal(fast.gap_m[below], full.gap_m[below])
            assert np.all(fast.gap_m[~below] > limit)
            hit = full.robust_gap_m <= limit
            assert np.array_equal(fast.robust_gap_m[hit], full.robust_gap_m[hit])
            assert np.array_equal(fast.t_closest_s[full.gap_m < 0], full.t_closest_s[full.gap_m < 0])


def test_unplannable_collision_falls_back_to_a_safe_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    """With no usable collision start, the first try's safe candidate is planned (built lazily at the end)."""
    from sightline.cosim.runner import run_generators

    cfg = SimulateConfig.model_validate(
        {"scenario": {"collision_share": 1.0, "near_miss_share": 0.0, "approach_min_s": 1000.0}}
    )
    pairs = conflicting_pairs(enumerate_paths(load_network(resolve_network("cross4"))), QCAR_WIDTH_M)
    monkeypatch.setattr(scenario, "MAX_TRIES", 3)
    dt = sumo_step_s(cfg)
    n_steps = int(np.ceil(cfg.sim.max_duration_s / dt)) + 1
    rngs = run_generators(2, 0)
    plan = scenario.sample_run(pairs, cfg.scenario, cfg.sim, dt, rngs["scenario"], rngs["driver"])
    assert plan.planned_kind == "safe"
    assert plan.predicted_gap_m > cfg.scenario.near_miss_gap_m
    for veh in plan.vehicles:
        assert veh.brake is None and len(veh.speeds_mps) == n_steps
        assert veh.speeds_mps[0] == veh.params.v_init_mps


def test_pose_only_steps_read_the_same_pose() -> None:
    """``step(full=False)`` gives the same pose as a full step (speeds NaN, no arc positions)."""
    net = load_network(resolve_network("straight"))
    poses = []
    with SumoSession(net.net_file, 0.027) as sim:
        for full in (True, False):
            sim.reset()
            sim.insert([VehicleSpec("v0", ("A2B",), 0, 1.0)])
            sim.step()
            run = []
            for i in range(40):
                sim.set_speeds({"v0": 1.0 + 0.01 * i})
                st = sim.step(full)
                run.append((st.x_m, st.y_m, st.heading_rad))
                assert (st.distance_m == {}) == (not full)
                assert bool(np.isnan(st.speed_mps[0])) == (not full)
            poses.append(run)
    assert poses[0] == poses[1]


def test_state_reset_equals_a_network_reload(monkeypatch: pytest.MonkeyPatch) -> None:
    """Runs after ``reset`` (restored start state) equal runs after a full reload, in any order."""
    from sightline.cosim.runner import SimContext, simulate_run

    ctx = SimContext.create(resolve_network("cross4"), SimulateConfig(), 5, sensing=False)
    order = [4, 0, 7, 0, 2]
    with ctx.session() as session:
        fast = [simulate_run(ctx, session, i) for i in order]
        monkeypatch.setattr(session, "reset", session.reload)
        slow = [simulate_run(ctx, session, i) for i in order]
    assert all(r.run["status"] == "ok" for r in fast)
    pd.testing.assert_frame_equal(pd.DataFrame([r.run for r in fast]), pd.DataFrame([r.run for r in slow]))
    frames = [pd.DataFrame([f for r in runs for f in r.frames]) for runs in (fast, slow)]
    pd.testing.assert_frame_equal(frames[0], frames[1])


def test_twins_driven_once_equal_twins_driven_apart(monkeypatch: pytest.MonkeyPatch) -> None:
    """:func:`simulate_variants` (one plan and SUMO drive fed to every twin's pipeline, the realistic
    channel's sim steps included) gives each twin the rows :func:`simulate_run` gives it alone; a
    pipeline that fails errs its own twin's run only; contexts of other trajectories are refused."""
    from sightline.cosim.runner import SimContext, simulate_run, simulate_variants
    from sightline.sensors.pipeline import SensorPipeline

    src = resolve_network("cross4")
    main = load_simulate_config(None, ["v2v.penetration=1.0", "v2v.channel.model=realistic"])
    no_buildings = ["v2v.penetration=1.0", "v2v.channel.model=realistic", "occlusion.enabled=false"]
    ego_only = load_simulate_config(None, ["v2v.penetration=0.0"])
    twins = [main, load_simulate_config(None, no_buildings), ego_only]
    ctxs = [SimContext.create(src, cfg, 3, sensing=True) for cfg in twins]
    with ctxs[0].session() as session:
        for i in (0, 1, 2):
            together = simulate_variants(ctxs, session, i)
            apart = [simulate_run(c, session, i) for c in ctxs]
            for a, b in zip(together, apart, strict=True):
                assert a.run["status"] == "ok"
                pd.testing.assert_frame_equal(pd.DataFrame([a.run]), pd.DataFrame([b.run]))
                pd.testing.assert_frame_equal(pd.DataFrame(a.frames), pd.DataFrame(b.frames))
        alone = simulate_run(ctxs[0], session, 0)
        on_frame = SensorPipeline.on_frame

        def fails_without_buildings(self: SensorPipeline, snap: Any, frame: int) -> Any:
            if len(self.footprints.edges) == 0 and frame == 3:
                raise RuntimeError("boom")
            return on_frame(self, snap, frame)

        monkeypatch.setattr(SensorPipeline, "on_frame", fails_without_buildings)
        got = simulate_variants(ctxs, session, 0)
        assert [r.run["status"] for r in got] == ["ok", "error: RuntimeError: boom", "ok"]
        assert got[1].frames == [] and got[2].frames
        pd.testing.assert_frame_equal(pd.DataFrame(got[0].frames), pd.DataFrame(alone.frames))
        other = SimContext.create(src, load_simulate_config(None, ["sim.max_duration_s=5"]), 3, sensing=True)
        with pytest.raises(ValueError, match="different trajectories"):
            simulate_variants([ctxs[0], other], session, 0)


def test_bench_reports_failed_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Regression: a failing run is fast, so the benchmark must count failures instead of timing them."""
    from sightline.cosim import runner
    from sightline.cosim.bench import bench_simulate

    cfg = load_simulate_config(None, [])
    ok = bench_simulate(resolve_network("cross4"), cfg, 3, 0, sensing=True, repeat=2, block_runs=2)
    assert ok.failed_runs == 0 and ok.ratio > 0 and ok.cpu_ratio > 0 and ok.sim_steps > 0
    times = (ok.simulate_s, ok.reference_s, ok.simulate_cpu_s, ok.reference_cpu_s)
    assert all(math.isfinite(t) and t > 0 for t in times)  # two blocks, each timed in both loops

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(runner, "_drive", broken)
    bad = bench_simulate(resolve_network("cross4"), cfg, 2, 0, sensing=False, repeat=1)
    assert bad.failed_runs == 2


@pytest.mark.parametrize("planned", ["collision", "safe"])
def test_every_planned_kind_reaches_the_conflict_zone_no_earlier_than_approach_min(planned: str) -> None:
    """Regression: only collisions were held to ``approach_min_s``, so on paper_occlusion safe runs
    came into sight at median frame 12 and collisions at 21: a long-hidden approach told the kind."""
    from sightline.cosim.runner import run_generators

    shares = {"collision": (1.0, 0.0), "safe": (0.0, 0.0)}[planned]
    cfg = SimulateConfig.model_validate(
        {
            "scenario": {
                "collision_share": shares[0],
                "near_miss_share": shares[1],
                "encounters": ["crossing"],
                "approach_min_s": 3.0,
            }
        }
    )
    pairs = conflicting_pairs(enumerate_paths(load_network(resolve_network("paper_occlusion"))), QCAR_WIDTH_M)
    dt = sumo_step_s(cfg)
    for run in range(8):
        rngs = run_generators(11, run)
        plan = scenario.sample_run(pairs, cfg.scenario, cfg.sim, dt, rngs["scenario"], rngs["driver"])
        assert plan.planned_kind == planned
        paths = (plan.vehicles[0].path, plan.vehicles[1].path)
        zones = scenario._ordered(plan.pair.conflict_m, plan.pair, paths)
        for veh, (zone_start, _) in zip(plan.vehicles, zones, strict=True):
            front = veh.depart_pos_m + scenario.distance_travelled(veh.speeds_mps, dt)
            first_in = int(np.argmax(front >= zone_start))
            assert front[first_in] >= zone_start
            assert first_in * dt >= cfg.scenario.approach_min_s - 1e-9, (run, veh.id)


def test_recorded_times_are_sumo_output_times(tmp_path: Path) -> None:
    """Regression (one clock): every recorded time is the time SUMO's own outputs give that state. The
    frames' body centres equal ``--fcd-output``'s front bumpers moved back half a length at the frame's
    ``time_s``, and ``collision_time_s`` is ``--collision-output``'s time (both were one step late)."""
    import xml.etree.ElementTree as ET

    from sightline.cosim.runner import SimContext, simulate_run

    cfg = SimulateConfig.model_validate({"scenario": {"collision_share": 1.0, "near_miss_share": 0.0}})
    ctx = SimContext.create(resolve_network("cross4"), cfg, 7, sensing=False)
    fcd, hits = tmp_path / "fcd.xml", tmp_path / "collisions.xml"
    v = cfg.scenario.vehicle
    extra = ["--fcd-output", str(fcd), "--precision", "6", "--collision-output", str(hits)]
    with SumoSession(ctx.network.net_file, sumo_step_s(cfg), v.length_m, v.width_m, v.height_m, extra) as s:
        result = simulate_run(ctx, s, 0)
    assert result.run["collision"], result.run["status"]
    front = {
        (round(float(step.get("time")), 3), veh.get("id")): (
            float(veh.get("x")),
            float(veh.get("y")),
            np.deg2rad(90.0 - float(veh.get("angle"))),
        )
        for step in ET.parse(fcd).getroot()
        for veh in step
    }
    assert result.frames
    for row in result.frames:
        fx, fy, h = front[(round(row["time_s"], 3), row["ego_id"])]
        assert abs(fx - 0.5 * v.length_m * np.cos(h) - row["ego_x_m"]) < 1e-4
        assert abs(fy - 0.5 * v.length_m * np.sin(h) - row["ego_y_m"]) < 1e-4
    times = [float(c.get("time")) for c in ET.parse(hits).getroot()]
    assert times and abs(times[0] - result.run["collision_time_s"]) < 1e-9


def test_reactive_near_misses_brake_a_reaction_time_after_the_driver_could_notice() -> None:
    """``scenario.near_miss_mechanism: reactive``: the yielding car brakes a drawn reaction time after
    the first step where its driver sees the other car and the SSM TTC is below ``perceive_ttc_s``;
    the braked encounter crosses the near-miss rule without contact. On paper_occlusion the corner
    building delays that moment against open ground (same trajectories)."""
    from sightline.cosim.conflicts import conflict_area, ssm_measures
    from sightline.cosim.runner import run_generators

    cfg = SimulateConfig.model_validate(
        {
            "scenario": {
                "collision_share": 0.0,
                "near_miss_share": 1.0,
                "encounters": ["crossing"],
                "near_miss_mechanism": "reactive",
            }
        }
    )
    net = load_network(resolve_network("paper_occlusion"))
    pairs = conflicting_pairs(enumerate_paths(net), QCAR_WIDTH_M)
    dt = sumo_step_s(cfg)
    sc, veh = cfg.scenario, cfg.scenario.vehicle
    later = 0
    for run in range(8):
        rngs = run_generators(5, run)
        args = (pairs, sc, cfg.sim, dt, rngs["scenario"], rngs["driver"], net.footprints, cfg.conflicts)
        plan = scenario.sample_run(*args)
        assert plan.planned_kind == "near_miss", run
        yielding = [v for v in plan.vehicles if v.brake is not None]
        assert len(yielding) == 1
        brake = yielding[0].brake
        assert brake is not None
        paths = (plan.vehicles[0].path, plan.vehicles[1].path)
        s = np.stack([v.depart_pos_m + scenario.distance_travelled(v.speeds_mps, dt) for v in plan.vehicles])
        v = np.stack([p.speeds_mps for p in plan.vehicles])
        # the unbraked encounter: the yielding car's profile up to its onset is the planned one
        onset_step = int(np.ceil(brake.start_s / dt - 1e-9))
        area = conflict_area(plan.pair, paths, veh.length_m, veh.width_m)
        assert area is not None
        k_seen = scenario.notice_step(area, paths, s, v, sc, dt, net.footprints)
        k_open = scenario.notice_step(area, paths, s, v, sc, dt, None)
        assert k_seen is not None and k_open is not None and k_seen < onset_step
        reaction = brake.start_s - (k_seen + 1) * dt
        assert sc.reaction_time_s.low - 1e-9 <= reaction <= sc.reaction_time_s.high + 1e-9, run
        later += k_seen > k_open
        m = ssm_measures(area, s, v, (np.arange(s.shape[1]) + 1.0) * dt, veh.length_m)
        assert cfg.conflicts.crossed(m.min_ttc_s, m.pet_s, m.max_drac_mps2), run
        assert plan.predicted_gap_m > 0.05
    assert later >= 4  # the building hides the other car past the TTC trigger on most runs


def test_reactive_near_misses_are_labelled_near_misses(tmp_path: Path) -> None:
    """Planned reactive near misses come out of SUMO as near misses (the label's own rule)."""
    out = tmp_path / "nm"
    sets = [
        "scenario.collision_share=0",
        "scenario.near_miss_share=1",
        "scenario.near_miss_mechanism=reactive",
    ]
    args = ["simulate", "-n", "cross4", "--runs", "12", "--seed", "3", "--out", str(out), "--no-sensors"]
    assert main([*args, *(a for s in sets for a in ("--set", s))]) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    planned = runs[runs["planned_kind"] == "near_miss"]
    assert len(planned) >= 10
    assert (planned["kind"] == "near_miss").all(), planned[["run_id", "kind", "min_ttc_s", "pet_s"]]
