"""Compiled inner loops of the sensor layer (numba; cached where :mod:`core.kernel_cache` finds a
folder): the per-frame work that numpy would otherwise spread over hundreds of tiny array calls.

Each kernel is the loop form of a documented function elsewhere and is only called through it:
:func:`cast_scan` and :func:`scan_returns` by :func:`sensors.lidar.cast_scan` (via
:func:`sensors.geometry.cast_scan_rays`), :func:`scan_points` and :func:`segment_scan` by
:func:`sensors.lidar.segment_arrays`, all four in one call (:func:`scan_segmented`) by
:func:`sensors.lidar.cast_segmented`, :func:`candidates` (with :func:`fit_rectangle`, :func:`fit_box`,
:func:`points_to_segments`) by :mod:`sensors.association`, :func:`box_in_camera` and
:func:`visible_counts`, :func:`fisheye_bbox` and :func:`fisheye_undistort` by :mod:`sensors.camera`
(for a fisheye, :func:`fisheye_view` runs the first three in one call and :func:`fisheye_column` the
last on a box's three pixels),
:func:`lidar_status_code` by :func:`sensors.lidar.target_status`,
:func:`box_corners` by :func:`sensors.geometry.box_corners`, :func:`occluder_edges` by
:func:`sensors.pipeline.world_edges`; :func:`py_hypot` (``math.hypot`` as CPython rounds it) by the
pipeline's fused per-ego chains (:mod:`sensors.ego_camera`, :mod:`sensors.ego_lidar`), which call the
kernels above from compiled code.
The arithmetic follows the numpy formulation operation by
operation, so results agree with it to the last bits or so (``math`` and numpy's vectorized
trigonometry may differ by an ulp). ``error_model="numpy"``: a division by zero gives inf/NaN as in
numpy, no exception.

The first call in a process loads the compiled code from ``__pycache__`` (about 0.3 s) or, once per
checkout, compiles it (a few seconds).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sightline.core.kernel_cache import KERNEL_CACHE

_HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi


@njit(cache=KERNEL_CACHE, error_model="numpy")
def cast_scan(
    ox: float,
    oy: float,
    heading: float,
    cosd: np.ndarray,
    sind: np.ndarray,
    edges: np.ndarray,
    max_range_m: float,
    margin: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit (range, edge index) per ray of a uniform scan; see ``cast_scan_rays``.

    ``cosd, sind``: (R,) direction cosines of ray k at ``heading + 2 pi k / R``; ``edges``: (E, 2, 2).
    Each edge within range is tested against the rays of its angular sector widened by ``margin`` rays
    (all rays when it is very near or spans half the circle); ties keep the lowest edge index.
    """
    n = cosd.shape[0]
    r = np.full(n, np.inf)
    idx = np.full(n, -1, dtype=np.int64)
    step = _TWO_PI / n
    lim = max_range_m * (1.0 + 1e-9) + 1e-6
    for e in range(edges.shape[0]):
        x0, y0, x1, y1 = edges[e, 0, 0], edges[e, 0, 1], edges[e, 1, 0], edges[e, 1, 1]
        fx, fy = x1 - x0, y1 - y0
        den = fx * fx + fy * fy
        s = 0.0
        if den > 0:
            s = min(max(((ox - x0) * fx + (oy - y0) * fy) / den, 0.0), 1.0)
        dist = math.hypot(x0 + s * fx - ox, y0 + s * fy - oy)
        if dist > lim:
            continue
        ax, ay = x0 - ox, y0 - oy
        a0 = math.atan2(ay, ax)
        a1 = math.atan2(y1 - oy, x1 - ox)
        diff = math.pi - (math.pi - (a1 - a0)) % _TWO_PI
        amin = a0 + min(diff, 0.0)
        span = abs(diff)
        rel = (amin - heading) % _TWO_PI
        lo = math.floor(rel / step) - margin
        count = math.floor(span / step) + 2 * margin + 2
        if dist < 1e-6 or span > math.pi - 1e-3 or count >= n:
            lo, count = 0, n
        num = ax * fy - ay * fx
        for c in range(count):
            k = (lo + c) % n
            if k < 0:
                k += n
            dx, dy = cosd[k], sind[k]
            inv = 1.0 / (dx * fy - dy * fx)
            t = num * inv
            u = (ax * dy - ay * dx) * inv
            if t >= 0.0 and t <= max_range_m and u >= 0.0 and u <= 1.0 and t < r[k]:
                r[k] = t
                idx[k] = e
    return r, idx


@njit(cache=KERNEL_CACHE, inline="always")
def _two_product(x: float, y: float) -> tuple[float, float]:
    """Dekker's exact product: (hi, lo) with hi + lo = x * y."""
    t = x * 134217729.0  # Veltkamp's splitter, 2**27 + 1
    xh = t - (t - x)
    t = y * 134217729.0
    yh = t - (t - y)
    xl, yl = x - xh, y - yh
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@njit(cache=KERNEL_CACHE, inline="always")
def _fast_two_sum(a: float, b: float) -> tuple[float, float]:
    """(a + b, its rounding error) for |a| >= |b|."""
    x = a + b
    return x, b - (x - a)


@njit(cache=KERNEL_CACHE)
def py_hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)`` of CPython 3.11 bit for bit (its ``vector_norm``: scaled, compensated sum of
    squares, square root and one differential correction), where numba's ``math.hypot`` calls the C
    library's, which differs in the last bit for about 1 in 500 arguments: for kernels that take over
    arithmetic the pipeline did in Python (tested against ``math.hypot``)."""
    a, b = abs(x), abs(y)
    if math.isinf(a) or math.isinf(b):
        return math.inf
    if math.isnan(a) or math.isnan(b):
        return math.nan
    top = max(a, b)
    if top == 0.0:
        return top
    _, e = math.frexp(top)
    if e < -1023:  # subnormal: scale up first, as CPython does
        tiny = 2.2250738585072014e-308
        return tiny * py_hypot(a / tiny, b / tiny)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (a * scale, b * scale):
        hi, lo = _two_product(v, v)
        csum, err = _fast_two_sum(csum, hi)
        frac1 += lo
        frac2 += err
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_product(-h, h)
    csum, err = _fast_two_sum(csum, hi)
    frac1 += lo
    frac2 += err
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return h / scale


_LOCAL_CORNERS = ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5))


@njit(cache=KERNEL_CACHE)
def box_corners(
    x: np.ndarray, y: np.ndarray, heading: np.ndarray, length: np.ndarray, width: np.ndarray
) -> np.ndarray:
    """(N, 4, 2) corners of N oriented rectangles (centre, heading, length, width), in the order
    rear-right, front-right, front-left, rear-left; see ``sensors.geometry.box_corners``."""
    out = np.empty((x.shape[0], 4, 2))
    for i in range(x.shape[0]):
        c, s = math.cos(heading[i]), math.sin(heading[i])
        for k in range(4):
            lx, ly = _LOCAL_CORNERS[k][0] * length[i], _LOCAL_CORNERS[k][1] * width[i]
            out[i, k, 0] = x[i] + c * lx - s * ly
            out[i, k, 1] = y[i] + s * lx + c * ly
    return out


@njit(cache=KERNEL_CACHE)
def occluder_edges(
    building: np.ndarray, corners: np.ndarray, ego: int, owner_building: int
) -> tuple[np.ndarray, np.ndarray]:
    """Building edges (B, 2, 2) then the outline edges of every vehicle of ``corners`` (N, 4, 2) but
    ``ego`` (edge k of a box runs from corner k to corner k + 1), with their owners (building label or
    vehicle index); see ``sensors.pipeline.world_edges``."""
    nb, n = building.shape[0], corners.shape[0]
    out = np.empty((nb + 4 * max(n - 1, 0), 2, 2))
    owner = np.full(out.shape[0], owner_building, dtype=np.int64)
    out[:nb] = building
    m = nb
    for v in range(n):
        if v == ego:
            continue
        for k in range(4):
            out[m, 0, 0], out[m, 0, 1] = corners[v, k, 0], corners[v, k, 1]
            out[m, 1, 0], out[m, 1, 1] = corners[v, (k + 1) % 4, 0], corners[v, (k + 1) % 4, 1]
            owner[m] = v
            m += 1
    return out, owner


@njit(cache=KERNEL_CACHE, error_model="numpy", inline="always")
def _sight_blocked(x0: float, y0: float, x1: float, y1: float, edges: np.ndarray) -> bool:
    """Whether an edge (E, 2, 2) crosses the sight line (x0, y0) -> (x1, y1) strictly inside it
    (parallel pairs never block)."""
    dx, dy = x1 - x0, y1 - y0
    for e in range(edges.shape[0]):
        fx, fy = edges[e, 1, 0] - edges[e, 0, 0], edges[e, 1, 1] - edges[e, 0, 1]
        denom = dx * fy - dy * fx
        if abs(denom) < 1e-12:
            continue
        wx, wy = edges[e, 0, 0] - x0, edges[e, 0, 1] - y0
        t = (wx * fy - wy * fx) / denom
        u = (wx * dy - wy * dx) / denom
        if t > 1e-9 and t < 1.0 - 1e-9 and u >= 0.0 and u <= 1.0:
            return True
    return False


@njit(cache=KERNEL_CACHE, error_model="numpy")
def points_to_segments(pts: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Distance (K,) from each point (K, 2) to the nearest segment (E, 2, 2); inf without segments."""
    out = np.full(pts.shape[0], np.inf)
    for i in range(pts.shape[0]):
        px, py = pts[i, 0], pts[i, 1]
        for e in range(seg.shape[0]):
            ax, ay = seg[e, 0, 0], seg[e, 0, 1]
            bx, by = seg[e, 1, 0] - ax, seg[e, 1, 1] - ay
            den = bx * bx + by * by
            t = 0.0
            if den > 0:
                t = min(max(((px - ax) * bx + (py - ay) * by) / den, 0.0), 1.0)
            d = math.sqrt((px - ax - t * bx) ** 2 + (py - ay - t * by) ** 2)
            if d < out[i]:
                out[i] = d
    return out


# ---- known-size rectangle fit (sensors.association) ------------------------------------------------


@njit(cache=KERNEL_CACHE, error_model="numpy")
def _near_face_cost(p: np.ndarray, phi: float, cap: float) -> float:
    """Sum over points of the distance to the nearer visible side of the phi-oriented bounding box."""
    c, s = math.cos(phi), math.sin(phi)
    k = p.shape[0]
    pu = c * p[:, 0] + s * p[:, 1]
    pv = -s * p[:, 0] + c * p[:, 1]
    dist = np.full(k, np.inf)
    for q in (pu, pv):
        lo, hi = q.min(), q.max()
        if lo > 0:
            face = lo
        elif hi < 0:
            face = hi
        else:
            continue
        for i in range(k):
            dist[i] = min(dist[i], abs(q[i] - face))
    total = 0.0
    for i in range(k):
        total += min(dist[i], cap) if math.isfinite(dist[i]) else cap
    return total


@njit(cache=KERNEL_CACHE)
def _on_face(q: np.ndarray, tol: float) -> np.ndarray:
    lo, hi = q.min(), q.max()
    if lo > 0:
        return np.abs(q - lo) <= tol
    if hi < 0:
        return np.abs(q - hi) <= tol
    return np.zeros(q.shape[0], dtype=np.bool_)


@njit(cache=KERNEL_CACHE)
def _tls_direction(p: np.ndarray) -> float:
    """Direction (rad, mod pi) of the principal axis of points (K, 2)."""
    mx, my = p[:, 0].mean(), p[:, 1].mean()
    sxx = ((p[:, 0] - mx) ** 2).sum()
    syy = ((p[:, 1] - my) ** 2).sum()
    sxy = ((p[:, 0] - mx) * (p[:, 1] - my)).sum()
    return 0.5 * math.atan2(2.0 * sxy, sxx - syy)


@njit(cache=KERNEL_CACHE, error_model="numpy")
def _slab_span(angle: float, range_m: float, k: int, cj: float, dim_j: float) -> tuple[bool, float, float]:
    """(hit, lo, hi): axis-k extent of the ray segment's part inside the other axis' slab."""
    if range_m <= 0.0:
        return False, 0.0, 0.0
    d0, d1 = math.cos(angle), math.sin(angle)
    dj = d1 if k == 0 else d0
    dk = d0 if k == 0 else d1
    lo_j, hi_j = cj - 0.5 * dim_j, cj + 0.5 * dim_j
    if abs(dj) < 1e-15:
        if not (lo_j <= 0.0 <= hi_j):
            return False, 0.0, 0.0
        t0, t1 = 0.0, range_m
    else:
        ta, tb = lo_j / dj, hi_j / dj
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(ta, 0.0), min(tb, range_m)
        if t0 > t1:
            return False, 0.0, 0.0
    qa, qb = t0 * dk, t1 * dk
    return True, min(qa, qb), max(qa, qb)


@njit(cache=KERNEL_CACHE, error_model="numpy")
def _ray_entry(c0: float, c1: float, dim0: float, dim1: float, angle: float) -> float:
    """Distance along a ray from the origin to where it enters the box (inf if it misses)."""
    d = (math.cos(angle), math.sin(angle))
    cen = (c0, c1)
    dims = (dim0, dim1)
    t0, t1 = 0.0, np.inf
    for k in range(2):
        a, b = cen[k] - 0.5 * dims[k], cen[k] + 0.5 * dims[k]
        if abs(d[k]) < 1e-15:
            if not (a <= 0.0 <= b):
                return np.inf
            continue
        ta, tb = a / d[k], b / d[k]
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
    return t0 if t0 <= t1 else np.inf


@njit(cache=KERNEL_CACHE, error_model="numpy")
def _centre_uv(
    dim0: float,
    dim1: float,
    lo: np.ndarray,
    hi: np.ndarray,
    seen0: bool,
    seen1: bool,
    ray_angles: np.ndarray,
    ray_ranges: np.ndarray,
    tol: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Centre in the box axes and the half-width of its feasible interval per axis (step 3 of fit_box)."""
    dims = (dim0, dim1)
    seen = (seen0, seen1)
    out = 0.5 * (lo + hi)
    half = np.zeros(2)
    fixed = [False, False]
    for k in range(2):
        if lo[k] > 0.0 and seen[k]:
            out[k] = lo[k] + 0.5 * dims[k]
            fixed[k] = True
        elif hi[k] < 0.0 and seen[k]:
            out[k] = hi[k] - 0.5 * dims[k]
            fixed[k] = True
    for k in range(2):
        if fixed[k]:
            continue
        j = 1 - k
        a, b = hi[k] - 0.5 * dims[k] - tol, lo[k] + 0.5 * dims[k] + tol
        if not fixed[j]:
            half[j] = max(0.5 * (dims[j] - (hi[j] - lo[j])), 0.0)
        for r in range(ray_angles.shape[0]):
            hit, s0, s1 = _slab_span(ray_angles[r], min(ray_ranges[r] - 3.0 * tol, 1e3), k, out[j], dims[j])
            if not hit:
                continue
            bl, bh = s0 - 0.5 * dims[k], s1 + 0.5 * dims[k]
            if bh <= a or bl >= b:
                continue
            if bl <= a and bh >= b:
                a, b = np.inf, -np.inf
                break
            if bl <= a:
                a = bh
            elif bh >= b or bl - a >= b - bh:
                b = bl
            else:
                a = bh
        if a > b:
            half[k] = np.inf
        else:
            out[k], half[k] = 0.5 * (a + b), 0.5 * (b - a)
    return out, half


@njit(cache=KERNEL_CACHE, error_model="numpy")
def fit_box(
    p: np.ndarray,
    length_m: float,
    width_m: float,
    tol: float,
    spacing_m: float,
    ray_angles: np.ndarray,
    ray_ranges: np.ndarray,
) -> tuple[float, float, float, float, float]:
    """(centre_x, centre_y, heading_rad, residual_m, ambiguity_m) of the known-size rectangle fit to
    K >= 2 cluster points (K, 2) seen from the origin (LiDAR frame, metres): it estimates the target's
    body centre, not a surface point. ``tol``: distance counted as "on a side" (range noise scale);
    ``spacing_m``: distance between neighbouring rays at the cluster's range (with twice the largest
    step between consecutive points along an axis it bounds how much of a side the rays missed);
    ``ray_angles, ray_ranges``: the free neighbour rays just outside the cluster (range inf when they
    returned nothing): a hypothesis they would have hit before that range is rejected.

    A scanner sees at most the two sides of a box that face it. With the box's length and width known,
    the centre follows from where those sides are:

    1. orientation: every pair of consecutive points proposes a side direction (mod 90 deg); the one
       that puts the most points on the *near* sides of the oriented bounding box wins (robust L1
       cost), then it is refined by a total-least-squares line through the inliers of the
       better-populated side;
    2. which axis is the length: the assignment under which the observed extents fit the box and most
       of them equal a full side (a convex box's visible side is seen whole unless something occludes
       it);
    3. centre along each axis: if the sensor is outside the box's slab on that axis and that side is
       seen, the centre is half the dimension behind it (exact for noise-free points, even when partly
       occluded); otherwise only the span of the perpendicular side's points is known: the box must
       cover it and must not cut either neighbour ray before its return, which leaves an interval of
       feasible centres; its midpoint is the estimate and its half-width the ambiguity (a neighbour ray
       stopped by a nearer occluder constrains nothing, so a side hidden behind an occluder stays
       ambiguous up to the box dimension);
    4. ambiguity: how far the true centre can be from the estimate for noise-free points consistent
       with the known box and the free rays, the radius over both axes, widened to cover the other
       length/width assignment when it fits the points and the free rays too; inf when the orientation
       is not determined (fewer than 3 points, or no 2 points on one side) or when no assignment fits.
       The association refuses fits above a threshold (:class:`sensors.config.AssociationConfig`).

    Heading: direction of the length axis, in [0, pi); residual: mean distance of the points to the
    fitted near sides. Both assignments are ranked by (feasible, -ambiguity, full sides seen, extent
    tie-break)."""
    k_pts = p.shape[0]
    cap = 3.0 * tol
    best_cost, phi = np.inf, 0.0
    for i in range(k_pts - 1):
        cand = math.atan2(p[i + 1, 1] - p[i, 1], p[i + 1, 0] - p[i, 0]) % _HALF_PI
        cost = _near_face_cost(p, cand, cap)
        if cost < best_cost:
            best_cost, phi = cost, cand
    c, s = math.cos(phi), math.sin(phi)
    pu, pv = c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]
    on_v, on_u = _on_face(pv, tol), _on_face(pu, tol)
    nv, nu = on_v.sum(), on_u.sum()
    if max(nv, nu) >= 3:
        if nv >= nu:
            phi = _tls_direction(p[on_v]) % _HALF_PI
        else:
            phi = (_tls_direction(p[on_u]) - _HALF_PI) % _HALF_PI
        c, s = math.cos(phi), math.sin(phi)
        pu, pv = c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]
        on_v, on_u = _on_face(pv, tol), _on_face(pu, tol)
        nv, nu = on_v.sum(), on_u.sum()
    lo = np.array([pu.min(), pv.min()])
    hi = np.array([pu.max(), pv.max()])
    ext = hi - lo
    slack = np.full(2, -1.0)
    for k in range(2):
        q = np.sort(pu[on_v]) if k == 0 else np.sort(pv[on_u])
        if q.shape[0] >= 2:
            slack[k] = tol + max(2.0 * (q[1:] - q[:-1]).max(), spacing_m)
    seen0 = bool((on_u & ~on_v).any())
    seen1 = bool((on_v & ~on_u).any())
    rel = ray_angles - phi
    # the two length/width assignments: key (feasible, -ambiguity, full sides, tie) ranks them
    cens = np.zeros((2, 2))
    ambs = np.zeros(2)
    keys = np.zeros((2, 4))
    for h in range(2):
        d0, d1 = (length_m, width_m) if h == 0 else (width_m, length_m)
        cen, half_w = _centre_uv(d0, d1, lo, hi, seen0, seen1, rel, ray_ranges, tol)
        feasible = math.isfinite(half_w[0]) and math.isfinite(half_w[1])
        feasible = feasible and ext[0] <= d0 + 3.0 * tol and ext[1] <= d1 + 3.0 * tol
        if feasible:
            for r in range(rel.shape[0]):
                if _ray_entry(cen[0], cen[1], d0, d1, rel[r]) < ray_ranges[r] - 3.0 * tol:
                    feasible = False
                    break
        full = int(abs(ext[0] - d0) <= slack[0]) + int(abs(ext[1] - d1) <= slack[1])
        tie = ext[0] - ext[1] if d0 >= d1 else ext[1] - ext[0]
        amb = math.hypot(half_w[0], half_w[1]) if feasible else np.inf
        cens[h] = cen
        ambs[h] = amb
        keys[h, 0], keys[h, 1], keys[h, 2], keys[h, 3] = 1.0 if feasible else 0.0, -amb, full, tie
    b = 0
    for m in range(4):  # lexicographic: the second wins only if strictly greater (stable sort)
        if keys[1, m] != keys[0, m]:
            b = 1 if keys[1, m] > keys[0, m] else 0
            break
    o = 1 - b
    ambiguity = ambs[b]
    if math.isfinite(ambs[o]):
        ambiguity = max(ambiguity, math.hypot(cens[o, 0] - cens[b, 0], cens[o, 1] - cens[b, 1]) + ambs[o])
    if k_pts < 3 or max(nv, nu) < 2:
        ambiguity = np.inf
    cu, cv = cens[b, 0], cens[b, 1]
    heading = phi if (length_m if b == 0 else width_m) == length_m else phi + _HALF_PI
    resid = _near_face_cost(p, phi, cap) / k_pts
    return c * cu - s * cv, s * cu + c * cv, heading % math.pi, resid, ambiguity


# ---- camera (sensors.camera) -------------------------------------------------------------------------

_BOX_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7))


@njit(cache=KERNEL_CACHE, error_model="numpy")
def box_in_camera(
    ex: float,
    ey: float,
    eh: float,
    forward_m: float,
    lateral_m: float,
    yaw_rad: float,
    height_m: float,
    corners: np.ndarray,
    near_m: float,
    edge_samples: int = 2,
) -> np.ndarray:
    """World box corners (8, 3) to the OpenCV camera frame, clipped against the plane ``z = near_m``:
    the corners in front, then where the 12 box edges cross that plane, then (``edge_samples`` > 2)
    the ``edge_samples - 2`` evenly spaced inner points of each edge that lie in front; (M, 3), M = 0
    when no corner is in front. See ``sensors.camera.project_box``."""
    c, s = math.cos(eh), math.sin(eh)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    pc = np.empty((8, 3))
    for i in range(8):
        dx, dy = corners[i, 0] - ex, corners[i, 1] - ey
        bx, by = c * dx + s * dy - forward_m, -s * dx + c * dy - lateral_m
        fwd, left = cy * bx + sy * by, -sy * bx + cy * by
        pc[i, 0], pc[i, 1], pc[i, 2] = -left, -(corners[i, 2] - height_m), fwd
    inner = max(edge_samples - 2, 0)
    out = np.empty((20 + 12 * inner, 3))
    m = 0
    for i in range(8):
        if pc[i, 2] > near_m:
            out[m] = pc[i]
            m += 1
    if m == 0:
        return out[:0].copy()
    if m < 8:
        for a, b in _BOX_EDGES:
            if (pc[a, 2] > near_m) != (pc[b, 2] > near_m):
                t = (near_m - pc[a, 2]) / (pc[b, 2] - pc[a, 2])
                out[m] = pc[a] + t * (pc[b] - pc[a])
                m += 1
    for a, b in _BOX_EDGES:
        for q in range(1, inner + 1):
            t = q / (inner + 1)
            p = pc[a] + t * (pc[b] - pc[a])
            if p[2] > near_m:
                out[m] = p
                m += 1
    return out[:m].copy()


@njit(cache=KERNEL_CACHE, error_model="numpy")
def visible_counts(
    cam_x: float,
    cam_y: float,
    cam_h: float,
    corners: np.ndarray,
    per_face: int,
    half_left: float,
    half_right: float,
    max_range_m: float,
    near_m: float,
    edges: np.ndarray,
    n_building_edges: int,
) -> tuple[int, int, int, int, int]:
    """Sample points on the camera-facing sides of a footprint (4, 2), counted stage by stage:
    ``(total, in_range, in_view, past_buildings, seen)``: all of them, those within ``max_range_m``,
    of those the ones in the horizontal FOV (and ``near_m`` in front), of those the ones whose sight
    line crosses none of the first ``n_building_edges`` occluder edges (E, 2, 2; the buildings), and of
    those the ones it crosses no other edge either (the other vehicles). ``total`` is 0 when no side
    faces the camera. See ``sensors.camera.visible_counts``."""
    c, s = math.cos(cam_h), math.sin(cam_h)
    total, in_range, in_view, past_b, seen = 0, 0, 0, 0, 0
    buildings = edges[:n_building_edges]
    others = edges[n_building_edges:]
    for i in range(4):
        ax, ay = corners[i, 0], corners[i, 1]
        fx, fy = corners[(i + 1) % 4, 0] - ax, corners[(i + 1) % 4, 1] - ay
        if fy * (cam_x - ax) - fx * (cam_y - ay) <= 1e-12:
            continue
        for k in range(per_face):
            t = k / (per_face - 1)
            px, py = ax + t * fx, ay + t * fy
            total += 1
            dx, dy = px - cam_x, py - cam_y
            bx, by = c * dx + s * dy, -s * dx + c * dy
            if not math.hypot(bx, by) <= max_range_m:
                continue
            in_range += 1
            bearing = math.atan2(-by, bx)
            if not (bx > near_m and -half_left <= bearing <= half_right):
                continue
            in_view += 1
            if _sight_blocked(cam_x, cam_y, px, py, buildings):
                continue
            past_b += 1
            if not _sight_blocked(cam_x, cam_y, px, py, others):
                seen += 1
    return total, in_range, in_view, past_b, seen


def warm_up() -> None:
    """Load (or compile) every kernel now, with tiny inputs, so that the one-off cost (about 0.3 s per
    process once cached) does not land inside a timed loop. Results are discarded."""
    edges = np.array([[[1.0, -1.0], [1.0, 1.0]]])
    pts = np.array([[1.0, 0.0], [1.0, 0.1], [1.1, 0.2]])
    ang = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)
    cast_scan(0.0, 0.0, 0.0, np.cos(ang), np.sin(ang), edges, 5.0, 3)
    points_to_segments(pts, edges)
    fit_box(pts, 0.4, 0.2, 0.01, 0.01, np.array([0.1]), np.array([np.inf]))
    fit_rectangle(pts[:1], 0.4, 0.2, 0.01, 0.01, np.array([0.1]), np.array([np.inf]))
    order = np.arange(3, dtype=np.int64)
    candidates(
        pts[:, 0].copy(),
        pts[:, 1].copy(),
        order,
        order,
        order[:1],
        np.full(1, 3, dtype=np.int64),
        2,
        np.ones(8),
        ang,
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        np.array([[1.0, 0.0]]),
        (0.1, 0.1, 0.1),
        1.0,
        edges,
        (0.01, 0.0, 0.0),
        (0.4, 0.2, 0.01, 0.01),
    )
    py_hypot(3.0, 4.0)
    one, frozen = np.ones(1), np.ones(1)
    frozen.setflags(write=False)
    box_corners(one, one, one, one, one)
    box_corners(frozen, frozen, frozen, frozen, frozen)  # snapshot fields are read-only
    box = np.zeros((8, 3))
    box[:4, :2] = box[4:, :2] = np.array([[2.0, -0.1], [2.4, -0.1], [2.4, 0.1], [2.0, 0.1]])
    box[4:, 2] = 0.2
    box_in_camera(0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.15, box, 0.01)
    visible_counts(0.0, 0.0, 0.0, box[:4, :2].copy(), 5, 0.5, 0.5, 10.0, 0.01, edges, 1)
    r = np.full(8, np.nan)
    r[[1, 2, 5]] = 1.0
    idx = np.zeros(8, dtype=np.int64)
    scan_returns(r, idx, idx, r, r, 0.0, 0.0, 0.0, 0.1, 5.0, -1)
    scan_returns(r, idx, idx, r[:0], r[:0], 0.0, 0.0, 0.0, 0.1, 5.0, -1)
    valid, px, py = scan_points(r, np.cos(ang), np.sin(ang))
    segment_scan(r, valid, px, py, 0.15, 3.0, 2, 0.45)
    for draws in (r, r[:0]):
        scan_segmented(
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
            np.cos(ang),
            np.sin(ang),
            edges,
            idx[:1],
            draws,
            draws,
            (0.0, 0.0, 0.0, 0.1, 5.0),
            -1,
            (0.15, 3.0, 2, 0.45),
        )
    box_in_camera(0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.15, box, 0.01, 5)
    fisheye_bbox(np.array([[0.1, 0.1, 1.0]]), 300.0, 300.0, 400.0, 200.0, np.zeros(4))
    fisheye_undistort(np.array([[410.0, 205.0]]), 300.0, 300.0, 400.0, 200.0, np.zeros(4))
    fisheye_column(410.0, 200.0, 210.0, 205.0, 300.0, 300.0, 400.0, 200.0, np.zeros(4))
    fisheye_view(
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        (0.2, 0.0, 0.0, 0.15),
        box[:4, :2].copy(),
        box,
        (5, 1.0, 1.0, 10.0, 0.01),
        edges,
        1,
        (300.0, 300.0, 400.0, 200.0, 800.0, 400.0),
        np.zeros(4),
        7,
    )
    lidar_status_code(
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, box[:4, :2].copy(), edges, np.array([-2]), 1, -2, 8, 0.1, 5.0, 3
    )


@njit(cache=KERNEL_CACHE)
def scan_returns(
    r: np.ndarray,
    idx: np.ndarray,
    edge_owner: np.ndarray,
    normals: np.ndarray,
    uniforms: np.ndarray,
    noise_floor_m: float,
    noise_frac: float,
    dropout: float,
    min_range_m: float,
    max_range_m: float,
    owner_none: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Measured ranges and owners of a cast scan; see ``sensors.lidar.cast_scan``.

    ``r, idx``: (R,) exact ranges (inf without hit) and hit edge; ``normals, uniforms``: (R,) noise
    draws, or empty arrays without noise (range noise sigma = hypot(floor, frac * r), dropout where the
    uniform is below ``dropout``). Returns (ranges with NaN where there is no valid return, owner).
    """
    n = r.shape[0]
    noisy = normals.shape[0] == n
    out = np.empty(n)
    owner = np.empty(n, dtype=np.int64)
    for k in range(n):
        rk = r[k]
        if noisy and math.isfinite(rk):  # a ray without a hit stays without a return either way
            rk = rk + math.hypot(noise_floor_m, noise_frac * rk) * normals[k]
            if uniforms[k] < dropout:
                rk = np.inf
        if not math.isfinite(rk) or rk < min_range_m or rk > max_range_m:
            out[k], owner[k] = np.nan, owner_none
        else:
            out[k], owner[k] = rk, edge_owner[idx[k]] if idx[k] >= 0 else owner_none
    return out, owner


@njit(cache=KERNEL_CACHE)
def scan_points(
    r: np.ndarray, cos_a: np.ndarray, sin_a: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(valid ray indices (V,), px (V,), py (V,)) of a scan's finite returns in the LiDAR frame, from
    the ray angles' cosines and sines (R,)."""
    n = r.shape[0]
    valid = np.empty(n, dtype=np.int64)
    v = 0
    for k in range(n):
        if math.isfinite(r[k]):
            valid[v] = k
            v += 1
    valid = valid[:v].copy()
    px, py = np.empty(v), np.empty(v)
    for i in range(v):
        k = valid[i]
        px[i], py[i] = r[k] * cos_a[k], r[k] * sin_a[k]
    return valid, px, py


# ---- LiDAR segmentation (sensors.lidar.segment) ------------------------------------------------------


@njit(cache=KERNEL_CACHE, error_model="numpy", inline="always")
def _farther_than(dx: float, dy: float, limit: float) -> bool:
    """``math.hypot(dx, dy) > limit``, deciding most cases without the hypot: it is at least the larger
    and at most the sum of ``|dx|, |dy|``, and the margins (1e-12 relative, far above hypot's rounding
    error) leave the near-ties to hypot itself."""
    ax, ay = abs(dx), abs(dy)
    if ax > limit * (1.0 + 1e-12) or ay > limit * (1.0 + 1e-12):
        return True
    if ax + ay < limit * (1.0 - 1e-12):
        return False
    return math.hypot(dx, dy) > limit


@njit(cache=KERNEL_CACHE, error_model="numpy")
def segment_scan(
    r: np.ndarray,
    valid: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    gap_m: float,
    gap_factor: float,
    max_missing: int,
    orphan_gap_m: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clusters of a circular scan as runs of the valid returns; see ``sensors.lidar.segment``.

    ``r``: (R,) ranges (NaN without return); ``valid``: (V,) indices of the returns in ray order;
    ``px, py``: (V,) their points. Returns ``(order, starts, lens)``: group g is
    ``order[(starts[g] + k) % V]`` for ``k < lens[g]`` (indices into ``valid``), in scan order; groups
    of length 0 were single returns adopted by a neighbour.
    """
    n, v = r.shape[0], valid.shape[0]
    step = 2.0 * math.pi / n
    brk = np.zeros(v, dtype=np.bool_)
    for i in range(v):
        j = (i + 1) % v
        ray_gap = (valid[j] - valid[i]) % n
        thresh = gap_m + gap_factor * min(r[valid[i]], r[valid[j]]) * step * ray_gap
        brk[i] = ray_gap > max_missing + 1 or _farther_than(px[j] - px[i], py[j] - py[i], thresh)
    if v == 1:
        brk[0] = True
    order = np.arange(v)
    last = -1
    for i in range(v):
        if brk[i]:
            last = i
    if last < 0:
        return order, np.zeros(1, dtype=np.int64), np.full(1, v, dtype=np.int64)
    start = (last + 1) % v
    order = np.roll(order, -start)
    g = 0
    for i in range(v):
        if brk[order[i]]:
            g += 1
    starts = np.zeros(g, dtype=np.int64)
    lens = np.zeros(g, dtype=np.int64)
    k, pos = 0, 0
    for i in range(v):
        if brk[order[i]]:
            starts[k], lens[k] = pos, i + 1 - pos
            pos = i + 1
            k += 1
    if g < 2:
        return order, starts, lens
    orig = lens.copy()
    for i in range(g):
        if orig[i] != 1 or (orig[(i - 1) % g] < 2 and orig[(i + 1) % g] < 2):
            continue
        me = order[starts[i]]
        for side in range(2):
            j = (i - 1) % g if side == 0 else (i + 1) % g
            if lens[j] < 2:
                continue
            nb = order[(starts[j] + lens[j] - 1) % v] if side == 0 else order[starts[j]]
            adjacent = (valid[me] - valid[nb]) % n
            if (adjacent == 1 or adjacent == n - 1) and math.hypot(
                px[nb] - px[me], py[nb] - py[me]
            ) <= orphan_gap_m:
                if side == 0:
                    lens[j] += 1
                else:
                    starts[j] = starts[i]
                    lens[j] += 1
                lens[i] = 0
                break
    return order, starts, lens


@njit(cache=KERNEL_CACHE, error_model="numpy")
def scan_segmented(
    ox: float,
    oy: float,
    heading: float,
    ch: float,
    sh: float,
    cos_a: np.ndarray,
    sin_a: np.ndarray,
    edges: np.ndarray,
    edge_owner: np.ndarray,
    normals: np.ndarray,
    uniforms: np.ndarray,
    noise: tuple[float, float, float, float, float],
    owner_none: int,
    segmenting: tuple[float, float, int, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One LiDAR scan cast and segmented in one call: the ray directions (the ray-angle table
    ``cos_a, sin_a`` (R,) rotated by ``(ch, sh)``, the cosine and sine of ``heading``, as
    ``sensors.lidar.cast_scan`` rotates it), :func:`cast_scan`, :func:`scan_returns`,
    :func:`scan_points` and :func:`segment_scan`, each on the previous one's result.

    ``noise``: (noise floor m, noise fraction, dropout, min range m, max range m); ``segmenting``:
    (gap m, gap factor, max missing rays, orphan gap m). Returns (ranges, owner, valid, points (V, 2),
    order, starts, lens); ``edges`` may be empty (no hit anywhere).
    """
    n = cos_a.shape[0]
    cosd, sind = np.empty(n), np.empty(n)
    for k in range(n):
        cosd[k] = cos_a[k] * ch - sin_a[k] * sh
        sind[k] = sin_a[k] * ch + cos_a[k] * sh
    r, idx = cast_scan(ox, oy, heading, cosd, sind, edges, noise[4], 3)
    ranges, owner = scan_returns(
        r, idx, edge_owner, normals, uniforms, noise[0], noise[1], noise[2], noise[3], noise[4], owner_none
    )
    valid, px, py = scan_points(ranges, cos_a, sin_a)
    pts = np.empty((valid.shape[0], 2))
    pts[:, 0] = px
    pts[:, 1] = py
    if valid.shape[0] == 0:
        empty = np.zeros(0, dtype=np.int64)
        return ranges, owner, valid, pts, empty, empty, empty
    order, starts, lens = segment_scan(
        ranges, valid, px, py, segmenting[0], segmenting[1], segmenting[2], segmenting[3]
    )
    return ranges, owner, valid, pts, order, starts, lens


# ---- vehicle candidates among LiDAR clusters (sensors.association.candidates) ------------------------


@njit(cache=KERNEL_CACHE, error_model="numpy")
def fit_rectangle(
    p: np.ndarray,
    length_m: float,
    width_m: float,
    tol: float,
    spacing_m: float,
    ra: np.ndarray,
    rr: np.ndarray,
) -> tuple[float, float, float, float, float]:
    """:func:`fit_box` for any K >= 1 points: one point gives a centre pushed back along its ray by half
    the mean half-dimension, heading along the ray, ambiguity inf."""
    if p.shape[0] == 1:
        half = 0.5 * (length_m + width_m) * 0.5
        r = math.hypot(p[0, 0], p[0, 1])
        return (
            p[0, 0] * (1.0 + half / r),
            p[0, 1] * (1.0 + half / r),
            math.atan2(p[0, 1], p[0, 0]) % math.pi,
            0.0,
            np.inf,
        )
    return fit_box(p, length_m, width_m, tol, spacing_m, ra, rr)


@njit(cache=KERNEL_CACHE, error_model="numpy")
def candidates(
    px: np.ndarray,
    py: np.ndarray,
    rays: np.ndarray,
    order: np.ndarray,
    starts: np.ndarray,
    lens: np.ndarray,
    min_points: int,
    ranges: np.ndarray,
    angles: np.ndarray,
    pose: tuple[float, float, float],
    mount: tuple[float, float, float],
    dets: np.ndarray,
    gate: tuple[float, float, float],
    max_extent_m: float,
    background: np.ndarray,
    background_gap: tuple[float, float, float],
    box: tuple[float, float, float, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fitted vehicle candidates among the groups of a segmented scan; see ``association.candidates``.

    Group g is ``order[(starts[g] + k) % V]`` (k < lens[g]) into ``px, py, rays`` (LiDAR-frame points and
    their ray indices); groups under ``min_points`` are skipped. ``ranges, angles``: the scan (R,), for
    the neighbour rays; ``pose``: LiDAR (x, y, heading) in the world; ``mount``: LiDAR (forward, lateral,
    yaw) on the ego. ``dets``: (D, 2) camera detections (d_m, theta_rad); D = 0 gates nothing. ``gate``:
    (gate_distance_m, gate_distance_frac, gate_bearing_rad), widened by the box diagonal.
    ``background``: (B, 2, 2) world outlines; ``background_gap``: (gap_m, range-noise fraction, range-
    noise floor; both 0 without noise). ``box``: (length, width, fit tolerance, angular resolution).

    Returns ``(group, centre_ego (M, 2), d_theta (M, 2), ambiguity (M,))`` of the M candidates in group
    order: the fitted box centre in the ego body frame and its eq. (7) range and bearing.
    """
    length_m, width_m, tol, res = box
    gate_d, gate_frac, gate_b = gate
    gap_m, noise_frac, noise_floor = background_gap
    fwd, lat, yaw = mount
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    ch, sh = math.cos(pose[2]), math.sin(pose[2])
    diag = math.hypot(length_m, width_m)
    n, v, g_count = ranges.shape[0], px.shape[0], starts.shape[0]
    out_g = np.empty(g_count, dtype=np.int64)
    out_c = np.empty((g_count, 2))
    out_dt = np.empty((g_count, 2))
    out_a = np.empty(g_count)
    m_out = 0
    for g in range(g_count):
        k_pts = lens[g]
        if k_pts < min_points or k_pts == 0:
            continue
        if dets.shape[0] > 0:  # gated on the group's first point, before its points are gathered
            first = order[starts[g] % v]
            p0x, p0y = px[first], py[first]
            bx0, by0 = fwd + cyaw * p0x - syaw * p0y, lat + syaw * p0x + cyaw * p0y
            d0, t0 = math.hypot(bx0, by0), math.atan2(-by0, bx0)
            near = False
            for q in range(dets.shape[0]):
                dt = math.pi - (math.pi - (t0 - dets[q, 1])) % (2.0 * math.pi)
                ok_d = abs(d0 - dets[q, 0]) <= gate_d + gate_frac * d0 + diag
                if ok_d and abs(dt) <= gate_b + math.atan2(diag, max(d0, 1e-6)):
                    near = True
                    break
            if not near:
                continue
        idx = np.empty(k_pts, dtype=np.int64)
        for k in range(k_pts):
            idx[k] = order[(starts[g] + k) % v]
        p = np.empty((k_pts, 2))
        for k in range(k_pts):
            p[k, 0], p[k, 1] = px[idx[k]], py[idx[k]]
        ext = 0.0
        for k in range(k_pts):  # the extent only decides whether it exceeds the limit: stop once it does
            ext = max(ext, math.hypot(p[k, 0] - p[0, 0], p[k, 1] - p[0, 1]))
            ext = max(ext, math.hypot(p[k, 0] - p[k_pts - 1, 0], p[k, 1] - p[k_pts - 1, 1]))
            if ext > max_extent_m:
                break
        if ext > max_extent_m:
            continue
        r_mean = 0.0
        for k in range(k_pts):
            r_mean += math.hypot(p[k, 0], p[k, 1])
        r_mean /= k_pts
        if background.shape[0] > 0:
            gap = gap_m + 3.0 * math.hypot(noise_frac * r_mean, noise_floor)
            world = np.empty((k_pts, 2))
            for k in range(k_pts):
                world[k, 0] = pose[0] + ch * p[k, 0] - sh * p[k, 1]
                world[k, 1] = pose[1] + sh * p[k, 0] + ch * p[k, 1]
            dist = points_to_segments(world, background)
            on_outline = 0
            for k in range(k_pts):
                if dist[k] <= gap:
                    on_outline += 1
            if 2 * on_outline > k_pts:
                continue
        ra, rr = np.empty(2), np.empty(2)
        for side in range(2):
            ray = (rays[idx[0]] - 1) % n if side == 0 else (rays[idx[k_pts - 1]] + 1) % n
            ra[side] = angles[ray]
            rr[side] = ranges[ray] if math.isfinite(ranges[ray]) else np.inf
        cx, cy, _, _, amb = fit_rectangle(p, length_m, width_m, tol, r_mean * res, ra, rr)
        bx, by = fwd + cyaw * cx - syaw * cy, lat + syaw * cx + cyaw * cy
        out_g[m_out] = g
        out_c[m_out, 0], out_c[m_out, 1] = bx, by
        out_dt[m_out, 0], out_dt[m_out, 1] = math.hypot(bx, by), math.atan2(-by, bx)
        out_a[m_out] = amb
        m_out += 1
    return out_g[:m_out].copy(), out_c[:m_out].copy(), out_dt[:m_out].copy(), out_a[:m_out].copy()


@njit(cache=KERNEL_CACHE, error_model="numpy")
def _ray_hit(ox: float, oy: float, dx: float, dy: float, e: np.ndarray) -> float:
    """Distance along the ray (origin, unit direction) to segment ``e`` (2, 2); inf when it misses."""
    ax, ay = e[0, 0] - ox, e[0, 1] - oy
    fx, fy = e[1, 0] - e[0, 0], e[1, 1] - e[0, 1]
    den = dx * fy - dy * fx
    if den == 0.0:
        return np.inf
    t = (ax * fy - ay * fx) / den
    u = (ax * dy - ay * dx) / den
    return t if t >= 0.0 and 0.0 <= u <= 1.0 else np.inf


@njit(cache=KERNEL_CACHE, error_model="numpy")
def fisheye_bbox(
    pts: np.ndarray, fx: float, fy: float, cx: float, cy: float, k: np.ndarray
) -> tuple[float, float, float, float]:
    """Pixel bounding box (u_min, v_min, u_max, v_max) of camera-frame points (M, 3), all in front,
    through OpenCV's fisheye model (``cv2.fisheye.projectPoints`` with no skew, operation by
    operation: theta = atan(r), theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8), the normalised
    point scaled by theta_d / r). See ``sensors.camera.project_box``."""
    u0, v0, u1, v1 = np.inf, np.inf, -np.inf, -np.inf
    for i in range(pts.shape[0]):
        a, b = pts[i, 0] / pts[i, 2], pts[i, 1] / pts[i, 2]
        r = math.sqrt(a * a + b * b)
        theta = math.atan(r)
        t2 = theta * theta
        t4 = t2 * t2
        theta_d = theta * (1.0 + k[0] * t2 + k[1] * t4 + k[2] * t4 * t2 + k[3] * t4 * t4)
        scale = theta_d / r if r > 1e-8 else 1.0
        u = fx * (a * scale) + cx
        v = fy * (b * scale) + cy
        u0, v0, u1, v1 = min(u0, u), min(v0, v), max(u1, u), max(v1, v)
    return u0, v0, u1, v1


@njit(cache=KERNEL_CACHE, error_model="numpy")
def fisheye_column(
    u: float,
    v_top: float,
    v_bottom: float,
    v_mid: float,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    k: np.ndarray,
) -> tuple[float, float, float]:
    """:func:`fisheye_undistort` of the three pixels eqs. (2)-(3) read off a box, (u, v_top),
    (u, v_bottom) and (u, v_mid): returns (undistorted top v, bottom v, middle u). See
    ``sensors.camera.bbox_features``."""
    uv = np.empty((3, 2))
    uv[0, 0], uv[0, 1] = u, v_top
    uv[1, 0], uv[1, 1] = u, v_bottom
    uv[2, 0], uv[2, 1] = u, v_mid
    out = fisheye_undistort(uv, fx, fy, cx, cy, k)
    return out[0, 1], out[1, 1], out[2, 0]


@njit(cache=KERNEL_CACHE, error_model="numpy")
def fisheye_view(
    cam: tuple[float, float, float],
    ego: tuple[float, float, float],
    mount: tuple[float, float, float, float],
    footprint: np.ndarray,
    box: np.ndarray,
    sampling: tuple[int, float, float, float, float],
    edges: np.ndarray,
    n_building_edges: int,
    lens: tuple[float, float, float, float, float, float],
    k: np.ndarray,
    edge_samples: int,
) -> tuple[int, int, int, int, int, float, float, float, float]:
    """A fisheye camera's view of one target in one call: :func:`visible_counts` of the ``footprint``
    (4, 2) from the camera pose ``cam`` (x, y, heading), then, when some sample point is seen, the
    clipped pixel box of ``box`` (8, 3) (:func:`box_in_camera` from the ``ego`` pose and ``mount``
    (forward, lateral, yaw, height), :func:`fisheye_bbox`, clipped to the image as
    ``sensors.camera.project_box`` clips it). ``sampling``: (samples per face, half left, half right,
    max range m, near m); ``lens``: (fx, fy, cx, cy, width px, height px).

    Returns the five counts then the box (x1, y1, x2, y2), NaNs where there is none (nothing seen,
    nothing in front of the camera, or outside the image)."""
    total, in_range, in_view, past_b, seen = visible_counts(
        cam[0],
        cam[1],
        cam[2],
        footprint,
        sampling[0],
        sampling[1],
        sampling[2],
        sampling[3],
        sampling[4],
        edges,
        n_building_edges,
    )
    nan = np.nan
    if total == 0 or seen == 0:
        return total, in_range, in_view, past_b, seen, nan, nan, nan, nan
    pts = box_in_camera(
        ego[0], ego[1], ego[2], mount[0], mount[1], mount[2], mount[3], box, sampling[4], edge_samples
    )
    if pts.shape[0] == 0:
        return total, in_range, in_view, past_b, seen, nan, nan, nan, nan
    x1, y1, x2, y2 = fisheye_bbox(pts, lens[0], lens[1], lens[2], lens[3], k)
    x1 = 0.0 if x1 < 0.0 else x1
    x2 = lens[4] if lens[4] < x2 else x2
    y1 = 0.0 if y1 < 0.0 else y1
    y2 = lens[5] if lens[5] < y2 else y2
    if x2 <= x1 or y2 <= y1:
        return total, in_range, in_view, past_b, seen, nan, nan, nan, nan
    return total, in_range, in_view, past_b, seen, x1, y1, x2, y2


@njit(cache=KERNEL_CACHE, error_model="numpy")
def fisheye_undistort(
    uv: np.ndarray, fx: float, fy: float, cx: float, cy: float, k: np.ndarray
) -> np.ndarray:
    """Fisheye pixels (M, 2) to the ideal pinhole pixels of the same K (M, 2): the inverse of
    :func:`fisheye_bbox`'s projection, as ``cv2.fisheye.undistortPoints(..., P=K)``: theta solved from
    theta_d by Newton's method (exact at once for the ideal equidistant lens, k = 0), then the point
    moved out to radius tan(theta). See ``sensors.camera.undistort_pixels``."""
    out = np.empty_like(uv)
    for i in range(uv.shape[0]):
        xd, yd = (uv[i, 0] - cx) / fx, (uv[i, 1] - cy) / fy
        theta_d = math.sqrt(xd * xd + yd * yd)
        theta = theta_d
        for _ in range(20):
            t2 = theta * theta
            t4 = t2 * t2
            f = theta * (1.0 + k[0] * t2 + k[1] * t4 + k[2] * t4 * t2 + k[3] * t4 * t4) - theta_d
            df = 1.0 + 3.0 * k[0] * t2 + 5.0 * k[1] * t4 + 7.0 * k[2] * t4 * t2 + 9.0 * k[3] * t4 * t4
            step = f / df
            theta -= step
            if abs(step) < 1e-15:
                break
        scale = math.tan(theta) / theta_d if theta_d > 1e-12 else 1.0
        out[i, 0] = fx * (xd * scale) + cx
        out[i, 1] = fy * (yd * scale) + cy
    return out


@njit(cache=KERNEL_CACHE, error_model="numpy")
def lidar_status_code(
    ex: float,
    ey: float,
    eh: float,
    forward_m: float,
    lateral_m: float,
    yaw_rad: float,
    corners: np.ndarray,
    edges: np.ndarray,
    owner: np.ndarray,
    target: int,
    owner_building: int,
    n_rays: int,
    min_range_m: float,
    max_range_m: float,
    min_points: int,
) -> int:
    """``sensors.lidar.target_status`` in one call, as an index into ``core.tables.LIDAR_STATUSES``
    (0 detected, 1 out_of_range, 2 occluded_building, 3 occluded_vehicle, 4 too_few_points).

    The scanner's pose comes from the ego pose and mount; a target whose outline (4, 2) lies beyond
    range is out_of_range. Otherwise the noise-free rays of the uniform scan (ray k at
    ``heading + k 2 pi / n_rays``) that point into the target's angular sector are cast: a candidate
    hits the target within [min_range_m, max_range_m], and is blocked when an occluder edge (E, 2, 2,
    ``owner`` (E,): ``owner_building`` or a vehicle index; the target's own ``target`` edges are
    skipped) lies nearer. The status is the first reason that leaves fewer than ``min_points`` rays."""
    c, s = math.cos(eh), math.sin(eh)
    lx, ly, lh = ex + c * forward_m - s * lateral_m, ey + s * forward_m + c * lateral_m, eh + yaw_rad
    near = np.inf  # distance from the scanner to the target's outline
    for i in range(4):
        ax, ay = corners[i, 0], corners[i, 1]
        fx, fy = corners[(i + 1) % 4, 0] - ax, corners[(i + 1) % 4, 1] - ay
        t = ((lx - ax) * fx + (ly - ay) * fy) / (fx * fx + fy * fy)
        t = min(max(t, 0.0), 1.0)
        near = min(near, math.hypot(ax + t * fx - lx, ay + t * fy - ly))
    if near > max_range_m:
        return 1
    mx = 0.25 * (corners[0, 0] + corners[1, 0] + corners[2, 0] + corners[3, 0])
    my = 0.25 * (corners[0, 1] + corners[1, 1] + corners[2, 1] + corners[3, 1])
    mid = math.atan2(my - ly, mx - lx)
    lo, hi = np.inf, -np.inf
    for i in range(4):
        a = math.atan2(corners[i, 1] - ly, corners[i, 0] - lx) - mid
        a = math.atan2(math.sin(a), math.cos(a))
        lo, hi = min(lo, a), max(hi, a)
    res = 2.0 * math.pi / n_rays
    seg = np.empty((2, 2))
    n_cand, n_b, n_v = 0, 0, 0
    for k in range(math.ceil((mid + lo - lh) / res), math.floor((mid + hi - lh) / res) + 1):
        ang = lh + k * res
        dx, dy = math.cos(ang), math.sin(ang)
        tt = np.inf
        for i in range(4):
            seg[0, 0], seg[0, 1] = corners[i, 0], corners[i, 1]
            seg[1, 0], seg[1, 1] = corners[(i + 1) % 4, 0], corners[(i + 1) % 4, 1]
            tt = min(tt, _ray_hit(lx, ly, dx, dy, seg))
        if not (min_range_m <= tt <= max_range_m):
            continue
        n_cand += 1
        by_building, by_vehicle = False, False
        for e in range(edges.shape[0]):
            if owner[e] == target or _ray_hit(lx, ly, dx, dy, edges[e]) >= tt:
                continue
            if owner[e] == owner_building:
                by_building = True
                break
            by_vehicle = True
        if by_building:
            n_b += 1
        elif by_vehicle:
            n_v += 1
    if n_cand == 0:
        return 4
    if n_cand - n_b - n_v >= min_points:
        return 0
    if n_b > 0 and n_cand - n_b < min_points:
        return 2
    if n_v > 0 and n_cand - n_b - n_v < min_points:
        return 3
    return 4
