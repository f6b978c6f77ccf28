"""Validated, frozen parameter models and readable errors.

Every parameter model in vtfic derives from `Params`: frozen, unknown
keys forbidden, values checked on construction.  A field declares its unit with
``field(default, unit=..., ...)``; when validation fails, `format_errors`
turns pydantic's errors into one line per problem naming the key path, the
value given, the allowed range or choices, and the unit, e.g.::

    fdfe.trigger.delta_f_max = -5.0: must be > 0 [N]

This module is the single place where these messages are produced, so the
controller parameters, the scenarios and the CLI all report errors alike.
"""

from __future__ import annotations

from typing import Any, Literal, Self, get_args, get_origin

import annotated_types
from pydantic import BaseModel, ConfigDict, Field, ValidationError


class ConfigError(ValueError):
    """Bad user input (parameters, scenario file, CLI option).  CLI exit code 2."""


def field(default: Any, *, unit: str = "", doc: str = "", **constraints: Any) -> Any:
    """A model field with a unit and a docstring (shown in error messages)."""
    return Field(default, description=doc, json_schema_extra={"unit": unit}, **constraints)


class Params(BaseModel):
    """Base of every parameter model: frozen, strict about unknown keys."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)

    def replace(self, **changes: Any) -> Self:
        """A validated copy with some fields changed (nested dicts merge)."""
        return validated(type(self), merge(self.model_dump(), changes))

    def with_path(self, dotted: str, value: Any) -> Self:
        """A validated copy with one dotted key (``fdfe.trigger.window``) set."""
        return validated(type(self), merge(self.model_dump(), nest(dotted, value)))


def flat(data: Any, prefix: str = "") -> dict[str, Any]:
    """The inverse of `nest`: a nested dict's leaves under dotted keys (a list or an empty dict is one
    leaf)."""
    if not isinstance(data, dict) or not data:
        return {prefix: data} if prefix else {}
    out: dict[str, Any] = {}
    for key, value in data.items():
        out.update(flat(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def nest(dotted: str, value: Any) -> dict:
    """``"a.b.c", 1`` → ``{"a": {"b": {"c": 1}}}``."""
    out: Any = value
    for key in reversed(dotted.split(".")):
        out = {key: out}
    return out


def merge(base: dict, changes: dict) -> dict:
    """Recursive dict merge; ``changes`` wins."""
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def validated(model: type[BaseModel], data: Any, prefix: str = "") -> Any:
    """``model.model_validate(data)`` with errors rewritten as `ConfigError`."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_errors(exc, model, prefix)) from None


def _walk(model: type[BaseModel], loc: tuple) -> tuple[list, Any]:
    """Clean a pydantic error location and find the field it names.

    Returns (path parts without union tags, FieldInfo of the last part or None).
    """
    clean: list = []
    info = None
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            clean.append(part)
            continue
        if current is not None and not hasattr(current, "model_fields"):
            member = next((a for a in get_args(current) if hasattr(a, "model_fields") and _tag_of(a) == part), None)
            if member is not None:  # a discriminated-union tag pydantic inserts: not a key
                current = member
                continue
        clean.append(part)
        fields = getattr(current, "model_fields", None) or {}
        info = fields.get(part)
        current = _inner_model(info.annotation) if info is not None else None
    return clean, info


def _inner_model(annotation: Any) -> Any:
    """The model (or union of models) inside an annotation such as Optional[M] or list[M]."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    args = [a for a in get_args(annotation) if a is not type(None)]
    models = [a for a in args if isinstance(a, type) and issubclass(a, BaseModel)]
    if len(models) > 1:
        return annotation
    if models:
        return models[0]
    for a in args:
        inner = _inner_model(a)
        if inner is not None:
            return inner
    return None


def _tag_of(model: Any) -> Any:
    f = model.model_fields.get("kind")
    lits = _literals(f.annotation) if f else []
    return lits[0] if len(lits) == 1 else None


def field_bounds(model: type[BaseModel], dotted: str, where: str = "") -> tuple[float, float]:
    """A numeric field's declared range ``(low, high)`` (its ``ge``/``gt`` and ``le``/``lt``), for a sweep or
    a tune that searches a field over its own range; a `ConfigError` naming ``where`` if the key is
    not a field of ``model`` or the field has no finite range on both sides."""
    _, info = _walk(model, tuple(dotted.split(".")))
    where = where or dotted
    if info is None:
        raise ConfigError(f"{where}: not a field of {model.__name__}")
    bounds = dict(_bounds(info))
    low = bounds.get("ge", bounds.get("gt"))
    high = bounds.get("le", bounds.get("lt"))
    if low is None or high is None:
        raise ConfigError(
            f"{where}: the field has no range on both sides ({describe_allowed(info) or 'none'}); give the bounds"
        )
    return float(low), float(high)


_SYMBOLS = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}


def _bounds(info: Any) -> list[tuple[str, Any]]:
    """A field's declared bounds as ``(gt|ge|lt|le, value)``, in declaration order."""
    out = []
    for meta in info.metadata:
        if isinstance(
            meta,
            (annotated_types.Gt, annotated_types.Ge, annotated_types.Lt, annotated_types.Le, annotated_types.Interval),
        ):
            out += [(attr, getattr(meta, attr)) for attr in _SYMBOLS if getattr(meta, attr, None) is not None]
    return out


def describe_allowed(info: Any) -> str:
    """The allowed range or choices of a field, in words, with its unit."""
    if info is None:
        return ""
    parts = [f"{_SYMBOLS[attr]} {bound}" for attr, bound in _bounds(info)]
    ann = info.annotation
    lits = _literals(ann)
    if lits:
        parts.append("one of " + ", ".join(repr(v) for v in lits))
    unit = (info.json_schema_extra or {}).get("unit", "") if isinstance(info.json_schema_extra, dict) else ""
    text = " and ".join(parts) if parts else ""
    if unit:
        text = f"{text} [{unit}]" if text else f"[{unit}]"
    return text


def _literals(annotation: Any) -> list:
    if get_origin(annotation) is Literal:
        return list(get_args(annotation))
    out: list = []
    for a in get_args(annotation):
        out.extend(_literals(a))
    return out


def format_errors(exc: ValidationError, model: type[BaseModel], prefix: str = "") -> str:
    """One line per error: key path, value, reason, allowed range or choices, unit."""
    lines = []
    for err in exc.errors():
        clean, info = _walk(model, tuple(err["loc"]))
        parts = ([prefix] if prefix else []) + [str(p) for p in clean]
        path = ".".join(parts) or "<top level>"
        allowed = describe_allowed(info)
        value = err.get("input")
        reason = err["msg"].replace("Value error, ", "")
        if err["type"] == "extra_forbidden":
            known = sorted(_known_keys(model, tuple(err["loc"][:-1])))
            msg = f"unknown key {path}" + (f" (known keys here: {', '.join(known)})" if known else "")
        elif err["type"] == "missing":
            msg = f"{path}: required key is missing" + (f" (allowed: {allowed})" if allowed else "")
        elif isinstance(value, dict) and err["type"] == "value_error":
            msg = f"{path}: {reason}"
        else:
            shown = "{...}" if isinstance(value, dict) else repr(value)
            msg = f"{path} = {shown}: {reason}" + (f" (allowed: {allowed})" if allowed else "")
        lines.append(msg)
    return "; ".join(lines)


def _known_keys(model: Any, loc: tuple) -> set:
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        if not hasattr(current, "model_fields"):
            current = next((a for a in get_args(current) if hasattr(a, "model_fields") and _tag_of(a) == part), None)
            if current is not None:
                continue
            return set()
        info = current.model_fields.get(part)
        current = _inner_model(info.annotation) if info is not None else None
        if current is None:
            return set()
    return set(getattr(current, "model_fields", {}))
