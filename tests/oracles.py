"""Reference implementations the tests check production code against (test oracles).

Plain numpy / shapely versions of what the production modules compute another way (compiled, on
floats, sector-culled, or inline), small builders of hand-made geometry, and :func:`speed_profile`
(the production driver profile in one call). Nothing outside the tests imports this module.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import NDArray

from cosim.driver import BrakePlan, DriverParams, ProfileBuilder, brake_profiles
from sensors.camera import box_points_from_footprint
from sensors.geometry import box_corners

FloatArray = NDArray[np.float64]


def ego_to_world(
    ego_x_m: FloatArray | float,
    ego_y_m: FloatArray | float,
    ego_heading_rad: FloatArray | float,
    bx_m: FloatArray | float,
    by_m: FloatArray | float,
) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`sensors.geometry.world_to_ego`."""
    c, s = np.cos(ego_heading_rad), np.sin(ego_heading_rad)
    bx = np.asarray(bx_m, dtype=np.float64)
    by = np.asarray(by_m, dtype=np.float64)
    return ego_x_m + c * bx - s * by, ego_y_m + s * bx + c * by


def boxes_overlap(corners_a: FloatArray, corners_b: FloatArray) -> bool:
    """True when two (4, 2) rectangles share area or touch (shapely polygon intersection)."""
    return bool(shapely.intersects(shapely.Polygon(corners_a), shapely.Polygon(corners_b)))


def boxes_distance(corners_a: FloatArray, corners_b: FloatArray) -> float:
    """Smallest distance between two (4, 2) rectangles, metres (0 when they overlap)."""
    return float(shapely.distance(shapely.Polygon(corners_a), shapely.Polygon(corners_b)))


_NEXT_CORNER = np.array([1, 2, 3, 0])


def box_edges(corners: FloatArray) -> FloatArray:
    """Edges of N rectangles (N, 4, 2) as segments, shape (N * 4, 2, 2); edge k of box n is row 4n + k."""
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    return np.stack([c, c[:, _NEXT_CORNER]], axis=2).reshape(-1, 2, 2)


def box_points_3d(
    x_m: float, y_m: float, heading_rad: float, length_m: float, width_m: float, height_m: float
) -> FloatArray:
    """The 8 corners (8, 3) of a vehicle box standing on the ground: bottom 4 then top 4 (world, metres)."""
    return box_points_from_footprint(box_corners(x_m, y_m, heading_rad, length_m, width_m)[0], height_m)


def cast_rays(
    origin: FloatArray, directions_rad: FloatArray, edges: FloatArray, max_range_m: float
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Dense 2D ray casting (the oracle of :func:`sensors.geometry.cast_scan_rays`): from ``origin``
    (2,) along R world directions against E segments (E, 2, 2), one (R, E) broadcast.

    Returns ``(ranges (R,), edge_index (R,))``: distance to the nearest crossed segment (``inf`` when
    none lies within ``max_range_m``) and which segment it is (-1 when none).
    """
    o = np.asarray(origin, dtype=np.float64).reshape(2)
    dirs = np.asarray(directions_rad, dtype=np.float64).reshape(-1)
    e = np.asarray(edges, dtype=np.float64).reshape(-1, 2, 2)
    if len(e) == 0 or len(dirs) == 0:
        return np.full(len(dirs), np.inf), np.full(len(dirs), -1, dtype=np.int64)
    dx, dy = np.cos(dirs)[:, None], np.sin(dirs)[:, None]
    a = e[None, :, 0, :] - o
    f = e[:, 1, :] - e[:, 0, :]
    fx, fy = f[None, :, 0], f[None, :, 1]
    denom = dx * fy - dy * fx
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / denom
        t = (a[..., 0] * fy - a[..., 1] * fx) * inv
        u = (a[..., 0] * dy - a[..., 1] * dx) * inv
    valid = (t >= 0.0) & (t <= max_range_m) & (u >= 0.0) & (u <= 1.0)
    t = np.where(valid, t, np.inf)
    idx = np.argmin(t, axis=1)
    r = t[np.arange(len(dirs)), idx]
    return np.asarray(r), np.where(np.isfinite(r), idx, -1).astype(np.int64)


def cluster_extent_m(points: FloatArray) -> float:
    """The size proxy the clustering kernel gates on: the largest distance from either end point of a
    cluster's (K, 2) points to any point, metres."""
    p = np.asarray(points, dtype=np.float64)
    d0 = np.hypot(p[:, 0] - p[0, 0], p[:, 1] - p[0, 1]).max()
    d1 = np.hypot(p[:, 0] - p[-1, 0], p[:, 1] - p[-1, 1]).max()
    return float(max(d0, d1))


def sumo_angle_to_heading_rad(angle_deg: float | np.ndarray) -> np.ndarray:
    """SUMO angle (degrees clockwise from north) to heading (radians CCW from +x, in (-pi, pi]); the
    numpy form of the conversion :func:`cosim.session.body_centre` writes out on floats."""
    h = np.pi / 2.0 - np.deg2rad(angle_deg)
    return np.asarray(np.pi - np.mod(np.pi - h, 2.0 * np.pi))


def front_to_centre(
    front_x_m: np.ndarray | float,
    front_y_m: np.ndarray | float,
    heading_rad: np.ndarray | float,
    length_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Body centre from SUMO's front-bumper position: move back half a length along the heading."""
    h = np.asarray(heading_rad, dtype=np.float64)
    return (
        np.asarray(front_x_m) - 0.5 * length_m * np.cos(h),
        np.asarray(front_y_m) - 0.5 * length_m * np.sin(h),
    )


def speed_profile(
    params: DriverParams,
    eps_mps2: FloatArray,
    n_steps: int,
    dt_s: float,
    substeps: int,
    brake: BrakePlan | None = None,
) -> FloatArray:
    """Speeds commanded in steps 0..n_steps-1 (m/s) the way :mod:`cosim.scenario` computes them: the
    :class:`cosim.driver.ProfileBuilder` profile, and with ``brake`` its :func:`cosim.driver.brake_profiles`
    row for that one onset."""
    base = ProfileBuilder(params, eps_mps2, n_steps, dt_s, substeps).prefix(n_steps)
    if brake is None:
        return base
    onsets = np.array([brake.start_s])
    return brake_profiles(params, eps_mps2, base, dt_s, substeps, onsets, brake.decel_mps2, brake.pause_s)[0]
