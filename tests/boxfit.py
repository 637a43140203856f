"""Test helper: the compiled known-size rectangle fit (:func:`sensors.kernels.fit_box`, whose docstring
describes the algorithm) called on one cluster's points, with its result as a record.

Production code reaches the fit only through :func:`sensors.association.candidates` (which also gates,
filters and moves the centre to the ego frame); the tests check the fit itself on hand-built scans.
All in the LiDAR frame, sensor at the origin, metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sightline.sensors import kernels
from sightline.sensors.geometry import FloatArray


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


def fit_box(
    pts: FloatArray,
    length_m: float,
    width_m: float,
    tolerance_m: float,
    spacing_m: float,
    neighbour_rays: Sequence[tuple[float, float]] = (),
) -> BoxFit:
    """Fit a ``length_m`` x ``width_m`` rectangle to cluster points (K, 2) seen from the origin.

    Args:
        pts: cluster points in scan order, LiDAR frame.
        tolerance_m: distance counted as "on a side" (range noise scale).
        spacing_m: distance between neighbouring rays at the cluster's range.
        neighbour_rays: (angle_rad, range_m) of the rays just outside the cluster (range ``inf`` when
            they returned nothing).
    """
    p = np.ascontiguousarray(pts, dtype=np.float64).reshape(-1, 2)
    rays = np.asarray(neighbour_rays, dtype=np.float64).reshape(-1, 2)
    cx, cy, heading, resid, amb = kernels.fit_rectangle(
        p,
        float(length_m),
        float(width_m),
        float(tolerance_m),
        float(spacing_m),
        np.ascontiguousarray(rays[:, 0]),
        np.ascontiguousarray(rays[:, 1]),
    )
    return BoxFit(np.array([cx, cy]), float(heading), float(resid), float(amb))
