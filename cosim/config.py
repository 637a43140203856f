"""Typed, frozen configuration of a ``simulate`` call, validated on load.

Sections: ``sim`` (time base), ``scenario`` (sampler and driver distributions), ``occlusion``
(buildings for sensing), ``sensors`` and ``v2v`` (from :mod:`sensors.config`). Any value can be set
from a YAML file (``--config``) and overridden with ``--set dotted.key=value`` (value parsed as YAML).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from sightline.core.config import FrozenModel, apply_overrides, read_yaml_mapping, validate
from sightline.core.qcar import QCAR_HEIGHT_M, QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.core.tables import EncounterKind
from sightline.cosim.parked import ParkedConfig
from sightline.sensors.config import SensorsConfig, V2VConfig


class TruncNormal(FrozenModel):
    """Normal(mean, std²) truncated to [low, high] by rejection (std 0 gives the mean)."""

    mean: float
    std: float = Field(ge=0)
    low: float
    high: float

    @model_validator(mode="after")
    def _bounds(self) -> TruncNormal:
        if not self.low <= self.mean <= self.high:
            raise ValueError(f"need low <= mean <= high, got {self.low}, {self.mean}, {self.high}")
        return self

    def sample(self, rng: np.random.Generator) -> float:
        """One draw; rejection sampling keeps the draws inside [low, high]."""
        if self.std == 0:
            return self.mean
        for _ in range(1000):
            x = float(rng.normal(self.mean, self.std))
            if self.low <= x <= self.high:
                return x
        return float(np.clip(self.mean, self.low, self.high))


class Uniform(FrozenModel):
    """Uniform on [low, high]."""

    low: float
    high: float

    @model_validator(mode="after")
    def _bounds(self) -> Uniform:
        if self.high < self.low:
            raise ValueError(f"need low <= high, got {self.low} > {self.high}")
        return self

    def sample(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))


class SimConfig(FrozenModel):
    """Time base: the sensor frame rate and the number of SUMO steps per frame."""

    sensor_rate_hz: float = Field(
        default=7.4, gt=0, le=100, description="Sensor frame rate (paper: 7.4 Hz; at most 100 Hz)."
    )
    substeps: int = Field(default=5, ge=1, le=100, description="SUMO steps per sensor frame (k).")
    max_duration_s: float = Field(
        default=15.0, gt=0, le=600, description="A run stops after this much time (at most 600 s)."
    )

    @property
    def dt_s(self) -> float:
        """Nominal SUMO step length: sensor period / k. SUMO rounds it to whole milliseconds
        (:func:`cosim.runner.sumo_step_s`); the real frame period is that times k (``meta.json``'s
        ``frame_dt_s``)."""
        return 1.0 / (self.sensor_rate_hz * self.substeps)


class VehicleConfig(FrozenModel):
    """Vehicle box; the defaults are the Quanser QCar's (:mod:`core.qcar`)."""

    length_m: float = Field(default=QCAR_LENGTH_M, gt=0)
    """Body length."""
    width_m: float = Field(default=QCAR_WIDTH_M, gt=0)
    """Body width."""
    height_m: float = Field(default=QCAR_HEIGHT_M, gt=0)
    """Body height (what the cameras see)."""


class ScenarioConfig(FrozenModel):
    """Scenario sampler and driver-model distributions (paper section III-A, eq. 1)."""

    collision_share: float = Field(default=0.40, ge=0, le=1, description="Planned share of collision runs.")
    near_miss_share: float = Field(
        default=0.20, ge=0, le=1, description="Planned share of near misses (one vehicle brakes and yields)."
    )
    near_miss_gap_m: float = Field(
        default=0.40,
        gt=0,
        description="Planning only: a planned near miss brakes to a box gap below this, a planned safe run "
        "stays above it (the label comes from the conflict measures, ``conflicts``).",
    )
    encounters: tuple[EncounterKind, ...] = Field(
        default=tuple(EncounterKind), min_length=1, description="Path-pair kinds to sample."
    )
    v_max_mps: TruncNormal = Field(
        default=TruncNormal(mean=3.75, std=1.318, low=1.0, high=7.0),
        description="Per-vehicle top speed (low > 0: a car that cannot move has no encounter).",
    )

    @field_validator("v_max_mps")
    @classmethod
    def _moving(cls, value: TruncNormal) -> TruncNormal:
        if value.low <= 0:
            raise ValueError(f"low must be > 0 m/s (every car drives), got {value.low}")
        return value

    a_mu_mps2: TruncNormal = Field(
        default=TruncNormal(mean=0.25, std=0.05, low=0.02, high=0.6), description="Mean acceleration."
    )
    sigma_a_mps2: TruncNormal = Field(
        default=TruncNormal(mean=0.08, std=0.02, low=0.0, high=0.3), description="Per-frame accel. std."
    )
    v_init_fraction: Uniform = Field(
        default=Uniform(low=0.4, high=0.9),
        description="Initial speed as a fraction of the vehicle's v_max (default U(0.4, 0.9)).",
    )
    approach_min_s: float = Field(
        default=2.0,
        ge=0,
        description="Both vehicles need at least this long to reach the conflict zone, whatever the planned "
        "kind (following pairs: a collision's closest approach comes no earlier).",
    )
    brake_decel_mps2: Uniform = Field(
        default=Uniform(low=1.5, high=3.0), description="Deceleration of the yielding vehicle (near misses)."
    )
    brake_pause_s: Uniform = Field(
        default=Uniform(low=0.5, high=1.5), description="Standstill before the yielding vehicle drives on."
    )
    near_miss_mechanism: Literal["random_brake", "reactive"] = Field(
        default="reactive",
        description="How a planned near miss comes about. reactive (default): the yielding car's driver "
        "notices the conflict at the first step where the other car is in sight (no building across the "
        "centre-to-centre line) and the encounter's SSM TTC is below perceive_ttc_s, and brakes "
        "reaction_time_s later; reaction draws whose braked encounter misses the near-miss rule are "
        "redrawn (near misses are the slow reactions and the late sightings). random_brake: the brake "
        "onset is drawn uniformly among those that leave a near-miss gap, so nothing in the encounter "
        "causes it and the frames before it cannot tell (cross4, 300 runs: an LSTM on ground-truth "
        "features reaches AUC 0.74 on such data, 0.86 on reactive near misses).",
    )
    perceive_ttc_s: float = Field(
        default=3.0,
        gt=0,
        description="reactive: the TTC below which a driver who sees the other car notices the conflict "
        "(SSM's default TTC threshold for an encounter, 3 s).",
    )
    reaction_time_s: TruncNormal = Field(
        default=TruncNormal(mean=1.0, std=0.3, low=0.4, high=2.0),
        description="reactive: brake reaction time to an unexpected hazard (Johansson & Rumar 1971: median "
        "0.9 s, most drivers 0.4-2 s; Green 2000: about 1.25 s when unexpected).",
    )
    vehicle: VehicleConfig = VehicleConfig()
    parked: ParkedConfig = Field(
        default=ParkedConfig(),
        description="Parked vehicles at the kerbs and vehicles waiting at the junction (cosim.parked): "
        "they stand still in SUMO and hide the cars from the sensors like buildings do.",
    )

    @model_validator(mode="after")
    def _shares(self) -> ScenarioConfig:
        if self.collision_share + self.near_miss_share > 1.0 + 1e-9:
            total = self.collision_share + self.near_miss_share
            raise ValueError(f"collision_share + near_miss_share must be <= 1, got {total}")
        return self


class OcclusionConfig(FrozenModel):
    """Buildings used for sensing (trajectories never depend on them).

    ``buildings="network"`` uses the network's ``*.poly.xml``; ``"generated"`` puts one building in each
    corner between adjacent junction arms (:mod:`cosim.buildings`), ``setback_m`` from the road edges and
    ``size_m`` on a side, so occlusion geometry can be swept on any network.
    """

    enabled: bool = Field(
        default=True,
        description="False removes every building, parked and waiting vehicle for sensing (twin runs).",
    )
    buildings: Literal["network", "generated"] = Field(
        default="network", description="Building source: the network's polygon file or generated corners."
    )
    setback_m: float = Field(default=0.75, ge=0, description="Generated buildings: gap to the road edge, m.")
    size_m: float = Field(default=4.0, gt=0, description="Generated buildings: side length, m.")


class ConflictConfig(FrozenModel):
    """When a run without a collision is a near miss: any SSM measure past its threshold
    (:mod:`cosim.conflicts`; SUMO's SSM device logs an encounter from TTC < 3 s, DRAC > 3 m/s2 or
    PET < 2 s, far looser than a conflict a driver would call close).

    Defaults from the traffic-conflict literature: TTC below 1.5 s marks a serious conflict in the
    Swedish Traffic Conflict Technique (Hyden 1987); PET below 1 s is Allen et al.'s (1978) conflict
    level; DRAC above 3.35 m/s2 is the AASHTO comfortable-braking limit Archer (2005) uses as the
    conflict threshold. Times are kept as published: at QCar scale the cars are slower but so short
    that the times stay comparable.
    """

    near_miss_ttc_s: float = Field(1.5, gt=0, description="Near miss if the run's minimum TTC is below this.")
    near_miss_pet_s: float = Field(1.0, gt=0, description="Near miss if the run's PET is below this.")
    near_miss_drac_mps2: float = Field(
        3.35, gt=0, description="Near miss if the run's maximum DRAC exceeds this."
    )

    def crossed(self, min_ttc_s: float, pet_s: float, max_drac_mps2: float) -> bool:
        """Whether any measure is past its threshold (NaN never counts): the near-miss rule, used by
        the labels (``cosim.runner``) and by the planner of ``reactive`` near misses."""
        return bool(
            min_ttc_s < self.near_miss_ttc_s
            or pet_s < self.near_miss_pet_s
            or max_drac_mps2 > self.near_miss_drac_mps2
        )


class SimulateConfig(FrozenModel):
    """Everything a ``simulate`` call needs besides the network, run count and seed."""

    sim: SimConfig = SimConfig()
    scenario: ScenarioConfig = ScenarioConfig()
    conflicts: ConflictConfig = ConflictConfig()
    occlusion: OcclusionConfig = OcclusionConfig()
    sensors: SensorsConfig = SensorsConfig()
    v2v: V2VConfig = V2VConfig()


def load_simulate_config(config_file: Path | None = None, sets: Sequence[str] = ()) -> SimulateConfig:
    """Defaults, then the YAML file, then ``--set`` overrides; validated into a :class:`SimulateConfig`."""
    data = read_yaml_mapping(config_file) if config_file is not None else {}
    data = apply_overrides(data, sets, SimulateConfig)
    source = str(config_file) if config_file is not None and not sets else ""
    return validate(SimulateConfig, data, source)
