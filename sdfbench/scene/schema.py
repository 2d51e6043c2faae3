"""Value checkers for scene files: each takes (value, key path, file) and returns the clean value
or raises `InputError` naming the file and key path."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..errors import InputError

MISSING = object()


@dataclass(frozen=True)
class Field:
    """One key of a table: its checker and its default (`MISSING`: required)."""

    check: Callable[[Any, str, str], Any]
    default: Any = MISSING
    doc: str = ""


def _type_name(v) -> str:
    return type(v).__name__


# Every number of a scene reaches float32 kernels: it must stay finite there and leave room for
# the arithmetic on it (a squared distance of 1.8e19 overflows float32's 3.4e38).  Coordinates and
# lengths far beyond the scene's own scale are caught by the precision check of the tracers.
NUMBER_LIMIT = 1e18
# ... and a positive number must stay positive there: below float32's smallest normal number a
# float32 kernel holds a denormal, which OpenCL lets a device flush to 0, and below 1.4e-45 it is 0
# on every device (measured on PoCL: eps 1e-44 renders as eps 1e-4 does, eps 1e-46 leaves every hit
# BUDGET; a smooth_union k of 1e-46 makes every pixel INVALID, 0/0; the float32 grid of it is
# empty).  Double kernels resolve such values, but the grid and the shading passes are float32.
POSITIVE_MIN = float(np.finfo(np.float32).tiny)  # 1.1754944e-38


def read_toml(path, what: str = "file") -> dict:
    """A TOML file (a scene, a sweep) as data, never executed: `InputError` naming the file for
    any fault (unreadable, not UTF-8, syntax, nesting too deep for the parser, an integer beyond
    Python's 4300-digit conversion limit).  A UTF-8 byte-order mark is accepted."""
    import tomllib

    from ..fileio import INPUT_LIMITS, read_input

    src = str(path)
    data = read_input(
        path, what if what in INPUT_LIMITS else "scene file"
    )  # a regular file, bounded
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(
            src, "", f"not UTF-8 text (byte {e.start}: {data[e.start : e.start + 1]!r})"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(src, "(toml)", f"syntax error: {e}") from None
    except RecursionError:
        raise InputError(
            src, "(toml)", "nested too deeply to parse (scenes nest at most 64 levels)"
        ) from None
    except ValueError as e:  # an integer of more than 4300 digits
        raise InputError(src, "(toml)", f"a value cannot be read: {e}") from None


def number(v, key, src):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(src, key, f"expected a number, got {_type_name(v)} {v!r}")
    try:
        v = float(v)
    except OverflowError:
        raise InputError(
            src,
            key,
            f"must be at most {NUMBER_LIMIT:g} in magnitude, got an integer of "
            f"{len(str(abs(v)))} digits",
        ) from None
    if not math.isfinite(v):
        raise InputError(src, key, f"must be finite, got {v}")
    if abs(v) > NUMBER_LIMIT:
        raise InputError(
            src,
            key,
            f"must be at most {NUMBER_LIMIT:g} in magnitude (the float32 kernels "
            f"square it), got {v:g}",
        )
    return v


def positive(v, key, src):
    v = number(v, key, src)
    if v <= 0:
        raise InputError(src, key, f"must be > 0, got {v:g}")
    if v < POSITIVE_MIN:
        raise InputError(src, key, _TINY.format(v=v))
    return v


_TINY = (
    f"{{v:g}} is below float32's smallest normal number, {POSITIVE_MIN:.8g}: the float32 kernels and the "
    "float32 grid would see 0 or a denormal (which devices may flush to 0), not this value"
)


def nonnegative(v, key, src):
    v = number(v, key, src)
    if v < 0:
        raise InputError(src, key, f"must be >= 0, got {v:g}")
    return v


def in_range(lo, hi, *, lo_open=False, hi_open=False):
    """A number in the interval; one open at 0 is a positive number, under `positive`'s floor."""

    def check(v, key, src):
        v = number(v, key, src)
        bad = (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi)
        if bad:
            lb, rb = ("(" if lo_open else "["), (")" if hi_open else "]")
            raise InputError(src, key, f"must be in {lb}{lo:g}, {hi:g}{rb}, got {v:g}")
        if lo == 0 and lo_open and v < POSITIVE_MIN:
            raise InputError(src, key, _TINY.format(v=v))
        return v

    return check


def integer(lo=None, hi=None):
    def check(v, key, src):
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(src, key, f"expected an integer, got {_type_name(v)} {v!r}")
        if lo is not None and v < lo:
            raise InputError(src, key, f"must be >= {lo}, got {v}")
        if hi is not None and v > hi:
            raise InputError(src, key, f"must be <= {hi}, got {v}")
        return v

    return check


def boolean(v, key, src):
    if not isinstance(v, bool):
        raise InputError(src, key, f"expected true or false, got {_type_name(v)} {v!r}")
    return v


def string(v, key, src):
    if not isinstance(v, str):
        raise InputError(src, key, f"expected a string, got {_type_name(v)} {v!r}")
    return v


def choice(*options):
    def check(v, key, src):
        v = string(v, key, src)
        if v not in options:
            raise InputError(src, key, f"must be one of {', '.join(options)}; got {v!r}")
        return v

    check.options = options  # for help texts and docs
    return check


def vec3(v, key, src):
    if not isinstance(v, list) or len(v) != 3:
        raise InputError(src, key, f"expected a list of 3 numbers, got {v!r}")
    return tuple(number(x, f"{key}[{i}]", src) for i, x in enumerate(v))


def vec3_positive(v, key, src):
    out = vec3(v, key, src)
    for i, x in enumerate(out):
        if x <= 0:
            raise InputError(src, f"{key}[{i}]", f"must be > 0, got {x:g}")
        if x < POSITIVE_MIN:
            raise InputError(src, f"{key}[{i}]", _TINY.format(v=x))
    return out


def vec3_nonzero(v, key, src):
    """A direction: a vec3 whose length (math.hypot, which does not underflow) is at least
    POSITIVE_MIN, so that normalising it in float64 is exact enough (|v|^2 stays a normal double)."""
    out = vec3(v, key, src)
    n = math.hypot(*out)
    if n == 0:
        raise InputError(src, key, "must not be the zero vector")
    if n < POSITIVE_MIN:
        raise InputError(
            src,
            key,
            f"has length {n:g}, below {POSITIVE_MIN:.8g}: too short to give a direction "
            "(scale it up: only its direction is used)",
        )
    return out


def scale(v, key, src):
    """``s`` or ``[sx, sy, sz]``, each > 0."""
    if isinstance(v, list):
        return vec3_positive(v, key, src)
    s = positive(v, key, src)
    return (s, s, s)


def table(v, key, src):
    if not isinstance(v, dict):
        raise InputError(src, key, f"expected a table, got {_type_name(v)} {v!r}")
    return v


def check_table(raw: dict, fields: dict[str, Field], key: str, src: str, *, ignore=()) -> dict:
    """Check every key of `raw` against `fields`; unknown keys and missing required ones are errors."""
    prefix = f"{key}." if key else ""
    for k in raw:
        if k not in fields and k not in ignore:
            known = ", ".join(sorted(fields)) or "none"
            raise InputError(src, f"{prefix}{k}", f"unknown key (known here: {known})")
    out = {}
    for k, fld in fields.items():
        if k in raw:
            out[k] = fld.check(raw[k], f"{prefix}{k}", src)
        elif fld.default is MISSING:
            raise InputError(src, f"{prefix}{k}", "required key is missing")
        else:
            out[k] = fld.default
    return out
