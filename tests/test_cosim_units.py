"""Unit tests of the co-simulation pieces that need no SUMO run: conversions, driver, sampler draws."""

from __future__ import annotations

import numpy as np
import pytest

from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.cosim.config import ScenarioConfig, SimConfig, TruncNormal
from sightline.cosim.driver import BrakePlan, DriverParams, ProfileBuilder, brake_profiles, distance_travelled
from sightline.cosim.paths import LanePath, PathPair
from sightline.cosim.runner import _gt_rows, _separation_bound, run_generators, sumo_step_s
from sightline.cosim.scenario import _predict_within
from sightline.cosim.session import StepState, body_centre, heading_rad_to_sumo_angle
from sightline.sensors.geometry import box_corners, range_bearing, world_to_ego
from tests.oracles import (
    box_separation,
    boxes_distance,
    boxes_overlap,
    ego_to_world,
    front_to_centre,
    predict_within_arrays,
    speed_profile,
    sumo_angle_to_heading_rad,
)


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
    from sightline.cosim.config import SimulateConfig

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


def test_box_separation_equals_the_per_axis_formula_bit_for_bit() -> None:
    """The reduced separating-axis arithmetic gives exactly the values of the plain four-axis loop."""
    rng = np.random.default_rng(11)
    n = 20000
    special = np.array([0.0, np.pi / 2, -np.pi / 2, np.pi, -np.pi, np.pi / 4, 1e-17, np.pi / 3])
    xa, ya, xb, yb = (rng.normal(0.0, 0.4, n) for _ in range(4))
    ha, hb = rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n)
    ha[::2] = rng.choice(special, len(ha[::2]))
    hb[::3] = ha[::3]
    length, width = QCAR_LENGTH_M, QCAR_WIDTH_M
    dx, dy = xb - xa, yb - ya
    ca, sa, cb, sb = np.cos(ha), np.sin(ha), np.cos(hb), np.sin(hb)
    best = np.full(n, -np.inf)
    for ux, uy in ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb)):
        dist = np.abs(dx * ux + dy * uy)
        ra = 0.5 * length * np.abs(ca * ux + sa * uy) + 0.5 * width * np.abs(-sa * ux + ca * uy)
        rb = 0.5 * length * np.abs(cb * ux + sb * uy) + 0.5 * width * np.abs(-sb * ux + cb * uy)
        best = np.maximum(best, dist - ra - rb)
    diag = float(np.hypot(length, width))
    centre = np.hypot(dx, dy)
    ref = np.where(centre < diag + 1.0, np.maximum(best, centre - diag), centre - diag)
    got = box_separation(xa, ya, ha, xb, yb, hb, length, width)
    assert got.tobytes() == ref.tobytes()


def _reference_speed_profile(
    params: DriverParams, eps: np.ndarray, n_steps: int, dt: float, k: int, brake: BrakePlan | None
) -> np.ndarray:
    """The plain per-step loop of eq. (1) and the brake manoeuvre that the driver's profiles (here
    through ``tests.oracles.speed_profile``) must reproduce."""
    v = [0.0] * n_steps
    cur = params.v_init_mps
    if n_steps:
        v[0] = cur
    stopped_at = -1.0
    for n in range(n_steps - 1):
        t = n * dt
        if brake is not None and t >= brake.start_s and (stopped_at < 0 or t < stopped_at + brake.pause_s):
            cur = max(0.0, cur - brake.decel_mps2 * dt)
            if cur == 0.0 and stopped_at < 0:
                stopped_at = t
        else:
            cur = max(0.0, cur + float(eps[min(n // k, len(eps) - 1)]) * (1.0 - cur / params.v_max_mps) * dt)
        v[n + 1] = cur
    return np.array(v, dtype=np.float64)


def test_speed_profiles_bit_identical_to_reference_loop() -> None:
    """Fast profiles (frame-wise eq. 1, brake tails from the onset) equal the per-step loop exactly."""
    rng = np.random.default_rng(4)
    for case in range(300):
        v_max = float(rng.uniform(1.0, 7.0))
        v0 = 0.0 if case % 9 == 0 else float(rng.uniform(0.0, 1.0)) * v_max
        params = DriverParams(v_max, 0.25, 0.08, v0)
        dt, k = (0.027, 5) if case % 2 else (0.01, int(rng.integers(1, 6)))
        n = int(rng.integers(0, 400))
        # negative factors (speed clamped at 0), and fewer factors than frames (the last one is reused)
        eps = rng.normal(0.25 if case % 3 else -0.05, 0.3, max(1, n // k + (2 if case % 4 else -5)))
        pause = 0.0 if case % 5 == 0 else float(rng.uniform(0.0, 1.5))
        brake = BrakePlan(float(rng.uniform(-0.1, 1.1 * n * dt)), float(rng.uniform(0.5, 30.0)), pause)
        for plan in (None, brake):
            ref = _reference_speed_profile(params, eps, n, dt, k, plan)
            assert speed_profile(params, eps, n, dt, k, plan).tobytes() == ref.tobytes()
        if n and case % 3 == 0:
            onsets = np.arange(0.0, n * dt, 3 * dt)
            base = speed_profile(params, eps, n, dt, k)
            got = brake_profiles(params, eps, base, dt, k, onsets, brake.decel_mps2, pause)
            for j, t_on in enumerate(onsets):
                plan = BrakePlan(t_on, brake.decel_mps2, pause)
                assert got[j].tobytes() == _reference_speed_profile(params, eps, n, dt, k, plan).tobytes()


def _reference_locate(path: LanePath, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = np.clip(s_m, 0.0, path.length_m)
    idx = np.clip(np.searchsorted(path.s_m, s, side="right") - 1, 0, len(path.s_m) - 2)
    s0, s1 = path.s_m[idx], path.s_m[idx + 1]
    w = np.where(s1 > s0, (s - s0) / np.where(s1 > s0, s1 - s0, 1.0), 0.0)
    x = path.xy_m[idx, 0] + w * (path.xy_m[idx + 1, 0] - path.xy_m[idx, 0])
    y = path.xy_m[idx, 1] + w * (path.xy_m[idx + 1, 1] - path.xy_m[idx, 1])
    return x, y, path.heading_rad[idx]


def _piecewise_path(rng: np.random.Generator, duplicate: bool) -> LanePath:
    """Samples like ``cosim.paths._sample_path``: each lane evenly sampled at <= 2 cm, lanes chained."""
    parts, offset = [np.zeros(1)], 0.0
    for length in rng.uniform(0.01, 6.0, 5):
        n = max(2, int(np.ceil(length / 0.02)) + 1)
        parts.append(offset + np.linspace(0.0, length, n)[1:])
        offset += length
    s = np.concatenate(parts)
    if duplicate:
        s = np.insert(s, 7, s[7])
    xy = np.cumsum(rng.normal(0.0, 0.02, (len(s), 2)), axis=0)
    return LanePath("p", ("l",), ("e",), 0, s, xy, rng.uniform(-np.pi, np.pi, len(s)), float(s[-1]))


def test_locate_grid_equals_binary_search_interpolation() -> None:
    rng = np.random.default_rng(5)
    for case in range(20):
        path = _piecewise_path(rng, duplicate=case % 4 == 0)
        s = np.concatenate(
            [
                rng.uniform(-1.0, path.length_m + 1.0, (50, 40)).ravel(),
                path.s_m,
                np.nextafter(path.s_m, -np.inf),
                np.nextafter(path.s_m, np.inf),
            ]
        )
        ref = _reference_locate(path, s)
        got = path.locate(s)
        for a, b in zip(ref, got, strict=True):
            assert a.tobytes() == b.tobytes()
        assert all(a.tobytes() == b.tobytes() for a, b in zip(ref[:2], path.locate_xy(s), strict=True))


def test_body_centre_equals_numpy_conversions() -> None:
    """The per-step float conversion gives exactly the values of the documented numpy helpers."""
    rng = np.random.default_rng(6)
    angle = np.concatenate([rng.uniform(0.0, 360.0, 5000), [0.0, 90.0, 180.0, 270.0, 359.999999]])
    fx, fy = rng.uniform(-50.0, 50.0, len(angle)), rng.uniform(-50.0, 50.0, len(angle))
    heading = sumo_angle_to_heading_rad(angle)
    cx, cy = front_to_centre(fx, fy, heading, QCAR_LENGTH_M)
    got = np.array(
        [
            body_centre(float(a), float(b), float(c), 0.5 * QCAR_LENGTH_M)
            for a, b, c in zip(fx, fy, angle, strict=True)
        ]
    )
    assert got[:, 0].tobytes() == cx.tobytes()
    assert got[:, 1].tobytes() == cy.tobytes()
    assert got[:, 2].tobytes() == heading.tobytes()


def test_gt_frame_rows_equal_per_ego_geometry() -> None:
    rng = np.random.default_rng(7)
    ids = ("v0", "v1", "v2")
    x, y, h, v = (tuple(float(q) for q in rng.uniform(-5.0, 5.0, 3)) for _ in range(4))
    state = StepState(1.25, ids, x, y, h, v, (QCAR_LENGTH_M, QCAR_WIDTH_M, QCAR_HEIGHT_M), (), {}, ())
    snap = state.snapshot
    rows = _gt_rows([(4, state)])
    expected = []
    for e in range(3):
        bx, by = world_to_ego(snap.x_m[e], snap.y_m[e], snap.heading_rad[e], snap.x_m, snap.y_m)
        d, theta = range_bearing(bx, by)
        expected += [(ids[e], ids[t], float(d[t]), float(theta[t])) for t in range(3) if t != e]
    assert [(r["ego_id"], r["target_id"], r["gt_d_m"], r["gt_theta_rad"]) for r in rows] == expected
    assert rows[0]["ego_x_m"] == snap.x_m[0] and rows[0]["tgt_heading_rad"] == snap.heading_rad[1]
    assert all(r["frame"] == 4 and r["time_s"] == 1.25 for r in rows)


def test_profile_builder_prefixes_equal_the_full_profile() -> None:
    rng = np.random.default_rng(10)
    params = DriverParams(3.0, 0.25, 0.08, 1.2)
    eps = rng.normal(0.25, 0.2, 120)
    full = _reference_speed_profile(params, eps, 557, 0.027, 5, None)  # one shot, the plain loop
    builder = ProfileBuilder(params, eps, 557, 0.027, 5)
    for m in (1, 2, 7, 300, 299, 556, 557, 900):
        assert builder.prefix(m).tobytes() == full[:m].tobytes()


def test_separation_bound_never_exceeds_the_shapely_distance() -> None:
    rng = np.random.default_rng(11)
    for _ in range(3000):
        x, y = tuple(rng.uniform(-0.6, 0.6, 2).tolist()), tuple(rng.uniform(-0.6, 0.6, 2).tolist())
        h = tuple(rng.uniform(-np.pi, np.pi, 2).tolist())
        size = (QCAR_LENGTH_M, QCAR_WIDTH_M, 0.1)
        state = StepState(0.0, ("a", "b"), (0.0, x[1]), (0.0, y[1]), h, (0.0, 0.0), size, (), {}, ())
        corners = box_corners(np.array(state.x_m), np.array(state.y_m), np.array(h), *size[:2])
        bound = _separation_bound(state, *size[:2])
        if boxes_overlap(corners[0], corners[1]):
            assert bound <= 1e-12
        else:
            assert bound <= boxes_distance(corners[0], corners[1]) + 1e-12


def test_one_nested_set_value_overrides_one_field() -> None:
    """Regression: ``--set scenario.v_max_mps.mean=3`` failed (std required) instead of changing the
    mean and keeping the default std and bounds; sections without required fields stay unset."""
    from sightline.cosim.config import SimulateConfig, load_simulate_config

    cfg = load_simulate_config(None, ["scenario.v_max_mps.mean=3.0"])
    default = SimulateConfig().scenario.v_max_mps
    assert cfg.scenario.v_max_mps.mean == 3.0
    assert (cfg.scenario.v_max_mps.std, cfg.scenario.v_max_mps.low) == (default.std, default.low)
    assert cfg.scenario.collision_share == SimulateConfig().scenario.collision_share


def _straight_path(name: str, start: tuple[float, float], heading_rad: float, duplicate: bool) -> LanePath:
    """A 6 m straight lane path sampled every 2 cm (with ``duplicate``, the sample at 3 m, inside the
    conflict zone, repeated: a zero-length interval, where the arc grid falls back to a binary
    search)."""
    s = np.arange(0.0, 6.0 + 1e-9, 0.02)
    if duplicate:
        s = np.sort(np.append(s, s[150]))
    xy = np.stack([start[0] + s * np.cos(heading_rad), start[1] + s * np.sin(heading_rad)], axis=1)
    return LanePath(name, (name,), (name,), 0, s, xy, np.full(len(s), heading_rad), 6.0)


def _speeds(rng: np.random.Generator, rows: int, n_steps: int) -> np.ndarray:
    """(rows, n_steps) speeds: each row its own pace (0.2-4 m/s), +-20 % per step, so that one car may
    reach its path end while the other has not yet cleared the conflict zone."""
    return rng.uniform(0.2, 4.0, (rows, 1)) * rng.uniform(0.8, 1.2, (rows, n_steps))


@pytest.mark.parametrize("duplicate", [False, True])
def test_compiled_encounter_prediction_equals_the_array_form_bit_for_bit(duplicate: bool) -> None:
    """Regression for the sampler's compiled prediction loop (``cosim.encounter_kernels``): on crossing
    paths in both orders, one side as one row or as many, pruned or not, with and without the need to
    end, it gives exactly the gaps, robust gaps and closest-approach times of the array form
    (``tests.oracles.predict_within_arrays``), and the same refusals."""
    a = _straight_path("a", (-3.0, -0.17), 0.0, duplicate)
    b = _straight_path("b", (0.17, -3.0), np.pi / 2, False)
    pair = PathPair(a, b, "crossing", ((2.9, 3.45), (2.55, 3.1)), ((2.5, 3.9), (2.2, 3.5)))
    cfg = ScenarioConfig()
    dt = 0.027
    rng = np.random.default_rng(8)
    seen = {"none": 0, "hit": 0, "inf": 0}
    for paths in ((a, b), (b, a)):
        for rows_a, rows_b in ((1, 30), (30, 1), (30, 30)):
            for n_steps in (40, 400):
                start_a = rng.uniform(0.5, 2.5, (rows_a, 1))
                start_b = rng.uniform(0.5, 2.5, (rows_b, 1))
                s_a = start_a + np.cumsum(_speeds(rng, rows_a, n_steps) * dt, axis=1)
                s_b = start_b + np.cumsum(_speeds(rng, rows_b, n_steps) * dt, axis=1)
                # fronts exactly on the path's samples (the repeated one too), where a search's side matters
                on_a = s_a if paths[0] is a else s_b
                on_a[:, 3:9] = a.s_m[147:153]
                for prune in (True, False):
                    for need_end in (True, False):
                        ref = predict_within_arrays(pair, s_a, s_b, paths, cfg, dt, prune, need_end)
                        got = _predict_within(pair, s_a, s_b, paths, cfg, dt, prune, need_end)
                        assert (ref is None) == (got is None)
                        if ref is None or got is None:
                            seen["none"] += 1
                            continue
                        for want, have in zip(
                            ref, (got.gap_m, got.robust_gap_m, got.t_closest_s), strict=True
                        ):
                            assert have.tobytes() == want.tobytes()
                        seen["hit"] += int((ref[0] < 0).any())
                        seen["inf"] += int(np.isinf(ref[0]).any())
    assert all(seen.values()), seen
