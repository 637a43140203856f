"""Parametric corner buildings from a network's junction and lane geometry (`occlusion.buildings`).

For every junction that is not a dead end, the arms are the directions from the junction centre to
its incoming/outgoing (non-internal) lanes. Between two neighbouring arms (angular gap < 180°) one
building is placed: a parallelogram with sides along the two arms, whose corner nearest the junction
lies ``setback_m`` beyond both road edges, of side ``size_m``. Across a straight gap (exactly 180°,
the far side of a T junction) a ``size_m`` x ``size_m`` block is centred on the junction, ``setback_m``
beyond the through road's edge. Road edges are measured from the lanes (max lateral offset of the lane
centre lines from the arm axis plus half a lane width). All lengths in metres.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from sightline.cosim.networks import Network
from sightline.sensors.geometry import Footprints

ARM_TOL_RAD = 0.35
"""Lanes whose directions differ by less than this belong to the same arm."""


def _arms(network: Network, centre: np.ndarray, lane_ids: set[str]) -> list[tuple[float, float]]:
    """(angle rad, road half-width m) of each arm at a junction."""
    samples: list[tuple[float, float, float]] = []  # (angle, lateral offset, lane width)
    for lid in lane_ids:
        lane = network.lanes.get(lid)
        if lane is None or lane.internal or len(lane.shape) < 2:
            continue
        pts = lane.shape
        first_near = np.hypot(*(pts[0] - centre)) < np.hypot(*(pts[-1] - centre))
        near, far = (pts[0], pts[-1]) if first_near else (pts[-1], pts[0])
        d = far - near
        ang = math.atan2(d[1], d[0])
        u = d / max(np.hypot(*d), 1e-9)
        lateral = abs(u[0] * (near - centre)[1] - u[1] * (near - centre)[0])
        samples.append((ang, lateral, lane.width_m))
    arms: list[list[tuple[float, float, float]]] = []
    for s in sorted(samples):
        for arm in arms:
            diff = abs(math.remainder(s[0] - arm[0][0], 2 * math.pi))
            if diff < ARM_TOL_RAD:
                arm.append(s)
                break
        else:
            arms.append([s])
    out = []
    for arm in arms:
        angle = math.atan2(sum(math.sin(a) for a, _, _ in arm), sum(math.cos(a) for a, _, _ in arm))
        half = max(lat + w / 2 for _, lat, w in arm)
        out.append((angle, half))
    return sorted(out)


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def corner_buildings(network: Network, setback_m: float, size_m: float) -> Footprints:
    """Corner buildings of every junction of ``network`` (see the module docstring)."""
    root = ET.parse(network.net_file).getroot()
    polygons: list[np.ndarray] = []
    ids: list[str] = []
    for junction in root.iter("junction"):
        if junction.get("type") in ("dead_end", "internal"):
            continue
        centre = np.array([float(junction.get("x", "0")), float(junction.get("y", "0"))])
        lane_ids = set(junction.get("incLanes", "").split())
        for lane in network.lanes.values():
            if not lane.internal and len(lane.shape) and np.hypot(*(lane.shape[0] - centre)) < 2.0:
                lane_ids.add(lane.id)
        arms = _arms(network, centre, lane_ids)
        if len(arms) < 2:
            continue
        for k, (a1, h1) in enumerate(arms):
            a2, h2 = arms[(k + 1) % len(arms)]
            gap = (a2 - a1) % (2 * math.pi)
            u1, u2 = _unit(a1), _unit(a2)
            if gap < math.pi - 1e-3:
                # corner P with distance h1 + s from arm 1's axis and h2 + s from arm 2's axis
                n1 = _unit(a1 + math.pi / 2)  # towards the wedge (counter-clockwise of arm 1)
                n2 = _unit(a2 - math.pi / 2)
                rhs = np.array([h1 + setback_m, h2 + setback_m])
                p = centre + np.linalg.solve(np.stack([n1, n2]), rhs)
                poly = np.stack([p, p + size_m * u1, p + size_m * (u1 + u2), p + size_m * u2])
            elif gap <= math.pi + 1e-3:
                n = _unit(a1 + math.pi / 2)
                p = centre + n * (max(h1, h2) + setback_m)
                poly = np.stack(
                    [
                        p - u1 * size_m / 2,
                        p + u1 * size_m / 2,
                        p + u1 * size_m / 2 + n * size_m,
                        p - u1 * size_m / 2 + n * size_m,
                    ]
                )
                # keep counter-clockwise order
                if (poly[1] - poly[0])[0] * (poly[2] - poly[1])[1] - (poly[1] - poly[0])[1] * (
                    poly[2] - poly[1]
                )[0] < 0:
                    poly = poly[::-1]
            else:
                continue
            polygons.append(poly)
            ids.append(f"gen_{junction.get('id')}_{k}")
    return Footprints.from_polygons(polygons, ids)
