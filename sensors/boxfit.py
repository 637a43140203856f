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
        spacing_m: distance between neighbouring rays at the cluster's range; with twice the largest
            step between consecutive points along an axis it bounds how much of a side the rays missed.
        neighbour_rays: (angle_rad, range_m) of the rays just outside the cluster (range ``inf`` when
            they returned nothing): a hypothesis the rays would have hit before that range is rejected
            (free-space check that settles which side is the length).

    The steps of the module docstring run compiled (:func:`sensors.kernels.fit_box`): orientation
    candidates from consecutive point pairs ranked by the near-side L1 cost, total-least-squares
    refinement on the better-populated side, both length/width assignments with their feasible centre
    intervals, ranked by (feasible, -ambiguity, full sides seen, extent tie-break).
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
