"""Reference implementations the tests check production code against (test oracles).

Plain numpy / shapely versions of what the production modules compute another way (compiled, on
floats, sector-culled, or inline), small builders of hand-made geometry, and :func:`speed_profile`
(the production driver profile in one call). Nothing outside the tests imports this module.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from sightline.cosim.driver import BrakePlan, DriverParams, ProfileBuilder, brake_profiles
from sightline.cosim.scenario import END_MARGIN_M, prune_separation_m, zone_ends
from sightline.sensors.camera import box_points_from_footprint
from sightline.sensors.geometry import box_corners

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


def body_centres(
    path: Any, s_front: FloatArray, length_m: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Body centres (x, y, heading) of vehicles whose front bumper is at arc position ``s_front`` on
    ``path``, as SUMO reports them: heading along the chord from the rear bumper (``length_m`` behind)
    to the front one, centre half a length back along it (ARCHITECTURE.md's vehicle position)."""
    s_front = np.asarray(s_front, dtype=np.float64)
    xf, yf = path.locate_xy(s_front)
    xr, yr = path.locate_xy(s_front - length_m)
    h = np.arctan2(yf - yr, xf - xr)
    return xf - 0.5 * length_m * np.cos(h), yf - 0.5 * length_m * np.sin(h), h


def zones_in_path_order(zones: tuple[Any, Any], pair: Any, paths: tuple[Any, Any]) -> tuple[Any, Any]:
    """A pair's per-path zones (``pair.a`` first) in the order of ``paths`` (its paths, either order)."""
    return (zones[0], zones[1]) if paths[0] is pair.a else (zones[1], zones[0])


def box_separation(
    xa: FloatArray,
    ya: FloatArray,
    ha: FloatArray,
    xb: FloatArray,
    yb: FloatArray,
    hb: FloatArray,
    length_m: float,
    width_m: float,
) -> FloatArray:
    """Separating-axis separation of two equal oriented boxes (broadcast arrays), metres.

    Negative means overlap (its magnitude is the penetration depth along the best axis); positive
    values are a lower bound on the distance between the boxes (exact when they face each other).
    """
    shape = np.broadcast_shapes(*(np.shape(v) for v in (xa, ya, ha, xb, yb, hb)))
    dx, dy, ha, hb = (
        np.array(np.broadcast_to(v, shape), dtype=np.float64).reshape(-1)
        for v in (np.subtract(xb, xa), np.subtract(yb, ya), ha, hb)
    )
    diag = float(np.hypot(length_m, width_m))
    centre = np.hypot(dx, dy)
    # boxes whose centres are farther apart than a diagonal cannot overlap: the lower bound suffices there
    out = centre - diag
    near = centre < diag + 1.0
    if not near.any():
        return out.reshape(shape)
    dxn, dyn, han, hbn = dx[near], dy[near], ha[near], hb[near]
    half_l, half_w = 0.5 * length_m, 0.5 * width_m
    ca, sa, cb, sb = np.cos(han), np.sin(han), np.cos(hbn), np.sin(hbn)
    # Per edge normal u of the four (ca, sa), (-sa, ca), (cb, sb), (-sb, cb): |d.u| - r_a(u) - r_b(u),
    # r(u) = half_l |c ux + s uy| + half_w |-s ux + c uy|. Written out, the projections reduce exactly
    # (IEEE: x*y == y*x, (-x)*y == -(x*y), -(x) + x == 0, a + (-b) == a - b == -(b - a)) to the
    # norms na = ca ca + sa sa, nb, and p = cb ca + sb sa, q = cb sa - sb ca, so these are the values the
    # per-axis formula gives, bit for bit, at half the operations.
    na = ca * ca + sa * sa
    nb = cb * cb + sb * sb
    p = np.abs(cb * ca + sb * sa)
    q = np.abs(cb * sa - sb * ca)
    r1 = half_l * p + half_w * q
    r2 = half_l * q + half_w * p
    best = np.abs(dxn * ca + dyn * sa) - half_l * na - r1
    np.maximum(best, np.abs(dyn * ca - dxn * sa) - half_w * na - r2, out=best)
    np.maximum(best, np.abs(dxn * cb + dyn * sb) - r1 - half_l * nb, out=best)
    np.maximum(best, np.abs(dyn * cb - dxn * sb) - r2 - half_w * nb, out=best)
    out[near] = np.maximum(best, out[near])
    return out.reshape(shape)


def _pruned_separation(
    pair: Any, paths: tuple[Any, Any], ca: FloatArray, cb: FloatArray, cfg: Any
) -> FloatArray:
    """``box_separation`` of the boxes at front positions ``ca`` (R or 1, M) and ``cb`` (R or 1, M), with
    ``inf`` where the boxes are provably more than :func:`prune_separation_m` apart.

    The separation is at least the centre distance minus the box diagonal, each centre lies half a
    length behind its front point, so front points farther apart than ``length + diagonal + that``
    cannot matter; :meth:`PathPair.front_distance_bound` tells those pairs cheaply.
    """
    length, width = cfg.vehicle.length_m, cfg.vehicle.width_m
    reach = length + float(np.hypot(length, width)) + prune_separation_m(cfg)
    shape = np.broadcast_shapes(ca.shape, cb.shape)
    close = np.broadcast_to(pair.front_distance_bound(paths, ca, cb) <= reach, shape)
    rows, cols = np.nonzero(close)
    out = np.full(shape, np.inf)
    if len(rows) == 0:
        return out
    sides = []
    for path, s2 in ((paths[0], ca), (paths[1], cb)):
        if s2.shape[0] == 1 and shape[0] > 1:  # one row: locate each column once
            x, y, h = body_centres(path, s2[0], length)
            sides.append((x[cols], y[cols], h[cols]))
        else:
            sides.append(body_centres(path, s2[rows, cols], length))
    (xa, ya, ha), (xb, yb, hb) = sides
    out[rows, cols] = box_separation(xa, ya, ha, xb, yb, hb, length, width)
    return out


def _min_until_stop(
    sep: FloatArray, hit: NDArray[np.bool_], ended: NDArray[np.bool_]
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Smallest separation per row up to the first contact or end, and the step where it occurs."""
    ended = np.broadcast_to(ended, sep.shape)
    stop_mask = hit | ended
    stop = np.where(stop_mask.any(axis=1), np.argmax(stop_mask, axis=1), sep.shape[1] - 1)
    steps = np.arange(sep.shape[1])[None, :]
    masked = np.where(steps <= stop[:, None], sep, np.inf)
    idx = np.argmin(masked, axis=1)
    return masked[np.arange(len(idx)), idx], idx


def predict_within_arrays(
    pair: Any,
    s_a: FloatArray,
    s_b: FloatArray,
    paths: tuple[Any, Any],
    cfg: Any,
    dt_s: float,
    prune: bool = True,
    need_end: bool = True,
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """The array form of the sampler's encounter prediction (``cosim.scenario._predict_within``, whose
    compiled loop is :func:`cosim.encounter_kernels.predict_rows`): (gap_m, robust_gap_m, t_closest_s)
    per candidate row, or None when ``need_end`` and some row does not end within the steps."""
    length, width = cfg.vehicle.length_m, cfg.vehicle.width_m
    last_a, last_b = zone_ends(pair, paths)
    sa2, sb2 = np.atleast_2d(s_a), np.atleast_2d(s_b)
    shape = np.broadcast_shapes(sa2.shape, sb2.shape)
    arrived = (sa2 >= paths[0].length_m) | (sb2 >= paths[1].length_m)
    leaving = (sa2 >= paths[0].length_m - END_MARGIN_M) | (sb2 >= paths[1].length_m - END_MARGIN_M)
    both_clear = (sa2 - length > last_a - 1e-6) & (sb2 - length > last_b - 1e-6)
    ended = np.broadcast_to(both_clear | arrived, shape)
    first_end = np.argmax(ended, axis=1)
    all_end = bool(ended[np.arange(shape[0]), first_end].all())
    if need_end and not all_end:
        return None
    horizon = int(first_end.max()) + 1 if all_end else shape[1]
    sa2, sb2 = sa2[:, :horizon], sb2[:, :horizon]
    shape = (shape[0], horizon)
    (near_lo, near_hi), _ = zones_in_path_order(pair.near_m, pair, paths)
    cols = np.flatnonzero(((sa2 >= near_lo) & (sa2 - length <= near_hi)).any(axis=0))
    sep = np.full(shape, np.inf)
    if len(cols):
        ca, cb = sa2[:, cols], sb2[:, cols]
        if prune:
            sep[:, cols] = _pruned_separation(pair, paths, ca, cb, cfg)
        else:
            xa, ya, ha = body_centres(paths[0], ca, length)
            xb, yb, hb = body_centres(paths[1], cb, length)
            sep[:, cols] = box_separation(xa, ya, ha, xb, yb, hb, length, width)
    arrived, leaving, both_clear = arrived[:, :horizon], leaving[:, :horizon], both_clear[:, :horizon]
    hit_gap, _ = _min_until_stop(sep, (sep < 0) & ~leaving, both_clear | leaving)
    gap, t_idx = _min_until_stop(sep, sep < 0, both_clear | arrived)
    return gap, hit_gap, np.asarray(t_idx * dt_s, dtype=np.float64)


def time_to_accident(
    frames: np.ndarray, prob: np.ndarray, collision_frame: int, frame_dt_s: float, threshold: float = 0.5
) -> float:
    """Eq. (15) of one run curve, a plain loop: ``(f_collision - f_first) * frame_dt_s`` seconds, where
    ``f_first`` is the first frame <= the collision frame with ``prob >= threshold`` (frames ascending);
    NaN when there is none (missed collision). The reference for :func:`models.metrics.run_level`'s
    ``tta_s``."""
    for f, p in zip(np.asarray(frames).tolist(), np.asarray(prob, dtype=np.float64).tolist(), strict=True):
        if f > collision_frame:
            break
        if p >= threshold:
            return (collision_frame - int(f)) * frame_dt_s
    return float("nan")
