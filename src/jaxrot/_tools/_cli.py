"""The `jaxrot` command line: convert between representations, identify conventions.

Run `jaxrot --help` (or `python -m jaxrot --help`). Everything is computed in float64
on the CPU. Bad input gives a one-line error on stderr and exit status 2, never a
traceback (set `JAXROT_DEBUG=1` to see one for an internal error).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from decimal import Decimal

_EPILOG_MAIN = """\
examples:
  jaxrot convert --from euler:xyz --to quat --degrees 10 20 30
  jaxrot convert --from quat --to matrix 0.7071 0 0 0.7071
  jaxrot convert --from axis-angle --to rotvec --degrees 0 0 1 90
  jaxrot convert --from matrix --to euler:ZYX --degrees  0 -1 0  1 0 0  0 0 1
  echo '[[10, 20, 30], [-5, 0, 90]]' | jaxrot convert --from euler:zyx --to quat --degrees -
  jaxrot identify --degrees --angles '10 20 30' --atol 1e-3 \\
      --matrix '0.8138 -0.4410 0.3785 0.4698 0.8826 0.0180 -0.3420 0.1632 0.9254'

run `jaxrot convert --help` or `jaxrot identify --help` for details.
"""

_REPRESENTATIONS = """\
representations (--from / --to):
  quat         quaternion w x y z (scalar first, 4 numbers; normalised on input)
  quat-xyzw    quaternion x y z w (scalar last, as SciPy and ROS; 4 numbers)
  matrix       rotation matrix, 9 numbers row-major (r11 r12 r13 r21 ... r33)
  rotvec       rotation vector: axis * angle (3 numbers)
  axis-angle   axis then angle (4 numbers: x y z angle); the axis is normalised
  euler:SEQ    Euler angles in the order of the letters of SEQ (3 numbers), SEQ one of
               xyz xzy yxz yzx zxy zyx xyx xzx yxy yzy zxz zyz: lowercase = extrinsic
               (fixed axes), uppercase = intrinsic (rotating axes), as in SciPy

Angles are in radians unless --degrees (which applies to Euler angles, the axis-angle
angle and the length of a rotation vector, on input and output). Rotations are active,
acting on column vectors x' = R @ x. Output quaternions have w >= 0.
"""

_EPILOG_CONVERT = (
    _REPRESENTATIONS
    + """
input:
  the numbers as arguments (plain decimals; negative numbers are fine: `... -10 20 30`;
  commas and brackets are ignored), or `-` to read JSON from stdin: one rotation (a list
  of numbers, or a 3x3 nested list for a matrix) or a batch (a list of those).

notes and errors:
  Euler angles at gimbal lock (input or output) get a note on stderr saying which
  combination of the first and third angles is determined; stdout and the exit status
  (0) stay as they are. An input without a rotation (a zero quaternion, a zero axis, or
  with --project a matrix whose nearest rotation is not unique) is an error, exit 2.

examples:
  jaxrot convert --from euler:xyz --to quat --degrees 10 20 30
  jaxrot convert --from quat --to euler:ZYX --degrees 0.9659 0 0 0.2588
  jaxrot convert --from matrix --to axis-angle  0 -1 0  1 0 0  0 0 1
  jaxrot convert --from rotvec --to quat-xyzw --json 0 0 1.5707963
  echo '[[1,0,0,0], [0,1,0,0]]' | jaxrot convert --from quat --to matrix -
"""
)

_EPILOG_IDENTIFY = """\
Tries all 96 readings of the angles (12 axis sequences x extrinsic/intrinsic x
object/reference-frame rotation (the transpose) x angles as given/negated) and prints
every one that reproduces the matrix, best first, with the jaxrot call that builds it.
When none does, it says so and prints the nearest candidates; if those are off by no
more than the rounding of the printed digits (half a unit in the last decimal of the
matrix entries, plus that of the angles), a note says so and which --atol accepts them.

The matrix is 9 numbers row-major, the angles 3 numbers in the order of the letters.
`--matrix -` reads JSON from stdin: a 3x3 matrix, a batch of them (then --angles must be
a batch too, or one triple for all), or an object {"matrix": ..., "angles": ...}.

exit status: 0 if some convention matches, 1 if none does, 2 for bad input,
3 for an internal error.

examples:
  jaxrot identify --matrix '0 -1 0 1 0 0 0 0 1' --angles '0 0 90' --degrees
  jaxrot identify --degrees --angles '10 20 30' --matrix \\
      '0.8138 -0.4410 0.3785  0.4698 0.8826 0.0180  -0.3420 0.1632 0.9254' --atol 1e-3
  echo '{"matrix": [[1,0,0],[0,0,-1],[0,1,0]], "angles": [90,0,0]}' \\
      | jaxrot identify --matrix - --degrees --json
"""

_COUNTS = {"quat": 4, "quat-xyzw": 4, "matrix": 9, "rotvec": 3, "axis-angle": 4, "euler": 3}
_ALIASES = {"quaternion": "quat", "wxyz": "quat", "xyzw": "quat-xyzw", "axis_angle": "axis-angle"}
# argparse takes `-1e-3`, `-inf` and `-10,20` for options; real options here start with
# `--` or are `-h`, so any such token is a number.
_NEGATIVE_NUMBER = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)
# A number as typed on the command line (and as JSON writes it, plus a leading `+` or `.`).
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_WHOLE = re.compile(r"[+-]?[0-9]+\Z")
_MATRIX_ATOL = 1e-6
_TEXT_ZERO = 1e-14
# float64 round-trips with 17 significant digits; more would print noise.
_MAX_PRECISION = 17
# Batches of matrices need 4 or 5 levels; NumPy allows at most 64 dimensions.
_MAX_JSON_DEPTH = 32
# A rounding note needs digits after the point: 0.1 is no claim about a rotation matrix.
_MAX_ROUNDING = 0.1


class _InputError(Exception):
    """Bad user input: reported as one line, exit status 2."""


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _UsageError(f"{self.prog}: error: {message} (see `{self.prog} --help`)")


# --------------------------------------------------------------------------------------
# Parsing numbers and representations
# --------------------------------------------------------------------------------------


def _parse_rep(text: str) -> tuple[str, str | None]:
    name, _, seq = text.partition(":")
    name = _ALIASES.get(name.lower(), name.lower())
    if name not in _COUNTS:
        valid = ", ".join([*(k for k in _COUNTS if k != "euler"), "euler:SEQ"])
        raise _InputError(f"unknown representation {text!r}; valid: {valid}")
    if name == "euler":
        from .._representations._euler import _AXIS_SEQUENCES

        if not seq:
            raise _InputError(f"{text!r}: give the axis sequence, e.g. euler:xyz or euler:ZYX")
        if not (seq.lower() in _AXIS_SEQUENCES and (seq.islower() or seq.isupper())):
            raise _InputError(
                f"unknown Euler sequence {seq!r}; valid: {' '.join(_AXIS_SEQUENCES)}, lowercase "
                "(extrinsic) or uppercase (intrinsic)"
            )
        return name, seq
    if seq:
        raise _InputError(f"representation {name!r} takes no ':' suffix, got {text!r}")
    return name, None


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
            raise _InputError(f"{what}: {t!r} is not a finite number")
        raise _InputError(f"{what}: {t!r} is not a number")
    value = float(t)
    if not math.isfinite(value):
        raise _InputError(f"{what}: {t!r} is not a finite number (outside the float64 range)")
    if _WHOLE.match(t):
        return _Number(value, 0.0)
    exponent = Decimal(t).as_tuple().exponent
    try:
        half_unit = 0.5 * 10.0**exponent
    except OverflowError:  # e.g. 0e999: a zero that says nothing about its digits
        half_unit = math.inf
    return _Number(value, half_unit)


def _parse_numbers(tokens: list[str], what: str):
    """Numbers typed as arguments: (values, half units), float64 arrays of shape (n,)."""
    import numpy as np

    text = " ".join(tokens)
    numbers = [_number(p, what) for p in re.sub(r"[,\[\]()]", " ", text).split()]
    return (
        np.array([n.value for n in numbers], dtype=np.float64),
        np.array([n.half_unit for n in numbers], dtype=np.float64),
    )


def _read_json_stdin(what: str):
    """Parse stdin as JSON, numbers as `_Number` (so that their digits are kept)."""
    try:
        text = sys.stdin.read()
    except UnicodeDecodeError:
        raise _InputError(f"{what}: stdin is not text (UTF-8)") from None

    def constant(name):
        raise _InputError(f"{what}: JSON holds {name}, not a finite number")

    try:
        return json.loads(
            text,
            parse_float=lambda s: _number(s, what),
            parse_int=lambda s: _number(s, what),
            parse_constant=constant,
        )
    except json.JSONDecodeError as err:
        raise _InputError(
            f"{what}: stdin is not valid JSON ({err.msg} at line {err.lineno})"
        ) from None
    except RecursionError:
        # The JSON parser recurses once per bracket.
        raise _InputError(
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


def _json_array(data, what: str):
    """Nested JSON lists of numbers as (values, half units), float64 arrays of one shape.

    Walked level by level, not recursively, so that no nesting depth can overflow the
    stack; only numbers are accepted (JSON true/false and strings are not numbers).
    """
    import numpy as np

    level, shape = [data], []
    while level and all(isinstance(x, list) for x in level):
        lengths = {len(x) for x in level}
        if len(lengths) > 1:
            raise _InputError(f"{what}: JSON lists of different lengths {sorted(lengths)}")
        if len(shape) == _MAX_JSON_DEPTH:
            raise _InputError(
                f"{what}: JSON is nested too deeply (more than {_MAX_JSON_DEPTH} levels)"
            )
        shape.append(lengths.pop())
        level = [y for x in level for y in x]
    for x in level:
        if isinstance(x, list):
            raise _InputError(f"{what}: JSON mixes numbers and lists at the same depth")
        if not isinstance(x, _Number):
            raise _InputError(f"{what}: JSON holds {_json_kind(x)}, not a number")
    values = np.array([x.value for x in level], dtype=np.float64).reshape(shape)
    halves = np.array([x.half_unit for x in level], dtype=np.float64).reshape(shape)
    return values, halves


def _shape_input(arr, name: str, what: str):
    """Reshape numbers for representation `name`: (..., n), or (..., 3, 3) for matrix."""
    n = _COUNTS[name]
    if name == "matrix":
        if arr.ndim >= 2 and arr.shape[-2:] == (3, 3):
            return arr
        if arr.ndim >= 1 and arr.shape[-1] == 9:
            return arr.reshape(*arr.shape[:-1], 3, 3)
        got = f"{arr.size} numbers" if arr.ndim <= 1 else f"shape {arr.shape}"
        raise _InputError(f"{what}: a matrix needs 9 numbers (row-major) or a 3x3 list, got {got}")
    if arr.ndim == 0 or arr.shape[-1] != n:
        got = f"{arr.size}" if arr.ndim <= 1 else f"shape {arr.shape}"
        raise _InputError(f"{what}: {name} needs {n} numbers, got {got}")
    return arr


def _shaped(pair, name: str, what: str):
    values, halves = pair
    return _shape_input(values, name, what), _shape_input(halves, name, what)


def _read_values(tokens: list[str], name: str, what: str, *, json_ok: bool = True):
    """The numbers of one option: (values, half units), shaped for representation `name`."""
    if tokens == ["-"] and json_ok:
        pair = _json_array(_read_json_stdin(what), what)
    else:
        if not tokens:
            raise _InputError(f"{what}: no numbers given (or `-` for JSON on stdin)")
        if "-" in tokens:
            raise _InputError(f"{what}: `-` (JSON on stdin) must be the only value")
        pair = _parse_numbers(tokens, what)
    return _shaped(pair, name, what)


def _precision(text: str) -> int:
    t = text.strip()
    if not (_WHOLE.match(t) and 1 <= int(t) <= _MAX_PRECISION):
        raise argparse.ArgumentTypeError(
            f"must be a whole number from 1 to {_MAX_PRECISION} (significant digits), got {t!r}"
        )
    return int(t)


def _tolerance(text: str) -> float:
    t = text.strip()
    value = float(t) if _NUMBER.match(t) else math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {t!r}")
    return value


# --------------------------------------------------------------------------------------
# Conversions (in float64)
# --------------------------------------------------------------------------------------


def _to_quat(name, seq, x, degrees):
    import jaxrot as jr

    if name == "quat":
        return jr.quat_normalize(x)
    if name == "quat-xyzw":
        return jr.quat_normalize(jr.quat_from_xyzw(x))
    if name == "rotvec":
        return jr.rotvec_to_quat(_rotvec_in(x, degrees))
    if name == "axis-angle":
        return jr.axis_angle_to_quat(x[..., :3], x[..., 3], degrees=degrees)
    if name == "euler":
        return jr.euler_to_quat(x, seq, degrees=degrees)
    raise AssertionError(name)


def _from_quat(name, seq, q, degrees):
    import jax.numpy as jnp

    import jaxrot as jr

    q = jr.quat_canonicalize(q)
    if name == "quat":
        return q
    if name == "quat-xyzw":
        return jr.quat_to_xyzw(q)
    if name == "rotvec":
        return _rotvec_out(jr.quat_to_rotvec(q), degrees)
    if name == "axis-angle":
        axis, angle = jr.quat_to_axis_angle(q, degrees=degrees)
        return jnp.concatenate([axis, angle[..., None]], axis=-1)
    if name == "euler":
        return jr.quat_to_euler(q, seq, degrees=degrees)
    raise AssertionError(name)


def _to_matrix(name, seq, x, degrees):
    import jaxrot as jr

    if name == "matrix":
        return x
    if name == "rotvec":
        return jr.rotvec_to_matrix(_rotvec_in(x, degrees))
    if name == "axis-angle":
        return jr.axis_angle_to_matrix(x[..., :3], x[..., 3], degrees=degrees)
    if name == "euler":
        return jr.euler_to_matrix(x, seq, degrees=degrees)
    return jr.quat_to_matrix(_to_quat(name, seq, x, degrees))


def _from_matrix(name, seq, R, degrees):
    import jax.numpy as jnp

    import jaxrot as jr

    if name == "matrix":
        return R
    if name == "rotvec":
        return _rotvec_out(jr.matrix_to_rotvec(R), degrees)
    if name == "axis-angle":
        axis, angle = jr.matrix_to_axis_angle(R, degrees=degrees)
        return jnp.concatenate([axis, angle[..., None]], axis=-1)
    if name == "euler":
        return jr.matrix_to_euler(R, seq, degrees=degrees)
    return _from_quat(name, seq, jr.matrix_to_quat(R), degrees)


def _rotvec_in(v, degrees):
    return v * (math.pi / 180.0) if degrees else v


def _rotvec_out(v, degrees):
    return v * (180.0 / math.pi) if degrees else v


def _check_matrix(R, *, project: bool, atol: float):
    import jax.numpy as jnp
    import numpy as np

    import jaxrot as jr

    if project:
        return jr.project_to_rotation(R)
    eye = np.eye(3)
    Rn = np.asarray(R)
    orth = float(np.max(np.abs(np.swapaxes(Rn, -1, -2) @ Rn - eye)))
    det = np.linalg.det(Rn)
    if not (orth <= atol) or np.any(det < 0):
        why = "det < 0, a reflection" if np.any(det < 0) else f"max |R^T R - I| = {orth:.3g}"
        raise _InputError(
            f"input is not a rotation matrix ({why}; tolerance --atol {atol:g}); "
            "pass --project to use the nearest rotation"
        )
    return jnp.asarray(R)


# --------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------


def _fmt(x: float, precision: int) -> str:
    # Text output only (JSON keeps every bit): rounding noise such as cos(pi/2) = 6e-17
    # prints as 0.
    if abs(x) < _TEXT_ZERO:
        return "0"
    s = f"{x:.{precision}g}"
    return "0" if s in ("-0", "0") else s


def _print_text(out, *, matrix: bool, precision: int):
    import numpy as np

    items = out.reshape(-1, 3, 3) if matrix else out.reshape(-1, out.shape[-1])
    blocks = []
    for item in items:
        rows = item if matrix else [item]
        blocks.append(
            "\n".join(" ".join(_fmt(v, precision) for v in np.atleast_1d(r)) for r in rows)
        )
    print(("\n\n" if matrix else "\n").join(blocks))


def _cmd_convert(args) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np

    src, src_seq = _parse_rep(args.src)
    dst, dst_seq = _parse_rep(args.dst)
    x, _ = _read_values(args.values, src, f"--from {args.src}")
    with jax.enable_x64(True):
        xj = jnp.asarray(_exact_rescale(src, x), dtype=jnp.float64)
        if src == "matrix":
            xj = _check_matrix(xj, project=args.project, atol=args.atol)
        if src == "matrix" or dst == "matrix":
            out = _from_matrix(
                dst, dst_seq, _to_matrix(src, src_seq, xj, args.degrees), args.degrees
            )
        else:
            out = _from_quat(dst, dst_seq, _to_quat(src, src_seq, xj, args.degrees), args.degrees)
        out = np.asarray(out, dtype=np.float64)
        if not np.all(np.isfinite(out)):
            raise _InputError(_no_result(args, src, x, out))
        notes = []
        if src == "euler":
            notes += _gimbal_notes("input", args.src, src_seq, x, args.degrees, args.precision)
        if dst == "euler":
            notes += _gimbal_notes("output", args.dst, dst_seq, out, args.degrees, args.precision)
    if args.json:
        print(
            json.dumps(
                {
                    "from": args.src,
                    "to": args.dst,
                    "degrees": args.degrees,
                    "result": out.tolist(),
                }
            )
        )
    else:
        _print_text(out, matrix=dst == "matrix", precision=args.precision)
    for note in notes:
        # stderr: a pipe reading the numbers is not disturbed.
        print(f"jaxrot convert: note: {note}", file=sys.stderr)
    return 0


def _exact_rescale(src: str, x):
    """Scale each quaternion, or each axis of an axis-angle, by a power of two so that its
    largest component lies in [0.5, 1).

    Only their direction matters, and a power of two is exact, so this changes nothing,
    except that every non-zero finite float64 works: XLA on the CPU flushes subnormal
    numbers (below 2.2e-308) to zero, and squares of large ones overflow.
    """
    import numpy as np

    n = {"quat": 4, "quat-xyzw": 4, "axis-angle": 3}.get(src)
    if n is None:
        return x
    x = np.array(x, dtype=np.float64)
    part = x[..., :n]
    biggest = np.max(np.abs(part), axis=-1, keepdims=True)
    _, exponent = np.frexp(biggest)  # biggest = m * 2**exponent, m in [0.5, 1); 0 for 0
    x[..., :n] = np.ldexp(part, -exponent)
    return x


def _fmt_triple(v, precision: int) -> str:
    return "(" + ", ".join(_fmt(float(t), precision) for t in v) + ")"


def _no_result(args, src: str, x, out) -> str:
    """Why a conversion gave NaN: name the (first) input and what is wrong with it."""
    import numpy as np

    n_items = out.size // (9 if args.dst == "matrix" else out.shape[-1])
    items = x.reshape(n_items, -1)
    bad = np.flatnonzero(~np.all(np.isfinite(out.reshape(n_items, -1)), axis=1))
    item = items[bad[0]]
    shown = " ".join(_fmt(float(v), 6) for v in item)
    if src in ("quat", "quat-xyzw") and not np.any(item):
        why = "it is the zero quaternion, which is no rotation"
    elif src == "axis-angle" and not np.any(item[:3]):
        why = "its axis is the zero vector, which has no direction"
    elif src == "matrix" and args.project:
        M = item.reshape(3, 3)
        sv = " ".join(f"{s:.3g}" for s in np.linalg.svd(M, compute_uv=False))
        why = (
            f"its nearest rotation is not unique (singular values {sv}, det {np.linalg.det(M):.3g})"
        )
    else:
        why = "jaxrot gives no finite result for it"
    where = f"input #{bad[0] + 1} of {n_items}" if n_items > 1 else "the input"
    others = len(bad) - 1
    more = f" ({others} more input{'s' if others > 1 else ''} neither)" if others else ""
    return f"no rotation for {where} (--from {args.src}: {shown}): {why}{more}"


def _gimbal_notes(side: str, rep: str, seq: str, angles, degrees: bool, precision: int):
    """A note for Euler angles at gimbal lock, where the outer angles are not unique."""
    import jax.numpy as jnp
    import numpy as np

    import jaxrot as jr

    a = np.asarray(angles, dtype=np.float64).reshape(-1, 3)
    locked = np.flatnonzero(np.asarray(jr.euler_is_gimbal_locked(a, seq, degrees=degrees)))
    if locked.size == 0:
        return []
    unit = " deg" if degrees else " rad"
    lines = "the first and third rotation axes line up"
    if a.shape[0] > 1:
        shown = ", ".join(f"#{i + 1}" for i in locked[:5]) + (", ..." if locked.size > 5 else "")
        return [
            f"{locked.size} of {a.shape[0]} {side} {rep} triples are at gimbal lock ({shown}; "
            f"{lines}): their first and third angles are not unique, only their sum or "
            "difference is"
        ]
    v = a[0]
    # At lock only one combination of the outer angles matters: turning both by t leaves
    # R unchanged for the difference, turning them oppositely for the sum.
    t = 15.0 if degrees else math.radians(15.0)
    M0, same, opposite = np.asarray(
        jr.euler_to_matrix(
            jnp.asarray([v, v + [t, 0.0, t], v + [t, 0.0, -t]]), seq, degrees=degrees
        )
    )
    diff = np.max(np.abs(same - M0)) < np.max(np.abs(opposite - M0))
    half_turn = 180.0 if degrees else math.pi
    value = v[0] - v[2] if diff else v[0] + v[2]
    value = value - 2 * half_turn * math.ceil((value - half_turn) / (2 * half_turn))
    op = "-" if diff else "+"
    note = (
        f"the {side} {rep} angles {_fmt_triple(v, precision)} are at gimbal lock (middle "
        f"angle {_fmt(float(v[1]), precision)}{unit}: {lines}), so the first and third "
        f"angles are not unique: only first {op} third = {_fmt(float(value), precision)}"
        f"{unit} is determined"
    )
    if side == "output" and v[2] == 0:
        note += "; the third angle is reported as 0"
    return [note]


def _round_up(x: float, digits: int = 2) -> float:
    """`x` rounded up to `digits` significant digits (a tolerance to suggest)."""
    if x <= 0:
        return x
    step = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    up = math.ceil(x / step * (1 - 1e-12)) * step
    return float(f"{up:.{digits}g}")


def _rounding_note(result, matrix_half, angles_half, degrees: bool):
    """If the nearest candidate is off by no more than the rounding of the digits given,
    a note saying so and the `--atol` that accepts it; else None.

    An entry printed as 0.8138 is only known to ±5e-5, half a unit in its last digit; a
    whole number (0, 1, -1) is taken as exact. Entries printed with different numbers of
    decimals (0.342 next to 0.8138: a trailing zero dropped) leave it open how coarse the
    rounding was, so the finest level that explains the error is used. Rounded angles add
    the sum of their half units (in radians): each entry of R(a) changes by at most |δa|
    per angle, since a derivative of a rotation about a unit axis has entries <= 1.
    """
    import numpy as np

    if result.matches:
        return None
    per_triple = np.sum(angles_half, axis=-1) * (math.pi / 180.0 if degrees else 1.0)
    bound_angles = float(np.max(per_triple))
    near = result.nearest
    for level in sorted({float(h) for h in np.ravel(matrix_half) if h > 0}):
        bound = level + bound_angles
        if not bound < _MAX_ROUNDING:
            return None
        if near.error <= bound * (1 + 1e-9):
            break
    else:
        return None
    atol = _round_up(bound)
    n = sum(1 for c in result.candidates if c.error <= atol)
    given = f"the matrix entries as printed are only good to ±{level:.2g}"
    if bound_angles > 0:
        given += f" (and the rounded angles add up to {bound_angles:.2g})"
    they = "it" if n == 1 else "them"
    note = (
        f"note: {given}, and the nearest {n} candidate{'s' if n > 1 else ''} "
        f"{'is' if n == 1 else 'are'} within {near.error:.3g} of it: that is rounding, not a "
        f"wrong convention; `--atol {atol:g}` accepts {they}"
    )
    return note, atol


def _cmd_identify(args) -> int:
    import jax
    import jax.numpy as jnp

    from ._detective import identify_euler_convention

    if args.matrix == ["-"] and args.angles == ["-"]:
        raise _InputError('only one of --matrix/--angles can be `-`; use {"matrix", "angles"}')
    matrix = angles = None
    for flag in ("matrix", "angles"):
        tokens = getattr(args, flag)
        if tokens == ["-"]:
            data = _read_json_stdin(f"--{flag}")
            if isinstance(data, dict):
                unknown = set(data) - {"matrix", "angles"}
                if unknown:
                    raise _InputError(f"stdin JSON: unknown keys {sorted(unknown)}")
                if "matrix" in data:
                    matrix = _shaped(_json_array(data["matrix"], "matrix"), "matrix", "matrix")
                if "angles" in data:
                    angles = _shaped(_json_array(data["angles"], "angles"), "euler", "angles")
            else:
                kind = "matrix" if flag == "matrix" else "euler"
                value = _shaped(_json_array(data, f"--{flag}"), kind, f"--{flag}")
                matrix, angles = (value, angles) if flag == "matrix" else (matrix, value)
    if matrix is None:
        if args.matrix is None:
            raise _InputError("--matrix is required (9 numbers row-major, or `-`)")
        matrix = _read_values(args.matrix, "matrix", "--matrix", json_ok=False)
    if angles is None:
        if args.angles is None:
            raise _InputError("--angles is required (3 numbers, or `-`)")
        angles = _read_values(args.angles, "euler", "--angles", json_ok=False)
    with jax.enable_x64(True):
        result = identify_euler_convention(
            jnp.asarray(matrix[0]), jnp.asarray(angles[0]), degrees=args.degrees, atol=args.atol
        )
    rounding = _rounding_note(result, matrix[1], angles[1], args.degrees)
    if args.json:
        d = result.to_dict()
        d["rounding"] = None if rounding is None else {"note": rounding[0], "atol": rounding[1]}
        if args.all:
            d["candidates"] = [
                {k: getattr(c, k) for k in c.__dataclass_fields__} for c in result.candidates
            ]
        print(json.dumps(d))
    elif args.all:
        print(result.summary())
        if rounding is not None:
            print(rounding[0])
        for i, c in enumerate(result.candidates):
            mark = "*" if c in result.matches else " "
            print(f"{mark}{i + 1:3d}  {c.error:.2e}  {c.name}  {c.product}  {c.call}")
    else:
        notes = () if rounding is None else (rounding[0],)
        print("\n".join(result._table_lines(notes, warn_rotation=rounding is None)))
    return 0 if result.matches else 1


# --------------------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------------------


def _build_parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    parser = _Parser(
        prog="jaxrot",
        description="jaxrot: differentiable 3D rotations for JAX.\n"
        "Convert rotations between representations and identify Euler conventions.",
        epilog=_EPILOG_MAIN,
        formatter_class=fmt,
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"jaxrot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser(
        "convert",
        help="convert a rotation from one representation to another",
        description="Convert rotations from one representation to another (float64).",
        epilog=_EPILOG_CONVERT,
        formatter_class=fmt,
    )
    p.add_argument("--from", dest="src", required=True, metavar="REP", help="input representation")
    p.add_argument("--to", dest="dst", required=True, metavar="REP", help="output representation")
    p.add_argument("--degrees", action="store_true", help="angles in degrees (input and output)")
    p.add_argument("--json", action="store_true", help="print JSON instead of plain numbers")
    p.add_argument(
        "--precision",
        type=_precision,
        default=12,
        metavar="N",
        help="significant digits of the text output, 1 to 17 (default 12; |x| < 1e-14 prints as 0)",
    )
    p.add_argument(
        "--project",
        action="store_true",
        help="project an input matrix to the nearest rotation instead of rejecting it",
    )
    p.add_argument(
        "--atol",
        type=_tolerance,
        default=_MATRIX_ATOL,
        metavar="TOL",
        help=f"tolerance of the rotation-matrix check of the input (default {_MATRIX_ATOL:g})",
    )
    p.add_argument("values", nargs="*", metavar="NUMBER", help="the numbers, or `-` for JSON")
    p.set_defaults(func=_cmd_convert)

    p = sub.add_parser(
        "identify",
        help="find the Euler conventions that turn the angles into the matrix",
        description="Find every Euler convention that turns ANGLES into MATRIX "
        "(jaxrot.identify_euler_convention).",
        epilog=_EPILOG_IDENTIFY,
        formatter_class=fmt,
    )
    p.add_argument("--matrix", nargs="+", metavar="R", help="9 numbers row-major, or `-`")
    p.add_argument("--angles", nargs="+", metavar="A", help="3 numbers, or `-`")
    p.add_argument("--degrees", action="store_true", help="the angles are in degrees")
    p.add_argument(
        "--atol",
        type=_tolerance,
        default=None,
        metavar="TOL",
        help="max entry error of a match (default 1.5e-8; for a rounded matrix the output "
        "says which --atol its printed digits need)",
    )
    p.add_argument("--all", action="store_true", help="list all 96 candidates")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_identify)
    return parser


def _protect_negative_numbers(argv: list[str]) -> list[str]:
    # A leading space makes argparse take the token as a value; float() ignores it.
    return [" " + a if _NEGATIVE_NUMBER.match(a) else a for a in argv]


def _one_line(message: object) -> str:
    return " ".join(str(message).split())


def main(argv: list[str] | None = None) -> int:
    """Run the `jaxrot` command line and return its exit status.

    `jaxrot convert --from REP --to REP [--degrees] [--json] NUMBERS...` converts between
    `quat` (w x y z), `quat-xyzw`, `matrix` (9 numbers, row-major), `rotvec`,
    `axis-angle` (x y z angle) and `euler:SEQ` (SciPy's sequences); `jaxrot identify
    --matrix '...' --angles '...'` runs
    [`identify_euler_convention`][jaxrot.identify_euler_convention]. Exit status:
    0 on success, 1 when `identify` finds no convention, 2 for bad input (with a
    one-line message on stderr), 3 for an internal error.

    **Arguments:**

    - `argv`: the arguments without the program name, a list of strings; default
      `sys.argv[1:]`. Only with the default (a real command-line run) does it switch
      JAX to the CPU, unless `JAX_PLATFORMS` says otherwise.

    **Returns:**

    The exit status, an `int`.
    """
    if argv is None:
        argv = sys.argv[1:]
        if not os.environ.get("JAX_PLATFORMS"):
            # Three numbers are not worth starting an accelerator for.
            import jax

            jax.config.update("jax_platforms", "cpu")
    argv = list(argv)
    parser = _build_parser()
    try:
        args = parser.parse_args(_protect_negative_numbers(argv))
    except _UsageError as err:
        print(_one_line(err), file=sys.stderr)
        return 2
    except SystemExit as err:  # --help, --version
        return err.code if isinstance(err.code, int) else 0
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    prog = f"jaxrot {args.command}"
    try:
        return args.func(args)
    except (_InputError, ValueError, TypeError) as err:
        # ValueError/TypeError: jaxrot's own input validation (shapes, sequences).
        if os.environ.get("JAXROT_DEBUG"):
            raise
        print(f"{prog}: error: {_one_line(err)}", file=sys.stderr)
        return 2
    except Exception as err:  # never a traceback for users
        if os.environ.get("JAXROT_DEBUG"):
            raise
        print(
            f"{prog}: internal error: {type(err).__name__}: {_one_line(err)} "
            "(set JAXROT_DEBUG=1 for a traceback and please report it)",
            file=sys.stderr,
        )
        return 3
