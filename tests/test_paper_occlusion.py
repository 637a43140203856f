"""The paper's occluded intersection (sumo_nets/paper_occlusion, studies/paper_occlusion.yaml).

Ground truth only (no camera model): the centre-to-centre sight line between the two approaching
cars, tested against the network's building footprints with ``Footprints.blocked``.

Geometry (network.yaml): the northbound car's centre is ``a`` metres before the junction centre on
x = 0, the eastbound car's ``b`` metres before it on y = 0, and the one building fills the corner
between the approaches, x <= -c and y <= -c, out to the arms' ends. The sight line from (0, -a) to
(-b, 0) is the line x / b + y / a = -1; it enters that quadrant exactly when the corner (-c, -c)
lies on the junction's side of it, so it is blocked iff a > c, b > c and 1/a + 1/b < 1/c (in
particular always while both cars are farther than 2c from the centre).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
import pytest

from sightline.core.config import with_values
from sightline.cosim.config import SimulateConfig
from sightline.cosim.networks import load_network, resolve_network
from sightline.cosim.runner import simulate, sumo_step_s
from sightline.sensors.geometry import Footprints
from sightline.studies.schema import load_study, shipped_studies

pytestmark = pytest.mark.sumo

N_RUNS = 12
SEED = 3

FIRST_SIGHT_MEDIAN_MAX_S = 1.2
"""Design goal of the network (network.yaml): the cars see each other only about 1 s or less before
the collision (the paper's worst case, a target "invisible until both vehicles enter the intersection
area"); measured median 0.9 s over 60 runs, so 1.2 s leaves two frames of slack for 12 runs."""

FIRST_SIGHT_MIN_S = 0.25
"""Every run's first sight comes at least two frames (2 x 0.135 s) before the impact, so an onboard
sensor gets a look at all (measured minimum 0.54 s over 60 runs). A 0.1-0.2 m setback fails it:
its view opens only 0.1-0.3 s before impact."""


@pytest.fixture(scope="module")
def collisions() -> tuple[Any, pd.DataFrame, pd.DataFrame, SimulateConfig]:
    """(network, run rows, frame rows up to the collision frame, config): the shipped study's scenario
    (crossing encounters, its approach time), collisions only, ground truth only."""
    study = load_study(shipped_studies()["paper_occlusion"])
    assert study.networks == ("paper_occlusion",)
    data = with_values(
        study.base.simulate_dict(),
        {"scenario.collision_share": 1.0, "scenario.near_miss_share": 0.0},
        SimulateConfig,
    )
    cfg = SimulateConfig.model_validate(data)
    src = resolve_network("paper_occlusion")
    runs, frames = simulate(src, cfg, N_RUNS, seed=SEED, workers=1, sensing=False)
    rdf = pd.DataFrame(runs)
    fdf = pd.DataFrame(frames).merge(rdf[["run_id", "collision_frame"]], on="run_id")
    fdf = fdf[fdf["frame"] <= fdf["collision_frame"]]
    return load_network(src), rdf, fdf, cfg


def _corner_c(network: Any) -> float:
    """c of the one building: its inner corner (-c, -c), nearest the junction centre (0, 0)."""
    (poly,) = network.footprints.polygons
    cx, cy = poly[:, 0].max(), poly[:, 1].max()
    assert cx == pytest.approx(cy) and cx < 0
    return float(-cx)


def _approach_distances(df: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(a, b): how far the northbound and the eastbound car's centres are before the junction centre."""
    ego_north = np.abs(df["ego_heading_rad"].to_numpy() - np.pi / 2) < 1e-6
    north_y = np.where(ego_north, df["ego_y_m"], df["tgt_y_m"])
    east_x = np.where(ego_north, df["tgt_x_m"], df["ego_x_m"])
    return -north_y, -east_x


def test_network_geometry(collisions: tuple[Any, pd.DataFrame, pd.DataFrame, SimulateConfig]) -> None:
    network, runs, frames, _ = collisions
    c = _corner_c(network)
    # lanes centred on the axes; the building stands back from both road edges and covers the arms
    half_width = max(lane.width_m for lane in network.lanes.values()) / 2
    assert c > half_width
    (poly,) = network.footprints.polygons
    arm = max(float(np.abs(lane.shape).max()) for lane in network.lanes.values())
    assert poly[:, 0].min() <= -arm and poly[:, 1].min() <= -arm
    assert (runs["status"] == "ok").all() and runs["collision"].all()
    assert set(runs["encounter"]) == {"crossing"}
    # every car drives on an axis: northbound on x = 0, eastbound on y = 0
    for side in ("ego", "tgt"):
        north = np.abs(frames[f"{side}_heading_rad"] - np.pi / 2) < 1e-6
        east = np.abs(frames[f"{side}_heading_rad"]) < 1e-6
        assert (north | east).all()
        assert np.allclose(frames.loc[north, f"{side}_x_m"], 0.0, atol=1e-6)
        assert np.allclose(frames.loc[east, f"{side}_y_m"], 0.0, atol=1e-6)


def test_sight_line_blocked_exactly_as_the_corner_rule_says(
    collisions: tuple[Any, pd.DataFrame, pd.DataFrame, SimulateConfig],
) -> None:
    network, _, frames, _ = collisions
    c = _corner_c(network)
    a, b = _approach_distances(frames)
    with np.errstate(divide="ignore"):
        expected = (a > c) & (b > c) & (1 / a + 1 / b < 1 / c)
    margin = np.abs(1 / np.maximum(a, 1e-9) + 1 / np.maximum(b, 1e-9) - 1 / c) > 1e-9
    blocked = network.footprints.blocked(
        frames[["ego_x_m", "ego_y_m"]].to_numpy(), frames[["tgt_x_m", "tgt_y_m"]].to_numpy()
    )
    assert np.array_equal(blocked[margin], expected[margin])
    # both farther than 2c from the centre: always hidden (1/a + 1/b < 2 / 2c)
    far = (a > 2 * c) & (b > 2 * c)
    assert far.any() and blocked[far].all()
    assert (
        not Footprints()
        .blocked(frames[["ego_x_m", "ego_y_m"]].to_numpy(), frames[["tgt_x_m", "tgt_y_m"]].to_numpy())
        .any()
    )


def test_first_sight_shortly_before_impact_and_whole_approach_without_buildings(
    collisions: tuple[Any, pd.DataFrame, pd.DataFrame, SimulateConfig],
) -> None:
    network, runs, frames, cfg = collisions
    frame_dt = sumo_step_s(cfg) * cfg.sim.substeps
    with_buildings: list[float] = []
    for (run_id, ego), g in frames.groupby(["run_id", "ego_id"]):
        g = g.sort_values("frame")
        hit = network.footprints.blocked(
            g[["ego_x_m", "ego_y_m"]].to_numpy(), g[["tgt_x_m", "tgt_y_m"]].to_numpy()
        )
        f = g["frame"].to_numpy()
        collision_frame = int(runs.loc[runs["run_id"] == run_id, "collision_frame"].iloc[0])
        # hidden from the first frame on, then visible without a gap until the impact
        assert hit[0], (run_id, ego)
        first_clear = int(np.argmin(hit))
        assert not hit[first_clear:].any(), (run_id, ego)
        with_buildings.append((collision_frame - f[first_clear]) * frame_dt)
        # without buildings the whole approach is in sight: at least the sampler's approach time
        # (the planned closest approach lies at or after approach_min_s), less one frame of rounding
        assert (collision_frame - f[0]) * frame_dt >= cfg.scenario.approach_min_s - frame_dt
    times = np.array(with_buildings)
    assert len(times) == 2 * N_RUNS  # both cars as ego, the same sight line
    assert np.median(times) <= FIRST_SIGHT_MEDIAN_MAX_S
    assert times.min() >= FIRST_SIGHT_MIN_S
