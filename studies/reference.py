"""The study file reference, generated from the schema so it cannot drift: every key of a study file
(path, type, default, unit, allowed values, whether it can be swept, what it does) and the study
folder's outputs (:data:`studies.outputs.STUDY_OUTPUTS`).

``sightline study reference`` prints :func:`reference_markdown`; ``docs/study-reference.md`` is its
output, and a test keeps the two equal. The walk starts at :class:`studies.schema.StudySpec`; the
cell-config sections a study holds as plain mappings (``sim`` ... ``model``) are described by the
models that validate them (:class:`studies.schema.CellConfig`, and ``model.config`` by
:class:`models.config.TrainConfig`). A key is sweepable when :func:`studies.schema.sweepable` says so,
the test the sweep validation applies.
"""

from __future__ import annotations

import enum
import re
import types
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel
from pydantic.fields import FieldInfo

from sightline.models.config import MODEL_NAMES, TrainConfig
from sightline.sensors.config import CAMERA_PRESETS, RIGS, CameraConfig, rig_cameras
from sightline.studies.executors import EXECUTORS
from sightline.studies.glossary import TERMS
from sightline.studies.outputs import STUDY_OUTPUTS
from sightline.studies.schema import DEFAULT_TRAIN_PENETRATION, CellConfig, StudySpec, sweepable

UNIT_SUFFIXES = (
    ("_mps2", "m/s²"),
    ("_mps", "m/s"),
    ("_dbm", "dBm"),
    ("_db", "dB"),
    ("_hz", "Hz"),
    ("_rad", "rad"),
    ("_px", "px"),
    ("_m", "m"),
    ("_s", "s"),
)
"""A key's unit from its name's suffix (the project's naming rule: units are in names), longest first."""

SKIPPED = frozenset({"model.config.model.name"})
"""Keys the schema has but a study may not set (the kind goes in ``model.kinds``)."""


@dataclass(frozen=True)
class Row:
    """One key of the reference."""

    key: str
    type: str
    default: str
    unit: str
    allowed: str
    sweep: str
    description: str


def unit_of(name: str) -> str:
    """The unit a key's last part names (``max_range_m`` -> ``m``), or ``""``."""
    return next((unit for suffix, unit in UNIT_SUFFIXES if name.endswith(suffix)), "")


def _plain(value: Any) -> Any:
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def _yaml(value: Any) -> str:
    """``value`` in YAML flow style, floats with 6 significant digits."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_yaml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_yaml(v) for v in value) + "]"
    return str(value) if value != "" else '""'


def _default(field: FieldInfo) -> str:
    if field.is_required():
        return "required"
    value = field.get_default(call_default_factory=True)
    if isinstance(value, tuple) and value and all(isinstance(c, CameraConfig) for c in value):
        rig = next((name for name in RIGS if rig_cameras(name) == value), None)
        if rig is not None:
            return rig
    return _yaml(_plain(value))


def _args(annotation: Any) -> tuple[Any, ...]:
    return tuple(a for a in typing.get_args(annotation) if a is not Ellipsis)


def _is_union(annotation: Any) -> bool:
    return typing.get_origin(annotation) in (typing.Union, types.UnionType)


def _type(annotation: Any) -> str:
    """A reader's name for a field's type."""
    if _is_union(annotation):
        parts = [a for a in typing.get_args(annotation) if a is not type(None)]
        text = " or ".join(_type(a) for a in parts)
        return f"{text} or null" if len(parts) < len(typing.get_args(annotation)) else text
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        return "text"
    if annotation is Any:
        return "value"
    if origin in (tuple, list):
        (item,) = _args(annotation) or (Any,)
        return "list" if item is Any else f"list of {_type(item)}"
    if origin is dict:
        value = _args(annotation)[1]
        return "mapping" if value is Any else f"mapping of {_type(value)}s"
    if isinstance(annotation, type):
        if issubclass(annotation, enum.Enum):
            return "text"
        if issubclass(annotation, BaseModel):
            required = [n for n, f in annotation.model_fields.items() if f.is_required()]
            return f"{annotation.__name__} ({', '.join(required)})" if required else "mapping"
        names = {bool: "true/false", int: "integer", float: "number", str: "text", Path: "path"}
        return names.get(annotation, annotation.__name__)
    return "value"


def _choices(annotation: Any) -> list[str]:
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        return [str(a) for a in typing.get_args(annotation)]
    if origin in (tuple, list) or _is_union(annotation):
        return [c for a in _args(annotation) for c in _choices(a)]
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        return [str(m.value) for m in annotation]
    return []


def _number(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if value > 10**6 and value & (value - 1) == 0:
        return f"2^{value.bit_length() - 1}"
    return f"{value:,}"


def _bounds(field: FieldInfo) -> list[str]:
    out = []
    for meta in field.metadata:
        for attr, sign in (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<")):
            value = getattr(meta, attr, None)
            if isinstance(value, int | float):
                out.append(f"{sign} {_number(value)}")
        least = getattr(meta, "min_length", None)
        if isinstance(least, int) and least > 0:
            unit = "character" if field.annotation is str else "item"
            out.append(f"at least {least} {unit}{'s' if least > 1 else ''}")
        pattern = getattr(meta, "pattern", None)
        if pattern:
            out.append(f"pattern `{pattern}`")
    return out


def _allowed(key: str, field: FieldInfo) -> str:
    choices = list(NAMED_VALUES.get(key, ())) or _choices(field.annotation)
    bounds = _bounds(field)
    if _item_model(field.annotation) is CameraConfig:
        return f"a rig ({', '.join(RIGS)}), or a list of presets ({', '.join(CAMERA_PRESETS)}) and mappings"
    return "; ".join(p for p in (" \\| ".join(choices), ", ".join(bounds)) if p)


NAMED_VALUES: dict[str, tuple[str, ...]] = {
    "model.kinds": MODEL_NAMES,
    "execution.executor": tuple(EXECUTORS),
}
"""Keys whose valid values a registry holds rather than their type (checked by a validator)."""


_ROLE = re.compile(r":(?:data|class|func|mod|meth|attr):`~?([^`]+)`")


_ABBREVIATIONS = frozenset({"e.g.", "i.e.", "eq.", "eqs.", "accel.", "vs.", "cf.", "fig.", "approx."})
"""Words ending in a full stop that end no sentence."""


def first_sentence(text: str) -> str:
    """The first sentence of a docstring or description, on one line, in Markdown."""
    flat = " ".join(text.split())
    flat = _ROLE.sub(lambda m: f"`{m.group(1)}`", flat).replace("``", "`")
    for end in re.finditer(r"[.!?](?=\s)", flat):
        word = flat[: end.end()].rsplit(" ", 1)[-1].lower()
        if word not in _ABBREVIATIONS:
            flat = flat[: end.end()]
            break
    return flat.replace("|", "\\|")


def _doc(model: type[BaseModel]) -> str:
    return first_sentence(model.__doc__ or "")


def _sub_model(annotation: Any) -> type[BaseModel] | None:
    """The model a field holds (``M`` or ``M | None``) when its keys are set one by one: every field of
    it has a default. A model with required fields (a distribution's ``mean``/``std``) is one value."""
    if _is_union(annotation):
        found = [m for m in map(_sub_model, typing.get_args(annotation)) if m is not None]
        return found[0] if len(found) == 1 else None
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return None if any(f.is_required() for f in annotation.model_fields.values()) else annotation
    return None


def _item_model(annotation: Any) -> type[BaseModel] | None:
    """``M`` of a ``tuple[M, ...]`` field (the cameras of a rig)."""
    if typing.get_origin(annotation) in (tuple, list):
        args = _args(annotation)
        if len(args) == 1 and isinstance(args[0], type) and issubclass(args[0], BaseModel):
            return args[0]
    return None


def _sweep_cell(key: str) -> str:
    return "yes" if "[]" not in key and sweepable(key) else "no"


def model_rows(model: type[BaseModel], prefix: str = "") -> Iterator[Row]:
    """The rows of ``model``'s fields under ``prefix`` (nested sections after their own row)."""
    for name, field in model.model_fields.items():
        key = f"{prefix}{name}"
        if key in SKIPPED:
            continue
        annotation = field.annotation
        sub = _sub_model(annotation)
        item = _item_model(annotation)
        description = first_sentence(field.description or "") or (_doc(sub) if sub else "")
        if sub is not None:
            yield Row(key, "section", "", "", "", "its keys", description)
            yield from model_rows(sub, f"{key}.")
            continue
        kind = "rig name or list of cameras" if item is CameraConfig else _type(annotation)
        yield Row(
            key, kind, _default(field), unit_of(name), _allowed(key, field), _sweep_cell(key), description
        )
        if item is not None:
            yield from model_rows(item, f"{key}[].")


SECTIONS = ("sim", "scenario", "conflicts", "occlusion", "sensors", "v2v", "model")
"""The study's cell-config sections, held as mappings by :class:`StudySpec` and validated by the
section models of :class:`CellConfig`."""


def study_rows() -> dict[str, list[Row]]:
    """Every key of a study file, grouped by section (``""``: the top level), in the schema's order."""
    groups: dict[str, list[Row]] = {"": []}
    for name, field in StudySpec.model_fields.items():
        if name in SECTIONS:
            section = CellConfig.model_fields[name].annotation
            assert isinstance(section, type) and issubclass(section, BaseModel)  # a schema invariant
            rows = list(model_rows(section, f"{name}."))
            if name == "model":
                at = next(i for i, r in enumerate(rows) if r.key == "model.config") + 1
                rows[at:at] = list(model_rows(TrainConfig, "model.config."))
            groups[name] = rows
            continue
        if name == "perception":
            field = CellConfig.model_fields[name]
        sub = _sub_model(field.annotation)
        if sub is not None:
            groups[name] = list(model_rows(sub, f"{name}."))
        else:
            groups[""].append(_top_row(name, field))
    return groups


def _top_row(name: str, field: FieldInfo) -> Row:
    return Row(
        name,
        _type(field.annotation),
        _default(field),
        unit_of(name),
        _allowed(name, field),
        _sweep_cell(name),
        first_sentence(field.description or ""),
    )


def _table(rows: list[Row]) -> list[str]:
    out = [
        "| Key | Type | Default | Unit | Allowed | Sweep | Description |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        default = f"`{r.default}`" if r.default else ""
        out.append(
            f"| `{r.key}` | {r.type} | {default} | {r.unit} | {r.allowed} | {r.sweep} | {r.description} |"
        )
    return out


def _section_doc(name: str) -> str:
    if name in SECTIONS:
        annotation = CellConfig.model_fields[name].annotation
        assert isinstance(annotation, type) and issubclass(annotation, BaseModel)
        return _doc(annotation)
    annotation = StudySpec.model_fields[name].annotation
    assert isinstance(annotation, type) and issubclass(annotation, BaseModel)
    return _doc(annotation)


FIRST_STUDY = """\
name: first
networks: [cross4]
sweep:
  grid:
    v2v.penetration: [0, 0.5, 1]
"""
"""The smallest useful study: V2V penetration 0, 50% and 100% on one network, every other key at its
default (a test validates it)."""


def value_models(model: type[BaseModel] = CellConfig) -> list[type[BaseModel]]:
    """The models below ``model`` given as one value (a distribution: every field required), in the
    order they first appear."""
    found: list[type[BaseModel]] = []
    for field in model.model_fields.values():
        for arg in (field.annotation, *typing.get_args(field.annotation)):
            if not (isinstance(arg, type) and issubclass(arg, BaseModel)):
                continue
            inner = [arg] if _sub_model(arg) is None and _item_model(field.annotation) is None else []
            for m in [*inner, *value_models(arg)]:
                if m not in found:
                    found.append(m)
    return found


def reference_markdown() -> str:
    """``docs/study-reference.md``: every study key and the study folder's outputs, in Markdown."""
    groups = study_rows()
    share = DEFAULT_TRAIN_PENETRATION
    values = [
        f"  - `{m.__name__}` ({', '.join(m.model_fields)}): {first_sentence(m.__doc__ or '')}"
        for m in value_models()
    ]
    lines = [
        "# Study file reference",
        "",
        "<!-- Generated by `sightline study reference` from studies/schema.py and studies/outputs.py;",
        "     do not edit by hand (tests/test_study_reference.py checks it). -->",
        "",
        "A study is one YAML file: the networks, the runs per cell, the simulate-config sections, the",
        "model to train and a sweep. `sightline study init study.yaml` writes a commented starting one;",
        "`sightline study validate FILE` checks it (every problem on one line, exit code 2) and",
        "`sightline study run FILE` runs it. The smallest useful study sweeps one key on one network:",
        "",
        "```yaml",
        *FIRST_STUDY.splitlines(),
        "```",
        "",
        "How to read the tables:",
        "",
        "- **Key**: a dotted path; `v2v.penetration` is written `v2v: {penetration: 0.5}` in the file,",
        "  and as the dotted key itself under `sweep.grid`, `sweep.zip` and `model.train_set`. `[]`",
        "  marks the keys of each item of a list (the cameras of `sensors.cameras`).",
        "- **Type**: a `section` row holds the keys below it. A distribution is one mapping of its keys",
        "  (a sweep may also set one of them, the others keep their defaults):",
        *values,
        "- **Default**: the value when the key is left out; `required` keys must be given.",
        "- **Unit**: from the key's name (`_m` metres, `_s` seconds, `_mps` m/s, `_hz` Hz, `_rad`",
        "  radians, `_px` pixels, `_db` dB).",
        "- **Allowed**: the values a text key takes, or the bounds of a number.",
        "- **Sweep**: `yes` if the key may be listed under `sweep.grid` (every combination) or",
        "  `sweep.zip` (row by row) with a list of values: `sweep: {grid: {v2v.penetration: [0, 1]}}`.",
        "  A list given at the key itself is refused with that hint. The keys of a list item are swept",
        "  by sweeping the whole list (`sensors.cameras: [qcar_csi_front, d435_rgb]`).",
        "",
        "An unknown key is refused with the closest valid ones (`v2v.penetraton: unknown key; did you",
        "mean 'v2v.penetration'?`).",
        "",
        "Defaults that depend on the study:",
        "",
        "- **Training penetration.** When `model.train_set` sets no `v2v.penetration`, the models are",
        "  trained per network (`model.retrain: per_network`) and at the study's own penetration they",
        "  would see only cooperative tracks while some cell or twin scores ego-only ones (a sweep of",
        "  `v2v.penetration` down to 0, `evaluation.twins`), the training runs use",
        f"  `v2v.penetration: {share:g}`: about half of the pairs cooperative (both ends equipped,",
        f"  {share:g}² = {share * share:.2f}) and half ego only. Set",
        "  `model.train_set: {v2v.penetration: ...}` to choose; a training set at penetration 1 that",
        "  would score ego-only tracks is refused.",
        "- **`model.config.data.ego_speed`** is true for the `ttc` model, which needs the ego's speed.",
        "",
        "## Top level",
        "",
        *_table(groups[""]),
    ]
    for name, rows in groups.items():
        if not name:
            continue
        lines += ["", f"## {name}", "", _section_doc(name), "", *_table(rows)]
    lines += [
        "",
        "## The study folder",
        "",
        "What `sightline study run FILE --out DIR` writes into `DIR` (`studies/outputs.py`). `*` is one",
        "path part: a cell id (`c001_cross4_penetration-0.5`), a training set (`train_cross4`), a twin",
        "(`reference`, `ego_only`), a model kind (`lstm`) or a model folder (`lstm-<fingerprint>`).",
        "",
        "| Path | What it is |",
        "|---|---|",
        *(f"| `{pattern}` | {text} |" for pattern, text in STUDY_OUTPUTS),
        "",
        "## The columns of the study's tables",
        "",
        "What each column of `summary.csv` (with `_lo`/`_hi` 95% bounds), `summary_long.parquet`",
        "(`metric` column), `answer.csv` and `runs_long.parquet` means, and the header the report shows",
        "for it (`studies/glossary.py`: the report's glossary and README's are the same table). A",
        "`summary.csv` column of a model other than the study's first kind carries its kind as a prefix",
        "(`gru_f1`).",
        "",
        "| Column | Report header | Level | Meaning |",
        "|---|---|---|---|",
        *(f"| `{t.name}` | {t.header} | {t.level} | {t.text} |" for t in TERMS),
    ]
    return "\n".join(lines) + "\n"
