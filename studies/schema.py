"""The study file: a pydantic schema (frozen, unknown keys rejected) and its loader.

A study names the networks, the runs per cell, the simulate-config sections (``sim``, ``scenario``,
``sensors``, ``v2v``), a parametric ``occlusion`` section, the ``model`` to train or load, the
``evaluation`` options, the ``execution`` defaults and a ``sweep`` (``grid`` and ``zip`` over dotted
keys of the cell config). Every problem is reported as ``path.to.field: what was expected, got X``.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import itertools
import json
import math
import re
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, Literal, Self, TypeVar

from pydantic import Field, PrivateAttr, ValidationError, field_validator, model_validator

from sightline.core.config import (
    FrozenModel,
    error_lines,
    key_problem,
    model_at,
    read_yaml,
    reported_errors,
    with_values,
)
from sightline.core.errors import ConfigError
from sightline.core.outputs import NAME_PATTERN
from sightline.cosim.config import SimulateConfig

TRAIN_RUN_ID_BASE = 10_000_000
"""Training runs use run ids from here on, so run ``i`` of a cell and training run ``j`` never share a
random stream (``SeedSequence(seed, spawn_key=(id,))``)."""


class ModelVariant(StrEnum):
    """What a study's model reads: the perceived features, the ground truth (the oracle) or the
    perceived features with the V2V intent channels."""

    PERCEIVED = "perceived"
    ORACLE = "oracle"
    INTENT = "intent"


MODEL_VARIANTS: dict[ModelVariant, dict[str, Any]] = {
    ModelVariant.PERCEIVED: {},
    ModelVariant.ORACLE: {"data.features": "gt"},
    ModelVariant.INTENT: {"data.v2v_ttc": True},
}
"""The training variants of a study's model kinds (``model.oracle``, ``model.intent``) and the
:class:`models.config.TrainConfig` keys each sets; ``perceived`` is the model cells are scored with."""


def model_variant_of(train_config: Mapping[str, Any]) -> ModelVariant:
    """The variant a training config (a model folder's ``config.json``, as a dict) was trained as: the
    first of :data:`MODEL_VARIANTS` whose keys it holds with the variant's values, else ``perceived``
    (how the report tells a folder's variant when its ``metrics.json`` does not record it)."""
    for variant, values in MODEL_VARIANTS.items():
        if values and all(_dotted(train_config, key) == value for key, value in values.items()):
            return variant
    return ModelVariant.PERCEIVED


def _dotted(tree: Mapping[str, Any], key: str) -> Any:
    node: Any = tree
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


class ModelSection(FrozenModel):
    """Which model(s) to train and how.

    ``kinds``: keys of :data:`models.nets.REGISTRY` (lstm, gru, tcn, ttc); the first one is the primary
    model (its scores go to ``scores.parquet``'s main rows and the figures). ``retrain``: one model per
    network (trained on ``train_runs`` runs of the base config), per cell (``train_runs`` runs of the
    cell's own config) or ``none`` (load ``path``). ``config``: a :class:`models.config.TrainConfig`
    dict (``data``, ``model``, ``train``, ``eval``) without ``model.name``. ``cv_folds`` > 0 also runs
    k-fold cross-validation on each training set (the paper's Table I); with ``oracle`` each kind is
    also cross-validated on the ground-truth features (``data.features: gt``), a row of its own in
    Table I: the gap between a model and its oracle is what perception costs. With ``intent`` each
    kind is also cross-validated with the V2V intent channels (``data.v2v_ttc``: the TTC along both
    routes when broadcasts carry the sender's route, beyond the paper), a row of its own too. Cells are
    scored with the perceiving models; the other variants are Table I rows only.
    """

    kinds: tuple[str, ...] = Field(default=("lstm",), min_length=1)
    """Model kinds to train, distinct; the first is the primary model (its scores fill the figures)."""
    retrain: Literal["per_network", "per_cell", "none"] = "per_network"
    """One model per network (trained on the base config), one per cell (on the cell's own config),
    or none (load ``model.path``)."""
    path: Path | None = None
    """A trained model folder (with ``model.pt``) to load; only with ``retrain: none``."""
    train_runs: int = Field(default=100, ge=4)
    """Training runs per training set (their run ids start at 10,000,000, apart from the cells')."""
    cv_folds: int = Field(default=0, ge=0)
    """More than 0: also k-fold cross-validate each kind on its training set (the paper's Table I)."""
    oracle: bool = False
    """Also cross-validate each kind on the ground-truth features (a Table I row; needs ``cv_folds``)."""
    intent: bool = False
    """Also cross-validate each kind with the V2V intent channels (a Table I row; needs ``cv_folds``
    and the ``pipeline`` perception)."""
    config: dict[str, Any] = Field(default_factory=dict)
    """The training config (``data``, ``model``, ``train``, ``eval``; ``sightline train``'s keys),
    without ``model.name``."""
    _train_configs: dict[tuple[str, str], Any] = PrivateAttr(default_factory=dict)
    train_set: dict[str, Any] = Field(default_factory=dict)
    """Dotted simulate-config keys set on the training runs only (``sim``, ``scenario``, ``conflicts``,
    ``sensors``, ``v2v``, ``occlusion``), e.g. ``occlusion.enabled: false`` trains on the network
    without its buildings and evaluates with them: the paper's protocol, whose model learns on
    unoccluded scenarios and meets the occluded intersection as a test case. Without
    ``v2v.penetration`` here, a per-network model that would otherwise train only on cooperative
    tracks but score ego-only ones trains at :data:`DEFAULT_TRAIN_PENETRATION`."""

    @field_validator("kinds")
    @classmethod
    def _known(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        from sightline.models.config import check_model_name

        for kind in value:
            check_model_name(kind)
        if len(set(value)) != len(value):
            raise ValueError("model kinds must be distinct")
        return value

    @field_validator("train_set")
    @classmethod
    def _train_set(cls, value: dict[str, Any]) -> dict[str, Any]:
        for key in value:
            if not isinstance(key, str) or key.split(".")[0] not in SimulateConfig.model_fields:
                raise ValueError(
                    f"train_set key {key!r}: expected a dotted key of one of the sections "
                    f"{', '.join(SimulateConfig.model_fields)}"
                )
            problem = key_problem(SimulateConfig, key.split("."))
            if problem is not None:
                raise ValueError(problem)
        return value

    @field_validator("config")
    @classmethod
    def _train_config(cls, value: dict[str, Any]) -> dict[str, Any]:
        from sightline.models.config import TrainConfig

        if "name" in (value.get("model") or {}):
            raise ValueError("set the model kind in model.kinds, not model.config.model.name")
        try:
            TrainConfig.model_validate(value)
        except ValidationError as exc:
            raise ValueError(error_lines(exc, schema=TrainConfig)[0]) from None
        return value

    @field_validator("path")
    @classmethod
    def _path(cls, value: Path | None) -> Path | None:
        if value is not None and not (value / "model.pt").is_file():
            raise ValueError(f"{value}: not a model folder (no model.pt)")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> ModelSection:
        if self.retrain == "none" and self.path is None:
            raise ValueError("retrain: none needs model.path (a trained model folder)")
        if self.retrain != "none" and self.path is not None:
            raise ValueError("model.path is only used with retrain: none")
        if self.retrain == "none" and len(self.kinds) > 1:
            raise ValueError("retrain: none loads one model; give a single kind")
        for flag in (ModelVariant.ORACLE, ModelVariant.INTENT):
            if getattr(self, flag) and self.cv_folds == 0:
                raise ValueError(f"{flag}: its Table I rows are cross-validated; set model.cv_folds > 0")
        op = ((self.config.get("eval") or {}) if isinstance(self.config.get("eval"), dict) else {}).get(
            "operating_point"
        )
        if op == "cv" and self.retrain != "none" and self.cv_folds == 0:
            raise ValueError(
                "config.eval.operating_point: cv chooses the threshold on the cross-validation's test "
                "folds; set model.cv_folds > 0"
            )
        from sightline.models.config import TrainConfig

        for kind in self.kinds:
            for variant in self.variants():
                values: dict[str, Any] = {"model.name": kind, **MODEL_VARIANTS[ModelVariant(variant)]}
                try:
                    cfg = TrainConfig.model_validate(with_values(self.config, values))
                except ValidationError as exc:
                    raise ValueError(
                        f"config for {kind}: {error_lines(exc, schema=TrainConfig)[0]}"
                    ) from None
                self._train_configs[(kind, variant)] = cfg
        return self

    def variants(self) -> tuple[ModelVariant, ...]:
        """The :data:`MODEL_VARIANTS` this section trains for each kind, ``perceived`` first."""
        return (ModelVariant.PERCEIVED, *(v for v in tuple(MODEL_VARIANTS)[1:] if getattr(self, v)))

    def train_config(self, kind: str, variant: str = ModelVariant.PERCEIVED) -> Any:
        """The :class:`models.config.TrainConfig` for ``kind`` in ``variant`` (of :data:`MODEL_VARIANTS`:
        the oracle reads the ground-truth features, intent the V2V intent channels too), validated once
        with this section."""
        return self._train_configs[(kind, ModelVariant(variant))]


class Evaluation(FrozenModel):
    """Per-cell evaluation options.

    ``twins``: also perceive every run without buildings (reference) and, where V2V is on, with
    buildings but without V2V (ego only), for the warning time lost (WTL) and the time V2V recovers.
    Off by default: the twins' tracks are ego-only, so the models must have trained on ego-only
    tracks too (a training penetration below 1; the study is refused otherwise).
    ``bootstrap``: resamples of runs for the 95% CIs of P/R/F1/AUC and the median TTA.
    """

    twins: bool = False
    """Also perceive every run without buildings and, with V2V, without V2V (the WTL and the time V2V
    recovers)."""
    bootstrap: int = Field(default=200, ge=0, le=10_000)
    """Resamples of runs for the 95% CIs (0: no intervals)."""
    threshold: float | None = Field(default=None, gt=0, lt=1)
    """Risk above which a run is warned (null: the model's threshold, by default the one chosen on its
    held-out training runs, ``eval.operating_point``)."""
    matched_false_alarm: float | None = Field(default=None, gt=0, lt=1)
    """Also compare every pair at a matched false-alarm rate (``answer.csv`` rows named ``... thresholds
    matched post hoc``): each side (cell, twin) at its own threshold, the lowest at which at most this
    share of its safe runs warn, chosen on the evaluation runs themselves (null: no such rows)."""


class Execution(FrozenModel):
    """Defaults for ``study run`` (the command-line options override them)."""

    executor: str = "local"
    """Where tasks run: ``local`` (a process pool) or ``ray``."""
    workers: int = Field(default=2, ge=1)
    """Worker processes (local) or CPUs (Ray)."""
    chunk_runs: int = Field(default=8, ge=1, le=1000, description="Runs per task and per stored chunk.")
    retries: int = Field(default=2, ge=0, le=20, description="Ray task retries after a worker dies.")
    address: str | None = None
    """Ray cluster address (``auto`` or ``HOST:PORT``); null starts a local Ray."""

    @field_validator("executor")
    @classmethod
    def _executor(cls, value: str) -> str:
        from sightline.studies.executors import EXECUTORS

        if value not in EXECUTORS:
            raise ValueError(f"unknown executor {value!r}; valid: {', '.join(sorted(EXECUTORS))}")
        return value


class Limits(FrozenModel):
    """Size limits checked before anything is expanded or allocated; raise them here if a study is
    meant to be that large."""

    max_cells: int = Field(default=1000, ge=1, description="Most cells (networks x sweep points).")
    max_runs_per_cell: int = Field(default=100_000, ge=1, description="Most runs per cell.")


class Sweep(FrozenModel):
    """``grid``: every combination of the listed values; ``zip``: lists of one length, taken row by
    row; the cells are grid points x zip rows (x networks). Keys are dotted keys of the cell config."""

    grid: dict[str, list[Any]] = Field(default_factory=dict)
    """Dotted cell-config key -> list of values; the cells are every combination."""
    zip: dict[str, list[Any]] = Field(default_factory=dict)
    """Dotted cell-config key -> list of values, all lists of one length, taken row by row."""

    @model_validator(mode="after")
    def _shape(self) -> Sweep:
        for part in ("grid", "zip"):
            for key, values in getattr(self, part).items():
                if not values:
                    raise ValueError(f"{part}.{key}: a sweep needs at least one value, got []")
        both = set(self.grid) & set(self.zip)
        if both:
            raise ValueError(f"key {sorted(both)[0]!r} is in both grid and zip")
        lengths = {len(v) for v in self.zip.values()}
        if len(lengths) > 1:
            raise ValueError(f"zip lists must have one length, got lengths {sorted(lengths)}")
        return self

    @property
    def keys(self) -> list[str]:
        return list(self.grid) + list(self.zip)

    def points(self) -> list[dict[str, Any]]:
        """The value dicts of the cells (grid product, then zip rows); ``[{}]`` when nothing is swept."""
        grid_keys = list(self.grid)
        grid = list(itertools.product(*(self.grid[k] for k in grid_keys))) or [()]
        zip_keys = list(self.zip)
        rows = list(zip(*(self.zip[k] for k in zip_keys), strict=True)) if zip_keys else [()]
        return [
            {**dict(zip(grid_keys, g, strict=True)), **dict(zip(zip_keys, z, strict=True))}
            for g in grid
            for z in rows
        ]


class CellConfig(SimulateConfig):
    """Everything that may differ between cells: the simulate config plus the model and perception."""

    model: ModelSection = ModelSection()
    perception: Literal["auto", "pipeline", "los"] = Field(
        default="auto",
        description="pipeline: sensors.pipeline (camera/LiDAR/V2V); los: ground truth with line-of-sight "
        "occlusion and Bernoulli V2V; auto: pipeline when installed.",
    )

    _training: CellConfig | None = PrivateAttr(default=None)

    def simulate_dict(self) -> dict[str, Any]:
        """The :class:`cosim.config.SimulateConfig` dict of this cell."""
        return self.model_dump(mode="json", include=set(SimulateConfig.model_fields))

    def simulate_config(self) -> SimulateConfig:
        """This cell's :class:`cosim.config.SimulateConfig` (its sections, already validated: no
        validation runs again)."""
        return SimulateConfig.model_construct(**{k: getattr(self, k) for k in SimulateConfig.model_fields})

    def training_config(self) -> CellConfig:
        """The config of this cell's training runs: ``model.train_set`` applied (and then emptied),
        validated once with this config."""
        return self if self._training is None else self._training

    def twin(self, twin: Twin) -> CellConfig:
        """This config as perception twin ``twin`` sees it (:data:`TWIN_VALUES`), validated here: the
        study builds each cell's twins once (:attr:`Cell.variants`)."""
        if twin == Twin.MAIN:
            return self
        return CellConfig.model_validate(with_values(self.model_dump(mode="json"), TWIN_VALUES[twin]))

    @model_validator(mode="after")
    def _intent_needs_the_pipeline(self) -> CellConfig:
        if self.model.intent and self.perception == "los":
            raise ValueError("model.intent: needs perception pipeline (los computes no V2V intent TTC)")
        return self

    @model_validator(mode="after")
    def _valid_training_config(self) -> CellConfig:
        if self.model.train_set:
            values = {**self.model.train_set, "model.train_set": {}}
            try:
                self._training = CellConfig.model_validate(with_values(self.model_dump(mode="json"), values))
            except ValidationError as exc:
                raise ValueError(f"model.train_set: {error_lines(exc)[0]}") from None
        return self


class Twin(StrEnum):
    """Perception twins of a cell's runs: the cell itself, without buildings (and V2V), and with
    buildings but without V2V. The trajectories are the same (they draw only from the scenario and
    driver streams)."""

    MAIN = "main"
    REFERENCE = "reference"
    EGO_ONLY = "ego_only"


TWIN_VALUES: dict[Twin, dict[str, Any]] = {
    Twin.MAIN: {},
    Twin.REFERENCE: {"occlusion.enabled": False, "v2v.penetration": 0.0},
    Twin.EGO_ONLY: {"v2v.penetration": 0.0},
}
"""The dotted keys each twin sets on the cell's config."""


@dataclass(frozen=True)
class Cell:
    """One point of the sweep on one network, resolved once when the study is validated.

    ``values``: the swept keys' values; ``config``: the cell's config with them applied; ``variants``:
    the perception twins the evaluation needs (:class:`Twin`, ``main`` first) and their configs."""

    index: int
    id: str
    network: str
    values: dict[str, Any]
    config: CellConfig
    variants: Mapping[str, CellConfig]


def _slug(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value)
    return re.sub(r"[^A-Za-z0-9.]+", "_", text).strip("_")[:24] or "x"


def network_key(network: str) -> str:
    """The network as it may appear in a folder name: a shipped name as it is, a folder path as a slug
    plus a hash of the path (two folders never share a key, and no key is a path)."""
    if NAME_PATTERN.match(network):
        return network
    slug = _slug(network).lstrip("._-") or "net"
    return f"{slug}_{hashlib.sha256(network.encode()).hexdigest()[:8]}"


def cell_id(index: int, network: str, values: dict[str, Any]) -> str:
    """``c003_cross4_setback_m-0.3_penetration-0.5``: index, network, last key part and value."""
    parts = [f"c{index:03d}", _slug(network)]
    parts += [f"{key.split('.')[-1]}-{_slug(v)}" for key, v in values.items()]
    return "_".join(parts)


class StudyProblemsError(ValueError):
    """The problems a whole-study check found, one line each (:func:`study_problems` lists them all)."""

    def __init__(self, lines: list[str]) -> None:
        super().__init__("; ".join(lines))
        self.lines = lines


class StudySpec(FrozenModel):
    """A study file."""

    name: str = Field(min_length=1, pattern=NAME_PATTERN.pattern, description="A name, not a path.")
    description: str = ""
    """One paragraph: the question the study asks (``sightline study list`` shows it)."""
    seed: int = Field(default=0, ge=0, lt=2**63)
    """Seed of every run and of the bootstrap; the same seed gives the same study."""
    networks: tuple[str, ...] = Field(min_length=1)
    """Shipped network names (``sightline nets list``) or network folders; each is a set of cells."""
    runs: int = Field(default=100, ge=1, description="Evaluation runs per cell.")
    perception: Literal["auto", "pipeline", "los"] = "auto"
    sim: dict[str, Any] = Field(default_factory=dict)
    scenario: dict[str, Any] = Field(default_factory=dict)
    conflicts: dict[str, Any] = Field(default_factory=dict)
    occlusion: dict[str, Any] = Field(default_factory=dict)
    sensors: dict[str, Any] = Field(default_factory=dict)
    v2v: dict[str, Any] = Field(default_factory=dict)
    model: dict[str, Any] = Field(default_factory=dict)
    evaluation: Evaluation = Evaluation()
    execution: Execution = Execution()
    sweep: Sweep = Sweep()
    limits: Limits = Limits()

    @model_validator(mode="after")
    def _within_limits(self) -> StudySpec:
        if self.runs > self.limits.max_runs_per_cell:
            raise ValueError(
                f"runs {self.runs}: more than limits.max_runs_per_cell ({self.limits.max_runs_per_cell})"
            )
        cells = len(self.networks) * max(1, math.prod(len(v) for v in self.sweep.grid.values()))
        if self.sweep.zip:
            cells *= len(next(iter(self.sweep.zip.values())))
        if cells > self.limits.max_cells:
            raise ValueError(f"{cells} cells: more than limits.max_cells ({self.limits.max_cells})")
        return self

    @field_validator("networks")
    @classmethod
    def _networks(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        from sightline.cosim.errors import NetworkError
        from sightline.cosim.networks import resolve_network

        for name in value:
            try:
                resolve_network(name)
            except NetworkError as exc:
                raise ValueError(str(exc)) from None
        if len(set(value)) != len(value):
            raise ValueError("networks must be distinct")
        return value

    _base: CellConfig | None = PrivateAttr(default=None)
    _cells: tuple[Cell, ...] = PrivateAttr(default=())

    @model_validator(mode="after")
    def _resolve(self) -> StudySpec:
        """Build the base cell and every cell (sweep values and twins applied) once, and check them
        all: every problem is one line of a :class:`StudyProblemsError`. Where the models would train
        only on cooperative tracks and score ego-only ones, and ``model.train_set`` leaves the
        penetration to the defaults, the per-network training set takes
        :data:`DEFAULT_TRAIN_PENETRATION` instead of refusing the study: the base config (what
        per-network training reads) is validated again with it, the cells are not (a cell's own
        ``model.train_set`` matters only to per-cell training, where no such default applies)."""
        base, cells = self._build()
        problems = _coverage_problems(self, base, cells)
        if problems and _default_mix_applies(base):
            train_set = {**base.model.train_set, "v2v.penetration": DEFAULT_TRAIN_PENETRATION}
            base = CellConfig.model_validate(
                {**self.base_cell_dict(), "model": {**self.model, "train_set": train_set}}
            )
            problems = _coverage_problems(self, base, cells)
        if problems:
            raise StudyProblemsError(problems)
        self._base, self._cells = base, cells
        return self

    def _build(self) -> tuple[CellConfig, tuple[Cell, ...]]:
        try:
            base = CellConfig.model_validate(self.base_cell_dict())
        except ValidationError as exc:
            raise StudyProblemsError(_lines_with_hints(exc, CellConfig)) from None
        cells: list[Cell] = []
        try:
            for network in self.networks:
                for values in self.sweep.points():
                    data = with_values(self.base_cell_dict(), values, CellConfig)
                    config = CellConfig.model_validate(data)
                    twins: dict[str, CellConfig] = {t: config.twin(t) for t in cell_twins(self, config)}
                    index = len(cells)
                    cells.append(Cell(index, cell_id(index, network, values), network, values, config, twins))
        except (ValidationError, ConfigError):
            raise StudyProblemsError(_sweep_problems(self)) from None
        return base, tuple(cells)

    @property
    def base(self) -> CellConfig:
        """The unswept cell config (what per-network training uses; its ``model.train_set`` holds
        :data:`DEFAULT_TRAIN_PENETRATION` where that default applies)."""
        assert self._base is not None  # set by the validator of every StudySpec
        return self._base

    @property
    def cells(self) -> tuple[Cell, ...]:
        """Every cell, networks outermost, then the sweep's points (:meth:`Sweep.points`)."""
        return self._cells

    def model_copy(self, *, update: Mapping[str, Any] | None = None, deep: bool = False) -> Self:
        """A copy with ``update`` applied, validated (and its cells built) again: pydantic's plain copy
        would keep the cells of the original."""
        return self.model_validate({**self.model_dump(), **(update or {})})

    def base_cell_dict(self) -> dict[str, Any]:
        """The cell-config sections as the file gives them."""
        return {
            "sim": self.sim,
            "scenario": self.scenario,
            "conflicts": self.conflicts,
            "occlusion": self.occlusion,
            "sensors": self.sensors,
            "v2v": self.v2v,
            "model": self.model,
            "perception": self.perception,
        }

    def digest(self) -> str:
        """SHA-256 of the resolved study (what ``--resume`` checks against the manifest); an unset
        ``evaluation.matched_false_alarm`` (a report-only key, newer than many study folders) is left
        out, so those folders keep their digest."""
        data = self.model_dump(mode="json")
        if data["evaluation"].get("matched_false_alarm") is None:
            del data["evaluation"]["matched_false_alarm"]
        text = json.dumps(data, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


DEFAULT_TRAIN_PENETRATION = 0.7
"""The training runs' ``v2v.penetration`` when ``model.train_set`` does not set one, the models are
trained per network (``retrain: per_network``, the default) and at the cells' own penetration they
would see only cooperative tracks while some cell or twin scores ego-only ones (a sweep of
``v2v.penetration`` down to 0, ``evaluation.twins``). At 0.7 about half of the pairs are cooperative
(both ends equipped: 0.7² = 0.49) and half ego only, the mix the shipped penetration studies train on.
A study that sets ``model.train_set: {v2v.penetration: 1}``, or trains per cell, is refused instead
(:func:`_coverage_problems`)."""


def _default_mix_applies(base: CellConfig) -> bool:
    return base.model.retrain == "per_network" and "v2v.penetration" not in base.model.train_set


def sweepable(key: str) -> bool:
    """Whether the dotted ``key`` may be swept (``sweep.grid``, ``sweep.zip``): any key of the cell
    config (:class:`CellConfig`: the simulate-config sections, ``model`` and ``perception``), a
    sub-model's key included; what the sweep validation accepts."""
    return key_problem(CellConfig, key.split(".")) is None


def _sweep_hint(loc: tuple[str | int, ...], value: Any, schema: type[FrozenModel]) -> str | None:
    """The hint for a sweep written in the wrong place: a list given to a sweepable key that takes one
    value (``v2v: {penetration: [0, 1]}``), a dotted key at the top level or right under ``sweep``,
    or a nested mapping under ``sweep.grid``/``sweep.zip`` instead of one dotted key."""
    if not loc or not all(isinstance(p, str) for p in loc):
        return None
    parts = [str(p) for p in loc]
    key = ".".join(parts)
    if parts[0] == "sweep" and len(parts) == 2 and sweepable(parts[1]):
        return (
            "swept keys go under sweep.grid (every combination) or sweep.zip (row by row): "
            f"sweep: {{grid: {{{parts[1]}: {_got_value(value)}}}}}"
        )
    if parts[0] == "sweep" and len(parts) == 3 and parts[1] in ("grid", "zip") and isinstance(value, dict):
        inner = next(iter(value), "key")
        shown = _got_value(value.get(inner))
        return f"give one dotted key per swept field: sweep: {{{parts[1]}: {{{parts[2]}.{inner}: {shown}}}}}"
    if len(parts) == 1 and "." in key and sweepable(key):
        if isinstance(value, list):
            shown = _got_value(value)
            return f"a dotted key: sweeps go under sweep.grid, e.g. sweep: {{grid: {{{key}: {shown}}}}}"
        head, *rest = key.split(".")
        nested = f"{{{rest[-1]}: {json.dumps(value)}}}"
        for part in reversed(rest[:-1]):
            nested = f"{{{part}: {nested}}}"
        return (
            f"a dotted key: give a fixed value in its section, {head}: {nested}, or sweep it under sweep.grid"
        )
    if (
        isinstance(value, list)
        and parts[0] != "sweep"
        and sweepable(key)
        and not _takes_a_list(schema, parts)
    ):
        return (
            f"to sweep it, give its values under sweep.grid: sweep: {{grid: {{{key}: {_got_value(value)}}}}}"
        )
    return None


def _got_value(value: Any) -> str:
    return json.dumps(value) if isinstance(value, list) and len(json.dumps(value)) <= 40 else "[...]"


def _takes_a_list(schema: type[FrozenModel], parts: list[str]) -> bool:
    """Whether the field at ``parts`` holds a sequence (a list there is a value, not a sweep)."""
    parent = model_at(schema, parts[:-1])
    field = parent.model_fields.get(parts[-1]) if parent is not None else None
    if field is None:
        return False
    return _is_sequence(field.annotation)


def _is_sequence(annotation: Any) -> bool:
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return any(_is_sequence(a) for a in typing.get_args(annotation))
    return origin in (tuple, list)


def _lines_with_hints(exc: ValidationError, schema: type[FrozenModel]) -> list[str]:
    """:func:`core.config.error_lines` (unknown keys with their closest valid ones), each line ending
    with :func:`_sweep_hint` where a sweep was written in the wrong place."""
    lines = error_lines(exc, schema=schema)
    out = []
    for err, line in zip(reported_errors(exc), lines, strict=True):
        hint = _sweep_hint(tuple(err["loc"]), err.get("input"), schema)
        if hint and err["type"] == "extra_forbidden":
            line = f"{'.'.join(str(p) for p in err['loc'])}: unknown key here"
        out.append(f"{line}; {hint}" if hint else line)
    return out


def cell_twins(study: StudySpec, cfg: CellConfig) -> tuple[Twin, ...]:
    """``main`` plus the twins the evaluation needs (reference without buildings; ego only with V2V)."""
    out = [Twin.MAIN]
    if study.evaluation.twins and cfg.occlusion.enabled:
        out.append(Twin.REFERENCE)
        if cfg.v2v.penetration > 0:
            out.append(Twin.EGO_ONLY)
    return tuple(out)


def _sweep_problems(study: StudySpec) -> list[str]:
    """Which sweep values make a cell invalid: each value applied alone to the base cell dict (called
    only when a cell failed, to name the key and value); an unknown key names the closest valid ones."""
    problems: list[str] = []
    base = study.base_cell_dict()
    for part in ("grid", "zip"):
        for key, values in getattr(study.sweep, part).items():
            problem = key_problem(CellConfig, key.split("."))
            if problem is not None:
                problems.append(f"sweep.{part}.{key}: {problem}")
                continue
            for i, value in enumerate(values):
                data = with_values(base, {key: value}, CellConfig)
                try:
                    CellConfig.model_validate(data)
                except ValidationError as exc:
                    for line in error_lines(exc, schema=CellConfig):
                        problems.append(f"sweep.{part}.{key}[{i}]: {line}")
    return problems or ["sweep: a combination of the swept values gives an invalid cell"]


def _coverage_problems(study: StudySpec, base_cfg: CellConfig, cells: tuple[Cell, ...]) -> list[str]:
    """Models trained only on cooperative tracks must not score ego-only ones. At
    ``v2v.penetration`` 1 every training track carries V2V from its first frame (on the ideal channel
    the fused mode is never ``none``), so a cell at a lower penetration, or the ``ego_only`` and
    ``reference`` twins (V2V off), feed the model inputs it never saw: measured on paper_replication
    (penetration-1 LSTM, cross4), both twins alarmed on every safe run from the first frame, so the
    warning time lost read 0.00 s and V2V seemed to cost 1.1 s. One line for the first such cell."""
    if base_cfg.model.retrain == "none":
        return []
    for cell in cells:
        trained = (cell.config if cell.config.model.retrain == "per_cell" else base_cfg).training_config()
        if trained.v2v.penetration < 1:
            continue
        pen = cell.config.v2v.penetration
        where = [f"cells at v2v.penetration {pen:g}"] if pen < 1 else []
        if study.evaluation.twins and cell.config.occlusion.enabled:
            where.append("the ego_only and reference twins (evaluation.twins)")
        if where:
            return [
                "model.train_set: the models train at v2v.penetration 1 (every track cooperative) but "
                f"would score ego-only tracks ({' and '.join(where)}); train on a mix, e.g. "
                "model.train_set: {v2v.penetration: 0.7} with model.config.data.mode_onehot: true "
                "(the default for per-network models when model.train_set sets no v2v.penetration)"
            ]
    return []


S = TypeVar("S", bound="StudySpec")


def study_problems(data: Any, cls: type[S] = StudySpec) -> tuple[S | None, list[str]]:  # type: ignore[assignment]
    """Validate a parsed study mapping as ``cls``: (the study or None, every problem as one line; an
    unknown key names the closest valid ones, a sweep in the wrong place says where sweeps go)."""
    if not isinstance(data, dict):
        return None, [f"(root): expected a mapping of study fields, got {type(data).__name__}"]
    try:
        return cls.model_validate(data), []
    except ValidationError as exc:
        whole = [e for e in exc.errors() if isinstance((e.get("ctx") or {}).get("error"), StudyProblemsError)]
        if whole:
            return None, [line for e in whole for line in e["ctx"]["error"].lines]
        return None, _lines_with_hints(exc, cls)


def shipped_studies() -> dict[str, Path]:
    """The studies shipped with the package (``studies/*.yaml``, package data): name -> file."""
    root = importlib.resources.files("sightline.studies")
    found = {}
    for entry in root.iterdir():
        if entry.name.endswith(".yaml") and entry.is_file():
            found[entry.name.removesuffix(".yaml")] = Path(str(entry))
    return dict(sorted(found.items()))


def resolve_study_file(path: Path | str) -> Path:
    """``path`` if it is a file, else the shipped study of that name (``quickstart``); otherwise a
    :class:`ConfigError` listing the shipped studies."""
    path = Path(path)
    if path.is_file():
        return path
    shipped = shipped_studies()
    if path.name == str(path) and path.name.removesuffix(".yaml") in shipped:
        return shipped[path.name.removesuffix(".yaml")]
    raise ConfigError(
        f"{path}: study file not found (give a path or a shipped study: {', '.join(shipped) or 'none'})"
    )


def read_study_yaml(path: Path) -> Any:
    """Parse the YAML of a study file (a path or a shipped study's name, :func:`resolve_study_file`);
    a missing file or bad syntax is a :class:`ConfigError`."""
    return read_yaml(resolve_study_file(path), "study file")


def load_study(path: Path | str, cls: type[S] = StudySpec) -> S:  # type: ignore[assignment]
    """Read a study file (or a shipped study by name) and validate it once as ``cls``; raises
    :class:`ConfigError` with the first problem."""
    study, problems = study_problems(read_study_yaml(Path(path)), cls)
    if study is None:
        more = (
            f" (and {len(problems) - 1} more: run `sightline study validate {path}`)"
            if len(problems) > 1
            else ""
        )
        raise ConfigError(f"{path}: {problems[0]}{more}")
    return study
