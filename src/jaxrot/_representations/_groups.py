"""The finite rotation groups (icosahedral, octahedral, tetrahedral, dihedral, cyclic) as
quaternions, and the reduction of rotations by them (SciPy's `create_group` and `reduce`)."""

from __future__ import annotations

import functools
import itertools
import re
from fractions import Fraction

import jax.numpy as jnp
import numpy as np
from jax.typing import DTypeLike
from jaxtyping import Array, Float, Int

from .._numerics._checks import Flag, RealArrayLike, check_flag, common_float, float_input
from .._numerics._tolerances import compute_dtype, eps
from ._quaternion import _canonical, _hamilton, _normalize

_GROUP_NAME = re.compile(r"[CD][0-9]+")
_AXES = "XYZ"
# Near-ties of |w| (within this many eps of the largest) go to the first pair: the pick
# then does not hang on the rounding of the products (FMAs, float32 vs float64).
_TIE_ULP = 8


# --------------------------------------------------------------------------------------
# The elements, built in float64 NumPy at trace time (the group is static)
# --------------------------------------------------------------------------------------


def _cos_sin_pi(t: Fraction) -> tuple[float, float]:
    """(cos pi t, sin pi t), reduced to t in [0, 1/4] first, so that the values at
    multiples of pi/2, pi/4 and pi/6 come out exact or correctly rounded (cos pi/2 == 0,
    cos pi/4 == sin pi/4, sin pi/6 == 1/2)."""
    t = t % 2
    if t >= 1:
        c, s = _cos_sin_pi(t - 1)
        return -c, -s
    if t > Fraction(1, 2):
        c, s = _cos_sin_pi(1 - t)
        return -c, s
    if t > Fraction(1, 4):
        c, s = _cos_sin_pi(Fraction(1, 2) - t)
        return s, c
    if t == 0:
        return 1.0, 0.0
    if t == Fraction(1, 6):
        return float(np.sqrt(3.0) / 2), 0.5
    if t == Fraction(1, 4):
        return float(np.sqrt(0.5)), float(np.sqrt(0.5))
    return float(np.cos(np.pi * float(t))), float(np.sin(np.pi * float(t)))


def _canonical_np(q: np.ndarray) -> np.ndarray:
    """The canonical sign (w > 0, or the first non-zero component positive), NumPy."""
    q = np.array(q, dtype=np.float64)
    for row in q:
        first = row[np.nonzero(row)[0][0]]
        row *= np.sign(first)
    return q + 0.0  # no -0.0


def _tetrahedral() -> list:
    # The half-turns about x, y, z, then the identity; then the eight third-turns about
    # the cube diagonals, 1/2 (1, +-1, +-1, +-1), in SciPy's order.
    half = [(0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)]
    thirds = [
        (0.5, 0.5 * sx, 0.5 * sy * sx, 0.5 * sz * sx)
        for sx, sy, sz in itertools.product((1.0, -1.0), (-1.0, 1.0), (-1.0, 1.0))
    ]
    return half + [(1.0, 0.0, 0.0, 0.0)] + thirds


def _octahedral() -> list:
    # T, then the quarter-turns +x, +y, +z, -z, -y, -x (w = cos pi/4), then the half-turns
    # about the face diagonals e_i + e_j and e_i - e_j, (i, j) = (y, z), (x, z), (x, y).
    c = float(np.sqrt(0.5))
    quarter = []
    for axis, sign in ((0, 1), (1, 1), (2, 1), (2, -1), (1, -1), (0, -1)):
        v = [0.0, 0.0, 0.0]
        v[axis] = sign * c
        quarter.append((c, *v))
    diagonal = []
    for i, j in ((1, 2), (0, 2), (0, 1)):
        for sign in (1.0, -1.0):
            v = [0.0, 0.0, 0.0]
            v[i], v[j] = c, sign * c
            diagonal.append((0.0, *v))
    return _tetrahedral() + quarter + diagonal


def _is_even(perm) -> bool:
    inversions = sum(perm[i] > perm[j] for i in range(4) for j in range(i + 1, 4))
    return inversions % 2 == 0


def _icosahedral() -> list:
    # T, then the 48 rotations 1/2 (phi, 1, 1/phi, 0) up to sign: signed even permutations
    # of (a, b, c, 0) = (1/2, 1/(2 phi), phi/2, 0) placed in (x, y, z, w), one of each
    # pair +-q (the first non-zero of x, y, z, w positive). SciPy lists them in the
    # lexicographic order of the symbolic entries (x, y, z, w), ranked +a < +b < +c < -a <
    # -b < -c < 0 (the order of the strings "+a", ..., "0").
    phi = (1.0 + np.sqrt(5.0)) / 2.0
    value = {"a": 0.5, "b": 0.5 / phi, "c": phi / 2.0, "0": 0.0}
    rank = {"+a": 0, "+b": 1, "+c": 2, "-a": 3, "-b": 4, "-c": 5, "0": 6}
    rows = set()
    for perm in itertools.permutations(range(4)):
        if not _is_even(perm):
            continue
        for signs in itertools.product("+-", repeat=3):
            symbols = ["+a", "+b", "+c", "0"]
            symbols[:3] = [s + n for s, n in zip(signs, "abc", strict=True)]
            xyzw = tuple(symbols[k] for k in perm)
            if next(s for s in xyzw if s != "0")[0] == "+":
                rows.add(xyzw)
    out = []
    for xyzw in sorted(rows, key=lambda r: [rank[s] for s in r]):
        x, y, z, w = ((-1.0 if s[0] == "-" else 1.0) * value[s[-1]] for s in xyzw)
        out.append((w, x, y, z))
    return _tetrahedral() + out


def _cyclic(n: int, axis: int) -> list:
    # The turns by 2 pi k / n about the axis, k = 0, ..., n - 1: (cos pi k/n, sin pi k/n e).
    out = []
    for k in range(n):
        c, s = _cos_sin_pi(Fraction(k, n))
        v = [0.0, 0.0, 0.0]
        v[axis] = s
        out.append((c, *v))
    return out


def _dihedral(n: int, axis: int) -> list:
    # C_n, then the half-turns about the n axes at angles pi j / n in the plane normal to
    # the axis, from e_{axis+1} towards e_{axis+2} (cyclically).
    out = []
    for j in range(n):
        c, s = _cos_sin_pi(Fraction(j, n))
        v = [0.0, 0.0, 0.0]
        v[(axis + 1) % 3], v[(axis + 2) % 3] = c, s
        out.append((0.0, *v))
    return _cyclic(n, axis) + out


@functools.lru_cache(maxsize=64)
def _group_elements(symbol: str, n: int, axis: int) -> np.ndarray:
    build = {
        "I": _icosahedral,
        "O": _octahedral,
        "T": _tetrahedral,
        "C": lambda: _cyclic(n, axis),
        "D": lambda: _dihedral(n, axis),
    }[symbol]
    q = _canonical_np(np.array(build(), dtype=np.float64))
    q.setflags(write=False)
    return q


def _parse_group(fn: str, group, axis) -> tuple[str, int, int]:
    if not isinstance(group, str):
        raise ValueError(
            f"{fn}: argument `group` must be a string, got {group!r} (type {type(group).__name__})"
        )
    if not isinstance(axis, str) or axis.upper() not in _AXES or len(axis) != 1:
        raise ValueError(
            f"{fn}: argument `axis` must be one of 'X', 'Y', 'Z' (or lowercase), got {axis!r}"
        )
    if group in ("I", "O", "T"):
        symbol, n = group, 1
    elif _GROUP_NAME.fullmatch(group):
        symbol, n = group[0], int(group[1:])
    else:
        raise ValueError(
            f"{fn}: argument `group` must be one of 'I', 'O', 'T', 'Dn', 'Cn' "
            f"(n a positive integer), got {group!r}"
        )
    if n < 1:
        raise ValueError(f"{fn}: argument `group`: Group order must be positive, got {group!r}")
    return symbol, n, _AXES.index(axis.upper())


def quat_group(
    group: str, *, axis: str = "Z", dtype: DTypeLike | None = None
) -> Float[Array, "n 4"]:
    r"""The elements of a finite rotation group as canonical quaternions `(w, x, y, z)`, in
    SciPy's order (`Rotation.create_group`).

    The groups and their orders $|G|$:

    - `"T"`, tetrahedral (the rotations of a tetrahedron), $|G| = 12$: the identity, the
      half-turns about $x, y, z$ and the third-turns $\tfrac12(1, \pm1, \pm1, \pm1)$.
    - `"O"`, octahedral (of a cube or an octahedron), $|G| = 24$: T, the quarter-turns
      about $x, y, z$ and the half-turns about the six face diagonals.
    - `"I"`, icosahedral (of an icosahedron or a dodecahedron), $|G| = 60$: T and the
      even permutations of $\tfrac12(\pm\varphi, \pm1, \pm\varphi^{-1}, 0)$.
    - `"Cn"`, cyclic, $|G| = n$: the turns by $2\pi k/n$ about `axis`, $k = 0, \dots,
      n - 1$.
    - `"Dn"`, dihedral, $|G| = 2n$: Cn, then the half-turns about the $n$ axes at angles
      $\pi j/n$ in the plane normal to `axis`.

    Every element $g$ is canonical (`quat_canonicalize(g) == g`) and of unit norm, and
    the set is a group: $g\,h \cong$ an element for all $g, h$ (equal up to sign), with
    the identity $(1, 0, 0, 0)$ and every inverse $g^{-1} = g^*$ among the elements. The
    rotations are SciPy's, in SciPy's order (SciPy's quaternions may have the other
    sign: `Rotation.create_group` does not canonicalise). For `Dn` the half-turn axes
    start at the next axis after `axis` (`"Z"`: $x$, then towards $y$; `"X"`: $y$;
    `"Y"`: $z$). Half-turns have $w = 0$ exactly, and the entries at multiples of
    $\pi/4$ and $\pi/6$ are exact or correctly rounded.

    **Arguments:**

    - `group`: `"I"`, `"O"`, `"T"`, `"Cn"` or `"Dn"`, with `n` a positive integer
      (`"D6"`); a Python string (static).
    - `axis`: the axis of `Cn` and `Dn`, `"X"`, `"Y"` or `"Z"` (or lowercase; checked
      but unused for `I`, `O`, `T`), keyword-only.
    - `dtype`: float dtype (keyword-only); defaults to JAX's default float (float32, or
      float64 with x64).

    **Returns:**

    The elements, shape `(|G|, 4)`. A name or axis not in the list raises a `ValueError`
    (at trace time) naming the argument and the valid choices.
    """
    symbol, n, ax = _parse_group("quat_group", group, axis)
    dtype = jnp.result_type(float) if dtype is None else dtype
    return jnp.asarray(_group_elements(symbol, n, ax), dtype=dtype)


# --------------------------------------------------------------------------------------
# Reduction
# --------------------------------------------------------------------------------------


def _group_input(name: str, g):
    g = float_input("quat_reduce", name, g, (4,))
    if g.ndim != 2 or g.shape[0] < 1:
        shape = "(" + ", ".join(str(s) for s in g.shape) + ("," if g.ndim == 1 else "") + ")"
        raise ValueError(f"quat_reduce: argument `{name}` must have shape (m, 4), got {shape}")
    return g


def quat_reduce(
    q: RealArrayLike,
    *,
    left: RealArrayLike | None = None,
    right: RealArrayLike | None = None,
    return_indices: Flag = False,
) -> (
    Float[Array, "*batch 4"]
    | tuple[Float[Array, "*batch 4"], Int[Array, "*batch"] | None, Int[Array, "*batch"] | None]
):
    r"""Reduce rotations by symmetry groups: the rotation $l_i\, q\, r_j$ of smallest angle
    over $l_i$ in `left` and $r_j$ in `right` (SciPy's `Rotation.reduce`).

    With $\hat q = q / |q|$ and unit $l_i$, $r_j$ (the inputs are normalised),

    $$\mathrm{reduce}(q) = \pm\, l_i\, \hat q\, r_j, \qquad
    (i, j) = \operatorname*{arg\,max}_{i, j}\ \big|(l_i\, \hat q\, r_j)_w\big|,$$

    the largest $|w|$ being the smallest angle $2 \arccos |w|$. As matrices,
    `quat_to_matrix(reduce(q)) == L_i @ R(q) @ R_j` with `L_i = quat_to_matrix(left[i])`
    and `R_j = quat_to_matrix(right[j])`: `q` is applied after the right element and
    before the left one. If `left` and `right` are the symmetry groups of two
    objects that `q` rotates, the result is the smallest rotation that aligns them.
    Ties go to the first pair in row-major order ($i$ first, then $j$), as SciPy's
    `argmax`; pairs whose $|w|$ is within $8\varepsilon$ of the largest count as tied
    (so the pick does not depend on rounding; SciPy may pick another of the tied pairs,
    one with the same $|w|$ up to rounding). A
    group not given is the identity alone, and with neither the result is $\hat q$. The
    result is canonical ($w \ge 0$; SciPy returns $l_i\, \hat q\, r_j$ with either sign).

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.
    - `left`: the left group, quaternions of shape `(m, 4)` (keyword-only; any set of
      rotations, e.g. `quat_group("O")`), or None for the identity.
    - `right`: the right group, shape `(k, 4)`, or None (keyword-only).
    - `return_indices`: also return $i$ and $j$ (keyword-only).

    **Returns:**

    The reduced quaternions, shape `(..., 4)`; with `return_indices`, the tuple
    `(reduced, i, j)` with integer indices of shape `(...)` into `left` and `right`, each
    None where that group is None (as SciPy). A zero or NaN `q` gives NaN (and the
    indices 0).
    """
    fn = "quat_reduce"
    return_indices = check_flag(fn, "return_indices", return_indices)
    q = float_input(fn, "q", q, (4,))
    named = (("left", left), ("right", right))
    groups = [None if g is None else _group_input(n, g) for n, g in named]
    given = [g for g in groups if g is not None]
    q, *given = common_float(q, *given)
    dtype = q.dtype
    work = compute_dtype(dtype)
    u = _normalize(q.astype(work))
    it = iter(given)
    one = jnp.array([[1.0, 0.0, 0.0, 0.0]], work)
    L, Rg = (one if g is None else _normalize(next(it).astype(work)) for g in groups)
    if left is None and right is None:
        out = _canonical(u).astype(dtype)
        return (out, None, None) if return_indices else out
    batch = u.shape[:-1]
    m, k = L.shape[0], Rg.shape[0]
    # l_i q for every i, then w of (l_i q) r_j = sum_c (l_i q)_c (r_j*)_c (conjugate
    # signs): component-wise products, no dot (whose float32 precision is lower on GPUs).
    shape = batch + (m, 4)
    lq = _hamilton(jnp.broadcast_to(L, shape), jnp.broadcast_to(u[..., None, :], shape))
    rc = Rg * jnp.array([[1.0, -1.0, -1.0, -1.0]], work)
    lead = (1,) * (len(batch) + 1)
    w = sum(lq[..., :, None, c] * rc[:, c].reshape(lead + (k,)) for c in range(4))  # (..., m, k)
    a = jnp.abs(w).reshape(batch + (m * k,))
    best = jnp.max(a, axis=-1, keepdims=True)
    flat = jnp.argmax(a >= best - _TIE_ULP * eps(work), axis=-1)
    i, j = flat // k, flat % k
    lq_best = jnp.take_along_axis(lq, i[..., None, None], axis=-2)[..., 0, :]
    out = _canonical(_hamilton(lq_best, Rg[j])).astype(dtype)
    if not return_indices:
        return out
    return out, (i if left is not None else None), (j if right is not None else None)
