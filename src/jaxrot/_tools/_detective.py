"""The convention detective: which Euler convention produced this matrix?

Matrices printed in textbooks and on slides mix conventions (fixed or rotating axes,
object or frame rotations), so a printed matrix has to be checked against the four
variants R(a), R(−a), R(a)ᵀ, R(−a)ᵀ. `identify_euler_convention` does that check, for every
axis sequence at once.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._numerics._checks import (
    Flag,
    RealArrayLike,
    Tolerance,
    check_broadcast,
    check_flag,
    check_tolerance,
    float_input,
)
from .._representations._euler import _AXIS_SEQUENCES, euler_to_matrix

_FN = "identify_euler_convention"

_ELEMENTARY = {"x": "R1", "y": "R2", "z": "R3"}
_TABLE_ROWS_WHEN_NOTHING_MATCHES = 5


@dataclasses.dataclass(frozen=True)
class ConventionMatch:
    """One candidate convention and how well it reproduces the matrix.

    A candidate is an Euler convention `seq` (lowercase extrinsic / fixed axes, uppercase
    intrinsic / rotating axes, as in SciPy), read as an object rotation (`active=True`:
    `R` is `euler_to_matrix(angles, seq)`, acting on column vectors `x' = R @ x`) or as a
    reference-frame rotation (`active=False`: `R` is the transpose), with the angles as
    given or negated (`negated=True`). The identity
    `euler_to_matrix(-a, "xyz").swapaxes(-1, -2) == euler_to_matrix(a, "XYZ")`
    means that every matrix is reproduced by (at least) two candidates.

    **Fields:**

    - `name`: readable description, e.g.
      `"intrinsic ZYX (rotating axes), active, angles as given"`.
    - `seq`: the jaxrot/SciPy sequence string, e.g. `"ZYX"`.
    - `active`: `True` for an object (active) rotation, `False` for a reference-frame
      (passive) rotation, i.e. the transpose.
    - `negated`: whether the angles had to be negated.
    - `variant`: which of the four variants this is, written with the fixed-axes
      product of the letters, e.g. `"R(-a)ᵀ"` where `R(a) = R3(c) R2(b) R1(a)` for "xyz".
    - `product`: the same matrix as a product of the elementary rotations R1, R2, R3
      R1 = rx, R2 = ry, R3 = rz, e.g. `"R1(a) R2(b) R3(c)"`.
    - `error`: the largest absolute entry error over the whole batch, a Python float
      (NaN if the input contains NaN).
    - `mismatched_entries`: the entries off by more than `atol` (in any matrix of the
      batch), e.g. `("r12",)`; empty for a match. One wrong entry usually means a
      misprint.
    - `call`: the jaxrot expression that reproduces the matrix from `angles` (shape
      `(..., 3)`), e.g. `'jaxrot.euler_to_matrix(-angles, "xyz").swapaxes(-1, -2)'`.
    """

    name: str
    seq: str
    active: bool
    negated: bool
    variant: str
    product: str
    error: float
    mismatched_entries: tuple[str, ...]
    call: str


@dataclasses.dataclass(frozen=True)
class EulerIdentification:
    """The result of [`identify_euler_convention`][jaxrot.identify_euler_convention].

    It behaves like the sequence of its `matches` (`len`, iteration, indexing, truth
    value: `bool(result)` is `False` when nothing matches) and prints as a table.

    **Fields:**

    - `matches`: tuple of `ConventionMatch` within `atol`, best first (errors below
      rounding noise count as ties, which are broken in favour of the angles as given,
      then of active candidates).
    - `nearest`: the best candidate, whether it is within `atol` or not. When nothing
      matches, this is the candidate to look at: the one with the fewest mismatched
      entries (then the smallest error), so a matrix with a misprint in one entry points
      at the intended convention and at the wrong entry.
    - `candidates`: all 96 candidates (12 sequences × extrinsic/intrinsic ×
      active/passive × angles as given/negated), best first: ordered by the number of
      mismatched entries, then by error.
    - `atol`: the tolerance used (max absolute entry error).
    - `degrees`: whether the angles were read in degrees.
    - `batch_shape`: the broadcast batch shape of `R` (shape `(..., 3, 3)`) and `angles`
      (shape `(..., 3)`).
    - `orthogonality_error`: max |RᵀR − I| over the batch; large values mean `R` is not
      a rotation at all (a typo in the matrix, for example); see `is_rotation`.
    - `determinant`: the determinant of `R` furthest from +1, over the batch.
    """

    matches: tuple[ConventionMatch, ...]
    nearest: ConventionMatch
    candidates: tuple[ConventionMatch, ...]
    atol: float
    degrees: bool
    batch_shape: tuple[int, ...]
    orthogonality_error: float
    determinant: float

    def __len__(self) -> int:
        return len(self.matches)

    def __iter__(self):
        return iter(self.matches)

    def __getitem__(self, i):
        return self.matches[i]

    def __bool__(self) -> bool:
        return bool(self.matches)

    @property
    def is_rotation(self) -> bool:
        """Whether `R` can be a rotation matrix with entries off by at most `atol`.

        An entry error of at most δ = `atol` moves RᵀR − I by at most 2√3 δ + 3δ² and
        det R − 1 by at most 3√3 δ + 18δ² + 27δ³ (first order: each column of a rotation
        has ℓ1 norm at most √3), so those are the bounds checked. A matrix that some
        candidate reproduces within `atol` is therefore always a rotation here.
        """
        d = self.atol
        orth_bound = 2 * math.sqrt(3) * d + 3 * d * d
        det_bound = 3 * math.sqrt(3) * d + 18 * d * d + 27 * d**3
        return bool(
            self.orthogonality_error <= orth_bound and abs(self.determinant - 1) <= det_bound
        )

    def summary(self) -> str:
        """One line: how many candidates match, or which one is nearest."""
        n = math.prod(self.batch_shape)
        what = "R" if n == 1 else f"all {n} matrices of the batch"
        if self.matches:
            return (
                f"{len(self.matches)} of {len(self.candidates)} candidate conventions "
                f"reproduce {what} within atol={self.atol:.3g}"
            )
        near = self.nearest
        entries = " ".join(near.mismatched_entries)
        return (
            f"NO convention reproduces {what} within atol={self.atol:.3g}; nearest: "
            f"{near.name} (error {near.error:.3g}, wrong entries: {entries})"
        )

    def table(self) -> str:
        """The matches (or, if none, the nearest few candidates) as a text table."""
        return "\n".join(self._table_lines())

    def _table_lines(self, notes: tuple[str, ...] = (), warn_rotation: bool = True) -> list[str]:
        # The command line adds notes under the summary (rounding of printed digits) and
        # drops the not-a-rotation warning when that is explained by rounding.
        rows = self.matches or self.candidates[:_TABLE_ROWS_WHEN_NOTHING_MATCHES]
        lines = [self.summary(), *notes]
        if warn_rotation and not self.is_rotation:
            lines.append(
                f"warning: R is not a rotation matrix (max |RᵀR - I| = "
                f"{self.orthogonality_error:.3g}, det = {self.determinant:.6g}); "
                "check it for typos"
            )
        if not self.matches:
            lines.append(f"nearest {len(rows)} candidates:")
        header = ["#", "error", "convention", "variant", "product", "jaxrot call"]
        body = [
            [str(i + 1), f"{m.error:.2e}", m.name, m.variant, m.product, m.call]
            for i, m in enumerate(rows)
        ]
        if not self.matches:
            header.insert(2, "wrong entries")
            for r, m in zip(body, rows, strict=True):
                r.insert(2, " ".join(m.mismatched_entries))
        widths = [max(len(r[k]) for r in [header, *body]) for k in range(len(header))]
        for r in [header, *body]:
            lines.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
        return lines

    def to_dict(self) -> dict:
        """A JSON-ready dictionary (used by `jaxrot identify --json`)."""
        return {
            "found": bool(self.matches),
            "summary": self.summary(),
            "atol": self.atol,
            "degrees": self.degrees,
            "batch_shape": list(self.batch_shape),
            "is_rotation": self.is_rotation,
            "orthogonality_error": self.orthogonality_error,
            "determinant": self.determinant,
            "matches": [dataclasses.asdict(m) for m in self.matches],
            "nearest": dataclasses.asdict(self.nearest),
        }

    def __str__(self) -> str:
        return self.table()


def _default_atol(dtype) -> float:
    # sqrt(eps): about half the digits. Matrices typed in from a book or a printout carry
    # rounding errors far above the library's own structural tolerance, while a wrong
    # convention is off by O(sin a) for generic angles.
    return float(np.sqrt(np.finfo(np.dtype(dtype)).eps))


def _variant(seq: str, negated: bool, active: bool) -> str:
    # Express the candidate with R(a) := fixed-axes product of the letters,
    # using euler(a, UPPER) == euler(-a, lower)ᵀ.
    minus = negated
    transposed = not active
    if seq.isupper():
        minus = not minus
        transposed = not transposed
    return "R(" + ("-a" if minus else "a") + ")" + ("ᵀ" if transposed else "")


def _product(seq: str, negated: bool, active: bool) -> str:
    # The product of elementary rotations the candidate stands for, with a, b, c the
    # angles in the order of the letters. Extrinsic applies the first letter first (so it
    # is the rightmost factor); a transpose reverses the order and negates every angle.
    factors = list(zip(seq.lower(), "abc", strict=True))
    if seq.islower():
        factors.reverse()
    minus = negated
    if not active:
        factors.reverse()
        minus = not minus
    sign = "-" if minus else ""
    return " ".join(f"{_ELEMENTARY[ax]}({sign}{ang})" for ax, ang in factors)


def _describe(seq: str, active: bool, negated: bool, degrees: bool) -> tuple[str, str]:
    kind = "extrinsic" if seq.islower() else "intrinsic"
    axes = "fixed axes" if seq.islower() else "rotating axes"
    sense = "active" if active else "passive"
    angles = "angles negated" if negated else "angles as given"
    name = f"{kind} {seq} ({axes}), {sense}, {angles}"
    arg = "-angles" if negated else "angles"
    deg = ", degrees=True" if degrees else ""
    call = f'jaxrot.euler_to_matrix({arg}, "{seq}"{deg})'
    if not active:
        call += ".swapaxes(-1, -2)"
    return name, call


# The 24 conventions in the contract's order: each axis sequence extrinsic, then intrinsic.
_SEQS = tuple(s for axes in _AXIS_SEQUENCES for s in (axes, axes.upper()))
# The variants of a convention, in the order of the error array's axes 1 and 2.
_NEGATED = (False, True)
_ACTIVE = (True, False)
_ENTRIES = tuple(f"r{i + 1}{j + 1}" for i in range(3) for j in range(3))


def _checked_inputs(R, angles, degrees, atol):
    """Validate the arguments of `identify_euler_convention`: `R` (..., 3, 3) and `angles`
    (..., 3) of one floating dtype, broadcast to one non-empty batch; `degrees` a bool;
    `atol` a float (the dtype's default if None)."""
    if any(isinstance(x, jax.core.Tracer) for x in (R, angles, atol, degrees)):
        raise TypeError(
            f"{_FN} is plain Python and cannot be traced: call it outside jit/vmap/grad"
        )
    degrees = check_flag(_FN, "degrees", degrees)
    atol = check_tolerance(_FN, "atol", atol)
    R = float_input(_FN, "R", R, (3, 3))
    angles = float_input(_FN, "angles", angles, (3,))
    dtype = jnp.result_type(R, angles)
    batch = check_broadcast(_FN, ("R", "angles"), R.shape[:-2], angles.shape[:-1])
    if math.prod(batch) == 0:
        raise ValueError(f"{_FN}: needs at least one matrix, got an empty batch {batch}")
    if atol is None:
        atol = _default_atol(dtype)
    R = jnp.broadcast_to(R.astype(dtype), (*batch, 3, 3))
    angles = jnp.broadcast_to(angles.astype(dtype), (*batch, 3))
    return R, angles, bool(degrees), atol


def _entry_errors(R, angles, degrees: bool) -> np.ndarray:
    """The worst absolute error of each entry over the batch, for all 96 candidates.

    `err[s, n, p, i, j]`: convention `_SEQS[s]`, angles negated (`n = 1`) or not,
    passive (`p = 1`, the transpose) or active, entry (i, j) of `R`; shape
    (24, 2, 2, 3, 3). Comparing M with Rᵀ is the same as comparing Mᵀ with R, so one
    matrix per (convention, sign) is enough; the four variants of a convention are
    evaluated together.
    """
    return np.asarray(_entry_errors_program(R, angles, degrees), dtype=np.float64)


# One compiled program for all 24 conventions, reused for every call with the same batch
# shape and dtype. Eagerly, a repeated call of identify_euler_convention took 78 ms; with
# this program 4 ms (the program alone 0.6 ms), on the 2-core CPU, 2026-12-20. The memory
# of very large batches under this program was not measured (the eager loop had been
# chosen for it: stacking the 24 matrices had taken 2.9x the peak at 1e5 matrices).
@functools.partial(jax.jit, static_argnums=2)
def _entry_errors_program(R, angles, degrees: bool):
    both = jnp.stack([angles, -angles])  # (2, ..., 3): as given, negated
    RT = jnp.swapaxes(R, -1, -2)
    batch_axes = tuple(range(1, both.ndim - 1))  # (2, *batch, 3, 3): reduce the batch
    errs = []
    for seq in _SEQS:
        M = euler_to_matrix(both, seq, degrees=degrees)
        e_active = jnp.max(jnp.abs(M - R[None]), axis=batch_axes)
        # Transposed back, so that entry (i, j) is always the error of R's entry (i, j).
        e_passive = jnp.swapaxes(jnp.max(jnp.abs(M - RT[None]), axis=batch_axes), -1, -2)
        errs.append(jnp.stack([e_active, e_passive], axis=1))
    return jnp.stack(errs)


def _rotation_defects(R) -> tuple[float, float]:
    """Is R a rotation at all: max over the batch of |RᵀR − I|, and the determinant
    furthest from +1."""
    RT = jnp.swapaxes(R, -1, -2)
    eye = jnp.broadcast_to(jnp.eye(3, dtype=R.dtype), R.shape)
    orth = float(np.max(np.abs(np.asarray(RT @ R - eye))))
    dets = np.asarray(jnp.linalg.det(R), dtype=np.float64).reshape(-1)
    return orth, float(dets[np.argmax(np.abs(dets - 1.0))])


def _candidates(errs: np.ndarray, atol: float, degrees: bool) -> list[ConventionMatch]:
    """The 96 candidates with their names, calls and errors, in the contract's order."""
    candidates = []
    for s, seq in enumerate(_SEQS):
        for n, negated in enumerate(_NEGATED):
            for p, active in enumerate(_ACTIVE):
                name, call = _describe(seq, active, negated, degrees)
                e = errs[s, n, p]
                candidates.append(
                    ConventionMatch(
                        name=name,
                        seq=seq,
                        active=active,
                        negated=negated,
                        variant=_variant(seq, negated, active),
                        product=_product(seq, negated, active),
                        error=float(np.max(e)),
                        mismatched_entries=tuple(
                            entry
                            for entry, err in zip(_ENTRIES, e.reshape(-1), strict=True)
                            if not err <= atol
                        ),
                        call=call,
                    )
                )
    return candidates


def _ranked(candidates: list[ConventionMatch], dtype) -> tuple[ConventionMatch, ...]:
    """Best first: fewest mismatched entries (a misprint in one entry of a textbook
    matrix shows as a candidate with one wrong entry), then by error. Errors below
    rounding noise are ties, broken in favour of the plainest reading (angles as given,
    then active), then in the contract's order. NaN sorts last."""
    noise = 64 * float(np.finfo(np.dtype(dtype)).eps)

    def key(item):
        i, c = item
        e = c.error if math.isfinite(c.error) else math.inf
        return (len(c.mismatched_entries), max(e, noise), c.negated, not c.active, i)

    return tuple(c for _, c in sorted(enumerate(candidates), key=key))


# Array arguments are annotated by container only (lists and tuples too): the function
# checks dtype and shape itself, so that a wrong one gets a message naming the argument.
def identify_euler_convention(
    R: RealArrayLike,
    angles: RealArrayLike,
    *,
    degrees: Flag = False,
    atol: Tolerance = None,
) -> EulerIdentification:
    """Find every Euler convention that turns `angles` into the matrix `R`.

    Given a rotation matrix and the three angles someone says produced it (a textbook,
    a paper, another library, a robot's log), try all 96 readings of those angles

    - the 12 axis sequences (`xyz`, ..., `zyz`) × extrinsic (lowercase, fixed axes) or
      intrinsic (uppercase, rotating axes);
    - × object rotation (active: `R` as is) or reference-frame rotation (passive: `Rᵀ`);
    - × the angles as given, or negated,

    and return those that reproduce `R`. With
    `R(a) = R3(c) R2(b) R1(a)` for `"xyz"`, these are the four variants
    `R(a), R(−a), R(a)ᵀ, R(−a)ᵀ` of each of the 24 conventions, and since

    $$\\mathrm{euler}(-a, \\texttt{"xyz"})^\\mathsf{T} = R_1(a) R_2(b) R_3(c)
    = \\mathrm{euler}(a, \\texttt{"XYZ"}),$$

    every matrix is matched by at least two candidates: all of them are returned.

    The convention must fit the whole batch: the error of a candidate is its largest
    absolute entry error over every matrix/angle pair.

    This is plain Python, outside `jit`: it returns Python objects, so it cannot be
    traced (calling it under `jit`/`vmap`/`grad` raises a `TypeError`).

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 3, 3)`, acting on column vectors.
    - `angles`: the claimed angles, shape `(..., 3)`, in the order of the letters of the
      convention; broadcast against `R`'s batch shape.
    - `degrees`: whether `angles` are in degrees (keyword-only); `True` or `False`
      (a NumPy bool is fine), anything else raises a `TypeError`.
    - `atol`: largest absolute entry error that counts as a match (keyword-only), a
      finite number >= 0 (a negative, NaN or infinite value raises a `ValueError`).
      Defaults to sqrt(eps) of the dtype (1.5e-8 for float64, 3.5e-4 for float32), which
      is loose enough for matrices printed with 8 (float32: 4) decimals; pass a larger
      value for matrices typed in with fewer digits.

    **Returns:**

    An [`EulerIdentification`][jaxrot.EulerIdentification]: `.matches` is the tuple
    of [`ConventionMatch`][jaxrot.ConventionMatch] records within `atol`, ordered by
    error; `.nearest` is the best candidate even when nothing matches; `str(result)` is a
    table. Each record has `name`, `seq`, `active`, `negated`, `variant`, `product`,
    `error`, `mismatched_entries` and `call`, the jaxrot expression that reproduces `R`,
    for example `jaxrot.euler_to_matrix(angles, "ZYX")`. When nothing matches, the
    candidates are ordered by the number of mismatched entries first, so a misprint in
    one entry of a textbook matrix points at the intended convention and at that entry.

    **Example:**

    ```python
    R = jaxrot.rz(0.3) @ jaxrot.ry(0.2) @ jaxrot.rx(0.1)
    result = jaxrot.identify_euler_convention(R, [0.1, 0.2, 0.3])
    print(result)                 # xyz active as given, XYZ passive negated
    result.matches[0].call        # 'jaxrot.euler_to_matrix(angles, "xyz")'
    ```
    """
    R, angles, degrees, atol = _checked_inputs(R, angles, degrees, atol)
    errs = _entry_errors(R, angles, degrees)
    orth, det = _rotation_defects(R)
    ranked = _ranked(_candidates(errs, atol, degrees), R.dtype)
    return EulerIdentification(
        matches=tuple(c for c in ranked if c.error <= atol),
        nearest=ranked[0],
        candidates=ranked,
        atol=atol,
        degrees=degrees,
        batch_shape=tuple(int(b) for b in R.shape[:-2]),
        orthogonality_error=orth,
        determinant=det,
    )
