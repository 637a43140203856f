"""The config toolkit every package shares: one frozen base model, one ``--set`` parser, one
validation-error formatter.

- :class:`FrozenModel`: immutable, unknown keys rejected, attribute docstrings as field descriptions.
- :func:`parse_set` / :func:`apply_overrides`: ``dotted.key=value`` with the value parsed as YAML. A
  value that is not valid YAML, or a key the schema does not have, is a :class:`ConfigError` naming
  the key. Sub-trees typed as free-form dicts (``dict[str, Any]``) accept any key there; their owner
  validates them.
- :func:`set_path`: the same override from a Python value (no string round trip), for derived configs.
- :func:`error_lines` / :func:`format_validation_error`: pydantic errors as
  ``path.to.field: what was expected, got X``, every error or the first one; an unknown key names the
  closest valid ones (:func:`did_you_mean`).
"""

from __future__ import annotations

import difflib
import json
import os
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, ValidationInfo, field_validator

from sightline.core.errors import ConfigError, SightlineError

M = typing.TypeVar("M", bound=BaseModel)


class FrozenModel(BaseModel):
    """Base of every config section and file schema: immutable, unknown keys rejected, no NaN or
    infinity, and no true/false where a number goes (pydantic would read ``runs: true`` as 1)."""

    model_config = ConfigDict(frozen=True, extra="forbid", use_attribute_docstrings=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_for_a_number(cls, value: Any, info: ValidationInfo) -> Any:
        if isinstance(value, bool) and info.field_name is not None:
            field = cls.model_fields.get(info.field_name)
            if field is not None and _is_number(field.annotation):
                raise ValueError("expected a number, not true/false")
        return value


def _is_number(annotation: Any) -> bool:
    """Whether ``annotation`` is ``int`` or ``float``, alone or with ``None``."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        return bool(args) and all(a in (int, float) for a in args)
    return annotation in (int, float)


def parse_set(item: str) -> tuple[list[str], Any]:
    """Split ``"a.b.c=value"`` into the key path and the YAML-parsed value."""
    key, sep, raw = item.partition("=")
    path = key.strip().split(".")
    if not sep or not key.strip() or any(not part for part in path):
        raise ConfigError(f"--set {item!r}: expected dotted.key=value")
    try:
        value = yaml.load(raw, Loader=GuardedLoader)  # the file limits: depth, size, duplicate keys
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or "syntax error"
        shown = raw if len(raw) <= 60 else raw[:57] + "..."
        raise ConfigError(f"--set {key.strip()}: value {shown!r} is not valid YAML ({problem})") from None
    return path, value


def _model_of(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model class an annotation holds (``M``, ``M | None``), or None for anything else."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        models = [m for m in map(_model_of, typing.get_args(annotation)) if m is not None]
        return models[0] if len(models) == 1 else None
    return None


def did_you_mean(name: str, valid: Sequence[str], parent: Sequence[str] = ()) -> str:
    """``"did you mean 'x'?"`` with the closest of ``valid`` to ``name`` (:mod:`difflib`: up to three,
    within 0.1 of the best match's similarity; as dotted keys under ``parent``), else ``"valid here:
    a, b, ..."``: the hint an unknown key's error ends with."""
    close = difflib.get_close_matches(name, list(valid), n=3, cutoff=0.6)
    if close:
        best = difflib.SequenceMatcher(None, name, close[0]).ratio()
        close = [c for c in close if difflib.SequenceMatcher(None, name, c).ratio() >= best - 0.1]
        return "did you mean " + " or ".join(repr(".".join([*parent, c])) for c in close) + "?"
    return f"valid here: {', '.join(valid)}"


def key_problem(schema: type[BaseModel], path: Sequence[str]) -> str | None:
    """Why ``path`` names no field of ``schema`` (``unknown key 'a.b'; did you mean 'a.c'?``, or that a
    leaf takes a value, not keys), or None when it does; free-form dict fields accept any key below
    them."""
    model: type[BaseModel] | None = schema
    for i, part in enumerate(path):
        if model is None:
            return None
        field = model.model_fields.get(part)
        if field is None:
            where = ".".join(path[: i + 1])
            return f"unknown key {where!r}; {did_you_mean(part, list(model.model_fields), path[:i])}"
        model = _model_of(field.annotation)
        if model is None and i < len(path) - 1 and not _free_form(field.annotation):
            return f"{'.'.join(path[: i + 1])!r} takes a value, not keys"
    return None


def check_key(schema: type[BaseModel], path: Sequence[str]) -> None:
    """Raise :class:`ConfigError` (``--set a.b: unknown key ...``, :func:`key_problem`) unless ``path``
    names a field of ``schema``."""
    problem = key_problem(schema, path)
    if problem is not None:
        raise ConfigError(f"--set {'.'.join(path)}: {problem}")


def model_at(schema: type[BaseModel], loc: Sequence[str | int]) -> type[BaseModel] | None:
    """The model class that a validation error's location ``loc`` (field names and list indices) leads
    to inside ``schema``, or None where it leaves the models (a free-form dict, a scalar)."""
    model: type[BaseModel] | None = schema
    annotation: Any = None
    for part in loc:
        if isinstance(part, int):
            args = [a for a in typing.get_args(annotation) if a is not Ellipsis]
            model = _model_of(args[0]) if len(args) == 1 else None
            annotation = args[0] if len(args) == 1 else None
        elif model is not None and part in model.model_fields:
            annotation = model.model_fields[part].annotation
            model = _model_of(annotation)
        else:
            return None
        if model is None and not typing.get_args(annotation):
            return None
    return model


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
            _seed_defaults(result, schema, path)
        set_path(result, path, value)
    return result


def _seed_defaults(data: dict[str, Any], schema: type[BaseModel], path: Sequence[str]) -> None:
    """Before ``path`` is set, give each sub-model on the way that ``data`` does not hold yet and
    whose own fields are not all optional (a distribution's mean and std) its schema default, as plain
    data, so ``--set a.b.c=1`` changes one field of ``a.b`` and keeps the others. Sub-models whose
    fields all have defaults stay absent (``set_path`` creates them empty), so no other key becomes
    explicitly set."""
    node, model = data, schema
    for part in path[:-1]:
        field = model.model_fields.get(part)
        sub = _model_of(field.annotation) if field is not None else None
        if field is None or sub is None:
            return
        if not isinstance(node.get(part), dict):
            default = field.get_default(call_default_factory=True)
            required = any(f.is_required() for f in sub.model_fields.values())
            node[part] = (
                deep_copy(default.model_dump(mode="python"))
                if required and isinstance(default, BaseModel)
                else {}
            )
        node, model = node[part], sub


def with_values(
    data: Mapping[str, Any], values: Mapping[str, Any], schema: type[BaseModel] | None = None
) -> dict[str, Any]:
    """A copy of ``data`` with ``{"dotted.key": value}`` applied in order (values already parsed); with
    ``schema``, keys are checked against it first and sub-models on the way get their defaults as
    :func:`apply_overrides` gives them (a swept ``scenario.v_max_mps.mean`` keeps the other three)."""
    result = deep_copy(data)
    for key, value in values.items():
        path = key.split(".")
        if schema is not None:
            check_key(schema, path)
            _seed_defaults(result, schema, path)
        set_path(result, path, value)
    return result


YAML_MAX_BYTES = int(os.environ.get("SIGHTLINE_YAML_MAX_BYTES", 1 << 20))
"""Largest YAML file read (1 MiB; the environment variable raises it)."""
YAML_MAX_NODES = int(os.environ.get("SIGHTLINE_YAML_MAX_NODES", 200_000))
"""Most nodes a YAML document may expand to, aliases counted each time they are used (a
'billion laughs' file is refused before anything is built from it)."""
YAML_MAX_DEPTH = 64
"""Deepest nesting of mappings and sequences."""


class GuardedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with limits: nesting depth, the document's expanded size (aliases count
    each time they appear) and duplicate mapping keys, each a YAML error at the offending node."""

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > YAML_MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise yaml.composer.ComposerError(
                    None, None, f"nested deeper than {YAML_MAX_DEPTH} levels", mark
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def compose_document(self) -> Any:
        node = super().compose_document()
        if node is not None:
            _check_expanded_size(node)
        return node

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                if isinstance(key, typing.Hashable) and key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark
                    )
                seen.add(key)
        return super().construct_mapping(node, deep)


def _check_expanded_size(root: Any) -> None:
    sizes: dict[int, int] = {}

    def size(node: Any) -> int:
        known = sizes.get(id(node))
        if known is not None:
            return known
        if isinstance(node, yaml.MappingNode):
            total = 1 + sum(size(k) + size(v) for k, v in node.value)
        elif isinstance(node, yaml.SequenceNode):
            total = 1 + sum(size(v) for v in node.value)
        else:
            total = 1
        if total > YAML_MAX_NODES:
            raise yaml.composer.ComposerError(
                None,
                None,
                f"expands to more than {YAML_MAX_NODES} nodes (aliases counted where used)",
                node.start_mark,
            )
        sizes[id(node)] = total
        return total

    size(root)


def read_yaml(path: Path, what: str = "config file", error: type[SightlineError] = ConfigError) -> Any:
    """Parse a YAML file (:class:`GuardedLoader`); a missing, oversized or non-UTF-8 file, bad syntax,
    a duplicate key or a document past the limits raises ``error`` naming the file and, where YAML
    knows it, the line and column."""
    if not path.is_file():  # a folder or a FIFO (which would be read for ever) is not a file either
        raise error(f"{path}: {what} {'is not a regular file' if path.exists() else 'not found'}")
    size = path.stat().st_size
    if size > YAML_MAX_BYTES:
        raise error(f"{path}: {size} bytes, more than the {YAML_MAX_BYTES} a {what} may have")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start})") from None
    try:
        return yaml.load(text, Loader=GuardedLoader)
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


JSON_MAX_BYTES = int(os.environ.get("SIGHTLINE_JSON_MAX_BYTES", 64 << 20))
"""Largest JSON file read with :func:`read_json` (64 MiB; the environment variable raises it)."""
JSON_MAX_DEPTH = YAML_MAX_DEPTH
"""Deepest nesting of objects and arrays in a JSON file (as :data:`YAML_MAX_DEPTH`)."""


def _json_depth(data: Any) -> int:
    """Nesting depth of parsed JSON (a scalar is 0), walked without recursion."""
    deepest, stack = 0, [(data, 0)]
    while stack:
        node, depth = stack.pop()
        children = node.values() if isinstance(node, dict) else node if isinstance(node, list) else None
        if children is not None:
            deepest = max(deepest, depth + 1)
            if deepest > JSON_MAX_DEPTH:
                break
            stack.extend((child, depth + 1) for child in children)
    return deepest


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def read_json(path: Path, what: str = "JSON file", error: type[SightlineError] = ConfigError) -> Any:
    """Parse a JSON file with the limits of :func:`read_yaml`: a missing, oversized
    (:data:`JSON_MAX_BYTES`) or non-UTF-8 file, bad syntax, a duplicate key or nesting deeper than
    :data:`JSON_MAX_DEPTH` raises ``error`` naming the file, before anything is built from it."""
    if not path.is_file():
        raise error(f"{path}: {what} not found")
    size = path.stat().st_size
    if size > JSON_MAX_BYTES:
        raise error(f"{path}: {size} bytes, more than the {JSON_MAX_BYTES} a {what} may have")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror})") from None
    deep = f"{path}: nested deeper than {JSON_MAX_DEPTH} levels (not a {what})"
    try:
        data = json.loads(text, object_pairs_hook=_unique_keys)
    except RecursionError:
        raise error(deep) from None
    except ValueError as exc:  # json.JSONDecodeError is one
        raise error(f"{path}: not valid JSON ({' '.join(str(exc).split())})") from None
    if _json_depth(data) > JSON_MAX_DEPTH:
        raise error(deep)
    return data


def _got(value: Any) -> str:
    if isinstance(value, dict | list) and len(json.dumps(value, default=str)) > 60:
        return f", got a {type(value).__name__}"
    return f", got {value!r}"


def reported_errors(exc: ValidationError) -> list[Any]:
    """The errors of ``exc`` worth a line, in order: all but a list's length error where items of the
    list failed (pydantic counts only the valid items, so ``[{a: 1}]`` for a non-empty list of text
    is also "at least 1 item"; the items' own errors say what is wrong)."""
    errors = exc.errors()
    above = {tuple(e["loc"][:i]) for e in errors for i in range(len(e["loc"]))}
    return [e for e in errors if not (e["type"] == "too_short" and tuple(e["loc"]) in above)]


def error_lines(exc: ValidationError, prefix: str = "", schema: type[BaseModel] | None = None) -> list[str]:
    """Every pydantic error of :func:`reported_errors` as ``path.to.field: message, got X`` (``prefix``
    joined before the path), one line per error, in order. With ``schema`` (the model validated), an
    unknown key says which valid keys are closest (:func:`did_you_mean`)."""
    lines = []
    for err in reported_errors(exc):
        loc = ".".join(str(p) for p in err["loc"])
        path = ".".join(p for p in (prefix, loc) if p)
        msg = " ".join(str(err["msg"]).split()).removeprefix("Value error, ")
        if not loc and err["type"] == "value_error":  # a whole-model check: its message names the fields
            lines.append(f"{path}: {msg}" if path else msg)
            continue
        if err["type"] == "extra_forbidden" and schema is not None:
            parent = model_at(schema, err["loc"][:-1])
            if parent is not None:
                above = [p for p in (prefix, *map(str, err["loc"][:-1])) if p]
                hint = did_you_mean(str(err["loc"][-1]), list(parent.model_fields), above)
                lines.append(f"{path}: unknown key; {hint}")
                continue
        quiet = err["type"] == "missing" or (
            err["type"] == "value_error" and isinstance(err.get("input"), dict)
        )
        lines.append(f"{path or '(root)'}: {msg}{'' if quiet else _got(err.get('input'))}")
    return lines


def format_validation_error(
    exc: ValidationError, source: str = "", schema: type[BaseModel] | None = None
) -> str:
    """The first error of :func:`error_lines`, as ``[source: ]path.to.field: message, got X``."""
    first = error_lines(exc, schema=schema)[0]
    return f"{source}: {first}" if source else first


def validate(schema: type[M], data: Any, source: str = "") -> M:
    """``schema.model_validate(data)`` with a failure raised as one-line :class:`ConfigError` (an
    unknown key with its closest valid ones)."""
    try:
        return schema.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, source, schema)) from None
