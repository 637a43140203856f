"""Unit tests of the co-simulation pieces that need no SUMO run: conversions, driver, sampler draws."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.config import ScenarioConfig, SimConfig, TruncNormal
from cosim.driver import BrakePlan, DriverParams, distance_travelled, speed_profile
from cosim.runner import run_generators, sumo_step_s
from cosim.scenario import box_separation
from cosim.session import front_to_centre, heading_rad_to_sumo_angle, sumo_angle_to_heading_rad
from sensors.geometry import ego_to_world, range_bearing, world_to_ego


@pytest.mark.parametrize(
    ("angle_deg", "heading_rad"),
    [(0.0, np.pi / 2), (90.0, 0.0), (180.0, -np.pi / 2), (270.0, np.pi), (45.0, np.pi / 4)],
)
def test_sumo_angle_to_heading(angle_deg: float, heading_rad: float) -> None:
    assert float(sumo_angle_to_heading_rad(angle_deg)) == pytest.approx(heading_rad)


def test_heading_round_trip() -> None:
    h = np.linspace(-np.pi + 1e-6, np.pi, 101)
    back = sumo_angle_to_heading_rad(heading_rad_to_sumo_angle(h))
    assert np.allclose(back, h)


def test_front_to_centre_moves_back_half_a_length() -> None:
    cx, cy = front_to_centre(10.0, 5.0, np.pi / 2, 0.4)
    assert (float(cx), float(cy)) == pytest.approx((10.0, 4.8))


def test_world_ego_round_trip_and_bearing_sign() -> None:
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-20, 20, 50), rng.uniform(-20, 20, 50)
    bx, by = world_to_ego(1.0, 2.0, 0.7, x, y)
    wx, wy = ego_to_world(1.0, 2.0, 0.7, bx, by)
    assert np.allclose(wx, x) and np.allclose(wy, y)
    # ego at origin facing +y: a point on its right (+x) has positive bearing pi/2
    bx, by = world_to_ego(0.0, 0.0, np.pi / 2, 3.0, 0.0)
    d, theta = range_bearing(bx, by)
    assert float(d) == pytest.approx(3.0)
    assert float(theta) == pytest.approx(np.pi / 2)


def test_eq1_euler_matches_analytic_solution() -> None:
    """With sigma_a = 0, dv/dt = a_mu (1 - v/v_max) has v(t) = v_max - (v_max - v0) exp(-a_mu t / v_max)."""
    params = DriverParams(v_max_mps=3.75, a_mu_mps2=0.25, sigma_a_mps2=0.0, v_init_mps=1.0)
    dt, n = 0.027, 600
    v = speed_profile(params, np.full(n, 0.25), n, dt, 5)
    t = np.arange(n) * dt
    exact = 3.75 - (3.75 - 1.0) * np.exp(-0.25 * t / 3.75)
    assert np.max(np.abs(v - exact)) < 1e-3
    # 20 m/s for 2 s is 40 m: the position update is v * dt per step
    assert distance_travelled(np.full(74, 20.0), 2.0 / 74)[-1] == pytest.approx(40.0)


def test_brake_plan_stops_pauses_and_resumes() -> None:
    params = DriverParams(v_max_mps=3.0, a_mu_mps2=0.3, sigma_a_mps2=0.0, v_init_mps=2.0)
    dt = 0.01
    v = speed_profile(
        params, np.full(400, 0.3), 400, dt, 5, BrakePlan(start_s=0.5, decel_mps2=2.0, pause_s=0.5)
    )
    stop = int(np.argmax(v == 0.0))
    assert stop * dt == pytest.approx(0.5 + v[50] / 2.0, abs=0.02)
    assert np.all(v[stop : stop + 45] == 0.0)
    assert v[-1] > 0.0


def test_truncated_normal_moments() -> None:
    rng = np.random.default_rng(1)
    cfg = ScenarioConfig()
    v_max = np.array([cfg.v_max_mps.sample(rng) for _ in range(20000)])
    a_mu = np.array([cfg.a_mu_mps2.sample(rng) for _ in range(20000)])
    sigma = np.array([cfg.sigma_a_mps2.sample(rng) for _ in range(20000)])
    assert a_mu.mean() == pytest.approx(0.25, abs=0.005) and a_mu.std() == pytest.approx(0.05, abs=0.004)
    assert sigma.mean() == pytest.approx(0.08, abs=0.004) and sigma.std() == pytest.approx(0.02, abs=0.003)
    # v_max is truncated to [1, 7] m/s: the mean stays near 3.75, the std a little under 1.318
    assert v_max.min() >= 1.0 and v_max.max() <= 7.0
    assert v_max.mean() == pytest.approx(3.75, abs=0.05)
    assert 1.15 < v_max.std() < 1.318


def test_truncnormal_rejects_bad_bounds() -> None:
    with pytest.raises(ValueError):
        TruncNormal(mean=5.0, std=1.0, low=0.0, high=1.0)


def test_sumo_step_is_whole_milliseconds() -> None:
    from cosim.config import SimulateConfig

    cfg = SimulateConfig(sim=SimConfig(sensor_rate_hz=7.4, substeps=5))
    assert sumo_step_s(cfg) == pytest.approx(0.027)


def test_run_generators_depend_only_on_seed_and_run() -> None:
    a = run_generators(3, 5)["driver"].random(4)
    b = run_generators(3, 5)["driver"].random(4)
    c = run_generators(3, 6)["driver"].random(4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_box_separation_analytic() -> None:
    # two 0.4 x 0.2 boxes nose to tail, 1 m between centres: 0.6 m apart; overlapping when 0.3 m apart
    sep = box_separation(0.0, 0.0, 0.0, np.array([1.0, 0.3]), 0.0, 0.0, 0.4, 0.2)
    assert sep == pytest.approx([0.6, -0.1])
