"""What the `jaxrot` command line prints besides the conversions' numbers: the numbers
as text, the notes on stderr (gimbal lock, rounding of printed digits) and the reason
why an input has no rotation."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .._representations._euler import euler_is_gimbal_locked, euler_to_matrix

_TEXT_ZERO = 1e-14
# A rounding note needs digits after the point: 0.1 is no claim about a rotation matrix.
_MAX_ROUNDING = 0.1


def fmt(x: float, precision: int) -> str:
    """One number as text, with `precision` significant digits."""
    # Text output only (JSON keeps every bit): rounding noise such as cos(pi/2) = 6e-17
    # prints as 0.
    if abs(x) < _TEXT_ZERO:
        return "0"
    s = f"{x:.{precision}g}"
    return "0" if s in ("-0", "0") else s


def print_text(out, *, matrix: bool, precision: int):
    """Print results one per line, or matrices as rows with a blank line between them."""
    items = out.reshape(-1, 3, 3) if matrix else out.reshape(-1, out.shape[-1])
    blocks = []
    for item in items:
        rows = item if matrix else [item]
        blocks.append(
            "\n".join(" ".join(fmt(v, precision) for v in np.atleast_1d(r)) for r in rows)
        )
    print(("\n\n" if matrix else "\n").join(blocks))


def _fmt_triple(v, precision: int) -> str:
    return "(" + ", ".join(fmt(float(t), precision) for t in v) + ")"


def no_result(src, src_text: str, dst, project: bool, x, out) -> str:
    """Why a conversion gave NaN: name the (first) input and what is wrong with it.

    `src`, `dst` are the `Representation`s, `src_text` as typed after `--from`, `x` the
    input numbers and `out` the result."""
    n_items = out.size // dst.size
    items = x.reshape(n_items, -1)
    bad = np.flatnonzero(~np.all(np.isfinite(out.reshape(n_items, -1)), axis=1))
    item = items[bad[0]]
    shown = " ".join(fmt(float(v), 6) for v in item)
    why = src.undefined(item, project) if src.undefined is not None else None
    if why is None:
        why = "jaxrot gives no finite result for it"
    where = f"input #{bad[0] + 1} of {n_items}" if n_items > 1 else "the input"
    others = len(bad) - 1
    more = f" ({others} more input{'s' if others > 1 else ''} neither)" if others else ""
    return f"no rotation for {where} (--from {src_text}: {shown}): {why}{more}"


def gimbal_notes(side: str, rep: str, seq: str, angles, degrees: bool, precision: int):
    """A note for Euler angles at gimbal lock, where the outer angles are not unique."""
    a = np.asarray(angles, dtype=np.float64).reshape(-1, 3)
    locked = np.flatnonzero(np.asarray(euler_is_gimbal_locked(a, seq, degrees=degrees)))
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
        euler_to_matrix(jnp.asarray([v, v + [t, 0.0, t], v + [t, 0.0, -t]]), seq, degrees=degrees)
    )
    diff = np.max(np.abs(same - M0)) < np.max(np.abs(opposite - M0))
    half_turn = 180.0 if degrees else math.pi
    value = v[0] - v[2] if diff else v[0] + v[2]
    value = value - 2 * half_turn * math.ceil((value - half_turn) / (2 * half_turn))
    op = "-" if diff else "+"
    note = (
        f"the {side} {rep} angles {_fmt_triple(v, precision)} are at gimbal lock (middle "
        f"angle {fmt(float(v[1]), precision)}{unit}: {lines}), so the first and third "
        f"angles are not unique: only first {op} third = {fmt(float(value), precision)}"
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


def rounding_note(result, matrix_half, angles_half, degrees: bool):
    """If the nearest candidate is off by no more than the rounding of the digits given,
    a note saying so and the `--atol` that accepts it; else None.

    An entry printed as 0.8138 is only known to ±5e-5, half a unit in its last digit; a
    whole number (0, 1, -1) is taken as exact. Entries printed with different numbers of
    decimals (0.342 next to 0.8138: a trailing zero dropped) leave it open how coarse the
    rounding was, so the finest level that explains the error is used. Rounded angles add
    the sum of their half units (in radians): each entry of R(a) changes by at most |δa|
    per angle, since a derivative of a rotation about a unit axis has entries <= 1.
    """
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
