"""Known-size rectangle fit to a LiDAR cluster: estimates the target's body centre, not a surface point.

A scanner sees at most the two sides of a box that face it. With the box's length and width known, the
centre follows from where those sides are:

1. orientation: every pair of consecutive points proposes a side direction (mod 90 deg); the one that
   puts the most points on the *near* sides of the oriented bounding box wins (robust L1 cost), then it
   is refined by a total-least-squares line through the inliers of the better-populated side;
2. which axis is the length: the assignment under which the observed extents fit the box and most of
   them equal a full side (a convex box's visible side is seen whole unless something occludes it);
3. centre along each axis: if the sensor is outside the box's slab on that axis, that side is seen and
   the centre is half the dimension behind it (exact for noise-free points, even when partly occluded);
   if the sensor is inside the slab, only the extent of the perpendicular side is known, so the centre is
   half a dimension in from the end that is not truncated by an occluder (midpoint if both are clean).

All in the LiDAR frame, sensor at the origin, metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sensors.geometry import FloatArray


@dataclass(frozen=True)
class BoxFit:
    """Result of :func:`fit_box`.

    Attributes:
        centre: (2,) estimated box centre, metres.
        heading_rad: direction of the length axis, in [0, pi).
        residual_m: mean distance of the points to the fitted near sides.
    """

    centre: FloatArray
    heading_rad: float
    residual_m: float


def _near_face_cost(pts: FloatArray, phis: FloatArray, cap_m: float) -> FloatArray:
    c, s = np.cos(phis)[:, None], np.sin(phis)[:, None]
    pu = c * pts[None, :, 0] + s * pts[None, :, 1]
    pv = -s * pts[None, :, 0] + c * pts[None, :, 1]
    dist = np.full(pu.shape, np.inf)
    for p in (pu, pv):
        lo, hi = p.min(axis=1, keepdims=True), p.max(axis=1, keepdims=True)
        face = np.where(lo > 0, lo, np.where(hi < 0, hi, np.nan))
        d = np.abs(p - face)
        dist = np.fmin(dist, d)
    cost = np.minimum(np.where(np.isfinite(dist), dist, cap_m), cap_m).sum(axis=1)
    return np.asarray(cost)


def _tls_direction(pts: FloatArray) -> float:
    q = pts - pts.mean(axis=0)
    cov = q.T @ q
    w, v = np.linalg.eigh(cov)
    d = v[:, int(np.argmax(w))]
    return math.atan2(d[1], d[0])


def fit_box(
    pts: FloatArray,
    length_m: float,
    width_m: float,
    tolerance_m: float,
    spacing_m: float,
    start_truncated: bool = False,
    end_truncated: bool = False,
    neighbour_rays: Sequence[tuple[float, float]] = (),
) -> BoxFit:
    """Fit a ``length_m`` x ``width_m`` rectangle to cluster points (K, 2) seen from the origin.

    Args:
        pts: cluster points in scan order, LiDAR frame.
        tolerance_m: distance counted as "on a side" (range noise scale).
        spacing_m: distance between neighbouring rays at the cluster's range; with twice the largest
            step between consecutive points along an axis it bounds how much of a side the rays missed.
        start_truncated, end_truncated: the first / last point's neighbour ray hit something nearer.
        neighbour_rays: (angle_rad, range_m) of the rays just outside the cluster (range ``inf`` when
            they returned nothing): a hypothesis the rays would have hit before that range is rejected
            (free-space check that settles which side is the length).
    """
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    half = 0.5 * (length_m + width_m) * 0.5
    if len(p) == 1:
        r = float(np.hypot(*p[0]))
        return BoxFit(p[0] * (1.0 + half / r), math.atan2(p[0, 1], p[0, 0]) % math.pi, 0.0)
    d = np.diff(p, axis=0)
    phis = np.mod(np.arctan2(d[:, 1], d[:, 0]), 0.5 * math.pi)
    cap = 3.0 * tolerance_m
    cost = _near_face_cost(p, phis, cap)
    phi = float(phis[int(np.argmin(cost))])

    c, s = math.cos(phi), math.sin(phi)
    pu, pv = c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]
    on_v_face = _on_face(pv, tolerance_m)
    on_u_face = _on_face(pu, tolerance_m)
    if max(on_v_face.sum(), on_u_face.sum()) >= 3:
        if on_v_face.sum() >= on_u_face.sum():
            phi = _tls_direction(p[on_v_face]) % (0.5 * math.pi)
        else:
            phi = (_tls_direction(p[on_u_face]) - 0.5 * math.pi) % (0.5 * math.pi)
        c, s = math.cos(phi), math.sin(phi)
        pu, pv = c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]
        on_v_face, on_u_face = _on_face(pv, tolerance_m), _on_face(pu, tolerance_m)

    lo = np.array([pu.min(), pv.min()])
    hi = np.array([pu.max(), pv.max()])
    ext = hi - lo
    slack = np.full(2, -1.0)
    for k, (q_all, on_face) in enumerate(((pu, on_v_face), (pv, on_u_face))):
        q = np.sort(q_all[on_face])
        if len(q) >= 2:
            slack[k] = tolerance_m + max(2.0 * float(np.diff(q).max()), spacing_m)
    ends = (np.array([pu[0], pv[0]]), np.array([pu[-1], pv[-1]]))
    seen = (bool((on_u_face & ~on_v_face).any()), bool((on_v_face & ~on_u_face).any()))
    best_key: tuple[int, int, int, float] = (-1, -1, -1, 0.0)
    dims, centre_uv = (length_m, width_m), np.zeros(2)
    for cand in ((length_m, width_m), (width_m, length_m)):
        cen = _centre_uv(cand, lo, hi, ends, (start_truncated, end_truncated), seen)
        free = int(
            all(
                _ray_entry(cen, cand, angle - phi) >= rng - 3.0 * tolerance_m for angle, rng in neighbour_rays
            )
        )
        feasible = int(all(ext[k] <= cand[k] + 3.0 * tolerance_m for k in range(2)))
        full = sum(bool(abs(ext[k] - cand[k]) <= slack[k]) for k in range(2))
        tie = float(ext[0] - ext[1]) if cand[0] >= cand[1] else float(ext[1] - ext[0])
        key = (feasible, free, full, tie)
        if key > best_key:
            best_key, dims, centre_uv = key, cand, cen
    centre = np.array([c * centre_uv[0] - s * centre_uv[1], s * centre_uv[0] + c * centre_uv[1]])
    heading = phi if dims[0] == length_m else phi + 0.5 * math.pi
    resid = float(_near_face_cost(p, np.array([phi]), cap)[0] / len(p))
    return BoxFit(centre, heading % math.pi, resid)


def _on_face(proj: FloatArray, tol: float) -> np.ndarray:
    lo, hi = proj.min(), proj.max()
    if lo > 0:
        return np.asarray(np.abs(proj - lo) <= tol)
    if hi < 0:
        return np.asarray(np.abs(proj - hi) <= tol)
    return np.zeros(len(proj), dtype=bool)


def _centre_uv(
    dims: tuple[float, float],
    lo: FloatArray,
    hi: FloatArray,
    ends: tuple[FloatArray, FloatArray],
    truncated: tuple[bool, bool],
    seen: tuple[bool, bool],
) -> FloatArray:
    """Centre in the box axes (step 3 of the module docstring); ``seen[k]``: some point lies only on the
    side perpendicular to axis k (a side that the sensor faces but no ray hit counts as not seen)."""
    out = np.zeros(2)
    for k in range(2):
        if lo[k] > 0.0 and seen[k]:
            out[k] = lo[k] + 0.5 * dims[k]
        elif hi[k] < 0.0 and seen[k]:
            out[k] = hi[k] - 0.5 * dims[k]
        else:
            first_is_lo = ends[0][k] <= ends[1][k]
            lo_trunc = truncated[0] if first_is_lo else truncated[1]
            hi_trunc = truncated[1] if first_is_lo else truncated[0]
            if lo_trunc and not hi_trunc:
                out[k] = hi[k] - 0.5 * dims[k]
            elif hi_trunc and not lo_trunc:
                out[k] = lo[k] + 0.5 * dims[k]
            else:
                out[k] = 0.5 * (lo[k] + hi[k])
    return out


def _ray_entry(centre_uv: FloatArray, dims: tuple[float, float], angle_rad: float) -> float:
    """Distance along a ray from the origin (angle in the box axes) to where it enters the box; inf if it
    misses (slab method)."""
    d = (math.cos(angle_rad), math.sin(angle_rad))
    t0, t1 = 0.0, math.inf
    for k in range(2):
        a, b = centre_uv[k] - 0.5 * dims[k], centre_uv[k] + 0.5 * dims[k]
        if abs(d[k]) < 1e-15:
            if not a <= 0.0 <= b:
                return math.inf
            continue
        ta, tb = sorted((a / d[k], b / d[k]))
        t0, t1 = max(t0, ta), min(t1, tb)
    return t0 if t0 <= t1 else math.inf
