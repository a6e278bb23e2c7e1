"""Shared base for every config model (extra fields forbidden, frozen, a description on every field) and the
one cross-field check the sections share: pairs of fields that must be ordered (``scale_min <= scale_max``)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ConfigDict, model_validator
from pydantic_core import PydanticCustomError


# ``json_schema_extra`` marker of a field that cannot change any output (e.g. a simulated latency): it is
# left out of :func:`key_dump`, so it never changes a cache key or a backend identity.
NOT_IN_KEY = {"in_cache_key": False}


class Section(BaseModel):
    """Base of all config sections (pydantic v2, ``extra="forbid"``, ``frozen=True``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def key_dump(section: BaseModel) -> dict:
    """``section.model_dump(mode="json")`` without the fields marked :data:`NOT_IN_KEY` (at any depth): what
    a cache key or a backend identity may see of a config section."""
    doc = section.model_dump(mode="json")
    for name, info in type(section).model_fields.items():
        extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
        if extra.get("in_cache_key") is False:
            doc.pop(name, None)
            continue
        value = getattr(section, name)
        if isinstance(value, BaseModel):
            doc[name] = key_dump(value)
    return doc


@dataclass(frozen=True)
class Ordered:
    """``low <= high`` (``low < high`` if ``strict``) between two fields of one section.

    A name may index a tuple field (``scale_range[0]``). ``unless_zero``: the check is skipped while ``high``
    is 0, for limits where 0 means "no limit" (``align.max_points``)."""

    low: str
    high: str
    strict: bool = False
    unless_zero: bool = False

    def describe(self) -> str:
        """The rule as one line of Markdown (docs/configuration.md)."""
        text = f"`{self.low}` {'<' if self.strict else '≤'} `{self.high}`"
        return text + (f" (unless `{self.high}` = 0)" if self.unless_zero else "")

    def check(self, section: BaseModel) -> None:
        """Raise a pydantic error naming both fields, their values and the fix, when out of order."""
        a, b = _field_value(section, self.low), _field_value(section, self.high)
        if (self.unless_zero and b == 0) or a < b or (a == b and not self.strict):
            return
        op = "<" if self.strict else "<="
        raise PydanticCustomError(
            "ordered_fields", "{low} ({a}) must be {op} {high} ({b}): lower {low} or raise {high}",
            {"low": self.low, "high": self.high, "op": op, "a": a, "b": b})


def _field_value(section: BaseModel, name: str) -> Any:
    field, _, index = name.partition("[")
    value = getattr(section, field)
    return value[int(index.rstrip("]"))] if index else value


def ordered_fields(*pairs: Ordered):
    """A ``model_validator(mode="after")`` checking each pair in turn; put it last in the section's class:

    ``_ordered = ordered_fields(Ordered("scale_min", "scale_max"))``. The pairs stay readable from the
    class (:func:`ordered_pairs`) so the generated docs list them."""
    def check_ordered(self):
        for pair in pairs:
            pair.check(self)
        return self

    check_ordered.ordered_pairs = pairs
    return model_validator(mode="after")(check_ordered)


def ordered_pairs(model: type[BaseModel]) -> tuple[Ordered, ...]:
    """Every :class:`Ordered` rule a model class declares through :func:`ordered_fields`."""
    found: list[Ordered] = []
    for dec in model.__pydantic_decorators__.model_validators.values():
        found.extend(getattr(dec.func, "ordered_pairs", ()))
    return tuple(found)
