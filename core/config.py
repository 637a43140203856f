"""The config toolkit every package shares: one frozen base model, one ``--set`` parser, one
validation-error formatter.

- :class:`FrozenModel`: immutable, unknown keys rejected, attribute docstrings as field descriptions.
- :func:`parse_set` / :func:`apply_overrides`: ``dotted.key=value`` with the value parsed as YAML. A
  value that is not valid YAML, or a key the schema does not have, is a :class:`ConfigError` naming
  the key. Sub-trees typed as free-form dicts (``dict[str, Any]``) accept any key there; their owner
  validates them.
- :func:`set_path`: the same override from a Python value (no string round trip), for derived configs.
- :func:`error_lines` / :func:`format_validation_error`: pydantic errors as
  ``path.to.field: what was expected, got X``, every error or the first one.
"""

from __future__ import annotations

import json
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from core.errors import ConfigError, SightlineError

M = typing.TypeVar("M", bound=BaseModel)


class FrozenModel(BaseModel):
    """Base of every config section and file schema: immutable, unknown keys rejected."""

    model_config = ConfigDict(frozen=True, extra="forbid", use_attribute_docstrings=True)


def parse_set(item: str) -> tuple[list[str], Any]:
    """Split ``"a.b.c=value"`` into the key path and the YAML-parsed value."""
    key, sep, raw = item.partition("=")
    path = key.strip().split(".")
    if not sep or not key.strip() or any(not part for part in path):
        raise ConfigError(f"--set {item!r}: expected dotted.key=value")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ConfigError(f"--set {key.strip()}: value {raw!r} is not valid YAML ({problem})") from None
    return path, value


def _model_of(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model class an annotation holds (``M``, ``M | None``), or None for anything else."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        models = [m for m in map(_model_of, typing.get_args(annotation)) if m is not None]
        return models[0] if len(models) == 1 else None
    return None


def check_key(schema: type[BaseModel], path: Sequence[str]) -> None:
    """Raise :class:`ConfigError` unless ``path`` names a field of ``schema`` (free-form dict fields
    accept any key below them)."""
    model: type[BaseModel] | None = schema
    for i, part in enumerate(path):
        if model is None:
            return
        field = model.model_fields.get(part)
        if field is None:
            where = ".".join(path[: i + 1])
            valid = ", ".join(model.model_fields)
            raise ConfigError(f"--set {'.'.join(path)}: unknown key {where!r}; valid here: {valid}")
        model = _model_of(field.annotation)
        if model is None and i < len(path) - 1 and not _free_form(field.annotation):
            raise ConfigError(f"--set {'.'.join(path)}: {'.'.join(path[: i + 1])!r} takes a value, not keys")


def _free_form(annotation: Any) -> bool:
    origin = typing.get_origin(annotation) or annotation
    return origin in (dict, Mapping) or annotation is Any


def set_path(data: dict[str, Any], path: Sequence[str], value: Any) -> None:
    """``data[path[0]]...[path[-1]] = value`` in place, creating the dicts on the way."""
    node = data
    for part in path[:-1]:
        child = node.get(part)
        if not isinstance(child, dict):
            child = {}
            node[part] = child
        node = child
    node[path[-1]] = value


def deep_copy(data: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of nested mappings (leaves shared), as plain dicts."""
    return {k: deep_copy(v) if isinstance(v, Mapping) else v for k, v in data.items()}


def apply_overrides(
    data: Mapping[str, Any], items: Sequence[str], schema: type[BaseModel] | None = None
) -> dict[str, Any]:
    """A copy of ``data`` with each ``--set`` item applied in order; with ``schema``, keys are checked
    against it first (:func:`check_key`)."""
    result = deep_copy(data)
    for item in items:
        path, value = parse_set(item)
        if schema is not None:
            check_key(schema, path)
        set_path(result, path, value)
    return result


def with_values(
    data: Mapping[str, Any], values: Mapping[str, Any], schema: type[BaseModel] | None = None
) -> dict[str, Any]:
    """A copy of ``data`` with ``{"dotted.key": value}`` applied in order (values already parsed)."""
    result = deep_copy(data)
    for key, value in values.items():
        path = key.split(".")
        if schema is not None:
            check_key(schema, path)
        set_path(result, path, value)
    return result


def read_yaml(path: Path, what: str = "config file", error: type[SightlineError] = ConfigError) -> Any:
    """Parse a YAML file (safe loader); a missing file or bad syntax raises ``error`` naming the file
    and, where YAML knows it, the line and column."""
    if not path.is_file():
        raise error(f"{path}: {what} not found")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise error(f"{path}: invalid YAML{where}: {problem}") from None


def read_yaml_mapping(
    path: Path, what: str = "config file", error: type[SightlineError] = ConfigError
) -> dict[str, Any]:
    """:func:`read_yaml` for a file that must hold a mapping (an empty file is ``{}``)."""
    data = read_yaml(path, what, error)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise error(f"{path}: expected a mapping, got {type(data).__name__}")
    return data


def _got(value: Any) -> str:
    if isinstance(value, dict | list) and len(json.dumps(value, default=str)) > 60:
        return f", got a {type(value).__name__}"
    return f", got {value!r}"


def error_lines(exc: ValidationError, prefix: str = "") -> list[str]:
    """Every pydantic error as ``path.to.field: message, got X`` (``prefix`` joined before the path)."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"])
        path = ".".join(p for p in (prefix, loc) if p) or "(root)"
        msg = " ".join(str(err["msg"]).split()).removeprefix("Value error, ")
        got = "" if err["type"] == "missing" else _got(err.get("input"))
        lines.append(f"{path}: {msg}{got}")
    return lines


def format_validation_error(exc: ValidationError, source: str = "") -> str:
    """The first error of :func:`error_lines`, as ``[source: ]path.to.field: message, got X``."""
    first = error_lines(exc)[0]
    return f"{source}: {first}" if source else first


def validate(schema: type[M], data: Any, source: str = "") -> M:
    """``schema.model_validate(data)`` with a failure raised as one-line :class:`ConfigError`."""
    try:
        return schema.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, source)) from None
