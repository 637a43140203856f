"""Typed configuration of the model package (pydantic v2, frozen, no extra keys).

:class:`TrainConfig` has four sections: ``data`` (dataset building), ``model`` (network), ``train``
(optimisation) and ``eval`` (cross-validation). :func:`build_config` applies dotted ``key=value``
overrides (values parsed as YAML) to the default dict before validation, so every field can be set
from the command line and mistakes are reported by key.
"""

from __future__ import annotations

import os
from enum import StrEnum
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator, model_validator

from sightline.core.config import FrozenModel, apply_overrides, format_validation_error
from sightline.core.errors import ConfigError
from sightline.core.qcar import QCAR_LENGTH_M, QCAR_WIDTH_M
from sightline.models.errors import TrainConfigError


class WindowConfig(FrozenModel):
    """Which frames of a track form one training/evaluation sequence.

    ``anchor="event"``: collision runs use the ``length`` frames ending at the collision frame,
    non-collision runs the ``length`` frames ending at the closest approach (min ``gt_d_m``), so both
    classes end at a close encounter and the window end is no cue. ``"end"``: the last ``length``
    frames of the track. ``"full"``: the whole track (``length`` ignored; collision tracks cut at the
    collision frame).

    ``warmup="track"``: the model reads the track from its first frame and only the window's frames are
    supervised and evaluated, so the recurrent state matches scoring whole runs; ``"none"``: the
    sequence starts at the window (the paper's isolated 15-frame scenarios).
    """

    length: int = Field(15, ge=2)
    """Frames per sequence (ignored with ``anchor: full``)."""
    anchor: Literal["event", "end", "full"] = "event"
    """Where a sequence ends: at the collision or closest approach (event), at the track's end, or the
    whole track (full)."""
    warmup: Literal["track", "none"] = "track"
    """Read the track from its first frame and supervise the window only (track), or start at the
    window (none: the paper's isolated scenarios)."""


class LabelConfig(FrozenModel):
    """Per-frame label: ``"run"`` = the run's collision flag on every frame (paper); ``"horizon"`` =
    1 on frames of a collision run at most ``horizon_s`` seconds before the collision frame."""

    kind: Literal["run", "horizon"] = "run"
    """The run's collision flag on every frame (run, the paper), or 1 only within ``horizon_s`` of the
    collision (horizon)."""
    horizon_s: float = Field(2.0, gt=0)
    """With ``kind: horizon``: how long before the collision frames are labelled 1."""


class DataConfig(FrozenModel):
    """Dataset options: features, missing-frame handling, windows, labels.

    Features per frame are eq. (11) ``[d_m, theta_rad, psi_rad, v_mps]``; ``angles="sincos"`` (default)
    feeds each angle as its sine and cosine, which removes the jump of psi at +-pi (on a 400-run cross4
    set it raised LSTM AUC from 0.74 to 0.79); ``"raw"`` feeds the radians as in the paper.
    ``mode_onehot`` adds three channels (ego, coop, none),
    ``message_age`` adds ``v2v_age_s`` (0 when absent). Frames with mode none (and the NaN psi/v of a
    track's first frame) hold the last observed value of the track; before any observation the
    normalised value is 0 (the training mean).

    Times (``label.horizon_s``, TTA) are frames times the frame period of the data itself
    (:attr:`models.tables.DataFolder.frame_dt_s`), so no rate is configured here.

    ``features="gt"`` trains and scores the model on the ground-truth relative geometry
    (``gt_d_m, gt_theta_rad, gt_psi_rad, gt_v_mps``) at every frame, as if the target were always
    observed exactly: the **oracle**, whose gap to the same model on ``"fused"`` (the perceived
    features, the default) is what perception costs.
    """

    features: Literal["fused", "gt"] = "fused"
    """The perceived features (fused) or the ground truth (gt: the oracle)."""
    angles: Literal["raw", "sincos"] = "sincos"
    """Angles as their sine and cosine (no jump at +-pi), or as radians (raw, the paper)."""
    mode_onehot: bool = False
    """Add three channels saying each frame's fused mode (ego, coop, none)."""
    message_age: bool = False
    """Add the V2V message age ``v2v_age_s`` (0 when absent) as a channel."""
    v2v_ttc: bool = False
    """Add what V2V intent sharing gives the ego (frame column ``v2v_ttc_s``,
    :data:`core.tables.INTENT_COLUMNS`: the SSM TTC along both routes from the target's last message) as
    two channels: ``v2v_inv_ttc_hz`` = 1 / TTC, capped at :data:`models.dataset.INV_TTC_CAP_HZ`, 0 where
    no collision is predicted, and ``v2v_ttc_known`` (1 where a message gave it). Beyond the paper,
    whose broadcasts carry kinematics only: off by default."""
    ego_speed: bool = False
    """Add the ego's own speed (frame column ``ego_speed_mps``: odometry, which every car has) as an
    input channel, observed on every frame. On by default for ``ttc``, which needs it."""
    window: WindowConfig = WindowConfig()
    label: LabelConfig = LabelConfig()
    min_prefix: int = Field(2, ge=1)
    """Prefixes shorter than this (frames) are not supervised; shorter tracks are dropped."""


class ModelKind(StrEnum):
    """The model kinds :data:`models.nets.REGISTRY` builds (a test keeps the two equal). Defined here so
    configs and study files validate without importing torch; add a model by adding its builder there
    and its member here."""

    GRU = "gru"
    LSTM = "lstm"
    TCN = "tcn"
    TTC = "ttc"


MODEL_NAMES: tuple[str, ...] = tuple(k.value for k in ModelKind)
""":class:`ModelKind`'s values, in order (what an unknown name's error lists)."""


def check_model_name(name: str) -> str:
    """``name`` if it is in :data:`MODEL_NAMES`, else ``ValueError`` listing the valid ones."""
    if name not in MODEL_NAMES:
        raise ValueError(f"unknown model {name!r}; valid: {', '.join(MODEL_NAMES)}")
    return name


def _limit(name: str, default: int) -> int:
    return int(os.environ.get(f"SIGHTLINE_MODEL_MAX_{name}", default))


MAX_HIDDEN = _limit("HIDDEN", 4096)
"""Most ``model.hidden`` units (the environment variable ``SIGHTLINE_MODEL_MAX_HIDDEN`` raises it)."""
MAX_LAYERS = _limit("LAYERS", 16)
"""Most ``model.layers`` (``SIGHTLINE_MODEL_MAX_LAYERS`` raises it)."""
MAX_KERNEL_SIZE = _limit("KERNEL_SIZE", 64)
"""Longest ``model.kernel_size`` (``SIGHTLINE_MODEL_MAX_KERNEL_SIZE`` raises it)."""
MAX_CHANNELS = _limit("CHANNELS", 4096)
"""Most ``model.channels`` (``SIGHTLINE_MODEL_MAX_CHANNELS`` raises it)."""
MAX_LEVELS = _limit("LEVELS", 16)
"""Most ``model.levels`` (``SIGHTLINE_MODEL_MAX_LEVELS`` raises it)."""
MAX_PARAMETERS = _limit("PARAMETERS", 50_000_000)
"""Most weights a network may have (:meth:`ModelConfig.parameter_count`), checked before anything is
allocated: 200 MB of float32 (``SIGHTLINE_MODEL_MAX_PARAMETERS`` raises it)."""
MAX_RECEPTIVE_FIELD = _limit("RECEPTIVE_FIELD", 4096)
"""Most frames a ``tcn`` looks back (``1 + 2 (kernel_size - 1) (2**levels - 1)``), which sets the
padding every sequence gets (``SIGHTLINE_MODEL_MAX_RECEPTIVE_FIELD`` raises it)."""
INPUT_CHANNELS_BOUND = 16
"""More input channels than any :class:`DataConfig` gives (:func:`models.dataset.n_channels`): the
input width :meth:`ModelConfig.parameter_count` assumes when it checks :data:`MAX_PARAMETERS`."""


class ModelConfig(FrozenModel):
    """Network options. ``name`` is one of :data:`MODEL_NAMES` (built by :data:`models.nets.REGISTRY`).

    Sizes are bounded before anything is allocated (a model folder's ``config.json`` is data): each
    field by its limit, the whole net by :data:`MAX_PARAMETERS` weights and a ``tcn`` by
    :data:`MAX_RECEPTIVE_FIELD` frames; an environment variable raises each limit."""

    name: str = "lstm"
    """The model kind (in a study: ``model.kinds``)."""
    hidden: int = Field(64, ge=1, le=MAX_HIDDEN)
    """Hidden units of the recurrent layers (lstm, gru); at most :data:`MAX_HIDDEN` (4096, the
    environment variable ``SIGHTLINE_MODEL_MAX_HIDDEN`` raises it)."""
    layers: int = Field(1, ge=1, le=MAX_LAYERS)
    """Stacked recurrent layers (lstm, gru); at most :data:`MAX_LAYERS` (16,
    ``SIGHTLINE_MODEL_MAX_LAYERS`` raises it)."""
    dropout: float = Field(0.0, ge=0, lt=1)
    """Dropout between layers."""
    kernel_size: int = Field(3, ge=2, le=MAX_KERNEL_SIZE)
    """Causal convolution kernel length (tcn); at most :data:`MAX_KERNEL_SIZE` (64,
    ``SIGHTLINE_MODEL_MAX_KERNEL_SIZE`` raises it)."""
    channels: int = Field(32, ge=1, le=MAX_CHANNELS)
    """Channels per convolution level (tcn); at most :data:`MAX_CHANNELS` (4096,
    ``SIGHTLINE_MODEL_MAX_CHANNELS`` raises it)."""
    levels: int = Field(3, ge=1, le=MAX_LEVELS)
    """Dilated convolution levels (tcn); at most :data:`MAX_LEVELS` (16, ``SIGHTLINE_MODEL_MAX_LEVELS``
    raises it)."""
    ttc_length_m: float = Field(QCAR_LENGTH_M, gt=0)
    """Length of the boxes the ``ttc`` baseline extrapolates (the QCar's, as cosim's
    ``scenario.vehicle.length_m``)."""
    ttc_width_m: float = Field(QCAR_WIDTH_M, gt=0)
    """Width of those boxes (the QCar's, as ``scenario.vehicle.width_m``)."""

    @field_validator("name")
    @classmethod
    def _known(cls, value: str) -> str:
        return check_model_name(value)

    def parameter_count(self, in_ch: int = INPUT_CHANNELS_BOUND) -> int:
        """Weights of the network this config builds on ``in_ch`` input channels (biases included;
        the ``ttc`` baseline has four numbers)."""
        if self.name in (ModelKind.LSTM, ModelKind.GRU):
            gates = 4 if self.name == ModelKind.LSTM else 3
            h = self.hidden
            rnn = sum(gates * h * ((in_ch if k == 0 else h) + h + 2) for k in range(self.layers))
            return rnn + h + 1
        if self.name == ModelKind.TCN:
            c, k = self.channels, self.kernel_size
            total = c + 1
            for i in range(self.levels):
                n_in = in_ch if i == 0 else c
                total += c * n_in * k + c + c * c * k + c + (c * n_in + c if n_in != c else 0)
            return total
        return 4

    def receptive_field(self) -> int:
        """Frames the ``tcn`` looks back (1 for the others)."""
        if self.name != ModelKind.TCN:
            return 1
        return 1 + 2 * (self.kernel_size - 1) * (2**self.levels - 1)

    @model_validator(mode="after")
    def _bounded(self) -> ModelConfig:
        params = self.parameter_count()
        if params > MAX_PARAMETERS:
            raise ValueError(
                f"{self.name} with these sizes has about {params:,} weights, more than "
                f"{MAX_PARAMETERS:,} (models.config.MAX_PARAMETERS; SIGHTLINE_MODEL_MAX_PARAMETERS raises it)"
            )
        frames = self.receptive_field()
        if frames > MAX_RECEPTIVE_FIELD:
            raise ValueError(
                f"tcn with kernel_size {self.kernel_size} and {self.levels} levels looks back "
                f"{frames:,} frames, more than {MAX_RECEPTIVE_FIELD:,} (models.config.MAX_RECEPTIVE_FIELD; "
                "SIGHTLINE_MODEL_MAX_RECEPTIVE_FIELD raises it)"
            )
        return self


class OptimConfig(FrozenModel):
    """Optimisation. ``earliness_tau_s``: weight collision frames by ``exp(-max(0, t_c - t) / tau)``
    (accident-anticipation exponential loss); ``None`` = uniform. ``label_flip``: fraction of collision
    training sequences relabelled as non-collision (test data stays clean). ``val_share``:
    validation-based early stopping: about that share of the training runs (grouped by run, stratified
    by collision, seeded) is held out, the loss on them is measured after every epoch, training stops
    after ``patience`` epochs without a new best, and the net of the best epoch is kept; the same runs
    choose the operating point (``eval.operating_point: held_out``, the default). 0 trains all
    ``epochs`` on all runs (then the operating point must be ``fixed`` or ``cv``)."""

    epochs: int = Field(40, ge=1)
    """Passes over the training sequences (the most, with ``val_share``)."""
    batch_size: int = Field(64, ge=1)
    """Sequences per optimiser step."""
    batching: Literal["random", "length", "recurrent"] = "random"
    """Batches of each epoch: ``random`` (a seeded permutation), ``length`` (similar lengths together,
    batches in seeded random order: less padding, faster, other weights) or ``recurrent``: ``length``
    for the recurrent nets (LSTM, GRU), whose cost is per padded step (a 5-fold CV measured 39 % / 49 %
    less CPU), ``random`` for the others (the TCN gained 3 % and its recall moved outside its CI). No
    shipped study uses it: on paper_replication Table I stayed inside its fold CIs, but the final GRU's
    cell metrics moved beyond theirs (false alarms 0.10 -> 0.24 on one protocol)."""
    lr: float = Field(3e-3, gt=0)
    """Adam learning rate."""
    weight_decay: float = Field(0.0, ge=0)
    """L2 weight decay."""
    grad_clip: float | None = Field(1.0, gt=0)
    """Largest gradient norm (null: no clipping)."""
    earliness_tau_s: float | None = Field(None, gt=0)
    """Weight collision frames by exp(-max(0, t_c - t) / tau) (null: uniform weights)."""
    pos_weight: float | None = Field(None, gt=0)
    """Weight of the collision class in the loss (null: 1)."""
    label_flip: float = Field(0.0, ge=0, le=1)
    """Share of collision training sequences relabelled as non-collision (test data stays clean)."""
    val_share: float = Field(0.25, ge=0, le=0.5)
    """Share of training runs held out for early stopping and the operating point (0: train all
    epochs on all runs)."""
    patience: int = Field(5, ge=1)
    """With ``val_share``: epochs without a new best validation loss before training stops."""
    seed: int = 0
    """Seed of the initial weights, batch order, dropout and folds."""
    num_threads: int = Field(1, ge=1)
    """Torch compute threads."""


class EvalConfig(FrozenModel):
    """Cross-validation: ``folds``-fold StratifiedGroupKFold by run; decisions at ``threshold``.

    ``target_false_alarm``: the operating point of a warning system: per fold, the threshold at which
    at most this share of the *training* runs without a collision would alarm; the test fold's
    detection rate, false-alarm rate and TTA at it are reported beside the fixed-threshold ones."""

    folds: int = Field(5, ge=2)
    """Cross-validation folds (grouped by run, stratified by collision)."""
    threshold: float = Field(0.5, gt=0, lt=1)
    """Risk above which a frame warns."""
    target_false_alarm: float = Field(0.1, ge=0, le=1)
    """The warning-system operating point: the share of held-out training runs (``false_alarm_on``)
    allowed to alarm."""
    operating_point: Literal["fixed", "held_out", "cv"] = "held_out"
    """Where the trained model's decision threshold comes from. ``held_out`` (default):
    chosen once the model is trained, on the training runs that ``train.val_share`` keeps out of the fit
    (never on evaluation data): by default the lowest threshold at which at most ``target_false_alarm``
    of those runs that end safely alarm, which is the highest run-level detection at that false-alarm
    rate (:func:`models.evaluation.choose_operating_point`). The model folder records it
    (``meta.json``, ``fit_info.operating_threshold``) and every decision of the model uses it
    (:attr:`models.training.TrainedModel.threshold`). ``cv``: chosen the same way on the
    cross-validation test folds' run scores, pooled (each run scored by the fold model that did not see
    it); needs the cross-validation (a study's ``model.cv_folds``, ``sightline train --folds``).
    ``fixed``: ``threshold``, as given. ``operating_rule`` says which threshold is chosen, and
    ``false_alarm_on`` on which runs a false alarm counts."""
    operating_rule: Literal["false_alarm", "detection", "max_f1", "cost"] = "false_alarm"
    """The operating point's target (:func:`models.metrics.choose_threshold`): ``false_alarm``, the
    highest run-level detection at a false-alarm rate <= ``target_false_alarm``; ``detection``, the
    fewest false alarms at a detection >= ``target_detection``; ``max_f1``, the highest run-level F1;
    ``cost``, the fewest ``cost_ratio * missed collisions + false alarms``."""
    target_detection: float = Field(0.8, gt=0, le=1)
    """``operating_rule: detection``: the share of collision runs that must be warned."""
    cost_ratio: float = Field(10.0, gt=0)
    """``operating_rule: cost``: what a missed collision costs, in false alarms."""
    false_alarm_on: Literal["safe", "non_collision"] = "safe"
    """The runs a false alarm is counted on when the operating point is chosen: ``safe`` runs only
    (default: a warned near miss is reported as such, not as a false alarm, and is neither counted
    nor in the denominator), or every run without a collision (stricter: near misses count too). The
    model folder records both rates and the near misses' warned share."""


class TrainConfig(FrozenModel):
    """Everything a training run needs; saved as ``config.json`` in the model folder."""

    data: DataConfig = DataConfig()
    model: ModelConfig = ModelConfig()
    train: OptimConfig = OptimConfig()
    eval: EvalConfig = EvalConfig()

    @model_validator(mode="before")
    @classmethod
    def _ttc_ego_speed_default(cls, data: Any) -> Any:
        """``data.ego_speed`` defaults to true for ``model.name: ttc`` (its TTC moves the ego too)."""
        if not isinstance(data, dict):
            return data
        model = data.get("model")
        name = model.get("name") if isinstance(model, dict) else getattr(model, "name", None)
        section = data.get("data")
        if name == ModelKind.TTC and (
            section is None or (isinstance(section, dict) and "ego_speed" not in section)
        ):
            data = {**data, "data": {**(section or {}), "ego_speed": True}}
        return data

    @model_validator(mode="after")
    def _ttc_needs_ego_speed(self) -> TrainConfig:
        if self.model.name == ModelKind.TTC and not self.data.ego_speed:
            raise ValueError("data.ego_speed: model ttc needs the ego's own speed (true)")
        return self

    @model_validator(mode="after")
    def _held_out_needs_runs(self) -> TrainConfig:
        if self.eval.operating_point == "held_out" and self.train.val_share <= 0:
            raise ValueError(
                "eval.operating_point: held_out chooses the threshold on the training runs that "
                "train.val_share holds out; set train.val_share > 0"
            )
        return self


def build_config(
    base: dict[str, Any] | TrainConfig | None = None, sets: list[str] | None = None
) -> TrainConfig:
    """Validate ``base`` (the default config if ``None``; a partial dict is merged over the defaults)
    with the ``--set`` overrides applied in order (:func:`core.config.apply_overrides`).

    Raises :class:`TrainConfigError` naming the first bad key.
    """
    data = base.model_dump() if isinstance(base, TrainConfig) else dict(base or {})
    try:
        data = apply_overrides(data, sets or [], TrainConfig)
    except ConfigError as exc:
        raise TrainConfigError(str(exc)) from None
    return validate_config(data)


def validate_config(data: dict[str, Any], strict: bool = False) -> TrainConfig:
    """``TrainConfig.model_validate`` with errors turned into a one-line :class:`TrainConfigError`;
    ``strict`` (a model folder's ``config.json``) takes no value of another type (no ``"64"`` or
    ``true`` for a number)."""
    try:
        return TrainConfig.model_validate(data, strict=strict)
    except ValidationError as exc:
        raise TrainConfigError(f"config {format_validation_error(exc)}") from None
