"""Reading numbers for the `jaxrot` command line: plain decimals typed as arguments, or
JSON on stdin, each number with the precision its digits claim.

Nothing here knows the representations; `_cli_hub` shapes the numbers for them.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from decimal import Decimal

import numpy as np

# argparse takes `-1e-3`, `-inf` and `-10,20` for options; real options here start with
# `--` or are `-h`, so any such token is a number.
NEGATIVE_NUMBER = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)
# A number as typed on the command line (and as JSON writes it, plus a leading `+` or `.`).
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_WHOLE = re.compile(r"[+-]?[0-9]+\Z")
# float64 round-trips with 17 significant digits; more would print noise.
MAX_PRECISION = 17
# Batches of matrices need 4 or 5 levels; NumPy allows at most 64 dimensions.
_MAX_JSON_DEPTH = 32


class InputError(Exception):
    """Bad user input: reported as one line, exit status 2."""


class _Number:
    """A number as typed: its value, and half a unit in its last printed digit (0 for a
    whole number written without a point or exponent, which is taken as exact)."""

    __slots__ = ("half_unit", "value")

    def __init__(self, value: float, half_unit: float):
        self.value = value
        self.half_unit = half_unit


def _number(text: str, what: str) -> _Number:
    t = text.strip()
    if not _NUMBER.match(t):
        if t.lstrip("+-").lower() in ("inf", "infinity", "nan"):
            raise InputError(f"{what}: {t!r} is not a finite number")
        raise InputError(f"{what}: {t!r} is not a number")
    value = float(t)
    if not math.isfinite(value):
        raise InputError(f"{what}: {t!r} is not a finite number (outside the float64 range)")
    if _WHOLE.match(t):
        return _Number(value, 0.0)
    exponent = Decimal(t).as_tuple().exponent
    try:
        half_unit = 0.5 * 10.0**exponent
    except OverflowError:  # e.g. 0e999: a zero that says nothing about its digits
        half_unit = math.inf
    return _Number(value, half_unit)


def parse_numbers(tokens: list[str], what: str):
    """Numbers typed as arguments: (values, half units), float64 arrays of shape (n,)."""
    text = " ".join(tokens)
    numbers = [_number(p, what) for p in re.sub(r"[,\[\]()]", " ", text).split()]
    return (
        np.array([n.value for n in numbers], dtype=np.float64),
        np.array([n.half_unit for n in numbers], dtype=np.float64),
    )


def read_json_stdin(what: str):
    """Parse stdin as JSON, numbers as `_Number` (so that their digits are kept)."""
    try:
        text = sys.stdin.read()
    except UnicodeDecodeError:
        raise InputError(f"{what}: stdin is not text (UTF-8)") from None

    def constant(name):
        raise InputError(f"{what}: JSON holds {name}, not a finite number")

    try:
        return json.loads(
            text,
            parse_float=lambda s: _number(s, what),
            parse_int=lambda s: _number(s, what),
            parse_constant=constant,
        )
    except json.JSONDecodeError as err:
        raise InputError(
            f"{what}: stdin is not valid JSON ({err.msg} at line {err.lineno})"
        ) from None
    except RecursionError:
        # The JSON parser recurses once per bracket.
        raise InputError(
            f"{what}: stdin JSON is nested too deeply (more than {_MAX_JSON_DEPTH} levels)"
        ) from None


def _json_kind(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if x is None:
        return "null"
    if isinstance(x, str):
        return f"the string {x[:20]!r}"
    if isinstance(x, dict):
        return "an object {...}"
    return type(x).__name__


def json_array(data, what: str):
    """Nested JSON lists of numbers as (values, half units), float64 arrays of one shape.

    Walked level by level, not recursively, so that no nesting depth can overflow the
    stack; only numbers are accepted (JSON true/false and strings are not numbers).
    """
    level, shape = [data], []
    while level and all(isinstance(x, list) for x in level):
        lengths = {len(x) for x in level}
        if len(lengths) > 1:
            raise InputError(f"{what}: JSON lists of different lengths {sorted(lengths)}")
        if len(shape) == _MAX_JSON_DEPTH:
            raise InputError(
                f"{what}: JSON is nested too deeply (more than {_MAX_JSON_DEPTH} levels)"
            )
        shape.append(lengths.pop())
        level = [y for x in level for y in x]
    for x in level:
        if isinstance(x, list):
            raise InputError(f"{what}: JSON mixes numbers and lists at the same depth")
        if not isinstance(x, _Number):
            raise InputError(f"{what}: JSON holds {_json_kind(x)}, not a number")
    values = np.array([x.value for x in level], dtype=np.float64).reshape(shape)
    halves = np.array([x.half_unit for x in level], dtype=np.float64).reshape(shape)
    return values, halves


def read_numbers(tokens: list[str], what: str, *, json_ok: bool = True):
    """The numbers of one option, as (values, half units): the tokens, or with `-` (if
    `json_ok`) JSON on stdin."""
    if tokens == ["-"] and json_ok:
        return json_array(read_json_stdin(what), what)
    if not tokens:
        raise InputError(f"{what}: no numbers given (or `-` for JSON on stdin)")
    if "-" in tokens:
        raise InputError(f"{what}: `-` (JSON on stdin) must be the only value")
    return parse_numbers(tokens, what)


def precision(text: str) -> int:
    """argparse type of `--precision`: significant digits, 1 to 17."""
    t = text.strip()
    if not (_WHOLE.match(t) and 1 <= int(t) <= MAX_PRECISION):
        raise argparse.ArgumentTypeError(
            f"must be a whole number from 1 to {MAX_PRECISION} (significant digits), got {t!r}"
        )
    return int(t)


def tolerance(text: str) -> float:
    """argparse type of `--atol`: a finite number >= 0."""
    t = text.strip()
    value = float(t) if _NUMBER.match(t) else math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {t!r}")
    return value
