"""The representations of `jaxrot convert` and the conversions between them.

Each representation is one `Representation` in `REPRESENTATIONS`: the numbers it reads
(their shape), its conversions to and from the hub, the unit quaternion, and, where
jaxrot has them, its direct conversions to and from the matrix. A conversion with the
matrix on either side goes through the matrix (a detour through the quaternion would add
rounding, and Euler angles at gimbal lock are read off the matrix itself); every other
one through the quaternion. Adding a representation is one entry in the table.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import jax.numpy as jnp
import numpy as np

from .._representations._axis_angle import (
    axis_angle_to_matrix,
    axis_angle_to_quat,
    matrix_to_axis_angle,
    matrix_to_rotvec,
    quat_to_axis_angle,
    quat_to_rotvec,
    rotvec_to_matrix,
    rotvec_to_quat,
)
from .._representations._euler import (
    _AXIS_SEQUENCES,
    euler_to_matrix,
    euler_to_quat,
    matrix_to_euler,
    quat_to_euler,
)
from .._representations._linalg import project_to_rotation
from .._representations._quaternion import (
    matrix_to_quat,
    quat_canonicalize,
    quat_from_xyzw,
    quat_normalize,
    quat_to_matrix,
    quat_to_xyzw,
)
from ._cli_input import InputError, read_numbers
from ._cli_notes import gimbal_notes

MATRIX = "matrix"

# A conversion: (numbers, Euler sequence or None, degrees) -> numbers.
Conversion = Callable[[jnp.ndarray, "str | None", bool], jnp.ndarray]


@dataclasses.dataclass(frozen=True)
class Representation:
    """One representation of the command line (`--from NAME`, `--to NAME[:SEQ]`).

    - `name`, `aliases`: what `--from`/`--to` accept (case-insensitive).
    - `shape`: the numbers of one rotation, e.g. `(4,)` or `(3, 3)`; a batch adds leading
      axes. A shape of two axes is also read from its numbers in row-major order and
      printed as rows.
    - `help`: its lines in `jaxrot convert --help`.
    - `to_quat`, `from_quat`: to and from the hub (the quaternion given is canonical,
      w >= 0); with `degrees`, the angles in the numbers are in degrees.
    - `to_matrix`, `from_matrix`: direct conversions to and from the matrix, or None to
      go through the quaternion.
    - `sequence`: whether it takes an Euler sequence, `NAME:SEQ`.
    - `direction`: how many leading numbers give only a direction (scaled exactly by a
      power of two before the conversion), 0 if none.
    - `check`: validates an input, `(x, project=, atol=) -> x`, or None.
    - `undefined`: `(numbers of one input, project) -> why it has no rotation`, or None.
    - `notes`: `(side, text, seq, values, degrees, precision) -> notes for stderr`.
    """

    name: str
    shape: tuple[int, ...]
    help: tuple[str, ...]
    to_quat: Conversion
    from_quat: Conversion
    to_matrix: Conversion | None = None
    from_matrix: Conversion | None = None
    aliases: tuple[str, ...] = ()
    sequence: bool = False
    direction: int = 0
    check: Callable | None = None
    undefined: Callable[[np.ndarray, bool], str | None] | None = None
    notes: Callable[..., list[str]] | None = None

    @property
    def label(self) -> str:
        return f"{self.name}:SEQ" if self.sequence else self.name

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    def shape_input(self, arr, what: str):
        """`arr` of shape (..., *shape), or (..., size) for a shape of two axes."""
        k = len(self.shape)
        if arr.ndim >= k and arr.shape[arr.ndim - k :] == self.shape:
            return arr
        if k > 1:
            if arr.ndim >= 1 and arr.shape[-1] == self.size:
                return arr.reshape(*arr.shape[:-1], *self.shape)
            got = f"{arr.size} numbers" if arr.ndim <= 1 else f"shape {arr.shape}"
            grid = "x".join(map(str, self.shape))
            raise InputError(
                f"{what}: a {self.name} needs {self.size} numbers (row-major) or a {grid} "
                f"list, got {got}"
            )
        got = f"{arr.size}" if arr.ndim <= 1 else f"shape {arr.shape}"
        raise InputError(f"{what}: {self.name} needs {self.size} numbers, got {got}")

    def shaped(self, pair, what: str):
        """(values, half units) shaped for this representation."""
        values, halves = pair
        return self.shape_input(values, what), self.shape_input(halves, what)

    def read(self, tokens: list[str], what: str, *, json_ok: bool = True):
        """The numbers of one option as (values, half units), shaped for this one."""
        return self.shaped(read_numbers(tokens, what, json_ok=json_ok), what)


# --------------------------------------------------------------------------------------
# What the entries need beyond jaxrot's own functions
# --------------------------------------------------------------------------------------


def _rotvec_in(v, degrees):
    # rotvec_to_* take radians; --degrees gives the length of the vector in degrees.
    return v * (math.pi / 180.0) if degrees else v


def _rotvec_out(v, degrees):
    return v * (180.0 / math.pi) if degrees else v


def _axis_angle_out(axis_angle):
    axis, angle = axis_angle
    return jnp.concatenate([axis, angle[..., None]], axis=-1)


def _zero_part(n: int, why: str):
    """`undefined` for numbers whose first `n` give a direction: the zero vector has none."""
    return lambda item, project: None if np.any(item[:n]) else why


def _check_matrix(R, *, project: bool, atol: float):
    if project:
        return project_to_rotation(R)
    Rn = np.asarray(R)
    orth = float(np.max(np.abs(np.swapaxes(Rn, -1, -2) @ Rn - np.eye(3))))
    det = np.linalg.det(Rn)
    if not (orth <= atol) or np.any(det < 0):
        why = "det < 0, a reflection" if np.any(det < 0) else f"max |R^T R - I| = {orth:.3g}"
        raise InputError(
            f"input is not a rotation matrix ({why}; tolerance --atol {atol:g}); "
            "pass --project to use the nearest rotation"
        )
    return jnp.asarray(R)


def _matrix_undefined(item, project: bool):
    if not project:
        return None
    M = item.reshape(3, 3)
    sv = " ".join(f"{s:.3g}" for s in np.linalg.svd(M, compute_uv=False))
    return f"its nearest rotation is not unique (singular values {sv}, det {np.linalg.det(M):.3g})"


_ZERO_QUAT = "it is the zero quaternion, which is no rotation"

REPRESENTATIONS: tuple[Representation, ...] = (
    Representation(
        "quat",
        (4,),
        ("quaternion w x y z (scalar first, 4 numbers; normalised on input)",),
        to_quat=lambda x, seq, deg: quat_normalize(x),
        from_quat=lambda q, seq, deg: q,
        aliases=("quaternion", "wxyz"),
        direction=4,
        undefined=_zero_part(4, _ZERO_QUAT),
    ),
    Representation(
        "quat-xyzw",
        (4,),
        ("quaternion x y z w (scalar last, as SciPy and ROS; 4 numbers)",),
        to_quat=lambda x, seq, deg: quat_normalize(quat_from_xyzw(x)),
        from_quat=lambda q, seq, deg: quat_to_xyzw(q),
        aliases=("xyzw",),
        direction=4,
        undefined=_zero_part(4, _ZERO_QUAT),
    ),
    Representation(
        MATRIX,
        (3, 3),
        ("rotation matrix, 9 numbers row-major (r11 r12 r13 r21 ... r33)",),
        to_quat=lambda R, seq, deg: matrix_to_quat(R),
        from_quat=lambda q, seq, deg: quat_to_matrix(q),
        to_matrix=lambda R, seq, deg: R,
        from_matrix=lambda R, seq, deg: R,
        check=_check_matrix,
        undefined=_matrix_undefined,
    ),
    Representation(
        "rotvec",
        (3,),
        ("rotation vector: axis * angle (3 numbers)",),
        to_quat=lambda v, seq, deg: rotvec_to_quat(_rotvec_in(v, deg)),
        from_quat=lambda q, seq, deg: _rotvec_out(quat_to_rotvec(q), deg),
        to_matrix=lambda v, seq, deg: rotvec_to_matrix(_rotvec_in(v, deg)),
        from_matrix=lambda R, seq, deg: _rotvec_out(matrix_to_rotvec(R), deg),
    ),
    Representation(
        "axis-angle",
        (4,),
        ("axis then angle (4 numbers: x y z angle); the axis is normalised",),
        to_quat=lambda x, seq, deg: axis_angle_to_quat(x[..., :3], x[..., 3], degrees=deg),
        from_quat=lambda q, seq, deg: _axis_angle_out(quat_to_axis_angle(q, degrees=deg)),
        to_matrix=lambda x, seq, deg: axis_angle_to_matrix(x[..., :3], x[..., 3], degrees=deg),
        from_matrix=lambda R, seq, deg: _axis_angle_out(matrix_to_axis_angle(R, degrees=deg)),
        aliases=("axis_angle",),
        direction=3,
        undefined=_zero_part(3, "its axis is the zero vector, which has no direction"),
    ),
    Representation(
        "euler",
        (3,),
        (
            "Euler angles in the order of the letters of SEQ (3 numbers), SEQ one of",
            f"{' '.join(_AXIS_SEQUENCES)}: lowercase = extrinsic",
            "(fixed axes), uppercase = intrinsic (rotating axes), as in SciPy",
        ),
        to_quat=lambda a, seq, deg: euler_to_quat(a, seq, degrees=deg),
        from_quat=lambda q, seq, deg: quat_to_euler(q, seq, degrees=deg),
        to_matrix=lambda a, seq, deg: euler_to_matrix(a, seq, degrees=deg),
        from_matrix=lambda R, seq, deg: matrix_to_euler(R, seq, degrees=deg),
        sequence=True,
        notes=gimbal_notes,
    ),
)

BY_NAME = {r.name: r for r in REPRESENTATIONS}
_ALIASES = {a: r.name for r in REPRESENTATIONS for a in r.aliases}


def help_lines() -> str:
    """The listing of `jaxrot convert --help`, one entry per representation."""
    width = max(len(r.label) for r in REPRESENTATIONS) + 4
    lines = []
    for r in REPRESENTATIONS:
        first, *rest = r.help
        lines.append(f"  {r.label.ljust(width - 1)}{first}")
        lines += [" " * (width + 1) + line for line in rest]
    return "\n".join(lines) + "\n"


def parse_rep(text: str) -> tuple[Representation, str | None]:
    """`--from`/`--to` text as (representation, Euler sequence or None)."""
    name, _, seq = text.partition(":")
    name = _ALIASES.get(name.lower(), name.lower())
    if name not in BY_NAME:
        valid = ", ".join(r.label for r in REPRESENTATIONS)
        raise InputError(f"unknown representation {text!r}; valid: {valid}")
    rep = BY_NAME[name]
    if rep.sequence:
        if not seq:
            raise InputError(f"{text!r}: give the axis sequence, e.g. euler:xyz or euler:ZYX")
        if not (seq.lower() in _AXIS_SEQUENCES and (seq.islower() or seq.isupper())):
            raise InputError(
                f"unknown Euler sequence {seq!r}; valid: {' '.join(_AXIS_SEQUENCES)}, lowercase "
                "(extrinsic) or uppercase (intrinsic)"
            )
        return rep, seq
    if seq:
        raise InputError(f"representation {name!r} takes no ':' suffix, got {text!r}")
    return rep, None


def exact_rescale(rep: Representation, x):
    """Scale the direction part of each input (a quaternion, the axis of an axis-angle) by
    a power of two so that its largest component lies in [0.5, 1).

    Only its direction matters, and a power of two is exact, so this changes nothing,
    except that every non-zero finite float64 works: XLA on the CPU flushes subnormal
    numbers (below 2.2e-308) to zero, and squares of large ones overflow.
    """
    n = rep.direction
    if not n:
        return x
    x = np.array(x, dtype=np.float64)
    part = x[..., :n]
    biggest = np.max(np.abs(part), axis=-1, keepdims=True)
    _, exponent = np.frexp(biggest)  # biggest = m * 2**exponent, m in [0.5, 1); 0 for 0
    x[..., :n] = np.ldexp(part, -exponent)
    return x


def _to_matrix(rep: Representation, x, seq, degrees):
    if rep.to_matrix is not None:
        return rep.to_matrix(x, seq, degrees)
    return quat_to_matrix(rep.to_quat(x, seq, degrees))


def _from_matrix(rep: Representation, R, seq, degrees):
    if rep.from_matrix is not None:
        return rep.from_matrix(R, seq, degrees)
    return rep.from_quat(quat_canonicalize(matrix_to_quat(R)), seq, degrees)


def convert(src: Representation, src_seq, dst: Representation, dst_seq, x, degrees: bool):
    """`x` (shape (..., *src.shape)) as `dst` (shape (..., *dst.shape)), through the
    matrix when either side is the matrix, else through the quaternion."""
    if MATRIX in (src.name, dst.name):
        return _from_matrix(dst, _to_matrix(src, x, src_seq, degrees), dst_seq, degrees)
    q = quat_canonicalize(src.to_quat(x, src_seq, degrees))
    return dst.from_quat(q, dst_seq, degrees)
