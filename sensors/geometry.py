"""Small geometry types for sensing: building footprints, vehicle boxes and ego-frame transforms.

Conventions used everywhere in Sightline:
    * world frame: SUMO's network coordinates (after netconvert's offset), metres, +x east, +y north;
    * headings: radians, counter-clockwise from +x, wrapped to (-pi, pi];
    * ego body frame (eqs. 5-6): b_x forward, b_y to the left;
    * bearing theta (eq. 7): ``atan2(-b_y, b_x)``, zero straight ahead, **positive to the ego's right**.

shapely stays behind this module: callers see numpy arrays and :class:`Footprints`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from numpy.typing import NDArray

from sightline.sensors import kernels

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def wrap_angle(angle_rad: FloatArray | float) -> FloatArray:
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(angle_rad, dtype=np.float64)
    out = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return np.asarray(out, dtype=np.float64)


def world_to_ego(
    ego_x_m: FloatArray | float,
    ego_y_m: FloatArray | float,
    ego_heading_rad: FloatArray | float,
    x_m: FloatArray | float,
    y_m: FloatArray | float,
) -> tuple[FloatArray, FloatArray]:
    """Eqs. (5)-(6): world point(s) to the ego body frame (b_x forward, b_y left), metres."""
    c, s = np.cos(ego_heading_rad), np.sin(ego_heading_rad)
    dx = np.asarray(x_m, dtype=np.float64) - ego_x_m
    dy = np.asarray(y_m, dtype=np.float64) - ego_y_m
    return c * dx + s * dy, -s * dx + c * dy


def world_to_ego_xy(
    ego_x_m: float, ego_y_m: float, ego_heading_rad: float, x_m: float, y_m: float
) -> tuple[float, float]:
    """:func:`world_to_ego` of one point in plain floats (the per-pair paths call it thousands of times
    per run, where numpy's per-call cost would dominate)."""
    c, s = math.cos(ego_heading_rad), math.sin(ego_heading_rad)
    dx, dy = x_m - ego_x_m, y_m - ego_y_m
    return c * dx + s * dy, -s * dx + c * dy


def ego_to_world_xy(
    ego_x_m: float, ego_y_m: float, ego_heading_rad: float, bx_m: float, by_m: float
) -> tuple[float, float]:
    """Inverse of :func:`world_to_ego_xy`: a point in the ego body frame back to world metres."""
    c, s = math.cos(ego_heading_rad), math.sin(ego_heading_rad)
    return ego_x_m + c * bx_m - s * by_m, ego_y_m + s * bx_m + c * by_m


def range_bearing_xy(bx_m: float, by_m: float) -> tuple[float, float]:
    """:func:`range_bearing` of one point in plain floats."""
    return math.hypot(bx_m, by_m), math.atan2(-by_m, bx_m)


def wrap_angle_f(angle_rad: float) -> float:
    """:func:`wrap_angle` of one float."""
    return math.pi - (math.pi - angle_rad) % (2.0 * math.pi)


def range_bearing(bx_m: FloatArray | float, by_m: FloatArray | float) -> tuple[FloatArray, FloatArray]:
    """Eq. (7): distance (m) and bearing (rad, positive to the ego's right) of a body-frame point."""
    bx = np.asarray(bx_m, dtype=np.float64)
    by = np.asarray(by_m, dtype=np.float64)
    return np.hypot(bx, by), np.arctan2(-by, bx)


def relative_motion(
    prev_bx_m: FloatArray | float,
    prev_by_m: FloatArray | float,
    bx_m: FloatArray | float,
    by_m: FloatArray | float,
    dt_s: FloatArray | float,
) -> tuple[FloatArray, FloatArray]:
    """Relative motion (ARCHITECTURE.md, eqs. 4 and 8): the target centre moves from ``b(t-1)`` (in the
    ego body frame of t-1) to ``b(t)`` (in the ego body frame of t) in ``dt_s``; with ``Δb = b(t) -
    b(t-1)``, ``psi = atan2(-Δb_y, Δb_x)`` (rad, zero = the way the ego faces, positive to its right)
    and ``v = |Δb| / dt`` (m/s). NaN where ``dt_s <= 0`` or ``Δb`` is not finite."""
    dbx = np.asarray(bx_m, dtype=np.float64) - prev_bx_m
    dby = np.asarray(by_m, dtype=np.float64) - prev_by_m
    dt = np.asarray(dt_s, dtype=np.float64)
    ok = (dt > 0) & np.isfinite(dbx) & np.isfinite(dby)
    v = np.where(ok, np.hypot(dbx, dby) / np.where(dt > 0, dt, 1.0), np.nan)
    psi = np.where(ok, np.arctan2(-dby, dbx), np.nan)
    return np.asarray(psi, dtype=np.float64), np.asarray(v, dtype=np.float64)


def relative_motion_xy(
    prev_b: tuple[float, float] | None, b: tuple[float, float] | None, dt_s: float
) -> tuple[float, float]:
    """:func:`relative_motion` of one pair of ego-frame centres in plain floats, ``(psi_rad, v_mps)``;
    NaNs when either centre is missing (None)."""
    if prev_b is None or b is None or not dt_s > 0:
        return math.nan, math.nan
    dx, dy = b[0] - prev_b[0], b[1] - prev_b[1]
    if not (math.isfinite(dx) and math.isfinite(dy)):
        return math.nan, math.nan
    return math.atan2(-dy, dx), math.hypot(dx, dy) / dt_s


def box_corners(
    x_m: FloatArray | float,
    y_m: FloatArray | float,
    heading_rad: FloatArray | float,
    length_m: FloatArray | float,
    width_m: FloatArray | float,
) -> FloatArray:
    """Corners of oriented rectangles centred at (x, y), shape (N, 4, 2), counter-clockwise.

    Order: rear-right, front-right, front-left, rear-left.
    """
    arrs = [
        v
        if type(v) is np.ndarray and v.ndim == 1 and v.dtype == np.float64
        else np.atleast_1d(np.asarray(v, dtype=np.float64))
        for v in (x_m, y_m, heading_rad, length_m, width_m)
    ]
    if len({a.shape for a in arrs}) > 1:
        arrs = [np.ascontiguousarray(a) for a in np.broadcast_arrays(*arrs)]
    x, y, h, ln, w = arrs
    return np.asarray(kernels.box_corners(x, y, h, ln, w))


def _segment_hits(
    p0: FloatArray, p1: FloatArray, e0: FloatArray, e1: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Intersections of M segments p0->p1 with E segments e0->e1.

    Returns ``(t, u)``, each (M, E): the parameter along the sight segment and along the edge; a hit has
    both in [0, 1]. Parallel pairs get ``t = inf``.
    """
    d = p1 - p0
    f = e1 - e0
    denom = d[:, None, 0] * f[None, :, 1] - d[:, None, 1] * f[None, :, 0]
    w = e0[None, :, :] - p0[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * f[None, :, 1] - w[..., 1] * f[None, :, 0]) / denom
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / denom
    parallel = np.abs(denom) < 1e-12
    t = np.where(parallel, np.inf, t)
    u = np.where(parallel, np.inf, u)
    return t, u


@dataclass(frozen=True)
class Footprints:
    """Building footprints: a fixed set of simple polygons in world coordinates (metres).

    Attributes:
        polygons: tuple of (K_i, 2) vertex arrays, not closed (the last vertex is not the first).
        ids: one id per polygon (SUMO polygon ids when loaded from a ``.poly.xml``).
    """

    polygons: tuple[FloatArray, ...] = ()
    ids: tuple[str, ...] = ()
    _edges: FloatArray = field(init=False, repr=False, compare=False)
    _shapes: tuple[object, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        polys = tuple(np.array(p, dtype=np.float64).reshape(-1, 2) for p in self.polygons)
        for p in polys:
            p.setflags(write=False)
        ids = self.ids or tuple(f"building{i}" for i in range(len(polys)))
        if len(ids) != len(polys):
            raise ValueError(f"Footprints: {len(ids)} ids for {len(polys)} polygons")
        object.__setattr__(self, "polygons", polys)
        object.__setattr__(self, "ids", tuple(ids))
        edges = [np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in polys if len(p) >= 3]
        all_edges = np.concatenate(edges, axis=0) if edges else np.zeros((0, 2, 2))
        all_edges.setflags(write=False)
        object.__setattr__(self, "_edges", all_edges)
        object.__setattr__(self, "_shapes", tuple(shapely.Polygon(p) for p in polys))

    @staticmethod
    def from_polygons(polygons: Sequence[object], ids: Sequence[str] = ()) -> Footprints:
        """Build from any sequence of (K, 2) array-likes."""
        return Footprints(tuple(np.asarray(p, dtype=np.float64) for p in polygons), tuple(ids))

    def __len__(self) -> int:
        return len(self.polygons)

    @property
    def edges(self) -> FloatArray:
        """All polygon edges, shape (E, 2, 2): edge index, endpoint, xy."""
        return self._edges

    def blocked(self, p0: FloatArray, p1: FloatArray) -> BoolArray:
        """For M sight lines p0[m] -> p1[m] (each (M, 2)), whether any building edge crosses them."""
        p0 = np.atleast_2d(np.asarray(p0, dtype=np.float64))
        p1 = np.atleast_2d(np.asarray(p1, dtype=np.float64))
        if len(self._edges) == 0:
            return np.zeros(len(p0), dtype=bool)
        t, u = _segment_hits(p0, p1, self._edges[:, 0], self._edges[:, 1])
        hit = (t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
        return np.asarray(hit.any(axis=1))

    def crossings(self, p0: FloatArray, p1: FloatArray) -> tuple[NDArray[np.int64], FloatArray]:
        """Walls crossed and metres travelled inside buildings along each of M segments p0 -> p1.

        Used by the Veins-style obstacle shadowing model. Returns ``(n_walls (M,), inside_m (M,))``.
        """
        p0 = np.atleast_2d(np.asarray(p0, dtype=np.float64))
        p1 = np.atleast_2d(np.asarray(p1, dtype=np.float64))
        n = np.zeros(len(p0), dtype=np.int64)
        inside = np.zeros(len(p0), dtype=np.float64)
        if len(self._edges) == 0:
            return n, inside
        t, u = _segment_hits(p0, p1, self._edges[:, 0], self._edges[:, 1])
        hit = (t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
        n = hit.sum(axis=1).astype(np.int64)
        lines = shapely.linestrings(np.stack([p0, p1], axis=1))
        for shape in self._shapes:
            inside += shapely.length(shapely.intersection(lines, shape))
        return n, inside


def segment_point_distance(edges: FloatArray, point: FloatArray) -> FloatArray:
    """Distance (m) from one point (2,) to each of E segments (E, 2, 2), shape (E,)."""
    e = np.asarray(edges, dtype=np.float64).reshape(-1, 2, 2)
    p = np.asarray(point, dtype=np.float64).reshape(2)
    a, b = e[:, 0], e[:, 1]
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.clip(np.einsum("ij,ij->i", p - a, ab) / denom, 0.0, 1.0)
    s = np.where(denom > 0, s, 0.0)
    closest = a + s[:, None] * ab
    return np.asarray(np.hypot(*(closest - p).T))


def mount_pose_world(
    ego_x_m: float, ego_y_m: float, ego_heading_rad: float, forward_m: float, lateral_m: float, yaw_rad: float
) -> tuple[float, float, float]:
    """World position (m) and heading (rad) of a sensor mounted at (forward, lateral, yaw) on the ego
    (plain floats: it runs per sensor per frame)."""
    c, s = math.cos(ego_heading_rad), math.sin(ego_heading_rad)
    x = ego_x_m + c * forward_m - s * lateral_m
    y = ego_y_m + s * forward_m + c * lateral_m
    return x, y, wrap_angle_f(ego_heading_rad + yaw_rad)


def cast_scan_rays(
    origin: FloatArray,
    heading_rad: float,
    angles_rad: FloatArray,
    edges: FloatArray,
    max_range_m: float,
    direction_trig: tuple[FloatArray, FloatArray] | None = None,
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Exact 2D ray casting of a uniform scan from ``origin`` (2,) against E segments (E, 2, 2): ray k
    points at ``heading_rad + angles_rad[k]`` with ``angles_rad[k] = k * 2 pi / R``.

    Returns ``(ranges (R,), edge_index (R,))``: distance to the nearest crossed segment (``inf`` when
    none lies within ``max_range_m``) and which segment it is (-1 when none). Each edge is only tested
    against the rays in its angular sector (plus a margin of a few rays), and edges out of range are
    skipped: every (ray, edge) pair that is tested uses exactly the arithmetic of a dense (R, E) cast
    (the tests' oracle), the untested pairs cannot hit, and ties keep the lowest edge index, so ranges
    and edge indices are identical to the dense cast's, bit for bit. The
    loop runs compiled (:func:`sensors.kernels.cast_scan`). ``direction_trig``: the rays' direction
    cosines and sines when the caller has them (else ``np.cos`` / ``np.sin`` of the directions).
    """
    o = np.asarray(origin, dtype=np.float64).reshape(2)
    ang = np.asarray(angles_rad, dtype=np.float64).reshape(-1)
    n = len(ang)
    e = np.ascontiguousarray(edges, dtype=np.float64).reshape(-1, 2, 2)
    if len(e) == 0 or n == 0:
        return np.full(n, np.inf), np.full(n, -1, dtype=np.int64)
    if direction_trig is None:
        dirs = ang + heading_rad
        direction_trig = (np.cos(dirs), np.sin(dirs))
    cos_d, sin_d = direction_trig
    r, idx = kernels.cast_scan(
        float(o[0]), float(o[1]), float(heading_rad), cos_d, sin_d, e, float(max_range_m), 3
    )
    return np.asarray(r), np.asarray(idx, dtype=np.int64)
