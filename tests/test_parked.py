"""Parked and waiting vehicles (issue 31, step 1): they hide the threat from camera and LiDAR like a
building does, as ``occluded_vehicle``; the sampler keeps them off every lane and building at the
stated gap; they stand in SUMO without touching the drive; blocked encounters are planned again and
counted; same seed, same result for any worker count."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
import pytest
import shapely

from sightline.core.config import ConfigError
from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.cosim import runner
from sightline.cosim.config import load_simulate_config
from sightline.cosim.networks import resolve_network
from sightline.cosim.parked import KerbMap, ParkedConfig, StaticVehicle, blocks
from sightline.cosim.runner import SimContext, plan_scene, simulate, simulate_run
from sightline.cosim.streams import run_generators
from sightline.sensors.config import SensorsConfig, V2VConfig
from sightline.sensors.geometry import Footprints
from sightline.sensors.pipeline import SensorPipeline
from sightline.sensors.snapshot import Snapshot

L, W, H = QCAR_LENGTH_M, QCAR_WIDTH_M, QCAR_HEIGHT_M


def _rows(with_van: bool) -> list[dict[str, object]]:
    """Ego at the origin facing +x, the threat 3 m ahead, and (optionally) a parked van, 0.5 m long
    and 0.25 m wide at full height, standing square across the sight line 1.5 m ahead: nothing else,
    noise off."""
    ids = ["ego", "threat"] + (["van"] if with_van else [])
    x = [0.0, 3.0] + ([1.5] if with_van else [])
    n = len(ids)
    snap = Snapshot.build(
        0.0,
        ids,
        x,
        [0.0] * n,
        [0.0, math.pi] + ([math.pi / 2] if with_van else []),
        [1.0, 1.0] + ([0.0] if with_van else []),
        [L, L] + ([0.5] if with_van else []),
        [W, W] + ([0.25] if with_van else []),
        [H, H] + ([0.29] if with_van else []),
        n_tracked=2,
    )
    ss = np.random.SeedSequence(0).spawn(2)
    pipe = SensorPipeline(
        SensorsConfig(noise=False),
        V2VConfig(),
        Footprints(),
        ["ego", "threat"],
        np.random.default_rng(ss[0]),
        np.random.default_rng(ss[1]),
    )
    return pipe.on_frame(snap, 0)


def test_a_parked_van_between_ego_and_threat_hides_it_from_camera_and_lidar() -> None:
    clear = {r["target_id"]: r for r in _rows(False) if r["ego_id"] == "ego"}
    assert clear["threat"]["cam_status"] == "detected" and clear["threat"]["lidar_status"] == "detected"
    rows = _rows(True)
    # rows only for the tracked pair, both ways; the van is no target
    assert sorted((r["ego_id"], r["target_id"]) for r in rows) == [("ego", "threat"), ("threat", "ego")]
    seen = {r["target_id"]: r for r in rows if r["ego_id"] == "ego"}["threat"]
    assert seen["cam_status"] == "occluded_vehicle"
    assert seen["lidar_status"] == "occluded_vehicle"
    assert seen["mode"] != "ego"


@pytest.fixture(scope="module")
def cross4() -> SimContext:
    cfg = load_simulate_config(
        None, ["scenario.parked.density_per_100m=10", "scenario.parked.waiting_share=0.5"]
    )
    return SimContext.create(resolve_network("cross4"), cfg, 3, True)


def test_parked_boxes_stand_off_every_lane_and_building_at_the_kerb_gap(cross4: SimContext) -> None:
    kerbs = KerbMap(cross4.network)
    cfg = cross4.config.scenario.parked
    lanes = {ln.id: ln for ln in kerbs.lanes}
    seen = 0
    for run_id in range(6):
        scene = plan_scene(cross4, run_generators(3, run_id))
        again = plan_scene(cross4, run_generators(3, run_id))
        assert scene.static == again.static  # same run, same vehicles
        for v in scene.static:
            box = shapely.polygons(v.corners())
            if not v.parking:
                assert lanes[v.lane_id].id not in scene.plan.vehicles[0].path.lanes
                continue
            seen += 1
            assert kerbs.free(v.corners())
            lane = lanes[v.lane_id]
            # the box's near side stands kerb_gap_m (full scale x 0.1) beyond the lane's edge
            gap = shapely.distance(box, shapely.linestrings(lane.shape)) - 0.5 * lane.width_m
            assert gap == pytest.approx(cfg.kerb_gap_m * 0.1, abs=1e-6)
            assert any(v.length_m == pytest.approx(c.length_m * 0.1) for c in cfg.mix.values())
    assert seen > 20


def test_density_zero_changes_nothing_and_a_denser_kerb_holds_more() -> None:
    ctx0 = SimContext.create(resolve_network("cross4"), load_simulate_config(None, []), 3, True)
    counts = []
    for dens in (2.0, 12.0):
        cfg = load_simulate_config(None, [f"scenario.parked.density_per_100m={dens}"])
        ctx = SimContext.create(resolve_network("cross4"), cfg, 3, True)
        counts.append(sum(len(plan_scene(ctx, run_generators(3, i)).static) for i in range(8)))
        for i in range(3):  # the encounter does not depend on the static vehicles
            assert (
                plan_scene(ctx, run_generators(3, i)).plan.pair
                == plan_scene(ctx0, run_generators(3, i)).plan.pair
            )
    assert plan_scene(ctx0, run_generators(3, 0)).static == ()
    assert counts[1] > 3 * counts[0] > 0


def test_a_density_that_cannot_fit_is_refused_naming_the_field() -> None:
    with pytest.raises(ConfigError, match=r"density_per_100m: at most 15\.4"):
        load_simulate_config(None, ["scenario.parked.density_per_100m=30"])


def test_blocks_sees_a_box_on_the_path_and_none_beside_it() -> None:
    path = np.array([[0.0, 0.0], [10.0, 0.0]])
    on = StaticVehicle("w", "car", "e_0", 5.0, False, 5.0, 0.0, 0.0, 0.5, 0.18, 0.15)
    beside = StaticVehicle("p", "car", "e_0", 5.0, True, 5.0, 0.5, 0.0, 0.5, 0.18, 0.15)
    assert blocks((on,), (path, path + 20), 0.11)
    assert not blocks((beside,), (path, path + 20), 0.11)


def test_blocked_encounters_are_planned_again_and_counted(
    monkeypatch: pytest.MonkeyPatch, cross4: SimContext
) -> None:
    calls: list[int] = []

    def blocked_twice(*args: Any) -> bool:
        calls.append(1)
        return len(calls) <= 2

    monkeypatch.setattr(runner, "blocks", blocked_twice)
    scene = plan_scene(cross4, run_generators(3, 0))
    assert scene.resamples == 2
    with cross4.session() as session:
        calls.clear()
        row = simulate_run(cross4, session, 0).run
        assert row["status"] == "ok" and row["blocked_resamples"] == 2
        monkeypatch.setattr(runner, "blocks", lambda *a: True)
        row = simulate_run(cross4, session, 1).run
    assert row["status"].startswith("error: planning failed: parked or waiting vehicles blocked all 21")


def test_static_vehicles_stand_in_sumo_and_leave_the_drive_untouched(cross4: SimContext) -> None:
    plain = SimContext.create(resolve_network("cross4"), load_simulate_config(None, []), 3, True)
    occluded = 0
    with cross4.session() as session:  # libsumo runs one simulation per process: both share it
        for run_id in range(4):
            ref = simulate_run(plain, session, run_id)
            got = simulate_run(cross4, session, run_id)
            assert got.run["status"] == "ok" and got.run["parked_vehicles"] > 0
            if got.run["blocked_resamples"] == 0:  # the same encounter, driven the same way
                for key in ("kind", "min_ttc_s", "pet_s", "duration_s", "v0_depart_pos_m"):
                    np.testing.assert_equal(got.run[key], ref.run[key])
                pose = ["time_s", "ego_id", "target_id", "ego_x_m", "ego_y_m", "tgt_x_m", "tgt_y_m"]
                assert [[f[k] for k in pose] for f in got.frames] == [
                    [f[k] for k in pose] for f in ref.frames
                ]
            occluded += sum(f["cam_status"] == "occluded_vehicle" for f in got.frames)
            vehicle = session.ts.vehicle
            statics = [v for v in vehicle.getIDList() if v.startswith(("parked_", "waiting_"))]
            assert len(statics) == got.run["parked_vehicles"] + got.run["waiting_vehicles"]
            assert all(vehicle.isStopped(v) for v in statics)
            assert sum(vehicle.isStoppedParking(v) for v in statics) == got.run["parked_vehicles"]
    assert occluded > 0


def test_same_seed_same_result_with_one_or_two_workers() -> None:
    cfg = load_simulate_config(
        None, ["scenario.parked.density_per_100m=8", "scenario.parked.waiting_share=0.5"]
    )
    one = simulate(resolve_network("cross4"), cfg, 4, 11, workers=1)
    two = simulate(resolve_network("cross4"), cfg, 4, 11, workers=2)
    for a, b in zip(one, two, strict=True):
        assert pd.DataFrame(a).equals(pd.DataFrame(b))
    assert len(one[1]) > 0 and all(r["status"] == "ok" for r in one[0])


def test_the_static_vehicles_come_back_from_a_folders_meta(tmp_path: Any) -> None:
    """Regression: meta.json writes the mix's keys sorted, and the sampler once drew classes in the
    mapping's order, so a re-plan from the folder (render, export) gave other vehicles."""
    from sightline.cosim.replay import open_run_scene
    from sightline.studies.cli import main

    out = tmp_path / "d"
    sets = ["scenario.parked.density_per_100m=12", "scenario.parked.waiting_share=1"]
    args = ["simulate", "-n", "cross4", "--runs", "2", "--seed", "4", "--out", str(out)]
    assert main(args + [a for s in sets for a in ("--set", s)]) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    scene = open_run_scene(out, 1)
    row = runs[runs["run_id"] == 1].iloc[0]
    assert sum(v.parking for v in scene.static) == row["parked_vehicles"] > 0
    assert sum(not v.parking for v in scene.static) == row["waiting_vehicles"]
    shuffled = dict(reversed(list(ParkedConfig().mix.items())))
    cfg = load_simulate_config(None, sets)
    other = cfg.model_copy(
        update={
            "scenario": cfg.scenario.model_copy(
                update={"parked": cfg.scenario.parked.model_copy(update={"mix": shuffled})}
            )
        }
    )
    a = plan_scene(SimContext.create(resolve_network("cross4"), cfg, 4), run_generators(4, 1)).static
    b = plan_scene(SimContext.create(resolve_network("cross4"), other, 4), run_generators(4, 1)).static
    assert a == b == scene.static


@pytest.mark.parametrize(
    ("setting", "expected"),
    [
        ("scenario.parked.density_per_100m=30", "density_per_100m: at most 15.4"),
        ("scenario.parked.density_per_100m=-1", "scenario.parked.density_per_100m"),
        ("scenario.parked.waiting_share=1.5", "scenario.parked.waiting_share"),
        ("scenario.parked.mix.car.share=-0.1", "scenario.parked.mix.car.share"),
        ("scenario.parked.mix={}", "scenario.parked.mix"),
        (
            "scenario.parked.mix={car: {share: 0, length_m: 5, width_m: 2, height_m: 1.5}}",
            "at least one class",
        ),
        ("scenario.parked.radius_m=0", "scenario.parked.radius_m"),
        ("scenario.parked.kerb_gap=0.3", "kerb_gap"),
    ],
)
def test_bad_parked_settings_are_one_error_before_any_run(
    tmp_path: Any, capsys: pytest.CaptureFixture[str], setting: str, expected: str
) -> None:
    from tests.hostile import refuses

    out = tmp_path / "d"
    refuses(
        ["simulate", "-n", "cross4", "--runs", "1", "--out", out, "--set", setting],
        capsys,
        contains=(expected,),
    )
    assert not out.exists()
