r"""Tangent-space calculus over pytrees of `Rotation`, `RigidTransform` and arrays: the
right perturbation $x \oplus \delta = x \exp(\delta^\wedge)$ and its inverse
$y \ominus x = \log(x^{-1} y)^\vee$ (Sola, Deray and Atchuthan 2018, "A micro Lie theory",
eqs. 25-26), and gradients with respect to the tangent at zero (jaxlie's `manifold`
module offers the same interface; the implementation here is jaxrot's own).

A pytree's leaves are found with `is_leaf=_is_group`: a `Rotation` or `RigidTransform`
is one leaf (its tangent an array of `shape + (3,)` or `shape + (6,)`), every other
array leaf is Euclidean. The group operations are the objects' own (`*`, `inv`,
`from_rotvec`, `as_rotvec`, `from_exp_coords`, `as_exp_coords`), which keep the stored
quaternion canonical and are NaN-free in value and gradient at the identity and at the
half-turn.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
from jaxtyping import PyTree

from .._numerics._checks import Flag, _fmt_shape, as_float, check_flag
from .._objects._rigid_transform import RigidTransform
from .._objects._rotation import Rotation


def _is_group(v) -> bool:
    return isinstance(v, Rotation | RigidTransform)


def _tangent_shape(x) -> tuple[int, ...]:
    """The shape of the tangent of one leaf: `shape + (3,)`, `shape + (6,)` or the
    array's own shape."""
    if isinstance(x, Rotation):
        return tuple(x.shape) + (3,)
    if isinstance(x, RigidTransform):
        return tuple(x.shape) + (6,)
    return tuple(jnp.shape(x))


def _what(x) -> str:
    if _is_group(x):
        return f"the tangent of a {type(x).__name__} of shape {_fmt_shape(tuple(x.shape))}"
    return f"an array leaf of shape {_fmt_shape(tuple(jnp.shape(x)))}"


def _tangent_input(fn: str, name: str, x, d):
    """`d` as a float array of exactly the tangent shape of the leaf `x`, else a
    trace-time `ValueError` naming the function, the argument and both shapes."""
    if _is_group(d):
        raise ValueError(
            f"{fn}: argument `{name}` must hold arrays (tangent vectors), got a "
            f"{type(d).__name__} where `x` has {_what(x)}"
        )
    d = as_float(d, name, fn=fn)
    expected = _tangent_shape(x)
    if tuple(d.shape) != expected:
        raise ValueError(
            f"{fn}: argument `{name}` must have shape {_fmt_shape(expected)} ({_what(x)}), "
            f"got {_fmt_shape(tuple(d.shape))}"
        )
    return d


PERTURBATIONS = ("right", "left")


def _check_perturbation(fn: str, perturbation) -> str:
    if not isinstance(perturbation, str) or perturbation not in PERTURBATIONS:
        raise ValueError(
            f"{fn}: `perturbation` must be one of {PERTURBATIONS}, got {perturbation!r}"
        )
    return perturbation


def _plus_leaf(fn: str, name: str, x, d, left: bool = False):
    d = _tangent_input(fn, name, x, d)
    if isinstance(x, Rotation):
        e = Rotation.from_rotvec(d)
    elif isinstance(x, RigidTransform):
        e = RigidTransform.from_exp_coords(d)
    else:
        return as_float(x, "x", fn=fn) + d
    return e * x if left else x * e


def _leaf_name(v) -> str:
    """`Rotation of shape (5,)`, `array of shape (2,)`: for error messages."""
    if _is_group(v):
        return f"{type(v).__name__} of shape {_fmt_shape(tuple(v.shape))}"
    return f"array of shape {_fmt_shape(tuple(jnp.shape(v)))}"


def _minus_leaf(fn: str, y, x, left: bool = False):
    same_type = type(x) is type(y) if _is_group(x) or _is_group(y) else True
    if not same_type or _tangent_shape(x) != _tangent_shape(y):
        raise ValueError(
            f"{fn}: argument `y` must match `x` leaf by leaf: expected a {_leaf_name(x)}, "
            f"got a {_leaf_name(y)}"
        )
    if not _is_group(x):
        return as_float(y, "y", fn=fn) - as_float(x, "x", fn=fn)
    e = y * x.inv() if left else x.inv() * y
    return e.as_rotvec() if isinstance(x, Rotation) else e.as_exp_coords()


def _plus_tree(fn: str, name: str, x, delta, perturbation: str = "right"):
    left = _check_perturbation(fn, perturbation) == "left"
    return jax.tree_util.tree_map(
        lambda a, d: _plus_leaf(fn, name, a, d, left), x, delta, is_leaf=_is_group
    )


def _minus_tree(fn: str, y, x, perturbation: str = "right"):
    left = _check_perturbation(fn, perturbation) == "left"
    return jax.tree_util.tree_map(lambda b, a: _minus_leaf(fn, b, a, left), y, x, is_leaf=_is_group)


def rplus(x: PyTree, delta: PyTree) -> PyTree:
    r"""Move every leaf of a pytree along a tangent vector, perturbing on the right:
    $x \oplus \delta = x \exp(\delta^\wedge)$.

    Leaf by leaf, for a `Rotation` `x`, `rplus(x, d) == x * Rotation.from_rotvec(d)`
    ($R \exp(S_d)$, `d` of shape `x.shape + (3,)`); for a `RigidTransform` `x`,
    `rplus(x, d) == x * RigidTransform.from_exp_coords(d)` with `d = (phi, rho)` of
    shape `x.shape + (6,)`, the **rotation vector first** (the layout of
    `RigidTransform.as_exp_coords`; [`jaxrot.se3_exp`][] orders `(rho, phi)`); for an
    array leaf, `rplus(x, d) == x + d`. So `rplus(x, zero_tangents(x)) == x` and
    `rplus(x, rminus(y, x)) == y`. Every `Rotation` and `RigidTransform` of the result
    stores a canonical unit quaternion ($w \ge 0$); values and gradients are finite at
    $\delta = 0$ and at the half-turn.

    **Arguments:**

    - `x`: a pytree of `Rotation`, `RigidTransform` and array leaves.
    - `delta`: a pytree of arrays of the structure of `zero_tangents(x)`: for each leaf of
      `x` an array of its tangent shape (`(..., 3)`, `(..., 6)`, or the array's shape).
      Another shape raises `ValueError` at trace time.

    **Returns:**

    A pytree of the structure of `x`, each leaf of its shape.
    """
    return _plus_tree("manifold.rplus", "delta", x, delta)


def retract(x: PyTree, delta: PyTree, *, perturbation: str = "right") -> PyTree:
    r"""The retraction of the manifold optimisers: the exponential map on the right,
    `retract(x, delta) == rplus(x, delta)`, $R_x(\delta) = x \exp(\delta^\wedge)$, or on
    the left with `perturbation="left"`, `retract(x, delta, perturbation="left") ==
    lplus(x, delta)`.

    The exact exponential, not a first-order approximation: `rminus(retract(x, d), x)
    == d` for rotation parts with $|\phi| < \pi$.

    **Arguments:**

    - `x`: a pytree of `Rotation`, `RigidTransform` and array leaves.
    - `delta`: tangent vectors of the structure and shapes of `zero_tangents(x)`.
    - `perturbation`: `"right"` ($x \exp(\delta^\wedge)$) or `"left"`
      ($\exp(\delta^\wedge) x$).

    **Returns:**

    A pytree of the structure of `x`, each leaf of its shape.
    """
    return _plus_tree("manifold.retract", "delta", x, delta, perturbation)


def apply_updates(x: PyTree, updates: PyTree, *, perturbation: str = "right") -> PyTree:
    r"""Apply an optimiser's updates and stay on the groups: the manifold version of
    `optax.apply_updates`, `apply_updates(x, updates) == rplus(x, updates)` (or
    `lplus(x, updates)` with `perturbation="left"`, for gradients taken with the same
    option).

    `updates` is what an optax `GradientTransformation.update` returns when it is fed
    the tangent gradients of [`jaxrot.manifold.grad`][] and initialised with
    `zero_tangents(x)`: a pytree of arrays of the tangent shapes. Each update lives in
    the tangent space at the current `x` (the optimiser's state is not transported
    between tangent spaces, as in jaxlie's example).

    **Arguments:**

    - `x`: a pytree of `Rotation`, `RigidTransform` and array leaves.
    - `updates`: tangent vectors of the structure and shapes of `zero_tangents(x)`.
    - `perturbation`: `"right"` or `"left"`, the side of the gradients the updates come
      from.

    **Returns:**

    A pytree of the structure of `x`, each leaf of its shape.
    """
    return _plus_tree("manifold.apply_updates", "updates", x, updates, perturbation)


def rminus(y: PyTree, x: PyTree) -> PyTree:
    r"""The tangent vector from `x` to `y`, on the right: $y \ominus x = \log(x^{-1} y)^\vee$,
    the inverse of [`jaxrot.manifold.rplus`][].

    Leaf by leaf, for `Rotation`s, `rminus(y, x) == (x.inv() * y).as_rotvec()` (shape
    `x.shape + (3,)`, norm in $[0, \pi]$); for `RigidTransform`s,
    `rminus(y, x) == (x.inv() * y).as_exp_coords()`, `(phi, rho)`, rotation vector first
    (shape `x.shape + (6,)`); for arrays, `rminus(y, x) == y - x`. So
    `rplus(x, rminus(y, x)) == y`, and `rminus(rplus(x, d), x) == d` when every rotation
    part has $|\phi| < \pi$. (jaxlie's `rminus(a, b)` is $\log(a^{-1} b)$: its arguments
    are in the other order.)

    **Arguments:**

    - `y`: a pytree of the structure of `x`, each leaf of the same type and shape.
    - `x`: a pytree of `Rotation`, `RigidTransform` and array leaves.

    **Returns:**

    A pytree of arrays of the structure of `zero_tangents(x)`.
    """
    return _minus_tree("manifold.rminus", y, x)


def lplus(x: PyTree, delta: PyTree) -> PyTree:
    r"""Move every leaf of a pytree along a tangent vector, perturbing on the left:
    $\delta \oplus_L x = \exp(\delta^\wedge)\, x$ (manif's `lplus`).

    Leaf by leaf, for a `Rotation` `x`, `lplus(x, d) == Rotation.from_rotvec(d) * x`
    ($\exp(S_d) R$: `d` is a rotation vector in the reference (space) frame, where
    [`jaxrot.manifold.rplus`][]'s is in the body frame); for a `RigidTransform`,
    `lplus(x, d) == RigidTransform.from_exp_coords(d) * x`, `d = (phi, rho)`; for an array
    leaf, `lplus(x, d) == x + d`. The two sides are related by the adjoint: for rotations
    `lplus(x, d) == rplus(x, R^T d)` ($\exp(S_d) R = R \exp(S_{R^T d})$). So
    `lplus(x, zero_tangents(x)) == x` and `lplus(x, lminus(y, x)) == y`.

    **Arguments:**

    - `x`: a pytree of `Rotation`, `RigidTransform` and array leaves.
    - `delta`: a pytree of arrays of the structure and shapes of `zero_tangents(x)`.

    **Returns:**

    A pytree of the structure of `x`, each leaf of its shape.
    """
    return _plus_tree("manifold.lplus", "delta", x, delta, "left")


def lminus(y: PyTree, x: PyTree) -> PyTree:
    r"""The tangent vector from `x` to `y`, on the left: $y \ominus_L x = \log(y x^{-1})^\vee$,
    the inverse of [`jaxrot.manifold.lplus`][] (manif's `lminus`).

    Leaf by leaf, `lminus(y, x) == (y * x.inv()).as_rotvec()` for `Rotation`s,
    `(y * x.inv()).as_exp_coords()` for `RigidTransform`s (`(phi, rho)`) and `y - x` for
    arrays. So `lplus(x, lminus(y, x)) == y`, and for rotations
    `lminus(y, x) == R @ rminus(y, x)` (the adjoint of $R$ maps the body-frame difference
    to the reference frame).

    **Arguments:**

    - `y`: a pytree of the structure of `x`, each leaf of the same type and shape.
    - `x`: a pytree of `Rotation`, `RigidTransform` and array leaves.

    **Returns:**

    A pytree of arrays of the structure of `zero_tangents(x)`.
    """
    return _minus_tree("manifold.lminus", y, x, "left")


def _zeros_leaf(x):
    if _is_group(x):
        return jnp.zeros(_tangent_shape(x), x.wxyz.dtype)
    return jnp.zeros_like(as_float(x, "x", fn="manifold.zero_tangents"))


def zero_tangents(x: PyTree) -> PyTree:
    r"""The zero tangent vector at every leaf: `rplus(x, zero_tangents(x)) == x`.

    Each `Rotation` leaf becomes zeros of shape `x.shape + (3,)`, each `RigidTransform`
    zeros of shape `x.shape + (6,)`, in the dtype of its quaternion; an array leaf
    becomes zeros of its shape and (float) dtype. The result is a plain pytree of arrays:
    what an optax optimiser's `init` takes, and the structure of the gradients of
    [`jaxrot.manifold.grad`][].

    **Arguments:**

    - `x`: a pytree of `Rotation`, `RigidTransform` and array leaves.

    **Returns:**

    A pytree of arrays, the tangent shape at each leaf.
    """
    return jax.tree_util.tree_map(_zeros_leaf, x, is_leaf=_is_group)


def _argnums(fn: str, argnums) -> tuple[tuple[int, ...], bool]:
    if isinstance(argnums, int) and not isinstance(argnums, bool):
        return (argnums,), False
    if isinstance(argnums, Sequence) and all(
        isinstance(i, int) and not isinstance(i, bool) for i in argnums
    ):
        return tuple(argnums), True
    raise TypeError(f"{fn}: `argnums` must be an int or a tuple of ints, got {argnums!r}")


def _tangent_function(fn_name: str, f, argnums, has_aux, perturbation):
    nums, many = _argnums(fn_name, argnums)
    has_aux = check_flag(fn_name, "has_aux", has_aux)
    perturbation = _check_perturbation(fn_name, perturbation)

    def with_tangents(*args, **kwargs):
        for i in nums:
            if not -len(args) <= i < len(args):
                raise ValueError(
                    f"{fn_name}: `argnums` {argnums!r} names argument {i}, but the function "
                    f"was called with {len(args)} positional arguments"
                )

        def at_deltas(*deltas):
            moved = list(args)
            for i, d in zip(nums, deltas, strict=True):
                moved[i] = _plus_tree(fn_name, "delta", args[i], d, perturbation)
            return f(*moved, **kwargs)

        zeros = [zero_tangents(args[i]) for i in nums]
        positions = tuple(range(len(nums))) if many else 0
        return jax.value_and_grad(at_deltas, argnums=positions, has_aux=has_aux)(*zeros)

    return with_tangents


def value_and_grad(
    f: Callable[..., Any],
    *,
    argnums: int | Sequence[int] = 0,
    has_aux: Flag = False,
    perturbation: str = "right",
) -> Callable[..., Any]:
    r"""The value of `f` and its gradient in the tangent space of its argument(s).

    With `g = lambda d: f(rplus(x, d), ...)`:
    `value_and_grad(f)(x, ...) == (f(x, ...), jax.grad(g)(zero_tangents(x)))`.

    For a `Rotation` leaf the gradient is $\partial f(R \exp(S_\delta)) / \partial \delta$
    at $\delta = 0$, shape `x.shape + (3,)` (the right, body-frame gradient); for a
    `RigidTransform` leaf, shape `x.shape + (6,)`, ordered `(phi, rho)` as
    [`jaxrot.manifold.rplus`][]; for an array leaf, the ordinary gradient. A step
    `rplus(x, -lr * g)` is gradient descent on the manifold. Works under `jit` and
    `vmap`; finite at the identity and at the half-turn. With `perturbation="left"` the
    gradient is that of `lambda d: f(lplus(x, d), ...)`, in the reference frame: for a
    `Rotation` leaf `g_left == R @ g_right`.

    **Arguments:**

    - `f`: a function of pytrees returning a scalar (or `(scalar, aux)` with `has_aux`).
    - `argnums`: which positional argument(s) to differentiate, an int or a tuple of ints
      (as `jax.value_and_grad`).
    - `has_aux`: whether `f` returns `(value, aux)`.
    - `perturbation`: `"right"` (`rplus`, the default) or `"left"` (`lplus`).

    **Returns:**

    A function of `f`'s arguments returning `(value, grads)`, or `((value, aux), grads)`
    with `has_aux`; `grads` has the structure and shapes of `zero_tangents(x)` (a tuple of
    them when `argnums` is a tuple).
    """
    return _tangent_function("manifold.value_and_grad", f, argnums, has_aux, perturbation)


def grad(
    f: Callable[..., Any],
    *,
    argnums: int | Sequence[int] = 0,
    has_aux: Flag = False,
    perturbation: str = "right",
) -> Callable[..., Any]:
    r"""The gradient of `f` in the tangent space of its argument(s), perturbing on the
    right: `grad(f)(x, ...) == jax.grad(lambda d: f(rplus(x, d), ...))(zero_tangents(x))`.

    The gradient of `value_and_grad` without the value: for a `Rotation` leaf
    $\partial f(R \exp(S_\delta)) / \partial \delta$ at $\delta = 0$, shape
    `x.shape + (3,)`; for a `RigidTransform` leaf shape `x.shape + (6,)`, `(phi, rho)`;
    for an array leaf the ordinary gradient. Works under `jit` and `vmap`. With
    `perturbation="left"`, `grad(f, perturbation="left")(x, ...) ==
    jax.grad(lambda d: f(lplus(x, d), ...))(zero_tangents(x))`.

    **Arguments:**

    - `f`: a function of pytrees returning a scalar (or `(scalar, aux)` with `has_aux`).
    - `argnums`: which positional argument(s) to differentiate, an int or a tuple of ints.
    - `has_aux`: whether `f` returns `(value, aux)`.
    - `perturbation`: `"right"` (`rplus`, the default) or `"left"` (`lplus`).

    **Returns:**

    A function of `f`'s arguments returning `grads` (shapes of `zero_tangents(x)`), or
    `(grads, aux)` with `has_aux`.
    """
    has_aux = check_flag("manifold.grad", "has_aux", has_aux)
    vg = _tangent_function("manifold.grad", f, argnums, has_aux, perturbation)

    def gradient(*args, **kwargs):
        value, grads = vg(*args, **kwargs)
        return (grads, value[1]) if has_aux else grads

    return gradient
