"""The one schema of every setting (scenarios, aircraft profiles, autopilot gains,
training settings): a dataclass field declares its range or choices, unit and help in its
metadata (:func:`spec`); :func:`check_value` and :func:`build` turn a bad value into one
line naming the setting and what is allowed, e.g.
``scenario 'explorer': episode.level = 7 is out of range [1, 4]``."""

from __future__ import annotations

import argparse
import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import field
from pathlib import Path
from typing import Any, get_args, get_type_hints


def spec(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[Any, ...] | None = None,
    default: Any = dataclasses.MISSING,
    default_factory: Any = dataclasses.MISSING,
    help: str | None = None,
    unit: str | None = None,
) -> Any:  # noqa: A002 (argparse's word)
    """A dataclass field with its allowed range (closed unless ``*_open``) or choices, and
    what a user reads of it: ``help`` (one sentence) and ``unit`` (e.g. ``"s"``, ``"m"``;
    None: dimensionless). Everything lives in the field's ``metadata``."""
    meta = {
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "choices": choices,
        "help": help,
        "unit": unit,
    }
    if default_factory is not dataclasses.MISSING:
        return field(default_factory=default_factory, metadata=meta)
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def interval(text: str, *, help: str | None = None, unit: str | None = None) -> Any:  # noqa: A002
    """A float field whose allowed range is written as an interval, e.g. ``"(0, inf)"``,
    ``"[0, n_f - 1]"`` (``(``/``)`` open, ``[``/``]`` closed; ``inf``/``-inf`` unbounded; a
    bound may be a symbol ``name`` or ``name - c``/``name + c``, resolved from the
    ``symbols`` that :func:`check_value` is given, unbounded without them). Required (no
    default), as the autopilot's gains are."""
    lo_s, hi_s = (t.strip() for t in text[1:-1].split(","))
    if text[0] not in "([" or text[-1] not in ")]":
        raise ValueError(f"interval {text!r} must start with ( or [ and end with ) or ]")

    def bound(tok: str) -> float | str | None:
        if tok in ("inf", "-inf"):
            return None
        try:
            return float(tok)
        except ValueError:
            return tok  # a symbol, resolved at check time

    meta = {
        "lo": bound(lo_s),
        "hi": bound(hi_s),
        "lo_open": text[0] == "(",
        "hi_open": text[-1] == ")",
        "choices": None,
        "help": help,
        "unit": unit,
        "interval": text,
    }
    return field(metadata=meta)


def _resolve(bound: float | str | None, symbols: Mapping[str, float] | None) -> float | None:
    """A bound of :func:`interval`: a number, None (unbounded) or a symbol expression."""
    if not isinstance(bound, str):
        return bound
    name, _, rest = bound.partition(" ")
    if symbols is None or name not in symbols:
        return None
    offset = 0.0
    if rest:
        op, _, num = rest.partition(" ")
        offset = float(num) if op == "+" else -float(num)
    return float(symbols[name]) + offset


def range_text(meta: Mapping[str, Any]) -> str:
    """The allowed values of a field: ``one of 'a', 'b'`` or an interval ``[lo, hi)``."""
    if meta.get("interval"):
        return meta["interval"]
    if meta.get("choices"):
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "(" if meta.get("lo_open") or lo is None else "["
    right = ")" if meta.get("hi_open") or hi is None else "]"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"{left}{lo_s}, {hi_s}{right}"


def allowed(meta: Mapping[str, Any]) -> str:
    """`` (allowed: <range>)`` for a field with a range or choices, else ``""``."""
    has = meta.get("choices") or meta.get("lo") is not None or meta.get("hi") is not None
    return f" (allowed: {range_text(meta)})" if has else ""


def check_value(
    value: Any,
    typ: Any,
    meta: Mapping[str, Any],
    where: str,
    symbols: Mapping[str, float] | None = None,
) -> Any:
    """``value`` of a field of type ``typ`` (float, int, str or bool) checked against its
    metadata (:func:`spec`, :func:`interval`; ``symbols`` resolve an interval's symbolic
    bounds); a bad one raises a one-line ``ValueError`` that starts with ``where`` (the
    setting's name). An int is accepted for a float (and returned as float)."""
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where} = {value!r} must be a number{allowed(meta)}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{where} = {value!r} must be finite")
    elif typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} = {value!r} must be an integer{allowed(meta)}")
    elif typ is str:
        if not isinstance(value, str):
            raise ValueError(f"{where} = {value!r} must be a string{allowed(meta)}")
    elif typ is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where} = {value!r} must be true or false")
    choices = meta.get("choices")
    if choices and value not in choices:
        raise ValueError(f"{where} = {value!r} is not {range_text(meta)}")
    lo, hi = _resolve(meta.get("lo"), symbols), _resolve(meta.get("hi"), symbols)
    if typ in (int, float):
        bad_lo = lo is not None and (value <= lo if meta.get("lo_open") else value < lo)
        bad_hi = hi is not None and (value >= hi if meta.get("hi_open") else value > hi)
        if bad_lo or bad_hi:
            symbolic = any(isinstance(meta.get(k), str) for k in ("lo", "hi"))
            resolved = (
                f" = [{-math.inf if lo is None else lo:g}, "
                f"{math.inf if hi is None else hi:g}] for "
                + ", ".join(f"{k} = {v:g}" for k, v in (symbols or {}).items())
                if symbolic and symbols
                else ""
            )
            shown = f"{value:g}" if meta.get("interval") else repr(value)  # gains read as %g
            raise ValueError(f"{where} = {shown} is out of range {range_text(meta)}{resolved}")
    return value


def build(cls: type, table: Mapping[str, Any], where: str) -> Any:
    """Build dataclass ``cls`` from a TOML table, validating every field.

    ``where`` prefixes the error messages (``"scenario 'explorer': episode"``).
    Nested dataclasses are built from sub-tables; ``dict`` fields are taken as
    given (validated by their consumer).
    """
    if not isinstance(table, Mapping):
        raise ValueError(f"{where} must be a table, got {table!r}")
    hints = get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        sep = "." if not where.endswith(":") else " "
        name = f"{where}{sep}{f.name}"
        typ = hints[f.name]
        if f.name not in table:
            has_default = (
                f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
            )
            if has_default:
                continue
            raise ValueError(f"{name} is missing{allowed(f.metadata)}")
        value = table[f.name]
        typ = next((t for t in get_args(typ) if dataclasses.is_dataclass(t)), typ)
        if dataclasses.is_dataclass(typ):
            kwargs[f.name] = build(typ, value, name)  # type: ignore[arg-type]
        elif typ in (float, int, str, bool):
            kwargs[f.name] = check_value(value, typ, f.metadata, name)
        else:  # free-form table, validated by the component that owns it
            if not isinstance(value, Mapping):
                raise ValueError(f"{name} must be a table")
            kwargs[f.name] = dict(value)
    obj = cls(**kwargs)
    check = getattr(obj, "_check", None)
    if check is not None:
        check(where)
    return obj


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """The TOML table of ``path``; an unreadable file or a syntax or encoding error becomes
    a one-line ``ValueError`` naming it."""
    try:
        with path.open("rb") as fh:
            return dict(tomllib.load(fh))
    except OSError as exc:
        raise ValueError(f"{what} file {path} cannot be read ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{what} file {path}: not valid TOML ({exc})") from None


# ----------------------------------------------------------- command-line text -> values


def int_text(text: str) -> int:
    """An integer written plainly or, as step counts often are, in exponent form (``1e6``,
    ``2.5e5``); ``ValueError`` for anything else (``1.5``, ``1e-3``, ``inf``)."""
    try:
        return int(text)
    except ValueError:
        value = float(text)  # (ValueError for words)
        if not (math.isfinite(value) and value.is_integer()):
            raise ValueError(f"{text!r} is not an integer") from None
        return int(value)


def int_in(lo: int, hi: int) -> Any:
    """An argparse type: an integer in ``[lo, hi]`` (exponent form allowed: ``1e6``)."""

    def parse(text: str) -> int:
        try:
            value = int_text(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is out of range [{lo}, {hi:,}]")
        return value

    return parse


def positive_number(unit: str = "", hint: str = "") -> Any:
    """An argparse type: a finite number > 0, ``unit`` written after it in the error and
    ``hint`` (e.g. what leaving the option out does) in brackets."""
    suffix = f" {unit}" if unit else ""
    tail = f" ({hint})" if hint else ""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{text}{suffix} must be a finite number > 0{tail}")
        return value

    return parse


#: An argparse type: an operating cycle > 0 [s] (the scenario checks the upper limit).
tau_seconds = positive_number("s", "leave --tau out to fly the level's cycle")
