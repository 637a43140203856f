"""Known-size rectangle fit to a LiDAR cluster: estimates the target's body centre, not a surface point.

A scanner sees at most the two sides of a box that face it. With the box's length and width known, the
centre follows from where those sides are:

1. orientation: every pair of consecutive points proposes a side direction (mod 90 deg); the one that
   puts the most points on the *near* sides of the oriented bounding box wins (robust L1 cost), then it
   is refined by a total-least-squares line through the inliers of the better-populated side;
2. which axis is the length: the assignment under which the observed extents fit the box and most of
   them equal a full side (a convex box's visible side is seen whole unless something occludes it);
3. centre along each axis: if the sensor is outside the box's slab on that axis and that side is seen,
   the centre is half the dimension behind it (exact for noise-free points, even when partly occluded);
   otherwise only the span of the perpendicular side's points is known: the box must cover it and must
   not cut either neighbour ray (the rays just outside the cluster) before its return, which leaves an
   interval of feasible centres; its midpoint is the estimate and its half-width the ambiguity (a
   neighbour ray stopped by a nearer occluder constrains nothing, so a side hidden behind an occluder
   stays ambiguous up to the box dimension);
4. ambiguity (:attr:`BoxFit.ambiguity_m`): the radius over both axes, widened to cover the other
   length/width assignment when it fits the points and the free rays too; inf when the orientation is
   not determined (fewer than 3 points, or no 2 points on one side). The association refuses fits above
   a threshold (:class:`sensors.config.AssociationConfig`).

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
        ambiguity_m: how far the true centre can be from ``centre`` for noise-free points consistent
            with the known box and the free neighbour rays (radius over both axes, and over both
            length/width assignments when both fit); inf for fewer than 3 points or without 2 points on
            one side (the orientation is then not determined) or when no assignment fits.
    """

    centre: FloatArray
    heading_rad: float
    residual_m: float
    ambiguity_m: float = 0.0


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
        start_truncated, end_truncated: the first / last point's neighbour ray hit something nearer
            (kept for callers; the neighbour rays' ranges carry the same information).
        neighbour_rays: (angle_rad, range_m) of the rays just outside the cluster (range ``inf`` when
            they returned nothing): a hypothesis the rays would have hit before that range is rejected
            (free-space check that settles which side is the length).
    """
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    half = 0.5 * (length_m + width_m) * 0.5
    if len(p) == 1:
        r = float(np.hypot(*p[0]))
        return BoxFit(p[0] * (1.0 + half / r), math.atan2(p[0, 1], p[0, 0]) % math.pi, 0.0, math.inf)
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
    seen = (bool((on_u_face & ~on_v_face).any()), bool((on_v_face & ~on_u_face).any()))
    rays = [(angle - phi, rng) for angle, rng in neighbour_rays]
    hyps = []
    for cand in ((length_m, width_m), (width_m, length_m)):
        cen, half_w = _centre_uv(cand, lo, hi, seen, rays, tolerance_m)
        feasible = bool(np.isfinite(half_w).all()) and all(
            ext[k] <= cand[k] + 3.0 * tolerance_m for k in range(2)
        )
        feasible = feasible and all(_ray_entry(cen, cand, a) >= r - 3.0 * tolerance_m for a, r in rays)
        full = sum(bool(abs(ext[k] - cand[k]) <= slack[k]) for k in range(2))
        tie = float(ext[0] - ext[1]) if cand[0] >= cand[1] else float(ext[1] - ext[0])
        amb = float(np.hypot(half_w[0], half_w[1])) if feasible else math.inf
        hyps.append((cand, cen, amb, (int(feasible), -amb, full, tie)))
    best, other = sorted(hyps, key=lambda h: h[3], reverse=True)
    dims, centre_uv, ambiguity = best[0], best[1], best[2]
    if math.isfinite(other[2]):
        ambiguity = max(ambiguity, float(np.hypot(*(other[1] - centre_uv))) + other[2])
    if len(p) < 3 or max(on_v_face.sum(), on_u_face.sum()) < 2:
        ambiguity = math.inf
    centre = np.array([c * centre_uv[0] - s * centre_uv[1], s * centre_uv[0] + c * centre_uv[1]])
    heading = phi if dims[0] == length_m else phi + 0.5 * math.pi
    resid = float(_near_face_cost(p, np.array([phi]), cap)[0] / len(p))
    return BoxFit(centre, heading % math.pi, resid, ambiguity)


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
    seen: tuple[bool, bool],
    rays: Sequence[tuple[float, float]],
    tol: float,
) -> tuple[FloatArray, FloatArray]:
    """Centre in the box axes and the half-width of the interval it is known to lie in, per axis.

    ``seen[k]``: some point lies only on the side perpendicular to axis k (a side the sensor faces but no
    ray hit counts as not seen); such an axis is fixed by that side (half-width 0). On the other axis
    the box must cover the points' span ``[lo, hi]`` and must not cut a neighbour ray ``(angle in box
    axes, range)`` before its return: the feasible centres are an interval, its midpoint is the estimate
    (half-width inf when the constraints leave nothing).
    """
    out, half = 0.5 * (lo + hi), np.zeros(2)
    fixed = [False, False]
    for k in range(2):
        if lo[k] > 0.0 and seen[k]:
            out[k], fixed[k] = lo[k] + 0.5 * dims[k], True
        elif hi[k] < 0.0 and seen[k]:
            out[k], fixed[k] = hi[k] - 0.5 * dims[k], True
    for k in range(2):
        if fixed[k]:
            continue
        j = 1 - k
        a, b = hi[k] - 0.5 * dims[k] - tol, lo[k] + 0.5 * dims[k] + tol
        if not fixed[j]:
            half[j] = max(0.5 * (dims[j] - (hi[j] - lo[j])), 0.0)
        for angle, rng in rays:
            span = _slab_span(angle, min(rng - 3.0 * tol, 1e3), k, out[j], dims[j])
            if span is None:
                continue
            bl, bh = span[0] - 0.5 * dims[k], span[1] + 0.5 * dims[k]
            if bh <= a or bl >= b:
                continue
            if bl <= a and bh >= b:
                a, b = math.inf, -math.inf
                break
            if bl <= a:
                a = bh
            elif bh >= b or bl - a >= b - bh:
                b = bl
            else:
                a = bh
        if a > b:
            half[k] = math.inf
        else:
            out[k], half[k] = 0.5 * (a + b), 0.5 * (b - a)
    return out, half


def _slab_span(
    angle_rad: float, range_m: float, k: int, cj: float, dim_j: float
) -> tuple[float, float] | None:
    """Axis-``k`` coordinates (lo, hi) of the part of the ray segment from the origin (angle in the box
    axes, length ``range_m``) inside the slab ``|q_j - cj| <= dim_j / 2`` of the other axis; None if the
    segment misses the slab."""
    if range_m <= 0.0:
        return None
    d = (math.cos(angle_rad), math.sin(angle_rad))
    j = 1 - k
    lo_j, hi_j = cj - 0.5 * dim_j, cj + 0.5 * dim_j
    if abs(d[j]) < 1e-15:
        if not lo_j <= 0.0 <= hi_j:
            return None
        t0, t1 = 0.0, range_m
    else:
        ta, tb = sorted((lo_j / d[j], hi_j / d[j]))
        t0, t1 = max(ta, 0.0), min(tb, range_m)
        if t0 > t1:
            return None
    qa, qb = t0 * d[k], t1 * d[k]
    return (min(qa, qb), max(qa, qb))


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
