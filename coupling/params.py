"""Documented case parameters and their overrides (``--set name=value``).

A case's parameters are a frozen dataclass whose fields are declared with :func:`param`,
which records the unit, a one-line description and the allowed range or choices. Overrides
are parsed from strings by the field's type and checked *before any heavy work*: an unknown
name lists the known ones, a value out of range names the range.

Example::

    @dataclass(frozen=True)
    class Parameters:
        dx: float = param(0.005, "m", "particle spacing", positive=True)
        scheme: str = param("explicit", "-", "coupling scheme",
                            choices=("explicit", "serial-implicit"))

    p = resolve(Parameters, {"dx": "0.002"})
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["param", "resolve", "describe", "as_dict", "ParameterError"]


class ParameterError(ValueError):
    """A parameter name or value that the case does not accept."""


def param(
    default: Any,
    unit: str,
    doc: str,
    *,
    positive: bool = False,
    bounds: tuple[float | None, float | None] | None = None,
    choices: Sequence[Any] | None = None,
    optional: bool = False,
) -> Any:
    """Declare a documented parameter field.

    Args:
        default: benchmark default value (``None`` allowed when ``optional``).
        unit: SI unit of the value (``"-"`` for dimensionless or categorical).
        doc: one-line description.
        positive: the value must be > 0.
        bounds: inclusive ``(low, high)``; either end may be ``None``.
        choices: the allowed values (for strings/enums).
        optional: ``None`` is an allowed value (e.g. "derived when omitted").
    """
    meta = {
        "unit": unit,
        "doc": doc,
        "positive": positive,
        "bounds": bounds,
        "choices": tuple(choices) if choices is not None else None,
        "optional": optional,
    }
    return dataclasses.field(default=default, metadata=meta)


def _field_type(cls: type, f: dataclasses.Field) -> Any:
    hints = typing.get_type_hints(cls)
    return hints.get(f.name, str)


def _parse(cls: type, f: dataclasses.Field, raw: Any) -> Any:
    tp = _field_type(cls, f)
    optional = f.metadata.get("optional", False)
    args = typing.get_args(tp)
    if args and type(None) in args:  # Optional[T]
        tp = next(a for a in args if a is not type(None))
        optional = True
    if isinstance(raw, str):
        s = raw.strip()
        if optional and s.lower() in ("none", "null", ""):
            return None
        try:
            if tp is bool:
                if s.lower() in ("1", "true", "yes", "on"):
                    return True
                if s.lower() in ("0", "false", "no", "off"):
                    return False
                raise ValueError(s)
            if tp is int:
                v = float(s)
                if v != int(v):
                    raise ValueError(s)
                return int(v)
            if tp is float:
                return float(s)
            if typing.get_origin(tp) is tuple or tp is tuple:
                return tuple(float(x) for x in s.strip("()[]").split(",") if x.strip())
        except ValueError:
            raise ParameterError(
                f"parameter '{f.name}': cannot read {raw!r} as {getattr(tp, '__name__', tp)}"
            ) from None
        return s
    if raw is None and optional:
        return None
    if tp is float and isinstance(raw, int | float) and not isinstance(raw, bool):
        return float(raw)
    return raw


def _check(f: dataclasses.Field, value: Any) -> None:
    m = f.metadata
    if value is None:
        if m.get("optional", False):
            return
        raise ParameterError(f"parameter '{f.name}' must be given (it has no default)")
    unit = m.get("unit", "")
    unit_s = f" {unit}" if unit and unit != "-" else ""
    if m.get("choices") is not None and value not in m["choices"]:
        allowed = ", ".join(repr(c) for c in m["choices"])
        raise ParameterError(
            f"parameter '{f.name}' = {value!r} is not allowed; choose one of {allowed}"
        )
    if isinstance(value, int | float) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise ParameterError(f"parameter '{f.name}' = {value} must be finite")
        if m.get("positive") and not value > 0:
            raise ParameterError(f"parameter '{f.name}' = {value}{unit_s} must be > 0")
        b = m.get("bounds")
        if b is not None:
            lo, hi = b
            if (lo is not None and value < lo) or (hi is not None and value > hi):
                lo_s = "-inf" if lo is None else f"{lo:g}"
                hi_s = "inf" if hi is None else f"{hi:g}"
                raise ParameterError(
                    f"parameter '{f.name}' = {value}{unit_s} is outside the allowed range "
                    f"[{lo_s}, {hi_s}]{unit_s}"
                )


def resolve(cls: type, overrides: Mapping[str, Any] | None = None) -> Any:
    """Build ``cls`` from its defaults and ``overrides`` (strings or typed values).

    Raises:
        ParameterError: an unknown name (with the close matches and all known names), a
            value that cannot be parsed, a value out of range, or a failed cross-field
            ``validate()`` of the dataclass.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    overrides = dict(overrides or {})
    kwargs = {}
    for name, raw in overrides.items():
        if name not in fields:
            close = difflib.get_close_matches(name, list(fields), n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ParameterError(
                f"unknown parameter '{name}'{hint}; known parameters: {', '.join(sorted(fields))}"
            )
        kwargs[name] = _parse(cls, fields[name], raw)
    obj = cls(**kwargs)
    for f in fields.values():
        _check(f, getattr(obj, f.name))
    validate = getattr(obj, "validate", None)
    if callable(validate):
        try:
            validate()
        except ParameterError:
            raise
        except ValueError as e:
            raise ParameterError(str(e)) from None
    return obj


def as_dict(obj: Any) -> dict[str, Any]:
    """The resolved parameters as a JSON-able dict."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def describe(cls: type) -> list[dict[str, Any]]:
    """One row per parameter: name, default, unit, doc, allowed values."""
    rows = []
    for f in dataclasses.fields(cls):
        m = f.metadata
        allowed = ""
        if m.get("choices") is not None:
            allowed = " | ".join(str(c) for c in m["choices"])
        elif m.get("bounds") is not None:
            lo, hi = m["bounds"]
            allowed = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        elif m.get("positive"):
            allowed = "> 0"
        if m.get("optional"):
            allowed = (allowed + " or none").strip()
        default = f.default if f.default is not dataclasses.MISSING else None
        rows.append(
            {
                "name": f.name,
                "default": default,
                "unit": m.get("unit", ""),
                "doc": m.get("doc", ""),
                "allowed": allowed,
            }
        )
    return rows
