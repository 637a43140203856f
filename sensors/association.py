"""Camera detection <-> LiDAR cluster association (section III-C) and cluster -> body-centre features.

Each LiDAR cluster narrow enough to be a vehicle is fitted with the known box
(:func:`sensors.kernels.fit_box`) and its centre moved from the LiDAR mount to the ego body frame, so
its (d, theta) are body centre to body centre like the ground truth. Camera detections (eq. 2-3 ranges
and bearings) are gated against those candidates and assigned optimally
(``scipy.optimize.linear_sum_assignment``) on the cost ``(delta_d / gate_d)^2 + (delta_theta /
gate_theta)^2``; pairs outside either gate are never matched.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from sightline.sensors import kernels
from sightline.sensors.config import AssociationConfig, LidarConfig
from sightline.sensors.geometry import FloatArray, wrap_angle, wrap_angle_f
from sightline.sensors.lidar import Cluster, Scan, Segmentation


@dataclass(frozen=True)
class Candidate:
    """A vehicle-sized LiDAR cluster with its fitted centre.

    Attributes:
        cluster: the cluster.
        centre_ego: (2,) fitted box centre in the ego body frame, metres.
        d_m, theta_rad: eq. (7) range and bearing of ``centre_ego`` from the ego body centre.
        ambiguity_m: the fit's centre ambiguity (:func:`sensors.kernels.fit_box`).
    """

    cluster: Cluster
    centre_ego: FloatArray
    d_m: float
    theta_rad: float
    ambiguity_m: float = 0.0


def candidates(
    scan: Scan,
    clusters: Sequence[Cluster],
    lidar: LidarConfig,
    cfg: AssociationConfig,
    length_m: float,
    width_m: float,
    noise: bool,
    near: Sequence[tuple[float, float]] | None = None,
    background: FloatArray | None = None,
) -> list[Candidate]:
    """Fit a ``length_m`` x ``width_m`` box to every cluster no wider than ``max_cluster_extent_m``.

    ``near``: camera detections (d_m, theta_rad); when given, only clusters whose first point could pass
    the gates of one of them (gates widened by the box diagonal) are fitted, which saves the fits of
    building fragments (the result of :func:`associate` is unchanged).
    ``background``: mapped static outlines, world segments (E, 2, 2) (the building footprints' edges);
    a cluster whose points mostly lie on them (see ``AssociationConfig.background_gap_m``) is a piece
    of building, not a vehicle candidate (a building corner seen through a gap fits a box corner).
    The per-cluster work runs compiled (:func:`sensors.kernels.candidates`).
    """
    if not clusters:
        return []
    sizes = np.array([len(c.rays) for c in clusters], dtype=np.int64)
    pts = np.concatenate([c.points for c in clusters])
    rays = np.concatenate([c.rays for c in clusters]).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    order = np.arange(len(rays), dtype=np.int64)
    groups = _PointGroups(pts, rays, order, starts, sizes, 1)
    found = _fit_groups(scan, groups, lidar, cfg, length_m, width_m, noise, near, background)
    return [Candidate(clusters[g], c, d, th, amb) for g, c, d, th, amb in found]


def scan_candidates(
    scan: Scan,
    seg: Segmentation,
    lidar: LidarConfig,
    cfg: AssociationConfig,
    length_m: float,
    width_m: float,
    noise: bool,
    near: Sequence[tuple[float, float]] | None = None,
    background: FloatArray | None = None,
) -> list[Candidate]:
    """:func:`candidates` of ``segment(scan, lidar)`` straight from its :class:`Segmentation`: only the
    clusters that become candidates are built."""
    groups = _PointGroups(seg.points, seg.valid, seg.order, seg.starts, seg.lens, lidar.min_cluster_points)
    found = _fit_groups(scan, groups, lidar, cfg, length_m, width_m, noise, near, background)
    return [Candidate(seg.cluster(scan, lidar, g), c, d, th, amb) for g, c, d, th, amb in found]


@dataclass(frozen=True, eq=False)
class _PointGroups:
    """A scan's points cut into groups, as :func:`sensors.kernels.candidates` takes them.

    ``pts`` (N, 2) points in the LiDAR frame, metres, and ``rays`` (N,) the scan ray of each; group
    ``g`` is the indices ``order[(starts[g] + k) % N]`` for ``k < lens[g]`` into them; groups of fewer
    than ``min_points`` points are skipped. A list of clusters (:func:`candidates`) and a
    :class:`Segmentation` (:func:`scan_candidates`) both give one.
    """

    pts: FloatArray
    rays: NDArray[np.int64]
    order: NDArray[np.int64]
    starts: NDArray[np.int64]
    lens: NDArray[np.int64]
    min_points: int


def _fit_groups(
    scan: Scan,
    groups: _PointGroups,
    lidar: LidarConfig,
    cfg: AssociationConfig,
    length_m: float,
    width_m: float,
    noise: bool,
    near: Sequence[tuple[float, float]] | None,
    background: FloatArray | None,
) -> list[tuple[int, FloatArray, float, float, float]]:
    """(group, centre_ego, d, theta, ambiguity) of each candidate among the groups (see kernels)."""
    if len(groups.starts) == 0:
        return []
    dets = np.asarray(near if near is not None else [], dtype=np.float64).reshape(-1, 2)
    if near is not None and len(dets) == 0:
        return []
    bg = np.ascontiguousarray(background if background is not None else _NO_SEGMENTS, dtype=np.float64)
    g, centre, dt, amb = kernels.candidates(
        np.ascontiguousarray(groups.pts[:, 0]),
        np.ascontiguousarray(groups.pts[:, 1]),
        groups.rays,
        groups.order,
        groups.starts,
        groups.lens,
        int(groups.min_points),
        scan.ranges_m,
        scan.angles_rad,
        scan.pose,
        (lidar.forward_m, lidar.lateral_m, lidar.yaw_rad),
        dets,
        (cfg.gate_distance_m, cfg.gate_distance_frac, cfg.gate_bearing_rad),
        cfg.max_cluster_extent_m,
        bg.reshape(-1, 2, 2),
        (
            cfg.background_gap_m,
            lidar.range_noise_frac if noise else 0.0,
            lidar.range_noise_floor_m if noise else 0.0,
        ),
        (
            float(length_m),
            float(width_m),
            cfg.line_tolerance_m if noise else 1e-3,
            lidar.angular_resolution_rad,
        ),
    )
    return [
        (int(g[m]), centre[m].copy(), float(dt[m, 0]), float(dt[m, 1]), float(amb[m])) for m in range(len(g))
    ]


_NO_SEGMENTS = np.zeros((0, 2, 2))


def associate(
    detections: Sequence[tuple[float, float]], cands: Sequence[Candidate], cfg: AssociationConfig
) -> list[int | None]:
    """Match camera detections ``(d_m, theta_rad)`` to candidates; returns one candidate index (or None)
    per detection. Optimal over all detections jointly, each candidate used at most once."""
    if not detections or not cands:
        return [None] * len(detections)
    if len(detections) == 1:  # one row: the assignment is the cheapest gated candidate
        d, t = detections[0]
        best, best_cost = None, math.inf
        for m, c in enumerate(cands):
            gate_m = cfg.gate_distance_m + cfg.gate_distance_frac * c.d_m
            err_d, err_t = abs(d - c.d_m), abs(wrap_angle_f(t - c.theta_rad))
            if err_d <= gate_m and err_t <= cfg.gate_bearing_rad:
                c_m = (err_d / gate_m) ** 2 + (err_t / cfg.gate_bearing_rad) ** 2
                if c_m < best_cost:
                    best, best_cost = m, c_m
        return [best]
    cd_ct = np.array([(c.d_m, c.theta_rad) for c in cands], dtype=np.float64)
    return associate_arrays(np.asarray(detections, dtype=np.float64).reshape(-1, 2), cd_ct, cfg)


def associate_arrays(
    detections: FloatArray, cands_d_theta: FloatArray, cfg: AssociationConfig
) -> list[int | None]:
    """:func:`associate`'s joint assignment of detections (D, 2) to candidates given by their range and
    bearing (M, 2) (d_m, theta_rad), both nonempty: one candidate index (or None) per detection."""
    det = detections
    cd = cands_d_theta[:, 0]
    ct = cands_d_theta[:, 1]
    gate_d = cfg.gate_distance_m + cfg.gate_distance_frac * cd[None, :]
    dd = np.abs(det[:, :1] - cd[None, :])
    dt = np.abs(wrap_angle(det[:, 1:2] - ct[None, :]))
    ok = (dd <= gate_d) & (dt <= cfg.gate_bearing_rad)
    cost = np.where(ok, (dd / gate_d) ** 2 + (dt / cfg.gate_bearing_rad) ** 2, 1e6)
    rows, cols = linear_sum_assignment(cost)
    out: list[int | None] = [None] * len(det)
    for r, c in zip(rows, cols, strict=True):
        if ok[r, c]:
            out[int(r)] = int(c)
    return out
