"""Numbers are numbers: a field the models declare as a number takes a JSON or TOML number,
not `"9"` nor `true` (pydantic's lax mode takes both, and a lab means neither). Strict mode
itself cannot be used: it refuses a JSON array for a tuple, which is how positions come.

`NumbersAreNumbers`, a base of every configuration, request and step model, walks the raw
data against each field's annotation (numbers, optional numbers, tuples and lists of them)
and refuses, naming the field, a string or a boolean where a number is due; everything else
is left to the model."""

from __future__ import annotations

import types
from collections.abc import Iterable
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, model_validator

NUMBERS = (int, float)


def _numeric(annotation: Any) -> bool:
    """Whether `annotation` is a number (through Annotated and Optional)."""
    while get_origin(annotation) is Annotated:
        annotation = get_args(annotation)[0]
    if get_origin(annotation) in (Union, types.UnionType):
        members = [a for a in get_args(annotation) if a is not type(None)]
        return bool(members) and all(_numeric(a) for a in members)
    return annotation in NUMBERS


def _problem(annotation: Any, value: Any) -> str | None:
    """Why `value` is not what a numeric part of `annotation` takes (None: fine, or not ours)."""
    while get_origin(annotation) is Annotated:
        annotation = get_args(annotation)[0]
    if value is None:
        return None
    if _numeric(annotation):
        if isinstance(value, bool) or not isinstance(value, NUMBERS):
            return f"a number is due, not {value!r:.40}"
        return None
    origin = get_origin(annotation)
    if origin in (Union, types.UnionType):
        members = [a for a in get_args(annotation) if a is not type(None)]
        return _problem(members[0], value) if len(members) == 1 else None
    if origin in (tuple, list) and isinstance(value, (list, tuple)):
        items = get_args(annotation)
        pairs: Iterable[tuple[Any, Any]]
        if origin is tuple and items and items[-1] is not Ellipsis:
            pairs = zip(items, value, strict=False)
        else:
            pairs = ((items[0] if items else Any, v) for v in value)
        for item, element in pairs:
            if (why := _problem(item, element)) is not None:
                return why
    return None


def refuse_non_numbers(model: Any, data: Any) -> Any:
    """ValueError naming the first field given a string or a boolean for a number."""
    if not isinstance(data, dict):
        return data
    for name, field in model.model_fields.items():
        key = field.alias or name
        if key in data and (why := _problem(field.annotation, data[key])) is not None:
            raise ValueError(f"{key}: {why}")
    return data


class NumbersAreNumbers(BaseModel):
    @model_validator(mode="before")
    @classmethod
    def _numbers_are_numbers(cls, data: Any) -> Any:
        return refuse_non_numbers(cls, data)
