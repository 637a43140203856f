"""Analytic checks of the pieces behind the noise-off accuracy of issue 3: V2V extrapolation models,
one-message cooperative motion, box-fit ambiguity and the mapped-background rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sightline.core.qcar import QCAR_LENGTH_M, QCAR_WHEELBASE_M, QCAR_WIDTH_M
from sightline.sensors.association import candidates
from sightline.sensors.config import AssociationConfig, LidarConfig, V2VConfig
from sightline.sensors.fusion import Fusion
from sightline.sensors.geometry import box_corners
from sightline.sensors.lidar import OWNER_BUILDING, Cluster, Scan, cast_scan, neighbour_rays, segment
from sightline.sensors.v2v import EXTRAPOLATIONS, V2VMessage, rear_axle_position
from tests.boxfit import fit_box
from tests.oracles import box_edges

L, W = QCAR_LENGTH_M, QCAR_WIDTH_M
OFF = 0.5 * QCAR_WHEELBASE_M


def _msg(t: float, x: float, y: float, h: float, v: float) -> V2VMessage:
    xr, yr = rear_axle_position(x, y, h, OFF)
    return V2VMessage("tgt", t, xr, yr, h, v, t)


def _arc(t: float, r: float, v: float) -> tuple[float, float, float]:
    """Body centre and heading at time t on a counter-clockwise circle of radius r about the origin."""
    a = v * t / r
    return r * math.cos(a), r * math.sin(a), a + math.pi / 2


def test_default_extrapolation_is_rigid_body() -> None:
    assert V2VConfig().extrapolation == "twist"


def test_twist_is_exact_on_an_arc_and_cv_is_not() -> None:
    r, v = 1.5, 2.0
    prev, msg = _msg(0.0, *_arc(0.0, r, v), v), _msg(0.1, *_arc(0.1, r, v), v)
    for t in (0.1, 0.15, 0.2, 0.03):  # forwards and backwards in time
        x, y, _ = _arc(t, r, v)
        tx, ty = EXTRAPOLATIONS.get("twist")(msg, prev, t, OFF)
        assert math.hypot(tx - x, ty - y) < 1e-9
    cx, cy = EXTRAPOLATIONS.get("cv")(msg, prev, 0.2, OFF)
    assert math.hypot(cx - _arc(0.2, r, v)[0], cy - _arc(0.2, r, v)[1]) > 0.01


@pytest.mark.parametrize("model", ["twist", "ca"])
def test_constant_acceleration_and_stop_on_a_line(model: str) -> None:
    h, a, v0 = 0.7, -2.0, 1.0  # brakes to a stop at t = 0.5 s, 0.25 m from the start

    def state(t: float) -> tuple[float, float, float, float]:
        tt = min(t, 0.5)
        s, v = v0 * tt + 0.5 * a * tt * tt, max(v0 + a * t, 0.0)
        return s * math.cos(h), s * math.sin(h), h, v

    prev, msg = _msg(0.1, *state(0.1)), _msg(0.2, *state(0.2))
    f = EXTRAPOLATIONS.get(model)
    for t in (0.25, 0.3, 0.45, 0.8):
        x, y, _, _ = state(t)
        ex, ey = f(msg, prev, t, OFF)
        assert math.hypot(ex - x, ey - y) < 1e-9, t


def test_coop_motion_uses_one_message_at_both_frame_times() -> None:
    fu = Fusion()
    gt0, gt1 = (5.0, 0.0), (5.0, -0.3)
    fu.update("e", "t", 0.0, (9.0, 9.0), None, gt0)  # a wrong ego position in the previous frame
    out = fu.update("e", "t", 0.1, None, gt1, gt1, coop_prev_b=gt0)
    assert out.mode == "coop"
    assert out.v_mps == pytest.approx(3.0) and out.psi_rad == pytest.approx(math.pi / 2)
    assert out.coop_v_mps == pytest.approx(3.0)
    # ego after coop differences against the cooperative estimate of the previous position
    back = fu.update("e", "t", 0.2, (5.0, -0.6), (5.0, -0.6), (5.0, -0.6), coop_prev_b=(5.0, -0.3))
    assert back.mode == "ego" and back.v_mps == pytest.approx(3.0)
    # ego after ego: the previous LiDAR centre
    again = fu.update("e", "t", 0.3, (5.0, -0.8), None, (5.0, -0.9))
    assert again.v_mps == pytest.approx(2.0)


def _scan_box(
    centre: tuple[float, float], heading: float, extra: np.ndarray | None = None
) -> tuple[LidarConfig, Scan, list[Cluster]]:
    cfg = LidarConfig()
    edges = box_edges(box_corners(*centre, heading, L, W))
    owner = np.zeros(4, dtype=np.int64)
    if extra is not None:
        edges = np.concatenate([edges, extra])
        owner = np.concatenate([owner, np.full(len(extra), OWNER_BUILDING)])
    scan = cast_scan(cfg, (0.0, 0.0, 0.0), edges, owner, None, False)
    return cfg, scan, segment(scan, cfg)


def test_corner_view_is_unambiguous() -> None:
    cfg, scan, (c,) = _scan_box((3.0, 1.0), 0.6)
    fit = fit_box(c.points, L, W, 1e-3, 3.2 * cfg.angular_resolution_rad, neighbour_rays(scan, c))
    assert fit.ambiguity_m < 1e-3
    assert math.hypot(*(fit.centre - np.array([3.0, 1.0]))) < 1e-3


def test_ambiguity_bounds_the_error_and_few_points_are_ambiguous() -> None:
    for centre, heading in [((3.0, 1.0), 0.6), ((6.0, -5.0), 1.2), ((-2.0, 4.0), 0.0), ((8.0, 0.0), 0.0)]:
        cfg, scan, (c,) = _scan_box(centre, heading)
        r = math.hypot(*centre)
        fit = fit_box(c.points, L, W, 1e-3, r * cfg.angular_resolution_rad, neighbour_rays(scan, c))
        assert math.hypot(*(fit.centre - np.array(centre))) <= fit.ambiguity_m + 2e-3
    two = np.array([[5.0, 0.0], [5.0, 0.04]])
    assert fit_box(two, L, W, 1e-3, 0.04).ambiguity_m == math.inf


def test_side_hidden_behind_an_occluder_is_ambiguous() -> None:
    # a wall segment in front of half of a box seen broadside: the hidden end constrains nothing
    wall = np.array([[[4.0, -1.0], [4.0, 0.0]]])
    cfg, scan, clusters = _scan_box((5.0, 0.0), math.pi / 2, wall)
    car = [c for c in clusters if (scan.owner[c.rays] == 0).all()]
    assert len(car) == 1
    c = car[0]
    fit = fit_box(c.points, L, W, 1e-3, 5.0 * cfg.angular_resolution_rad, neighbour_rays(scan, c))
    assert fit.ambiguity_m > 0.05


def test_cluster_on_a_mapped_building_is_not_a_candidate() -> None:
    cfg = LidarConfig()
    # a building corner in view: two walls meeting at (4, 1), a short stub of each visible
    bld = np.array([[[4.0, 1.0], [4.0, 1.15]], [[4.0, 1.0], [4.2, 1.0]]])
    scan = cast_scan(cfg, (0.0, 0.0, 0.0), bld, np.full(2, OWNER_BUILDING), None, False)
    clusters = segment(scan, cfg)
    assert clusters
    args = (scan, clusters, cfg, AssociationConfig(), L, W, False)
    assert len(candidates(*args)) == len(clusters)
    assert candidates(*args, background=bld) == []
