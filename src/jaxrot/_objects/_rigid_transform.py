"""`RigidTransform`: SciPy's `scipy.spatial.transform.RigidTransform` interface as an
immutable, differentiable JAX pytree on jaxrot's functions."""

from __future__ import annotations

import numbers
import types
from collections.abc import Iterable, Iterator

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._lie._se3 import _se3_exp_translation, _se3_log_translation
from .._numerics._checks import (
    Flag,
    RealArrayLike,
    _fmt_shape,
    as_float,
    broadcast_batch,
    check_flag,
    common_float,
)
from .._representations._axis_angle import quat_to_rotvec, rotvec_to_quat
from .._representations._dual_quat import dual_quat_from_parts, dual_quat_to_parts
from .._representations._linalg import project_to_rotation
from .._representations._quaternion import (
    matrix_to_quat,
    quat_canonicalize,
    quat_conjugate,
    quat_from_xyzw,
    quat_identity,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
    quat_to_xyzw,
)
from ._rotation import Rotation, _check_index_bounds, _concrete, _index


def _input(fn: str, name: str, x, trailing: tuple[int, ...], what: str | None = None):
    """A float array ending in `trailing`, else SciPy's `ValueError` wording ("Expected
    `name` to have shape ..."), prefixed by the method."""
    x = as_float(x, name, fn=fn)
    n = len(trailing)
    if x.ndim < n or tuple(x.shape[x.ndim - n :]) != trailing:
        expected = "(..., " + ", ".join(str(t) for t in trailing) + ")"
        label = what or f"`{name}`"
        raise ValueError(
            f"{fn}: Expected {label} to have shape {expected}, got {_fmt_shape(x.shape)}."
        )
    return x


def _broadcast_to(fn: str, batches, names=("first", "second")):
    try:
        return tuple(np.broadcast_shapes(*batches))
    except ValueError:
        raise ValueError(
            f"{fn}: Cannot broadcast {_fmt_shape(tuple(batches[0]))} transforms in {names[0]} "
            f"to {_fmt_shape(tuple(batches[1]))} transforms in {names[1]} object."
        ) from None


def _quat_of_rotation_block(fn: str, M):
    """Canonical quaternions of the rotation blocks `M` (..., 3, 3), as
    `Rotation.from_matrix`: the nearest rotation; det <= 0 raises (concrete) or NaN."""
    det = jnp.linalg.det(M)
    if _concrete(M) and np.any(np.asarray(det) <= 0):
        ind = int(np.flatnonzero(np.asarray(det) <= 0)[0])
        raise ValueError(
            f"{fn}: Non-positive determinant (left-handed or null coordinate frame) in "
            f"rotation matrix {ind}."
        )
    q = matrix_to_quat(project_to_rotation(M))
    return jnp.where((det > 0)[..., None], q, jnp.nan)


def _shape_arg(fn: str, num, shape) -> tuple[int, ...]:
    if num is not None and shape is not None:
        raise ValueError(f"{fn}: Only one of `num` and `shape` can be specified.")
    if shape is not None:
        if isinstance(shape, numbers.Integral):
            return (int(shape),)
        if not isinstance(shape, tuple) or not all(isinstance(s, numbers.Integral) for s in shape):
            raise ValueError(
                f"{fn}: `shape` must be an int or a tuple of ints or None, got {shape!r}."
            )
        return tuple(int(s) for s in shape)
    return () if num is None else (int(num),)


class RigidTransform(eqx.Module):
    r"""Rigid transforms (rotation and translation) in 3 dimensions: SciPy's
    `scipy.spatial.transform.RigidTransform` (1.17) on jaxrot, as an immutable pytree that
    works under `jit`, `vmap` and `grad`.

    Two fields: `wxyz`, canonical unit quaternions, scalar first, shape `(*shape, 4)`,
    and `translation`, shape `(*shape, 3)`. A transform acts actively,
    $x \mapsto R x + t$: `tf.apply(x) == tf.rotation.apply(x) + tf.translation`, and
    `tf.as_matrix() == [[R, t], [0, 0, 0, 1]]` with `R == quat_to_matrix(tf.wxyz)`.
    `a * b` is "`b` first, then `a`" (SciPy's):
    `(a * b).as_matrix() == a.as_matrix() @ b.as_matrix()`.

    **Exponential coordinates.** `from_exp_coords` and `as_exp_coords` use SciPy's
    layout, the rotation vector first: `tf.as_exp_coords() == concatenate([phi, rho])`
    where [`jaxrot.se3_log`][] (translation part first, as Sophus and jaxlie) gives
    `(rho, phi)`; `tf ** n == RigidTransform.from_exp_coords(n * tf.as_exp_coords())`.

    **Single or stacked**, **bad values** and **indexing** as [`jaxrot.Rotation`][]: a
    transform of one matrix (`wxyz` of shape `(4,)`) is single (`len`, indexing and
    iteration raise `TypeError`); where SciPy raises `ValueError` on a value (a last row
    other than `[0, 0, 0, 1]`, a rotation block with $\det \le 0$, a negative weight), so
    does `RigidTransform` for concrete input, and it gives NaN when traced. Wrong shapes
    raise `ValueError` at trace time, in SciPy's words after the method's name.

    **Deliberate differences from SciPy.** The stored rotation is a canonical quaternion,
    so `as_matrix()` is rebuilt from it (SciPy returns the matrix it stores) and
    `as_dual_quat()` has $w \ge 0$. Floats keep their dtype. `copy` has no effect (JAX
    arrays are immutable), and `tf[i] = other` rebinds the fields to updated arrays.
    A dual quaternion with a zero real part gives NaN (SciPy reads it as the identity).
    """

    wxyz: Float[Array, "*batch 4"]
    """Canonical unit quaternions `(w, x, y, z)` of the rotations, $w \\ge 0$."""
    translation: Float[Array, "*batch 3"]
    """The translations $t$ of $x \\mapsto R x + t$ (SciPy's `translation` property)."""

    def __init__(self, matrix: RealArrayLike, normalize: Flag = True, copy: Flag = True):
        fn = "RigidTransform"
        normalize = check_flag(fn, "normalize", normalize)
        check_flag(fn, "copy", copy)
        wxyz, t = RigidTransform._parts_of_matrix(fn, matrix, normalize)
        self.wxyz = wxyz
        self.translation = t

    @staticmethod
    def _new(wxyz, translation) -> RigidTransform:
        """A transform of canonical unit quaternions and translations (no checks)."""
        tf = object.__new__(RigidTransform)
        object.__setattr__(tf, "wxyz", wxyz)
        object.__setattr__(tf, "translation", translation)
        return tf

    @staticmethod
    def _parts_of_matrix(fn: str, matrix, normalize: bool):
        M = _input(fn, "matrix", matrix, (4, 4))
        last = M[..., 3, :]
        unit_row = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 0.0, 1.0], M.dtype), last.shape)
        ok = jnp.all(last == unit_row, axis=-1)
        if _concrete(ok) and not bool(np.all(np.asarray(ok))):
            bad = np.asarray(~ok)
            idx = tuple(int(i[0]) for i in np.nonzero(bad)) if bad.ndim else ()
            raise ValueError(
                f"{fn}: Expected last row of transformation matrix {idx} to be exactly "
                f"[0, 0, 0, 1], got {np.asarray(last)[idx]}"
            )
        R = M[..., :3, :3]
        q = _quat_of_rotation_block(fn, R) if normalize else quat_canonicalize(matrix_to_quat(R))
        t = M[..., :3, 3]
        return (
            jnp.where(ok[..., None], q, jnp.nan),
            jnp.where(ok[..., None], t, jnp.nan),
        )

    # ----------------------------------------------------------------------------------
    # Constructors
    # ----------------------------------------------------------------------------------

    @staticmethod
    def from_matrix(matrix: RealArrayLike) -> RigidTransform:
        r"""Initialise from 4x4 homogeneous matrices `[[R, t], [0, 0, 0, 1]]`; a block `R`
        that is not orthogonal is replaced by the nearest rotation, as in SciPy.

        `RigidTransform.from_matrix(M).as_matrix() == M` for `M` in SE(3), and
        `from_matrix(M).translation == M[..., :3, 3]`.

        **Arguments:**

        - `matrix`: shape `(..., 4, 4)`. A last row other than exactly `[0, 0, 0, 1]`, or
          $\det R \le 0$, raises `ValueError` (concrete input) or gives NaN (traced).

        **Returns:**

        A `RigidTransform` of shape `matrix.shape[:-2]` (single for `(4, 4)`).
        """
        q, t = RigidTransform._parts_of_matrix("RigidTransform.from_matrix", matrix, True)
        return RigidTransform._new(q, t)

    @staticmethod
    def from_rotation(rotation: Rotation) -> RigidTransform:
        r"""A pure rotation: `RigidTransform.from_rotation(r).rotation == r` and
        `.translation == 0`.

        **Arguments:**

        - `rotation`: a [`jaxrot.Rotation`][] (else `TypeError`).

        **Returns:**

        A `RigidTransform` of shape `rotation.shape`.
        """
        if not isinstance(rotation, Rotation):
            raise TypeError(
                "RigidTransform.from_rotation: Expected `rotation` to be a `Rotation` "
                f"instance, got {type(rotation)}."
            )
        q = rotation.wxyz
        return RigidTransform._new(q, jnp.zeros(q.shape[:-1] + (3,), q.dtype))

    @staticmethod
    def from_translation(translation: RealArrayLike) -> RigidTransform:
        r"""A pure translation: `RigidTransform.from_translation(t).apply(x) == x + t`.

        **Arguments:**

        - `translation`: shape `(..., 3)`.

        **Returns:**

        A `RigidTransform` of shape `translation.shape[:-1]`, rotation the identity.
        """
        t = _input("RigidTransform.from_translation", "translation", translation, (3,))
        return RigidTransform._new(quat_identity(t.shape[:-1], dtype=t.dtype), t)

    @staticmethod
    def from_components(translation: RealArrayLike, rotation: Rotation) -> RigidTransform:
        r"""Rotate, then translate: `from_components(t, r).apply(x) == r.apply(x) + t`,
        equal to `from_translation(t) * from_rotation(r)` (SciPy's definition).

        **Arguments:**

        - `translation`: shape `(..., 3)`.
        - `rotation`: a [`jaxrot.Rotation`][]; its shape broadcasts against
          `translation.shape[:-1]`.

        **Returns:**

        A `RigidTransform` of the broadcast shape.
        """
        fn = "RigidTransform.from_components"
        if not isinstance(rotation, Rotation):
            raise TypeError(
                f"{fn}: Expected `rotation` to be a `Rotation` instance, got {type(rotation)}."
            )
        t = _input(fn, "translation", translation, (3,))
        batch = _broadcast_to(fn, (t.shape[:-1], rotation.shape), ("translation", "rotation"))
        q, t = common_float(rotation.wxyz, t)
        return RigidTransform._new(
            jnp.broadcast_to(q, batch + (4,)), jnp.broadcast_to(t, batch + (3,))
        )

    @staticmethod
    def from_exp_coords(exp_coords: RealArrayLike) -> RigidTransform:
        r"""Initialise from exponential coordinates in SciPy's layout, the rotation vector
        $\phi$ first, then $\rho$: the transform $\exp(\rho, \phi)$ of [`jaxrot.se3_exp`][].

        `from_exp_coords(c).as_matrix() == se3_exp(concatenate([c[..., 3:], c[..., :3]]))`:
        rotation `rotvec_to_matrix(phi)`, translation `so3_left_jacobian(phi) @ rho`.

        **Arguments:**

        - `exp_coords`: `(phi, rho)`, shape `(..., 6)`.

        **Returns:**

        A `RigidTransform` of shape `exp_coords.shape[:-1]`.
        """
        c = _input("RigidTransform.from_exp_coords", "exp_coords", exp_coords, (6,))
        phi, rho = c[..., :3], c[..., 3:]
        return RigidTransform._new(rotvec_to_quat(phi), _se3_exp_translation(phi, rho))

    @staticmethod
    def from_dual_quat(dual_quat: RealArrayLike, *, scalar_first: Flag = False) -> RigidTransform:
        r"""Initialise from unit dual quaternions $q_r + \varepsilon q_d$, normalised first
        ($|q_r| = 1$, $q_r \cdot q_d = 0$, SciPy's rule); scalar last by default.

        The translation is $t = 2\, q_d\, q_r^*$ (its vector part): with `scalar_first`,
        `from_dual_quat(tf.as_dual_quat(scalar_first=True), scalar_first=True) == tf`.

        **Arguments:**

        - `dual_quat`: `(real, dual)`, shape `(..., 8)`; a zero real part gives NaN.
        - `scalar_first`: whether each quaternion is `(w, x, y, z)`.

        **Returns:**

        A `RigidTransform` of shape `dual_quat.shape[:-1]`.
        """
        fn = "RigidTransform.from_dual_quat"
        scalar_first = check_flag(fn, "scalar_first", scalar_first)
        dq = _input(fn, "dual_quat", dual_quat, (8,))
        real, dual = dq[..., :4], dq[..., 4:]
        if not scalar_first:
            real, dual = quat_from_xyzw(real), quat_from_xyzw(dual)
        q, t = dual_quat_to_parts(real, dual)
        return RigidTransform._new(q, t)

    @staticmethod
    def identity(
        num: int | None = None, *, shape: int | tuple[int, ...] | None = None
    ) -> RigidTransform:
        r"""The identity transform(s): `RigidTransform.identity().as_matrix() == eye(4)`.

        **Arguments:**

        - `num`: the number of transforms; `None` (default) for a single one.
        - `shape`: the batch shape instead of `num` (not both).

        **Returns:**

        A `RigidTransform` of shape `()` (single), `(num,)` or `shape`.
        """
        batch = _shape_arg("RigidTransform.identity", num, shape)
        q = quat_identity(batch)
        return RigidTransform._new(q, jnp.zeros(batch + (3,), q.dtype))

    @staticmethod
    def concatenate(transforms: RigidTransform | Iterable[RigidTransform]) -> RigidTransform:
        r"""Concatenate transforms along the first axis (single ones count as one).

        `RigidTransform.concatenate([a, b]).as_matrix() ==
        jnp.concatenate([a.as_matrix(), b.as_matrix()])` for stacked `a`, `b`.

        **Arguments:**

        - `transforms`: a `RigidTransform` (returned as it is) or a sequence of them.

        **Returns:**

        A stacked `RigidTransform`.
        """
        if isinstance(transforms, RigidTransform):
            return RigidTransform._new(transforms.wxyz, transforms.translation)
        transforms = list(transforms)
        if not all(isinstance(x, RigidTransform) for x in transforms):
            raise TypeError(
                "RigidTransform.concatenate: input must contain RigidTransform objects only"
            )
        qs = common_float(*[jnp.atleast_2d(x.wxyz) for x in transforms])
        ts = common_float(*[jnp.atleast_2d(x.translation) for x in transforms])
        return RigidTransform._new(jnp.concatenate(qs, axis=0), jnp.concatenate(ts, axis=0))

    # ----------------------------------------------------------------------------------
    # Representations
    # ----------------------------------------------------------------------------------

    def as_matrix(self) -> Float[Array, "*batch 4 4"]:
        r"""Represent as 4x4 homogeneous matrices:
        `tf.as_matrix() == [[quat_to_matrix(tf.wxyz), tf.translation], [0, 0, 0, 1]]`.

        **Returns:**

        Shape `(*tf.shape, 4, 4)`.
        """
        R = quat_to_matrix(self.wxyz)
        top = jnp.concatenate([R, self.translation[..., None].astype(R.dtype)], axis=-1)
        bottom = jnp.broadcast_to(
            jnp.asarray([0.0, 0.0, 0.0, 1.0], R.dtype), top.shape[:-2] + (1, 4)
        )
        return jnp.concatenate([top, bottom], axis=-2)

    def as_components(self) -> tuple[Float[Array, "*batch 3"], Rotation]:
        r"""The translation and the rotation:
        `RigidTransform.from_components(*tf.as_components()) == tf`.

        **Returns:**

        `(translation, rotation)`: shape `(*tf.shape, 3)` and a `Rotation` of `tf.shape`.
        """
        return self.translation, self.rotation

    def as_exp_coords(self) -> Float[Array, "*batch 6"]:
        r"""Represent as exponential coordinates in SciPy's layout, `(phi, rho)`, with
        $|\phi| \in [0, \pi]$: `tf.as_exp_coords()[..., :3] == tf.rotation.as_rotvec()`
        and `[..., 3:] == so3_left_jacobian_inv(phi) @ tf.translation` (the reordered
        [`jaxrot.se3_log`][] of `tf.as_matrix()`).

        **Returns:**

        Shape `(*tf.shape, 6)`.
        """
        phi = quat_to_rotvec(self.wxyz)
        rho = _se3_log_translation(phi, self.translation.astype(phi.dtype))
        return jnp.concatenate([phi, rho], axis=-1)

    def as_dual_quat(self, *, scalar_first: Flag = False) -> Float[Array, "*batch 8"]:
        r"""Represent as unit dual quaternions `(real, dual)`, scalar last by default:
        real part `tf.wxyz` (canonical), dual part $q_d = \tfrac12 (0, t)\, q_r$.

        `tf.as_dual_quat(scalar_first=True)[..., :4] == tf.wxyz`.

        **Arguments:**

        - `scalar_first`: whether each quaternion is `(w, x, y, z)`.

        **Returns:**

        Shape `(*tf.shape, 8)`.
        """
        scalar_first = check_flag("RigidTransform.as_dual_quat", "scalar_first", scalar_first)
        real, dual = dual_quat_from_parts(self.wxyz, self.translation)
        if not scalar_first:
            real, dual = quat_to_xyzw(real), quat_to_xyzw(dual)
        return jnp.concatenate([real, dual], axis=-1)

    @property
    def rotation(self) -> Rotation:
        """The rotation part, a `Rotation` of `tf.shape` (`tf.rotation.wxyz == tf.wxyz`)."""
        return Rotation._new(self.wxyz)

    # ----------------------------------------------------------------------------------
    # Operations
    # ----------------------------------------------------------------------------------

    def apply(self, vector: RealArrayLike, inverse: Flag = False) -> Float[Array, "*batch 3"]:
        r"""Transform points: `tf.apply(x) == R @ x + t`, and
        `tf.apply(x, inverse=True) == R.T @ (x - t)` (`== tf.inv().apply(x)`).

        **Arguments:**

        - `vector`: shape `(..., 3)`; its batch broadcasts against `tf.shape`.
        - `inverse`: whether to apply the inverse transform.

        **Returns:**

        Shape `(*broadcast(tf.shape, vector.shape[:-1]), 3)`.
        """
        fn = "RigidTransform.apply"
        inverse = check_flag(fn, "inverse", inverse)
        v = _input(fn, "vector", vector, (3,), what="vector")
        try:
            np.broadcast_shapes(self.shape, v.shape[:-1])
        except ValueError:
            raise ValueError(
                f"{fn}: operands could not be broadcast together: transforms of shape "
                f"{_fmt_shape(self.shape)}, `vector` of shape {_fmt_shape(v.shape)}"
            ) from None
        q, t, v = common_float(self.wxyz, self.translation, v)
        q, t, v = broadcast_batch(fn, ("transform", "translation", "vector"), (q, t, v), (1, 1, 1))
        if inverse:
            return quat_rotate(quat_conjugate(q), v - t)
        return quat_rotate(q, v) + t

    def __mul__(self, other: RigidTransform) -> RigidTransform | types.NotImplementedType:
        r"""Compose: `a * b` is "`b` first, then `a`",
        `(a * b).as_matrix() == a.as_matrix() @ b.as_matrix()`; the batch shapes broadcast.

        **Arguments:**

        - `other`: a `RigidTransform` (anything else: `NotImplemented`).

        **Returns:**

        A `RigidTransform` of `broadcast(a.shape, b.shape)`: rotation $R_a R_b$,
        translation $R_a t_b + t_a$.
        """
        if not isinstance(other, RigidTransform):
            return NotImplemented
        fn = "RigidTransform.__mul__"
        _broadcast_to(fn, (self.shape, other.shape))
        qa, ta, qb, tb = common_float(self.wxyz, self.translation, other.wxyz, other.translation)
        qa, ta, qb, tb = broadcast_batch(fn, ("a", "a", "b", "b"), (qa, ta, qb, tb), (1,) * 4)
        q = quat_canonicalize(quat_normalize(quat_multiply(qa, qb)))
        return RigidTransform._new(q, quat_rotate(qa, tb) + ta)

    def __pow__(self, n, modulus: None = None) -> RigidTransform:
        r"""Power through the exponential map: `tf ** n ==
        RigidTransform.from_exp_coords(n * tf.as_exp_coords())` (principal branch, rotation
        angle in $[0, \pi]$); for a concrete `n` of 0, 1 or -1 exactly the identity, `tf`
        and `tf.inv()`.

        **Arguments:**

        - `n`: a real scalar (or an array of shape `()` or `(1,)`).
        - `modulus`: not supported (must be None).

        **Returns:**

        A `RigidTransform` of `tf.shape`.
        """
        fn = "RigidTransform.__pow__"
        if modulus is not None:
            raise NotImplementedError(f"{fn}: modulus not supported")
        if not isinstance(n, numbers.Real):
            n = as_float(n, "n", fn=fn)
            if n.shape == (1,):
                n = n[0]
            elif n.ndim != 0:
                raise ValueError(
                    f"{fn}: Array exponent must be a scalar: argument `n` must have shape () "
                    f"or (1,), got {_fmt_shape(n.shape)}"
                )
        if _concrete(n):
            if n == 0:
                return RigidTransform.identity(shape=self.shape)._astype(self.wxyz.dtype)
            if n == 1:
                return RigidTransform._new(self.wxyz, self.translation)
            if n == -1:
                return self.inv()
        c = self.as_exp_coords()
        return RigidTransform.from_exp_coords(n * c)

    def _astype(self, dtype) -> RigidTransform:
        return RigidTransform._new(self.wxyz.astype(dtype), self.translation.astype(dtype))

    def inv(self) -> RigidTransform:
        r"""The inverse transforms, $x \mapsto R^T (x - t)$:
        `tf.inv().as_matrix() == [[R.T, -R.T @ t], [0, 0, 0, 1]]`, and `tf * tf.inv()` is
        the identity.

        **Returns:**

        A `RigidTransform` of `tf.shape`.
        """
        q = quat_canonicalize(quat_conjugate(self.wxyz))
        return RigidTransform._new(q, -quat_rotate(q, self.translation))

    def mean(self, weights: RealArrayLike | None = None, axis=None) -> RigidTransform:
        r"""The mean transform: the chordal L2 mean of the rotations (`Rotation.mean`) and
        the weighted mean of the translations, over all transforms or over `axis`.

        `tf.mean(w).rotation == tf.rotation.mean(w)` and `tf.mean(w).translation ==
        sum(w * t) / sum(w)`.

        **Arguments:**

        - `weights`: non-negative weights of shape `tf.shape` (else `ValueError`); a
          negative weight raises `ValueError` (concrete) or gives NaN (traced).
        - `axis`: an axis or a tuple of axes of `tf.shape`; `None` for all.

        **Returns:**

        A `RigidTransform` of the remaining batch shape (single for `axis=None`).
        """
        fn = "RigidTransform.mean"
        batch = self.shape if self.shape else (1,)
        if batch[0] == 0:
            raise ValueError(f"{fn}: Mean of an empty rotation set is undefined.")
        if weights is not None:
            w = as_float(weights, "weights", fn=fn)
            if tuple(w.shape) != tuple(self.shape):
                raise ValueError(
                    f"{fn}: Expected `weights` to match transform shape, got shape "
                    f"{_fmt_shape(w.shape)} for {_fmt_shape(self.shape)} transformations."
                )
            if _concrete(w) and np.any(np.asarray(w) < 0):
                raise ValueError(f"{fn}: `weights` must be non-negative.")
            w = w.reshape(batch)
        else:
            w = None
        r = Rotation._new(self.wxyz.reshape(batch + (4,))).mean(weights=w, axis=axis)
        nd = len(batch)
        if axis is None:
            axes = tuple(range(nd))
        elif isinstance(axis, numbers.Integral):
            axes = (int(axis),)
        else:
            axes = tuple(axis)
        axes = tuple(sorted({a % nd for a in axes}))
        t = self.translation.reshape(batch + (3,))
        if w is None:
            t_mean = jnp.mean(t, axis=axes)
        else:
            t, w = common_float(t, w)
            # Rotation.mean has NaN for a negative weight: the translation follows it.
            t_mean = jnp.sum(t * w[..., None], axis=axes) / jnp.sum(w[..., None], axis=axes)
            t_mean = jnp.where(jnp.any(jnp.isnan(r.wxyz), -1, keepdims=True), jnp.nan, t_mean)
        q = r.wxyz
        return RigidTransform._new(q, t_mean.astype(q.dtype))

    # ----------------------------------------------------------------------------------
    # Container
    # ----------------------------------------------------------------------------------

    @property
    def single(self) -> bool:
        """Whether this is a single transform (`wxyz` of shape `(4,)`)."""
        return self.wxyz.ndim == 1

    @property
    def shape(self) -> tuple[int, ...]:
        """The batch shape, `wxyz.shape[:-1]` (`()` for a single transform)."""
        return tuple(self.wxyz.shape[:-1])

    def __bool__(self) -> bool:
        return True

    def __len__(self) -> int:
        if self.single:
            raise TypeError("Single transform has no len")
        return self.wxyz.shape[0]

    def _check_subscriptable(self):
        if self.single:
            raise TypeError("Single transform is not subscriptable.")

    def __getitem__(self, indexer) -> RigidTransform:
        self._check_subscriptable()
        indexer = _index(indexer)
        _check_index_bounds(indexer, self.wxyz.shape[0])
        if indexer is Ellipsis:
            return RigidTransform._new(self.wxyz, self.translation)
        return RigidTransform._new(self.wxyz[indexer, ...], self.translation[indexer, ...])

    def __setitem__(self, indexer, value: RigidTransform):
        self._check_subscriptable()
        if not isinstance(value, RigidTransform):
            raise TypeError("value must be a RigidTransform object")
        indexer = _index(indexer)
        _check_index_bounds(indexer, self.wxyz.shape[0])
        q = self.wxyz.at[indexer].set(value.wxyz.astype(self.wxyz.dtype))
        t = self.translation.at[indexer].set(value.translation.astype(self.translation.dtype))
        # Rebinds the fields; the old arrays are not mutated.
        object.__setattr__(self, "wxyz", q)
        object.__setattr__(self, "translation", t)

    def __iter__(self) -> Iterator[RigidTransform]:
        if self.single:
            raise TypeError("Single transform is not iterable.")
        return (
            RigidTransform._new(self.wxyz[i], self.translation[i])
            for i in range(self.wxyz.shape[0])
        )

    def __repr__(self) -> str:
        if not _concrete(self.wxyz, self.translation):
            return f"RigidTransform(wxyz={self.wxyz!r}, translation={self.translation!r})"
        m = repr(np.asarray(self.as_matrix())).splitlines()
        m[1:] = [" " * 27 + line for line in m[1:]]
        return "RigidTransform.from_matrix(" + "\n".join(m) + ")"
