"""One ego's LiDAR side of a pipeline frame in one compiled call (:func:`lidar_chain`): occluders,
scan, segmentation, vehicle candidates near the detections, their association and every target's
``lidar_status``.

It composes the kernels the separate functions call (:func:`sensors.kernels.occluder_edges`,
:func:`~sensors.kernels.scan_segmented`, :func:`~sensors.kernels.candidates`,
:func:`~sensors.kernels.lidar_status_code`) with the same arguments, and does the single-detection
association of :func:`sensors.association.associate` and the pipeline's fit acceptance with the same
arithmetic, so the results are those of the Python chain bit for bit (the sensor rows are compared
before and after); it exists because the calls' own overhead (tuples, small arrays, objects per
cluster) cost more than their work. :class:`LidarChain` packs one pipeline's constants once.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from sightline.core.kernel_cache import KERNEL_CACHE
from sightline.sensors import kernels
from sightline.sensors.config import SensorsConfig
from sightline.sensors.geometry import FloatArray
from sightline.sensors.lidar import OWNER_BUILDING, OWNER_NONE, ray_angles, ray_trig

_IntArray = NDArray[np.int64]

# indices into the packed settings (LidarChain.settings)
_FWD, _LAT, _YAW = 0, 1, 2
_NOISE_FLOOR, _NOISE_FRAC, _DROPOUT, _MIN_R, _MAX_R = 3, 4, 5, 6, 7
_GAP, _GAP_FACTOR, _MAX_MISSING, _ORPHAN_GAP = 8, 9, 10, 11
_MIN_CLUSTER, _GATE_D, _GATE_FRAC, _GATE_B, _MAX_EXTENT = 12, 13, 14, 15, 16
_BG_GAP, _BG_NOISE_FRAC, _BG_NOISE_FLOOR, _TOL, _RES = 17, 18, 19, 20, 21
_MIN_FIT, _NOISY, _MAX_AMBIGUITY, _N_RAYS = 22, 23, 24, 25
_N_SETTINGS = 26


LidarMatches = tuple[_IntArray, _IntArray, FloatArray]
""":func:`lidar_chain`'s result for one ego: ``(status, match, candidates)``.

``status`` (N,): the ``lidar_status`` index (:data:`core.tables.LIDAR_STATUSES`) of every vehicle of
the snapshot (the ego's own entry is meaningless); ``match`` (D,): the accepted candidate of each
detection, -1 for none, all -2 when D > 1 and there are candidates (the joint assignment is then the
caller's, :func:`sensors.association.associate_arrays`); ``candidates`` (M, 6), one row per candidate:
its cluster's point count, the fitted centre b_x, b_y in the ego body frame (m), its range (m) and
bearing (rad), and the fit's centre ambiguity (m)."""

CAND_POINTS, CAND_BX, CAND_BY, CAND_D, CAND_THETA, CAND_AMBIGUITY = range(6)
"""Columns of the candidates of :data:`LidarMatches`."""


class LidarChain:
    """:func:`lidar_chain` with one pipeline's sensor settings packed once into a float64 array (a
    numba call pays per tuple argument, not per array element)."""

    def __init__(self, sensors: SensorsConfig) -> None:
        lid, a, noise = sensors.lidar, sensors.association, sensors.noise
        s = np.zeros(_N_SETTINGS)
        s[[_FWD, _LAT, _YAW]] = lid.forward_m, lid.lateral_m, lid.yaw_rad
        s[[_NOISE_FLOOR, _NOISE_FRAC, _DROPOUT]] = lid.range_noise_floor_m, lid.range_noise_frac, lid.dropout
        s[[_MIN_R, _MAX_R]] = lid.min_range_m, lid.max_range_m
        s[[_GAP, _GAP_FACTOR, _MAX_MISSING, _ORPHAN_GAP]] = (
            lid.cluster_gap_m,
            lid.cluster_gap_factor,
            lid.max_missing_rays,
            lid.orphan_gap_m,
        )
        s[_MIN_CLUSTER] = lid.min_cluster_points
        s[[_GATE_D, _GATE_FRAC, _GATE_B]] = a.gate_distance_m, a.gate_distance_frac, a.gate_bearing_rad
        s[_MAX_EXTENT] = a.max_cluster_extent_m
        s[_BG_GAP] = a.background_gap_m
        s[_BG_NOISE_FRAC] = lid.range_noise_frac if noise else 0.0
        s[_BG_NOISE_FLOOR] = lid.range_noise_floor_m if noise else 0.0
        s[_TOL] = a.line_tolerance_m if noise else 1e-3
        s[_RES] = lid.angular_resolution_rad
        s[[_MIN_FIT, _NOISY, _MAX_AMBIGUITY]] = a.min_fit_points, float(noise), a.max_centre_ambiguity_m
        s[_N_RAYS] = lid.n_rays
        s.setflags(write=False)
        self.settings = s
        self._angles = ray_angles(lid)
        self._cos_a, self._sin_a = ray_trig(lid.n_rays)

    def __call__(
        self,
        ego: int,
        n_targets: int,
        ego_pose: tuple[float, float, float],
        building: FloatArray,
        corners: FloatArray,
        near: FloatArray,
        normals: FloatArray,
        uniforms: FloatArray,
        fit_length_m: float,
        fit_width_m: float,
    ) -> LidarMatches:
        """The LiDAR side of vehicle ``ego`` at ``ego_pose`` (x_m, y_m, heading_rad), with the statuses of
        the first ``n_targets`` vehicles (every vehicle occludes): ``building`` (B, 2,
        2) the building edges near it, ``corners`` (N, 4, 2) every vehicle's footprint, ``near`` (D, 2)
        the detections (d_m, theta_rad) to look for (D = 0: no scan is cast), ``normals, uniforms`` the
        scan's noise draws (empty without noise), ``fit_length_m, fit_width_m`` the box fit's size."""
        ex, ey, eh = ego_pose
        return lidar_chain(
            ego, n_targets, ex, ey, eh, building, corners, near, normals, uniforms,
            self._cos_a, self._sin_a, self._angles, self.settings, fit_length_m, fit_width_m,
        )  # fmt: skip


@njit(cache=KERNEL_CACHE, error_model="numpy")
def lidar_chain(
    ego: int,
    n_targets: int,
    ex: float,
    ey: float,
    eh: float,
    building: np.ndarray,
    corners: np.ndarray,
    near: np.ndarray,
    normals: np.ndarray,
    uniforms: np.ndarray,
    cos_a: np.ndarray,
    sin_a: np.ndarray,
    angles: np.ndarray,
    s: np.ndarray,
    fit_length_m: float,
    fit_width_m: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """See :meth:`LidarChain.__call__`; ``s``: the packed settings, ``cos_a, sin_a, angles`` (R,) the
    scan's ray table. Returns :data:`LidarMatches`."""
    edges, owner = kernels.occluder_edges(building, corners, ego, OWNER_BUILDING)
    n = n_targets
    status = np.zeros(n, dtype=np.int64)
    fwd, lat, yaw = s[_FWD], s[_LAT], s[_YAW]
    n_rays, min_fit = int(s[_N_RAYS]), int(s[_MIN_FIT])
    for j in range(n):
        if j != ego:
            status[j] = kernels.lidar_status_code(
                ex, ey, eh, fwd, lat, yaw, corners[j], edges, owner, j, OWNER_BUILDING,
                n_rays, s[_MIN_R], s[_MAX_R], min_fit,
            )  # fmt: skip
    n_near = near.shape[0]
    match = np.full(n_near, -1, dtype=np.int64)
    if n_near == 0:
        return status, match, np.zeros((0, 6))
    # the scanner's pose (sensors.lidar.lidar_pose, sensors.geometry.mount_pose_world)
    c, sn = math.cos(eh), math.sin(eh)
    lx, ly = ex + c * fwd - sn * lat, ey + sn * fwd + c * lat
    lh = math.pi - (math.pi - (eh + yaw)) % (2.0 * math.pi)
    ranges, _, valid, pts, order, starts, lens = kernels.scan_segmented(
        lx, ly, lh, math.cos(lh), math.sin(lh), cos_a, sin_a, edges, owner, normals, uniforms,
        (s[_NOISE_FLOOR], s[_NOISE_FRAC], s[_DROPOUT], s[_MIN_R], s[_MAX_R]),
        OWNER_NONE,
        (s[_GAP], s[_GAP_FACTOR], int(s[_MAX_MISSING]), s[_ORPHAN_GAP]),
    )  # fmt: skip
    if starts.shape[0] == 0:
        return status, match, np.zeros((0, 6))
    g, centre, d_theta, amb = kernels.candidates(
        np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), valid, order, starts, lens,
        int(s[_MIN_CLUSTER]), ranges, angles, (lx, ly, lh), (fwd, lat, yaw), near,
        (s[_GATE_D], s[_GATE_FRAC], s[_GATE_B]), s[_MAX_EXTENT], building,
        (s[_BG_GAP], s[_BG_NOISE_FRAC], s[_BG_NOISE_FLOOR]),
        (fit_length_m, fit_width_m, s[_TOL], s[_RES]),
    )  # fmt: skip
    m_count = g.shape[0]
    out = np.empty((m_count, 6))
    for m in range(m_count):
        out[m, 0] = lens[g[m]]
        out[m, 1], out[m, 2] = centre[m, 0], centre[m, 1]
        out[m, 3], out[m, 4] = d_theta[m, 0], d_theta[m, 1]
        out[m, 5] = amb[m]
    if m_count == 0:
        return status, match, out
    if n_near > 1:
        match[:] = -2
        return status, match, out
    # one detection: the cheapest gated candidate (sensors.association.associate), then acceptance
    gate_b = s[_GATE_B]
    d, t = near[0, 0], near[0, 1]
    best, best_cost = -1, np.inf
    for m in range(m_count):
        cd, ct = d_theta[m, 0], d_theta[m, 1]
        gate_m = s[_GATE_D] + s[_GATE_FRAC] * cd
        err_d = abs(d - cd)
        err_t = abs(math.pi - (math.pi - (t - ct)) % (2.0 * math.pi))
        if err_d <= gate_m and err_t <= gate_b:
            cost = (err_d / gate_m) ** 2 + (err_t / gate_b) ** 2
            if cost < best_cost:
                best, best_cost = m, cost
    if best >= 0 and accepted(lens[g[best]], amb[best], s):
        match[0] = best
    return status, match, out


@njit(cache=KERNEL_CACHE)
def accepted(points: int, ambiguity_m: float, s: np.ndarray) -> bool:
    """Whether a matched candidate's fit is trustworthy (``SensorPipeline._accept``): enough points and,
    with noise off, a small enough centre ambiguity."""
    if points < int(s[_MIN_FIT]):
        return False
    return s[_NOISY] != 0.0 or ambiguity_m <= s[_MAX_AMBIGUITY]
