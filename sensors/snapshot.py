"""Immutable per-step snapshot of every vehicle, the only thing that crosses from ``cosim`` to sensors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _frozen(values: object) -> FloatArray:
    arr = np.array(values, dtype=np.float64)
    arr.setflags(write=False)
    return arr


_FIELDS = ("x_m", "y_m", "heading_rad", "speed_mps", "length_m", "width_m", "height_m")


@dataclass(frozen=True)
class Snapshot:
    """State of all N vehicles at one simulation step, in world coordinates.

    Attributes:
        time_s: simulation time of the step.
        ids: vehicle ids, length N; arrays below are indexed like ``ids``.
        x_m, y_m: body-centre position (N,), metres (SUMO reports the front bumper; converted).
        heading_rad: (N,) radians counter-clockwise from +x (SUMO reports degrees clockwise from north).
        speed_mps: (N,) longitudinal speed, m/s.
        length_m, width_m, height_m: (N,) vehicle box dimensions, metres.
        n_tracked: the first ``n_tracked`` vehicles are the tracked ones (egos and targets: the sensors
            make rows for their pairs); the rest are parked or waiting vehicles, which only hide.
    """

    time_s: float
    ids: tuple[str, ...]
    x_m: FloatArray
    y_m: FloatArray
    heading_rad: FloatArray
    speed_mps: FloatArray
    length_m: FloatArray
    width_m: FloatArray
    height_m: FloatArray
    n_tracked: int = -1

    def __post_init__(self) -> None:
        n = len(self.ids)
        if self.n_tracked < 0:
            object.__setattr__(self, "n_tracked", n)
        elif self.n_tracked > n:
            raise ValueError(f"Snapshot.n_tracked: {self.n_tracked} > {n} vehicles")

    @staticmethod
    def build(
        time_s: float,
        ids: tuple[str, ...] | list[str],
        x_m: object,
        y_m: object,
        heading_rad: object,
        speed_mps: object,
        length_m: object,
        width_m: object,
        height_m: object,
        n_tracked: int = -1,
    ) -> Snapshot:
        """Create a snapshot from array-likes, copying them into read-only float64 arrays
        (``n_tracked`` -1: every vehicle is tracked)."""
        ids = tuple(ids)
        n = len(ids)
        fields = (x_m, y_m, heading_rad, speed_mps, length_m, width_m, height_m)
        try:  # one (7, N) copy whose rows are the fields (read-only views)
            table = np.array(fields, dtype=np.float64)
        except ValueError:
            table = None
        if table is None or table.shape != (7, n):
            arrays = [_frozen(v) for v in fields]
            for name, arr in zip(_FIELDS, arrays, strict=True):
                if arr.shape != (n,):
                    raise ValueError(f"Snapshot.{name}: expected shape ({n},), got {arr.shape}")
        else:
            table.setflags(write=False)
            arrays = list(table)
        x, y, h, v, length, width, height = arrays
        return Snapshot(float(time_s), ids, x, y, h, v, length, width, height, n_tracked)

    def index(self, vehicle_id: str) -> int:
        """Position of ``vehicle_id`` in the arrays; ``KeyError`` if absent."""
        try:
            return self.ids.index(vehicle_id)
        except ValueError:
            raise KeyError(vehicle_id) from None

    def corners(self) -> FloatArray:
        """Footprint rectangles of all vehicles, shape (N, 4, 2), metres, counter-clockwise
        (:func:`sensors.geometry.box_corners`, whose checks the snapshot's float64 (N,) fields pass by
        construction)."""
        from sightline.sensors import kernels

        return np.asarray(
            kernels.box_corners(self.x_m, self.y_m, self.heading_rad, self.length_m, self.width_m)
        )
