"""Parked and stopped vehicles: the traffic that hides traffic (``scenario.parked``).

A run's static vehicles are drawn after its encounter is planned, from the run's own ``parked`` stream
(:data:`cosim.streams.STREAMS`), so the encounter's draws (and with them its trajectories) are the
same at every density: the cells of a density sweep are paired run by run.

- **Parked at the kerb**: along the right-hand kerb of the rightmost lane of every edge, within
  ``radius_m`` of the encounter's conflict zone, vehicles stand ``kerb_gap_m`` beyond the lane's edge,
  one after the other (bumper gap ``min_gap_m`` plus an exponential gap whose mean gives
  ``density_per_100m``), none within ``junction_clearance_m`` of either end of the edge. A spot whose
  box would touch a lane (of any edge, internal lanes included) or a building is left empty.
- **Waiting at the junction**: each approach lane of the encounter's junction that neither encounter
  path uses holds, with probability ``waiting_share``, a vehicle stopped at its stop line.

Every length is given at full scale (real-world metres) and multiplied by the network's ``scale``.
The classes' sizes are SUMO's vehicle-class defaults (SUMO documentation, "Vehicle Type Parameter
Defaults": passenger 5.0 x 1.8 x 1.5 m, delivery 6.5 x 2.16 x 2.86 m, truck 7.1 x 2.4 x 2.4 m, bus 12 x
2.5 x 3.4 m). A static vehicle whose box reaches into either encounter path's swept corridor blocks
the encounter: the caller plans the encounter again (:func:`blocks`) and counts it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from pydantic import Field, model_validator

from sightline.core.config import FrozenModel
from sightline.cosim.networks import Network
from sightline.sensors.geometry import box_corners

FloatArray = NDArray[np.float64]

__all__ = ["KerbMap", "ParkedClass", "ParkedConfig", "StaticVehicle", "blocks", "sample_static"]


class ParkedClass(FrozenModel):
    """One vehicle class of the parked mix: its share and box at full scale (SUMO's class defaults)."""

    share: float = Field(ge=0, description="Relative share of the mix (the shares are normalised).")
    length_m: float = Field(gt=0, description="Body length, full-scale metres.")
    width_m: float = Field(gt=0, description="Body width, full-scale metres.")
    height_m: float = Field(gt=0, description="Body height, full-scale metres.")


DEFAULT_MIX: dict[str, ParkedClass] = {
    "car": ParkedClass(share=0.80, length_m=5.0, width_m=1.8, height_m=1.5),
    "van": ParkedClass(share=0.12, length_m=6.5, width_m=2.16, height_m=2.86),
    "truck": ParkedClass(share=0.05, length_m=7.1, width_m=2.4, height_m=2.4),
    "bus": ParkedClass(share=0.03, length_m=12.0, width_m=2.5, height_m=3.4),
}
"""SUMO's defaults for vClass passenger, delivery, truck and bus; the shares are a city-street guess
(mostly cars, a van in eight, few trucks and buses), stated as such."""


class ParkedConfig(FrozenModel):
    """Parked vehicles along the kerbs and vehicles waiting at the encounter's junction (module docs)."""

    density_per_100m: float = Field(
        default=0.0,
        ge=0,
        description="Parked vehicles per 100 m of kerb at full scale (0: none). A kerb fully parked with "
        "the default mix holds about 15 (a 6 m parallel bay per car).",
    )
    kerb_gap_m: float = Field(
        default=0.3,
        ge=0,
        description="Gap between the lane's edge and a parked vehicle's side, full-scale m.",
    )
    min_gap_m: float = Field(
        default=1.0, ge=0, description="Smallest bumper-to-bumper gap between parked vehicles, full-scale m."
    )
    junction_clearance_m: float = Field(
        default=5.0,
        ge=0,
        description="No parking this close to either end of an edge, full-scale m (German StVO para. 12: "
        "5 m from an intersection).",
    )
    radius_m: float = Field(
        default=8.0,
        gt=0,
        description="Only kerbs within this distance of the encounter's conflict zone get parked "
        "vehicles, network metres (what lies farther hides nothing the sensors would see).",
    )
    waiting_share: float = Field(
        default=0.0,
        ge=0,
        le=1,
        description="Probability that an approach lane of the encounter's junction that neither path "
        "uses holds a vehicle waiting at its stop line.",
    )
    mix: dict[str, ParkedClass] = Field(
        default_factory=lambda: dict(DEFAULT_MIX),
        min_length=1,
        description="Vehicle classes (name -> share and full-scale box); default SUMO's passenger, "
        "delivery, truck and bus sizes.",
    )

    @model_validator(mode="after")
    def _feasible(self) -> ParkedConfig:
        total = sum(c.share for c in self.mix.values())
        if total <= 0:
            raise ValueError("mix: at least one class needs a share > 0")
        mean_len = sum(c.share * c.length_m for c in self.mix.values()) / total
        most = 100.0 / (mean_len + self.min_gap_m)
        if self.density_per_100m > most:
            raise ValueError(
                f"density_per_100m: at most {most:.1f} vehicles fit on 100 m of kerb with this mix "
                f"(mean length {mean_len:.2f} m + min_gap_m {self.min_gap_m:g} m), "
                f"got {self.density_per_100m:g}"
            )
        return self

    @property
    def active(self) -> bool:
        """Whether a run gets any static vehicle at all."""
        return self.density_per_100m > 0 or self.waiting_share > 0


@dataclass(frozen=True)
class StaticVehicle:
    """A parked or stopped vehicle of a run: body centre, heading (CCW from +x) and box, network metres.

    ``lane_id``/``pos_m``: the lane it stands on or beside and the lane position of its front bumper in
    SUMO's lane coordinates (where SUMO places it; they run to the lane's ``length``, which can differ
    from its shape's); ``parking``: True at the kerb (off the lane), False waiting on the lane."""

    id: str
    kind: str
    lane_id: str
    pos_m: float
    parking: bool
    x_m: float
    y_m: float
    heading_rad: float
    length_m: float
    width_m: float
    height_m: float

    def corners(self) -> FloatArray:
        """Footprint rectangle (4, 2), counter-clockwise (:func:`sensors.geometry.box_corners`)."""
        return box_corners(self.x_m, self.y_m, self.heading_rad, self.length_m, self.width_m)[0]


class KerbMap:
    """The lanes of a network as the sampler needs them, with one spatial index of what a parked box
    must not touch (every lane as a polygon, internal lanes included, and every building); built once
    per network (:meth:`cosim.runner.SimContext.kerbs`)."""

    def __init__(self, network: Network) -> None:
        self.scale = network.source.meta.scale
        self.lanes = tuple(network.lanes.values())
        geoms = [
            shapely.buffer(shapely.linestrings(ln.shape), 0.5 * ln.width_m, cap_style="flat")
            for ln in self.lanes
        ]
        geoms += [shapely.polygons(p) for p in network.footprints.polygons]
        self.tree = shapely.STRtree(geoms)

    def junction_centre(self, junction: str) -> tuple[float, float]:
        """Mean of the points of the junction's internal lanes."""
        pts = np.concatenate(
            [ln.shape for ln in self.lanes if ln.internal and ln.id.startswith(f":{junction}_")]
        )
        return float(pts[:, 0].mean()), float(pts[:, 1].mean())

    def free(self, corners: FloatArray) -> bool:
        """Whether a box (4, 2) touches no lane and no building."""
        return len(self.tree.query(shapely.polygons(corners), predicate="intersects")) == 0


def _along(shape: FloatArray, s_m: float) -> tuple[float, float, float]:
    """(x, y, heading) on polyline ``shape`` at arc length ``s_m`` (clamped)."""
    seg = np.diff(shape, axis=0)
    lens = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate(([0.0], np.cumsum(lens)))
    s = min(max(s_m, 0.0), float(cum[-1]))
    k = min(int(np.searchsorted(cum, s, side="right")) - 1, len(lens) - 1)
    while k > 0 and lens[k] == 0.0:
        k -= 1
    w = 0.0 if lens[k] == 0.0 else (s - cum[k]) / lens[k]
    x, y = shape[k] + w * seg[k]
    return float(x), float(y), math.atan2(float(seg[k, 1]), float(seg[k, 0]))


def _length(shape: FloatArray) -> float:
    seg = np.diff(shape, axis=0)
    return float(np.hypot(seg[:, 0], seg[:, 1]).sum())


def _junction(path_lanes: tuple[tuple[str, ...], tuple[str, ...]]) -> str | None:
    """The junction both encounter paths pass through (internal lane ids are ``:<junction>_<n>_<k>``)."""

    def junctions(lanes: tuple[str, ...]) -> list[str]:
        return [ln[1:].rsplit("_", 2)[0] for ln in lanes if ln.startswith(":")]

    a, b = junctions(path_lanes[0]), set(junctions(path_lanes[1]))
    common = [j for j in a if j in b]
    return common[0] if common else None


START_MARGIN_M = 1.0
"""Full-scale metres kept free of parked cars ahead of and behind a driven car's start on its lane."""

STOP_LINE_GAP_M = 1.0
"""A waiting vehicle's front stops this far before the stop line, full-scale metres."""


def sample_static(
    cfg: ParkedConfig,
    kerbs: KerbMap,
    zone_xy: tuple[float, float],
    path_lanes: tuple[tuple[str, ...], tuple[str, ...]],
    rng: np.random.Generator,
    clear: dict[str, list[tuple[float, float]]] | None = None,
) -> tuple[StaticVehicle, ...]:
    """The run's static vehicles (module docstring): ``kerbs`` the network's lanes and obstacles,
    ``zone_xy`` a point of the encounter's conflict zone (used where the paths share no junction),
    ``path_lanes`` the lanes of both encounter paths; all draws from ``rng``, lane by lane in the
    network's order, so the same run gives the same vehicles. Distances (``radius_m``) count from the
    centre of the junction both paths pass through, else from ``zone_xy``. ``clear``: per lane, the
    (rear, front) lane positions of the driven cars' starts; a static vehicle is never placed over
    them (SUMO inserts a parked car on its lane for its first step, where it would delay the driven
    car's insertion)."""
    if not cfg.active:
        return ()
    junction = _junction(path_lanes)
    centre_xy = kerbs.junction_centre(junction) if junction is not None else zone_xy
    scale = kerbs.scale
    names = sorted(cfg.mix)  # not the mapping order: meta.json writes its keys sorted
    shares = np.array([cfg.mix[n].share for n in names], dtype=np.float64)
    shares = shares / shares.sum()
    mean_len = float(sum(shares[k] * cfg.mix[n].length_m for k, n in enumerate(names))) * scale
    gap0 = cfg.min_gap_m * scale
    clearance = cfg.junction_clearance_m * scale
    side = cfg.kerb_gap_m * scale
    mean_extra = 0.0
    if cfg.density_per_100m > 0:
        mean_extra = max(100.0 * scale / cfg.density_per_100m - mean_len - gap0, 0.0)
    cx, cy = centre_xy
    centre = shapely.points(cx, cy)
    out: list[StaticVehicle] = []

    cum = np.cumsum(shares)

    def draw_kind() -> tuple[str, float, float, float]:
        kind = names[min(int(np.searchsorted(cum, rng.random(), side="right")), len(names) - 1)]
        c = cfg.mix[kind]
        return kind, c.length_m * scale, c.width_m * scale, c.height_m * scale

    def gap() -> float:
        return float(rng.exponential(mean_extra)) if mean_extra > 0 else 0.0

    placed: list[shapely.Polygon] = []
    if cfg.density_per_100m > 0:
        for lane in kerbs.lanes:
            if lane.internal or lane.index != 0:
                continue
            total = _length(lane.shape)
            if (
                total <= 2 * clearance
                or shapely.distance(shapely.linestrings(lane.shape), centre) > cfg.radius_m
            ):
                continue
            to_sumo = lane.length_m / total  # SUMO's lane positions run to the lane's length attribute
            # the lane's whole row of spots first (each draw is made whether or not its spot is used)
            spots: list[StaticVehicle] = []
            s = clearance + gap()
            while True:
                kind, length, width, height = draw_kind()
                if s + length > total - clearance:
                    break
                x, y, h = _along(lane.shape, s + 0.5 * length)
                off = 0.5 * lane.width_m + side + 0.5 * width
                spots.append(StaticVehicle(
                    "", kind, lane.id, (s + length) * to_sumo, True,
                    x + off * math.sin(h), y - off * math.cos(h), h, length, width, height,
                ))  # fmt: skip
                s += length + gap0 + gap()
            if not spots:
                continue
            boxes = shapely.polygons(np.array([v.corners() for v in spots]))
            hit = np.zeros(len(spots), dtype=bool)
            hit[kerbs.tree.query(boxes, predicate="intersects")[0]] = True
            if placed:
                hit[shapely.STRtree(placed).query(boxes, predicate="intersects")[0]] = True
            starts = (clear or {}).get(lane.id, [])
            margin = START_MARGIN_M * scale
            for v, box, bad in zip(spots, boxes, hit, strict=True):
                front = v.pos_m / to_sumo
                rear = front - v.length_m
                if (
                    bad
                    or math.hypot(v.x_m - cx, v.y_m - cy) > cfg.radius_m
                    or any(
                        rear - margin < hi / to_sumo and lo / to_sumo < front + margin for lo, hi in starts
                    )
                ):
                    continue
                out.append(dataclasses.replace(v, id=f"parked_{len(out)}"))
                placed.append(box)
    if cfg.waiting_share > 0:
        used = set(path_lanes[0]) | set(path_lanes[1])
        for lane in kerbs.lanes:
            if junction is None or lane.internal or lane.id in used:
                continue
            if not any(via.startswith(f":{junction}_") for _, via in lane.outgoing):
                continue
            if rng.random() >= cfg.waiting_share:
                continue
            kind, length, width, height = draw_kind()
            total = _length(lane.shape)
            front = total - STOP_LINE_GAP_M * scale
            if front - length < 0:
                continue
            x, y, h = _along(lane.shape, front - 0.5 * length)
            pos = front * lane.length_m / total
            out.append(
                StaticVehicle(
                    f"waiting_{len(out)}", kind, lane.id, pos, False, x, y, h, length, width, height
                )
            )
    return tuple(out)


def blocks(
    vehicles: tuple[StaticVehicle, ...], paths_xy: tuple[FloatArray, FloatArray], half_width_m: float
) -> bool:
    """Whether any static vehicle's box reaches into either encounter path's corridor (the path's centre
    line ``paths_xy`` (K, 2) buffered by ``half_width_m``): that encounter cannot be driven."""
    if not vehicles:
        return False
    corridor = shapely.union_all([shapely.buffer(shapely.linestrings(p), half_width_m) for p in paths_xy])
    return any(shapely.intersects(corridor, shapely.polygons(v.corners())) for v in vehicles)
