"""Camera detection <-> LiDAR cluster association (section III-C) and cluster -> body-centre features.

Each LiDAR cluster narrow enough to be a vehicle is fitted with the known box (:mod:`sensors.boxfit`)
and its centre moved from the LiDAR mount to the ego body frame, so its (d, theta) are body centre to
body centre like the ground truth. Camera detections (eq. 2-3 ranges and bearings) are gated against
those candidates and assigned optimally (``scipy.optimize.linear_sum_assignment``) on the cost
``(delta_d / gate_d)^2 + (delta_theta / gate_theta)^2``; pairs outside either gate are never matched.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from sensors import kernels
from sensors.boxfit import fit_box
from sensors.config import AssociationConfig, LidarConfig
from sensors.geometry import FloatArray, range_bearing, wrap_angle
from sensors.lidar import Cluster, Scan, cluster_to_ego, local_to_world, neighbour_rays


@dataclass(frozen=True)
class Candidate:
    """A vehicle-sized LiDAR cluster with its fitted centre.

    Attributes:
        cluster: the cluster.
        centre_ego: (2,) fitted box centre in the ego body frame, metres.
        d_m, theta_rad: eq. (7) range and bearing of ``centre_ego`` from the ego body centre.
        ambiguity_m: :attr:`~sensors.boxfit.BoxFit.ambiguity_m` of the fit.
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
    """
    tol = cfg.line_tolerance_m if noise else 1e-3
    diag = math.hypot(length_m, width_m)
    if near is not None and clusters:
        first = np.array([c.points[0] for c in clusters])
        bx, by = cluster_to_ego(lidar, first[:, 0], first[:, 1])
        d0, t0 = range_bearing(bx, by)
        gate_d = cfg.gate_distance_m + cfg.gate_distance_frac * d0 + diag
        gate_t = cfg.gate_bearing_rad + np.arctan2(diag, np.maximum(d0, 1e-6))
        keep = np.zeros(len(clusters), dtype=bool)
        for det_d, det_t in near:
            keep |= (np.abs(d0 - det_d) <= gate_d) & (np.abs(wrap_angle(t0 - det_t)) <= gate_t)
        clusters = [c for c, k in zip(clusters, keep.tolist(), strict=True) if k]
    out = []
    for c in clusters:
        if c.extent_m > cfg.max_cluster_extent_m:
            continue
        r = float(np.mean(np.hypot(c.points[:, 0], c.points[:, 1])))
        if background is not None and len(background):
            gap = cfg.background_gap_m
            if noise:
                gap += 3.0 * math.hypot(lidar.range_noise_frac * r, lidar.range_noise_floor_m)
            world = np.ascontiguousarray(local_to_world(scan, c.points))
            on_outline = kernels.points_to_segments(world, np.ascontiguousarray(background)) <= gap
            if 2 * int(on_outline.sum()) > len(c.points):
                continue
        fit = fit_box(
            c.points,
            length_m,
            width_m,
            tol,
            r * lidar.angular_resolution_rad,
            c.start_truncated,
            c.end_truncated,
            neighbour_rays(scan, c),
        )
        cx, cy = cluster_to_ego(lidar, fit.centre[0], fit.centre[1])
        d, th = range_bearing(cx, cy)
        out.append(Candidate(c, np.array([float(cx), float(cy)]), float(d), float(th), fit.ambiguity_m))
    return out


def associate(
    detections: Sequence[tuple[float, float]], cands: Sequence[Candidate], cfg: AssociationConfig
) -> list[int | None]:
    """Match camera detections ``(d_m, theta_rad)`` to candidates; returns one candidate index (or None)
    per detection. Optimal over all detections jointly, each candidate used at most once."""
    if not detections or not cands:
        return [None] * len(detections)
    det = np.asarray(detections, dtype=np.float64).reshape(-1, 2)
    cd = np.array([c.d_m for c in cands])
    ct = np.array([c.theta_rad for c in cands])
    gate_d = cfg.gate_distance_m + cfg.gate_distance_frac * cd[None, :]
    dd = np.abs(det[:, :1] - cd[None, :])
    dt = np.abs(wrap_angle(det[:, 1:2] - ct[None, :]))
    ok = (dd <= gate_d) & (dt <= cfg.gate_bearing_rad)
    cost = np.where(ok, (dd / gate_d) ** 2 + (dt / cfg.gate_bearing_rad) ** 2, 1e6)
    rows, cols = linear_sum_assignment(cost)
    out: list[int | None] = [None] * len(detections)
    for r, c in zip(rows, cols, strict=True):
        if ok[r, c]:
            out[int(r)] = int(c)
    return out
