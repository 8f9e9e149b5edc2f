"""Field-by-field validation of TOML tables: one checker per field type; errors name the field."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from ..core.errors import ConfigError

REQUIRED = object()
Check = Callable[[Any, str, str], Any]


def _fail(src: str, field: str, message: str, value: Any) -> ConfigError:
    return ConfigError(src, field, f"{message}, got {value!r}")


def number(*, positive: bool = False, nonneg: bool = False, bound: float | None = None) -> Check:
    """A finite int or float (never a bool), optionally > 0 or >= 0, optionally |v| <= bound."""

    def check(v: Any, src: str, field: str) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise _fail(src, field, "must be a number", v)
        try:
            v = float(v)  # TOML integers are unbounded: a huge one overflows here
        except OverflowError:
            raise _fail(src, field, "must be finite", v) from None
        if not math.isfinite(v):
            raise _fail(src, field, "must be finite", v)
        if positive and v <= 0:
            raise _fail(src, field, "must be > 0", v)
        if nonneg and v < 0:
            raise _fail(src, field, "must be >= 0", v)
        if bound is not None and abs(v) > bound:
            lo = "> 0 and" if positive else ">= 0 and" if nonneg else f">= {-bound:g} and"
            raise _fail(src, field, f"must be {lo} <= {bound:g}", v)
        return v

    return check


def vector(
    length: int | tuple[int, ...], *, positive: bool = False, bound: float | None = None
) -> Check:
    """A list of finite numbers of the given length (or one of several lengths)."""
    lengths = (length,) if isinstance(length, int) else length
    item = number(positive=positive, bound=bound)

    def check(v: Any, src: str, field: str) -> list[float]:
        if not isinstance(v, list) or len(v) not in lengths:
            want = " or ".join(str(n) for n in lengths)
            raise _fail(src, field, f"must be a list of {want} numbers", v)
        return [item(x, src, f"{field}[{k}]") for k, x in enumerate(v)]

    return check


def number_or_vector(*, positive: bool = False, bound: float | None = None) -> Check:
    """A number or a list of numbers (same checks as number)."""
    one = number(positive=positive, bound=bound)

    def check(v: Any, src: str, field: str) -> float | list[float]:
        if isinstance(v, list):
            if not v:
                raise _fail(src, field, "must be a number or a non-empty list of numbers", v)
            return [one(x, src, f"{field}[{k}]") for k, x in enumerate(v)]
        return one(v, src, field)

    return check


def choice(*allowed: str) -> Check:
    """One of the allowed strings."""

    def check(v: Any, src: str, field: str) -> str:
        if v not in allowed:
            raise _fail(src, field, f"must be one of {', '.join(allowed)}", v)
        return v

    return check


def text(v: Any, src: str, field: str) -> str:
    """Any string."""
    if not isinstance(v, str):
        raise _fail(src, field, "must be a string", v)
    return v


def boolean(v: Any, src: str, field: str) -> bool:
    """true or false."""
    if not isinstance(v, bool):
        raise _fail(src, field, "must be true or false", v)
    return v


def table(
    raw: Any, fields: Mapping[str, tuple[Check, Any]], src: str, prefix: str
) -> dict[str, Any]:
    """Validate a TOML table against {key: (check, default, REQUIRED or None for optional)};
    unknown keys fail. The result has every key that was given or has a default."""
    where = prefix or "top level"
    if not isinstance(raw, Mapping):
        raise _fail(src, where, "must be a table", raw)
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        key = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise ConfigError(src, key, f"unknown key; allowed keys: {', '.join(fields)}")
    out: dict[str, Any] = {}
    for key, (check, default) in fields.items():
        name = f"{prefix}.{key}" if prefix else key
        if key in raw:
            out[key] = check(raw[key], src, name)
        elif default is REQUIRED:
            raise ConfigError(src, name, "missing required field")
        elif default is not None:  # an optional field without a default stays absent
            out[key] = default
    return out
