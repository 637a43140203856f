"""Compiled inner loop of the scenario sampler's encounter prediction (numba; cached where
:mod:`core.kernel_cache` finds a folder).

:func:`predict_rows` is the loop form of the array computation in ``tests/oracles.py``
(:func:`tests.oracles.predict_within_arrays`): for every candidate row it walks the steps once, locates
both body centres on their paths (:meth:`cosim.paths.LanePath.locate_xy`, then the chord heading of
:func:`cosim.scenario._centres`), takes the separating-axis separation of the two boxes and keeps the
two running minima the sampler needs, stopping each row at its own end. The arithmetic follows the
array form operation by operation (no fast-math, the same libm calls), so the results are the same
doubles; the test compares them bit for bit. As numpy calls on (candidates x steps) arrays the same
work took about a quarter of a ``simulate`` run.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from sightline.core.kernel_cache import KERNEL_CACHE
from sightline.cosim.paths import ArcGridArrays

FloatArray = NDArray[np.float64]


@njit(cache=KERNEL_CACHE, error_model="numpy", inline="always")
def _centre(
    s_arr: FloatArray,
    table: NDArray[np.intp],
    inv_cell: float,
    last: int,
    ds: FloatArray,
    nonzero: NDArray[np.bool_],
    x0: FloatArray,
    y0: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
    length_m: float,
    exact: bool,
    s_m: float,
    car_m: float,
) -> tuple[float, float, float, float]:
    """(x, y, cos h, sin h) of the body centre of a car of length ``car_m`` whose front is at arc
    position ``s_m``: front and rear bumper located as ``_ArcGrid.interval`` + ``_ArcGrid.xy`` give
    them (the path's arc grid, :attr:`cosim.paths.LanePath.arc_grid`), heading along the chord."""
    xf = yf = xr = yr = 0.0
    for k in range(2):
        s = min(max(s_m if k == 0 else s_m - car_m, 0.0), length_m)
        if exact:
            t = table[min(int(s * inv_cell), len(table) - 1)]
            i = t + (1 if s_arr[t + 1] <= s else 0) - (1 if s_arr[t] > s else 0)
        else:
            i = np.searchsorted(s_arr, s, side="right") - 1
        i = min(max(i, 0), last)
        w = (s - s_arr[i]) / ds[i] if nonzero[i] else 0.0
        x, y = x0[i] + w * dx[i], y0[i] + w * dy[i]
        if k == 0:
            xf, yf = x, y
        else:
            xr, yr = x, y
    h = math.atan2(yf - yr, xf - xr)
    c, s = math.cos(h), math.sin(h)
    return xf - 0.5 * car_m * c, yf - 0.5 * car_m * s, c, s


@njit(cache=KERNEL_CACHE, error_model="numpy")
def predict_rows(
    sa: FloatArray,
    sb: FloatArray,
    ends: FloatArray,
    need_end: bool,
    bound: tuple[NDArray[np.float32], bool, float, np.float32],
    grid_a: ArcGridArrays,
    grid_b: ArcGridArrays,
    car: tuple[float, float, float],
) -> tuple[bool, FloatArray, FloatArray, NDArray[np.int64]]:
    """Predicted encounter of front trajectories ``sa`` (Ra, N) on path a and ``sb`` (Rb, N) on path b,
    Ra and Rb in {1, C}: ``(ok, gap_m, robust_gap_m, t_index)``, each (C,).

    ``ends``: (path a length, path b length, end margin, zone end on a, zone end on b, near zone
    start and end on a) in metres. ``bound``: the paths' front-distance table (indexed
    ``[cell on pair.a, cell on pair.b]``), whether a is ``pair.a``, the inverse cell size, and the
    reach beyond which a pair of fronts is pruned (``inf`` for none). ``car``: (length, width,
    diagonal) in metres.

    Per row: ``ended`` = both rear ends past their zone ends, or a front past its path end. Unless
    every row ends within the N steps, ``ok`` is False when ``need_end``; otherwise the steps up to
    the last row's first end (all N if some row never ends) are the horizon. A step counts only if
    some row of ``sa`` has its box in a's near zone there. The separation is ``inf`` where pruned or
    not counted. ``gap_m``/``t_index``: the smallest separation (first step of it) up to the first
    contact or end; ``robust_gap_m``: the same up to the first contact away from the path ends or
    the first step a front is within the margin of its path end.
    """
    len_a, len_b, margin, last_a, last_b, near_lo, near_hi = (
        ends[0],
        ends[1],
        ends[2],
        ends[3],
        ends[4],
        ends[5],
        ends[6],
    )
    table, in_order, inv_cell, reach = bound
    car_m, width_m, diag_m = car
    sA, tA, iA, lA, dsA, nzA, xA, yA, dxA, dyA, LA, eA = grid_a
    sB, tB, iB, lB, dsB, nzB, xB, yB, dxB, dyB, LB, eB = grid_b
    rows = max(sa.shape[0], sb.shape[0])
    n_steps = sa.shape[1]
    one_a, one_b = sa.shape[0] == 1, sb.shape[0] == 1
    gap = np.full(rows, np.inf)
    robust = np.full(rows, np.inf)
    t_index = np.zeros(rows, dtype=np.int64)
    leave_a, leave_b = len_a - margin, len_b - margin
    clear_a, clear_b = last_a - 1e-6, last_b - 1e-6
    # the horizon: every row's first end
    all_end = True
    horizon = 0
    for r in range(rows):
        ra = 0 if one_a else r
        rb = 0 if one_b else r
        first = -1
        for n in range(n_steps):
            a, b = sa[ra, n], sb[rb, n]
            if (a - car_m > clear_a and b - car_m > clear_b) or a >= len_a or b >= len_b:
                first = n
                break
        if first < 0:
            all_end = False
        elif first + 1 > horizon:
            horizon = first + 1
    if need_end and not all_end:
        return False, gap, robust, t_index
    if not all_end:
        horizon = n_steps
    counted = np.zeros(horizon, dtype=np.bool_)
    for n in range(horizon):
        for r in range(sa.shape[0]):
            if sa[r, n] >= near_lo and sa[r, n] - car_m <= near_hi:
                counted[n] = True
                break
    n_a, n_b = table.shape
    half_l, half_w = 0.5 * car_m, 0.5 * width_m
    cache_a = np.empty((horizon, 4))
    cache_b = np.empty((horizon, 4))
    done_a = np.zeros(horizon, dtype=np.bool_)
    done_b = np.zeros(horizon, dtype=np.bool_)
    for r in range(rows):
        ra = 0 if one_a else r
        rb = 0 if one_b else r
        best_robust, best, best_n = np.inf, np.inf, 0
        stopped_robust = stopped = False
        for n in range(horizon):
            a, b = sa[ra, n], sb[rb, n]
            sep = np.inf
            if counted[n]:
                if in_order:
                    i = min(int(min(max(a, 0.0), len_a) * inv_cell), n_a - 1)
                    j = min(int(min(max(b, 0.0), len_b) * inv_cell), n_b - 1)
                else:
                    i = min(int(min(max(b, 0.0), len_b) * inv_cell), n_a - 1)
                    j = min(int(min(max(a, 0.0), len_a) * inv_cell), n_b - 1)
                if table[i, j] <= reach:
                    # a and b written out: a shared cached-centre helper made planning 30 % slower
                    if one_a and done_a[n]:
                        x0, y0, c0, s0 = cache_a[n, 0], cache_a[n, 1], cache_a[n, 2], cache_a[n, 3]
                    else:
                        x0, y0, c0, s0 = _centre(sA, tA, iA, lA, dsA, nzA, xA, yA, dxA, dyA, LA, eA, a, car_m)
                        if one_a:
                            cache_a[n, 0], cache_a[n, 1], cache_a[n, 2], cache_a[n, 3] = x0, y0, c0, s0
                            done_a[n] = True
                    if one_b and done_b[n]:
                        x1, y1, c1, s1 = cache_b[n, 0], cache_b[n, 1], cache_b[n, 2], cache_b[n, 3]
                    else:
                        x1, y1, c1, s1 = _centre(sB, tB, iB, lB, dsB, nzB, xB, yB, dxB, dyB, LB, eB, b, car_m)
                        if one_b:
                            cache_b[n, 0], cache_b[n, 1], cache_b[n, 2], cache_b[n, 3] = x1, y1, c1, s1
                            done_b[n] = True
                    ddx, ddy = x1 - x0, y1 - y0
                    centre = math.hypot(ddx, ddy)
                    sep = centre - diag_m
                    if centre < diag_m + 1.0:
                        na = c0 * c0 + s0 * s0
                        nb = c1 * c1 + s1 * s1
                        p = abs(c1 * c0 + s1 * s0)
                        q = abs(c1 * s0 - s1 * c0)
                        r1 = half_l * p + half_w * q
                        r2 = half_l * q + half_w * p
                        axis = abs(ddx * c0 + ddy * s0) - half_l * na - r1
                        axis = max(axis, abs(ddy * c0 - ddx * s0) - half_w * na - r2)
                        axis = max(axis, abs(ddx * c1 + ddy * s1) - r1 - half_l * nb)
                        axis = max(axis, abs(ddy * c1 - ddx * s1) - r2 - half_w * nb)
                        sep = max(axis, sep)
            both_clear = a - car_m > clear_a and b - car_m > clear_b
            if not stopped_robust:
                if sep < best_robust:
                    best_robust = sep
                leaving = a >= leave_a or b >= leave_b
                stopped_robust = (sep < 0.0 and not leaving) or both_clear or leaving
            if not stopped:
                if sep < best:
                    best, best_n = sep, n
                stopped = sep < 0.0 or both_clear or a >= len_a or b >= len_b
            if stopped and stopped_robust:
                break
        gap[r], robust[r], t_index[r] = best, best_robust, best_n
    return True, gap, robust, t_index
