"""Geometry transforms and the 2D LiDAR against hand-built boxes and walls (analytic answers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sightline.core.qcar import QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.core.tables import LIDAR_STATUSES
from sightline.sensors.association import associate, associate_arrays, scan_candidates
from sightline.sensors.config import LidarConfig, SensorsConfig
from sightline.sensors.ego_lidar import CAND_AMBIGUITY, CAND_POINTS, LidarChain
from sightline.sensors.geometry import Footprints, box_corners, cast_scan_rays, range_bearing, world_to_ego
from sightline.sensors.kernels import py_hypot
from sightline.sensors.lidar import (
    OWNER_NONE,
    cast_scan,
    cast_segmented,
    draw_noise,
    neighbour_rays,
    segment,
    segment_arrays,
    target_status,
)
from sightline.sensors.pipeline import world_edges
from sightline.sensors.snapshot import Snapshot
from tests.boxfit import fit_box
from tests.oracles import box_edges, cast_rays, cluster_extent_m, ego_to_world


def test_world_ego_world_round_trip() -> None:
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-50, 50, 100), rng.uniform(-50, 50, 100)
    for ex, ey, eh in [(0.0, 0.0, 0.0), (3.0, -2.0, 2.5), (-10.0, 7.0, -3.1)]:
        bx, by = world_to_ego(ex, ey, eh, x, y)
        wx, wy = ego_to_world(ex, ey, eh, bx, by)
        np.testing.assert_allclose(wx, x, atol=1e-12)
        np.testing.assert_allclose(wy, y, atol=1e-12)


def test_bearing_positive_to_the_right() -> None:
    bx, by = world_to_ego(0.0, 0.0, math.pi / 2, 1.0, 1.0)
    d, th = range_bearing(bx, by)
    assert d == pytest.approx(math.sqrt(2))
    assert th == pytest.approx(math.pi / 4)


def test_box_at_known_range_gives_exact_lidar_range() -> None:
    cfg = LidarConfig()
    edges = box_edges(box_corners(5.0, 0.0, 0.0, QCAR_LENGTH_M, QCAR_WIDTH_M))
    scan = cast_scan(cfg, (0.0, 0.0, 0.0), edges, np.zeros(len(edges), dtype=np.int64), None, False)
    assert scan.ranges_m[0] == pytest.approx(5.0 - 0.2125, abs=1e-12)
    k = 2
    assert scan.ranges_m[k] == pytest.approx((5.0 - 0.2125) / math.cos(k * cfg.angular_resolution_rad))
    assert np.isnan(scan.ranges_m[len(scan.ranges_m) // 2])
    assert scan.owner[len(scan.ranges_m) // 2] == OWNER_NONE


def test_cast_rays_nearest_of_several_edges() -> None:
    edges = np.array([[[2.0, -1.0], [2.0, 1.0]], [[1.0, -1.0], [1.0, 1.0]]])
    r, idx = cast_rays(np.zeros(2), np.array([0.0, math.pi]), edges, 10.0)
    assert r[0] == pytest.approx(1.0) and idx[0] == 1
    assert math.isinf(r[1]) and idx[1] == -1


def test_range_limits_and_noise() -> None:
    cfg = LidarConfig()
    far = box_edges(box_corners(13.0, 0.0, 0.0, QCAR_LENGTH_M, QCAR_WIDTH_M))
    scan = cast_scan(cfg, (0.0, 0.0, 0.0), far, np.zeros(4, dtype=np.int64), None, False)
    assert np.isnan(scan.ranges_m).all()
    near = box_edges(box_corners(5.0, 0.0, 0.0, QCAR_LENGTH_M, QCAR_WIDTH_M))
    noisy = cast_scan(cfg, (0.0, 0.0, 0.0), near, np.zeros(4, dtype=np.int64), np.random.default_rng(0), True)
    hit = np.isfinite(noisy.ranges_m)
    assert 0 < hit.sum() <= 6
    assert np.nanmax(np.abs(noisy.ranges_m[hit] - 4.7875 / np.cos(noisy.angles_rad[hit]))) < 0.25


def test_segmentation_separates_vehicle_from_wall() -> None:
    cfg = LidarConfig()
    wall = np.array([[[4.0, -3.0], [4.0, 3.0]]])
    car = box_edges(box_corners(2.0, 0.5, 0.3, QCAR_LENGTH_M, QCAR_WIDTH_M))
    edges = np.concatenate([wall, car])
    owner = np.array([-2, 1, 1, 1, 1], dtype=np.int64)
    scan = cast_scan(cfg, (0.0, 0.0, 0.0), edges, owner, None, False)
    clusters = segment(scan, cfg)
    kinds = sorted({int(o) for o in scan.owner[c.rays]}.pop() for c in clusters)
    assert kinds.count(1) == 1
    car_cluster = next(c for c in clusters if scan.owner[c.rays[0]] == 1)
    assert cluster_extent_m(car_cluster.points) < 0.5


@pytest.mark.parametrize("heading", [0.0, 0.4, 1.2, 2.0, -2.7])
@pytest.mark.parametrize("centre", [(3.0, 1.0), (-2.0, 4.0), (6.0, -5.0)])
def test_box_fit_recovers_centre(centre: tuple[float, float], heading: float) -> None:
    cfg = LidarConfig()
    edges = box_edges(box_corners(*centre, heading, QCAR_LENGTH_M, QCAR_WIDTH_M))
    scan = cast_scan(cfg, (0.0, 0.0, 0.0), edges, np.zeros(4, dtype=np.int64), None, False)
    (c,) = segment(scan, cfg)
    r = math.hypot(*centre)
    fit = fit_box(
        c.points, QCAR_LENGTH_M, QCAR_WIDTH_M, 1e-3, r * cfg.angular_resolution_rad, neighbour_rays(scan, c)
    )
    assert math.hypot(*(fit.centre - np.array(centre))) < 0.03


def test_cast_scan_rays_matches_dense_cast_rays() -> None:
    """The sector-culled scan cast returns exactly (bit for bit) what the dense one does."""
    rng = np.random.default_rng(3)
    n = 800
    ang = np.arange(n, dtype=np.float64) * (2.0 * math.pi / n)
    for trial in range(300):
        m = int(rng.integers(1, 30))
        edges = rng.uniform(-15.0, 15.0, (m, 1, 2)) + rng.uniform(-3.0, 3.0, (m, 2, 2))
        if trial % 5 == 0:
            edges[0] = [[0.0, -1.0], [0.0, 1.0]]  # through the origin
        if trial % 7 == 0:
            edges[-1, 1] = edges[-1, 0]  # degenerate
        if trial % 11 == 0:
            edges = np.round(edges)  # shared vertices, ties
        origin = np.zeros(2) if trial % 3 == 0 else rng.uniform(-2.0, 2.0, 2)
        heading = 0.0 if trial % 4 == 0 else float(rng.uniform(-math.pi, math.pi))
        r1, i1 = cast_rays(origin, ang + heading, edges, 12.0)
        r2, i2 = cast_scan_rays(origin, heading, ang, edges, 12.0)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(i1, i2)


@pytest.mark.parametrize("noise", [False, True])
def test_cast_segmented_equals_cast_scan_then_segment_arrays_bit_for_bit(noise: bool) -> None:
    """The pipeline's one-call scan (``cast_segmented``) against the documented two-step form, on
    random scenes of boxes and walls around a mounted, yawed scanner (empty scenes included)."""
    cfg = LidarConfig(forward_m=0.05, lateral_m=-0.02, yaw_rad=0.3)
    rng = np.random.default_rng(11)
    for scene in range(25):
        n_boxes = int(rng.integers(0, 6))
        corners = box_corners(
            rng.uniform(-6, 6, n_boxes),
            rng.uniform(-6, 6, n_boxes),
            rng.uniform(-math.pi, math.pi, n_boxes),
            np.full(n_boxes, QCAR_LENGTH_M),
            np.full(n_boxes, QCAR_WIDTH_M),
        )
        edges = box_edges(corners) if n_boxes else np.zeros((0, 2, 2))
        walls = rng.uniform(-10, 10, (int(rng.integers(0, 4)), 2, 2))
        edges = np.concatenate([edges, walls])
        owner = rng.integers(-2, 5, len(edges))
        pose = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), float(rng.uniform(-4, 4)))
        draws = draw_noise(cfg, np.random.default_rng(scene), noise)
        scan, seg = cast_segmented(cfg, pose, edges, owner, draws)
        ref = cast_scan(cfg, pose, edges, owner, None, False, draws)
        ref_seg = segment_arrays(ref, cfg)
        assert scan.pose == ref.pose
        np.testing.assert_array_equal(scan.ranges_m, ref.ranges_m)
        np.testing.assert_array_equal(scan.owner, ref.owner)
        for field in ("valid", "points", "order", "starts", "lens"):
            np.testing.assert_array_equal(getattr(seg, field), getattr(ref_seg, field), err_msg=field)
        assert len(ref_seg.lens) > 0 or not np.isfinite(ref.ranges_m).any()


def test_segmentation_break_test_equals_hypot_including_near_ties() -> None:
    """The break test's shortcut (``kernels._farther_than``) gives the compiled ``hypot(dx, dy) > limit``
    exactly, also for limits one ulp around that hypot (numba's, which may differ from CPython's in the
    last bit) and for axis-aligned steps."""
    from numba import njit

    from sightline.sensors import kernels

    hypot = njit(lambda dx, dy: math.hypot(dx, dy))
    rng = np.random.default_rng(8)
    cases = [(0.3, 0.0, 0.3), (0.0, -0.2, 0.2), (0.0, 0.0, 0.0)]
    for dx, dy in rng.normal(0.0, 0.3, (300, 2)):
        h = hypot(dx, dy)
        cases += [
            (dx, dy, lim) for lim in (h, math.nextafter(h, 0.0), math.nextafter(h, 1.0), 0.5 * h, 2 * h)
        ]
        cases += [(dx, dy, max(abs(dx), abs(dy))), (dx, dy, abs(dx) + abs(dy))]
    for dx, dy, lim in cases:
        assert kernels._farther_than(dx, dy, lim) == (hypot(dx, dy) > lim), (dx, dy, lim)


@pytest.mark.parametrize("noise", [False, True])
def test_lidar_chain_equals_the_separate_functions_bit_for_bit(noise: bool) -> None:
    """The pipeline's one-call LiDAR side (``sensors.ego_lidar``) against the documented functions it
    fuses: ``world_edges``, ``cast_segmented``, ``scan_candidates``, ``associate`` with the fit
    acceptance, and ``target_status`` of every other vehicle, on random scenes of vehicles around
    buildings with detections placed on, near and away from them."""
    sensors = SensorsConfig(noise=noise)
    lid, a = sensors.lidar, sensors.association
    chain = LidarChain(sensors)
    fp = Footprints.from_polygons(
        [[(1.5, 1.0), (4.0, 1.0), (4.0, 3.0), (1.5, 3.0)], [(-4, -3), (-2, -3), (-2, -1)]]
    )
    rng = np.random.default_rng(5)
    matched = 0
    for scene in range(60):
        n = int(rng.integers(2, 5))
        dims = (np.full(n, QCAR_LENGTH_M), np.full(n, QCAR_WIDTH_M), np.full(n, 0.2))
        xy = rng.uniform(-3, 3, (2, n))
        snap = Snapshot.build(
            0.0, [f"v{k}" for k in range(n)], xy[0], xy[1], rng.uniform(-4, 4, n), np.ones(n), *dims
        )
        ego = int(rng.integers(0, n))
        pose = (float(snap.x_m[ego]), float(snap.y_m[ego]), float(snap.heading_rad[ego]))
        edges, owner, corners = world_edges(snap, fp, ego, 10.0)
        truth = [range_bearing(*world_to_ego(*pose, snap.x_m[j], snap.y_m[j])) for j in range(n) if j != ego]
        near = [(float(d) + rng.normal(0, 0.05), float(t) + rng.normal(0, 0.02)) for d, t in truth]
        near = near[: int(rng.integers(0, len(near) + 1))] + [(float(rng.uniform(0, 5)), 0.1)] * (scene % 2)
        draws = draw_noise(lid, np.random.default_rng(scene), noise)
        normals, uniforms = draws if draws is not None else (np.zeros(0), np.zeros(0))
        near_arr = np.array(near, dtype=np.float64).reshape(-1, 2)
        status, match, cands = chain(ego, n, pose, fp.edges, corners, near_arr, normals, uniforms, 0.4, 0.2)
        for j in range(n):
            if j != ego:
                code = status[j]
                assert LIDAR_STATUSES[code] == target_status(
                    lid, pose, corners[j], j, edges, owner, a.min_fit_points
                )
        if not near:
            assert len(match) == 0 and len(cands) == 0
            continue
        scan, seg = cast_segmented(lid, pose, edges, owner, draws)
        ref = scan_candidates(scan, seg, lid, a, 0.4, 0.2, noise, near, edges[: len(fp.edges)])
        assert cands[:, CAND_POINTS].tolist() == [len(c.cluster.rays) for c in ref]
        assert cands[:, 1:3].tolist() == [c.centre_ego.tolist() for c in ref]
        assert cands[:, 3:5].tolist() == [[c.d_m, c.theta_rad] for c in ref]
        assert cands[:, CAND_AMBIGUITY].tolist() == [c.ambiguity_m for c in ref]
        pairs = associate(near, ref, a)
        if len(near) > 1 and len(ref):
            assert match.tolist() == [-2] * len(near)
            assert associate_arrays(near_arr, cands[:, 3:5], a) == pairs
            continue
        ok = [
            m is not None and len(ref[m].cluster.rays) >= a.min_fit_points
            and (noise or ref[m].ambiguity_m <= a.max_centre_ambiguity_m)
            for m in pairs
        ]  # fmt: skip
        assert match.tolist() == [m if keep else -1 for m, keep in zip(pairs, ok, strict=True)]
        matched += sum(ok)
    assert matched >= 3  # the acceptance path ran


def test_py_hypot_is_cpython_math_hypot_bit_for_bit() -> None:
    """The compiled hypot the fused kernels use where the pipeline used ``math.hypot``: equal to it on
    random magnitudes (about 1 in 500 of which the C library's hypot rounds differently), zeros,
    subnormals, infinities and NaNs."""
    rng = np.random.default_rng(3)
    x = rng.normal(0, 1, 20000) * 10.0 ** rng.integers(-310, 308, 20000)
    y = rng.normal(0, 1, 20000) * 10.0 ** rng.integers(-310, 308, 20000) * rng.choice([0.0, 1.0, 1e-8], 20000)
    special = [0.0, -0.0, 5e-324, 1e-310, math.inf, -math.inf, math.nan, 3.0]
    pairs = list(zip(x.tolist(), y.tolist(), strict=True)) + [(a, b) for a in special for b in special]
    pairs += [(float(a), float(b)) for a, b in rng.normal(0, 3, (20000, 2))]
    for a, b in pairs:
        got, want = py_hypot(a, b), math.hypot(a, b)
        assert got == want or (math.isnan(got) and math.isnan(want)), (a, b, got, want)
