"""``SumoSession``: the one owner of the in-process SUMO simulation (libsumo).

This is the only module that imports libsumo and, for every simulated run, the only caller of its
``simulationStep()`` (``cosim.bench``'s bare reference loop steps :attr:`SumoSession.ts` itself, on
purpose; ``cosim.traci_replay`` steps the ``sumo`` binary through TraCI). libsumo allows one
simulation per process, so parallel runs use separate processes (see ``cosim.runner``).
"""

from __future__ import annotations

import math
import os
import tempfile
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.cosim.errors import SimulationError
from sightline.cosim.networks import sumo_binary
from sightline.cosim.parked import StaticVehicle
from sightline.cosim.traci_replay import SUMO_RUN_OPTIONS
from sightline.sensors.snapshot import Snapshot

SPEED_MODE_ALL_CHECKS_OFF = 32
LANE_CHANGE_MODE_OFF = 0
VEHICLE_TYPE_ID = "qcar"

_TYPE_SETTERS: tuple[tuple[str, str], ...] = (
    ("length", "setLength"),
    ("width", "setWidth"),
    ("height", "setHeight"),
    ("minGap", "setMinGap"),
    ("maxSpeed", "setMaxSpeed"),
    ("accel", "setAccel"),
    ("decel", "setDecel"),
    ("emergencyDecel", "setEmergencyDecel"),
    ("sigma", "setImperfection"),
    ("speedFactor", "setSpeedFactor"),
    ("speedDev", "setSpeedDeviation"),
)


def vehicle_type_attributes(length_m: float, width_m: float, height_m: float) -> dict[str, float]:
    """The ``<vType>`` of every run, as SUMO attribute names: the QCar's size, a 5 cm min gap, limits
    that never bind (speeds and accelerations are commanded, speed mode 32), no driver imperfection and
    no speed factor spread (SUMO's default speedDev 0.1 would scale the lane limit per car)."""
    return {
        "length": float(length_m),
        "width": float(width_m),
        "height": float(height_m),
        "minGap": 0.05,
        "maxSpeed": 20.0,
        "accel": 20.0,
        "decel": 20.0,
        "emergencyDecel": 20.0,
        "sigma": 0.0,
        "speedFactor": 1.0,
        "speedDev": 0.0,
    }


@dataclass(frozen=True)
class VehicleSpec:
    """A vehicle to insert: route edges, departure lane index and front-bumper position (m)."""

    id: str
    edges: tuple[str, ...]
    depart_lane: int
    depart_pos_m: float


STATIC_STOP_S = 1.0e6
"""How long a parked or waiting vehicle's stop lasts: longer than any run."""


def static_type_id(vehicle: StaticVehicle) -> str:
    """The SUMO vehicle type of a parked or waiting vehicle: one per class and size (the export's
    ``.rou.xml`` defines the same ones)."""
    return f"static_{vehicle.kind}_{vehicle.length_m:.4f}x{vehicle.width_m:.4f}x{vehicle.height_m:.4f}"


@dataclass(frozen=True)
class StaticSet:
    """A run's parked and waiting vehicles as :attr:`StepState.snapshot` appends them (after the
    tracked ones): ids and, per vehicle, the pose and box :mod:`cosim.parked` gave it."""

    ids: tuple[str, ...]
    x_m: tuple[float, ...]
    y_m: tuple[float, ...]
    heading_rad: tuple[float, ...]
    length_m: tuple[float, ...]
    width_m: tuple[float, ...]
    height_m: tuple[float, ...]

    @staticmethod
    def of(vehicles: Sequence[StaticVehicle]) -> StaticSet:
        return StaticSet(
            tuple(v.id for v in vehicles),
            tuple(v.x_m for v in vehicles),
            tuple(v.y_m for v in vehicles),
            tuple(v.heading_rad for v in vehicles),
            tuple(v.length_m for v in vehicles),
            tuple(v.width_m for v in vehicles),
            tuple(v.height_m for v in vehicles),
        )


class StepState:
    """What one step reports: each present vehicle's state, SUMO's collisions and each vehicle's path arc.

    The per-vehicle values are plain floats (indexed like ``ids``); :attr:`snapshot` turns them into the
    immutable :class:`Snapshot` the sensors take, built on first use. Treat every attribute as read-only.
    """

    __slots__ = (
        "_dims",
        "_snapshot",
        "_static",
        "_tracked",
        "arrived",
        "distance_m",
        "heading_rad",
        "ids",
        "speed_mps",
        "sumo_collisions",
        "time_s",
        "x_m",
        "y_m",
    )

    def __init__(
        self,
        time_s: float,
        ids: tuple[str, ...],
        x_m: tuple[float, ...],
        y_m: tuple[float, ...],
        heading_rad: tuple[float, ...],
        speed_mps: tuple[float, ...],
        dims_m: tuple[float, float, float],
        sumo_collisions: tuple[tuple[str, str], ...],
        distance_m: dict[str, float],
        arrived: tuple[str, ...],
        static: StaticSet | None = None,
    ) -> None:
        self.time_s = time_s
        self.ids = ids
        self.x_m = x_m
        self.y_m = y_m
        self.heading_rad = heading_rad
        self.speed_mps = speed_mps
        self._dims = dims_m
        self.sumo_collisions = sumo_collisions
        self.distance_m = distance_m
        self.arrived = arrived
        self._static = static
        self._snapshot: Snapshot | None = None
        self._tracked: Snapshot | None = None

    @property
    def tracked_snapshot(self) -> Snapshot:
        """:attr:`snapshot` without the parked and waiting vehicles (for sensing without occlusion)."""
        if self._static is None or not self._static.ids:
            return self.snapshot
        if self._tracked is None:
            self._tracked = self._build(StaticSet.of(()))
        return self._tracked

    @property
    def snapshot(self) -> Snapshot:
        """The step as an immutable :class:`Snapshot` (body centres, heading CCW from +x, sizes): the
        tracked vehicles (``ids``), then the run's parked and waiting ones (speed 0), which only hide
        (``Snapshot.n_tracked``)."""
        if self._snapshot is None:
            self._snapshot = self._build(self._static or StaticSet.of(()))
        return self._snapshot

    def _build(self, st: StaticSet) -> Snapshot:
        n = len(self.ids)
        length, width, height = self._dims
        return Snapshot.build(
            self.time_s,
            self.ids + st.ids,
            self.x_m + st.x_m,
            self.y_m + st.y_m,
            self.heading_rad + st.heading_rad,
            self.speed_mps + (0.0,) * len(st.ids),
            (length,) * n + st.length_m,
            (width,) * n + st.width_m,
            (height,) * n + st.height_m,
            n_tracked=n,
        )


def _libsumo() -> Any:
    import libsumo

    return libsumo


def sumo_version() -> str:
    """Version string of the SUMO build behind libsumo (e.g. ``SUMO 1.28.0``)."""
    return str(_libsumo().getVersion()[1])


class SumoSession:
    """Context manager around one libsumo simulation.

    ``with SumoSession(net_file, dt_s) as sim:`` starts SUMO with collision detection on junctions and a
    mingap factor of 0 (vehicles collide only when their boxes touch), teleports off, and the collision
    action ``warn`` so both vehicles stay where they hit. :meth:`reset` restores the state saved right
    after the start (:meth:`reload` reloads the network, five times slower) so runs never depend on each
    other.
    """

    def __init__(
        self,
        net_file: Path,
        dt_s: float,
        vehicle_length_m: float = QCAR_LENGTH_M,
        vehicle_width_m: float = QCAR_WIDTH_M,
        vehicle_height_m: float = QCAR_HEIGHT_M,
        extra_args: Sequence[str] = (),
    ) -> None:
        self.net_file = Path(net_file)
        self.dt_s = float(dt_s)
        self.length_m = vehicle_length_m
        self.width_m = vehicle_width_m
        self.height_m = vehicle_height_m
        self._extra = tuple(extra_args)
        self._ts: Any = None
        self._ids: tuple[str, ...] = ()
        self._type_id = VEHICLE_TYPE_ID
        self._state_file: str | None = None
        self._static = StaticSet.of(())

    def _args(self) -> list[str]:
        return [
            "-n",
            str(self.net_file),
            "--step-length",
            repr(self.dt_s),
            *(arg for key, value in SUMO_RUN_OPTIONS for arg in (f"--{key}", value)),
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            "--duration-log.disable",
            "true",
            *self._extra,
        ]

    def __enter__(self) -> SumoSession:
        ts = _libsumo()
        try:
            ts.start([sumo_binary("sumo"), *self._args()])
        except Exception as exc:
            raise SimulationError(f"SUMO failed to start on {self.net_file}: {exc}") from exc
        self._ts = ts
        self._define_type()
        # the state right after the start (time 0, no vehicles, the type defined): reset restores it
        fd, name = tempfile.mkstemp(prefix="sightline-state-", suffix=".xml")
        os.close(fd)
        self._state_file = name
        # removed on __exit__, or at interpreter exit for sessions never closed (pool workers)
        weakref.finalize(self, _unlink_quietly, name)
        ts.simulation.saveState(name)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._ts is not None:
            self._ts.close()
            self._ts = None
        if self._state_file is not None:
            Path(self._state_file).unlink(missing_ok=True)
            self._state_file = None

    @property
    def ts(self) -> Any:
        if self._ts is None:
            raise SimulationError("SumoSession used outside its 'with' block")
        return self._ts

    def _define_type(self) -> None:
        self.ts.vehicletype.copy("DEFAULT_VEHTYPE", self._type_id)
        self._set_type()

    def _set_type(self) -> None:
        vt = self.ts.vehicletype
        attributes = vehicle_type_attributes(self.length_m, self.width_m, self.height_m)
        for name, setter in _TYPE_SETTERS:
            getattr(vt, setter)(self._type_id, attributes[name])

    def reset(self) -> None:
        """Back to the state right after the start: time 0, no vehicles, routes or collisions.

        Restores the state saved at the start (``simulation.loadState``, ~0.7 ms) instead of reloading
        the network (``load``, ~5 ms); the type is set again because the state file rounds its sizes.
        """
        if self._state_file is None:
            self.reload()
            return
        self.ts.simulation.loadState(self._state_file)
        self._set_type()
        self._ids = ()
        self._static = StaticSet.of(())

    def reload(self) -> None:
        """Reload the network from scratch: time back to 0, no vehicles."""
        self.ts.load(self._args())
        self._define_type()
        self._ids = ()
        self._static = StaticSet.of(())

    def insert(self, vehicles: Sequence[VehicleSpec]) -> None:
        """Add vehicles at speed 0 (avoids insertion failures near junctions), all checks off."""
        ts = self.ts
        for spec in vehicles:
            route_id = f"route_{spec.id}"
            ts.route.add(route_id, list(spec.edges))
            ts.vehicle.add(
                spec.id,
                route_id,
                typeID=self._type_id,
                depart="now",
                departLane=str(spec.depart_lane),
                departPos=repr(float(spec.depart_pos_m)),
                departSpeed="0",
            )
            ts.vehicle.setSpeedMode(spec.id, SPEED_MODE_ALL_CHECKS_OFF)
            ts.vehicle.setLaneChangeMode(spec.id, LANE_CHANGE_MODE_OFF)
        self._ids = tuple(spec.id for spec in vehicles)

    def place_static(self, vehicles: Sequence[StaticVehicle]) -> None:
        """Add a run's parked and waiting vehicles (:mod:`cosim.parked`), after :meth:`insert`.

        Each stands still for the whole run: a parked one has a parking stop at its lane position (SUMO
        takes it off the lane from its second step and draws it at its own fixed roadside offset, so
        it never meets the driven cars), a waiting one a stop on its lane at the stop line. Their boxes
        reach the sensors from :attr:`StepState.snapshot` at the places :mod:`cosim.parked` computed;
        SUMO's copies make them part of the traffic (and of its outputs). One vehicle type per class,
        defined again after every :meth:`reset` (the saved state predates them)."""
        ts = self.ts
        known = set(ts.vehicletype.getIDList())
        for v in vehicles:
            type_id = static_type_id(v)
            if type_id not in known:
                ts.vehicletype.copy(self._type_id, type_id)
                ts.vehicletype.setLength(type_id, v.length_m)
                ts.vehicletype.setWidth(type_id, v.width_m)
                ts.vehicletype.setHeight(type_id, v.height_m)
                known.add(type_id)
            edge, lane_index = v.lane_id.rsplit("_", 1)
            route_id = f"route_{v.id}"
            ts.route.add(route_id, [edge])
            pos = repr(float(v.pos_m))
            ts.vehicle.add(v.id, route_id, typeID=type_id, depart="now", departLane=lane_index, departPos=pos,
                           departSpeed="0")  # fmt: skip
            ts.vehicle.setStop(v.id, edge, float(v.pos_m), laneIndex=int(lane_index), duration=STATIC_STOP_S,
                               flags=1 if v.parking else 0)  # fmt: skip
        self._static = StaticSet.of(vehicles)

    def set_speeds(self, speeds_mps: dict[str, float]) -> None:
        """Command each vehicle's speed for the next step (the driver model, eq. 1)."""
        vehicle = self.ts.vehicle
        for vid, v in speeds_mps.items():
            vehicle.setSpeed(vid, float(v))

    def _state_time_s(self, clock_s: float) -> float:
        """The time SUMO's own outputs (FCD, collision output, SSM) give the state a step just made.

        After ``simulationStep()`` the clock already reads the next step's time: the positions read
        then are the ones SUMO writes under ``clock - step length`` (checked in test_cosim_sumo against
        ``--fcd-output``). Whole milliseconds, as SUMO keeps time.
        """
        return (round(clock_s * 1000.0) - round(self.dt_s * 1000.0)) / 1000.0

    def step(self, full: bool = True) -> StepState:
        """Advance one step and read every tracked vehicle (body centre, heading CCW from +x).

        The conversions (:func:`body_centre`) work on floats, which keeps a step cheap. With
        ``full=False`` only the pose is read: speeds are NaN and ``distance_m`` is empty (for steps whose
        speed and arc position nobody looks at; two libsumo calls fewer per vehicle).
        """
        ts = self.ts
        ts.simulationStep()
        simulation = ts.simulation
        hits = simulation.getCollisions()
        collisions = tuple((c.collider, c.victim) for c in hits) if hits else ()
        arrived = tuple(simulation.getArrivedIDList())
        present = tuple(vid for vid in self._ids if vid not in arrived) if arrived else self._ids
        vehicle = ts.vehicle
        half = 0.5 * self.length_m
        xs: list[float] = []
        ys: list[float] = []
        headings: list[float] = []
        speeds: list[float] = []
        distance: dict[str, float] = {}
        get_position, get_angle = vehicle.getPosition, vehicle.getAngle
        for vid in present:
            fx, fy = get_position(vid)
            cx, cy, h = body_centre(fx, fy, get_angle(vid), half)
            xs.append(cx)
            ys.append(cy)
            headings.append(h)
        if full:
            for vid in present:
                speeds.append(vehicle.getSpeed(vid))
                distance[vid] = vehicle.getDistance(vid)
        else:
            speeds = [math.nan] * len(present)
        self._ids = present
        return StepState(
            self._state_time_s(simulation.getTime()),
            present,
            tuple(xs),
            tuple(ys),
            tuple(headings),
            tuple(speeds),
            (self.length_m, self.width_m, self.height_m),
            collisions,
            distance,
            arrived,
            self._static,
        )


def _unlink_quietly(name: str) -> None:
    Path(name).unlink(missing_ok=True)


_HALF_PI = math.pi / 2.0
_TWO_PI = 2.0 * math.pi


def body_centre(
    front_x_m: float, front_y_m: float, angle_deg: float, half_length_m: float
) -> tuple[float, ...]:
    """(centre x, centre y, heading) from SUMO's front bumper and angle, on floats: the angle (degrees
    clockwise from north) becomes a heading (radians CCW from +x, in (-pi, pi]), and the front bumper
    moves back half a length along it. The unit test checks it against the numpy form of both steps
    (``tests/oracles.py``), bit for bit.
    """
    h = _HALF_PI - math.radians(angle_deg)
    h = math.pi - (math.pi - h) % _TWO_PI
    return front_x_m - half_length_m * math.cos(h), front_y_m - half_length_m * math.sin(h), h


def heading_rad_to_sumo_angle(heading_rad: float | np.ndarray) -> np.ndarray:
    """Heading (radians CCW from +x) to a SUMO angle (degrees clockwise from north, in [0, 360)); the
    inverse of the conversion in :func:`body_centre`."""
    return np.asarray(np.mod(90.0 - np.rad2deg(heading_rad), 360.0))
