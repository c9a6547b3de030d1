"""`Slerp`: SciPy's `scipy.spatial.transform.Slerp` interface as an immutable,
differentiable JAX pytree on jaxrot's functions."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._numerics._checks import RealArrayLike, _fmt_shape, as_float
from .._representations._axis_angle import quat_to_rotvec, rotvec_to_quat
from .._representations._quaternion import quat_canonicalize, quat_conjugate, quat_multiply
from ._rotation import Rotation, _concrete


class Slerp(eqx.Module):
    r"""Spherical linear interpolation of rotations, piecewise between key rotations.

    Between consecutive keys $r_i$ at $t_i$ and $r_{i+1}$ at $t_{i+1}$, the rotation at
    time $t$ turns about one fixed axis at a constant rate (Shoemake 1985):

    $$r(t) = r_i \exp\!\Big(\frac{t - t_i}{t_{i+1} - t_i}\,
    \log(r_i^{-1} r_{i+1})\Big),$$

    with $\log$ the rotation vector of angle in $[0, \pi]$, so each piece is the shortest
    path. `Slerp(times, rotations)(times[i]) == rotations[i]` and
    `Slerp([0, 1], r)(t) == Rotation.from_quat(quat_slerp(r[0].wxyz, r[1].wxyz, t),
    scalar_first=True)`.

    SciPy's interface and semantics (1.17): `Slerp(times, rotations)`, then
    `slerp(times)`. It is a pytree: under `jit`, `vmap` and `grad` it is differentiable in
    the key rotations, the key times and the query times.

    **Bad values** follow `Rotation`'s rule: where SciPy raises `ValueError` (key times not
    strictly increasing, query times outside `[times[0], times[-1]]`), `Slerp` raises it
    for concrete input and gives NaN when traced (NaN times, NaN rotations for the query
    times out of range). Wrong types and shapes raise at trace time.

    **Arguments:**

    - `times`: key times, shape `(N,)`, strictly increasing.
    - `rotations`: the `N` key rotations, a `Rotation` of shape `(N,)`, `N >= 2`.

    **Fields** (SciPy's attributes):

    - `times`: the key times, shape `(N,)`, in the rotations' dtype.
    - `timedelta`: `times[1:] - times[:-1]`, shape `(N - 1,)`.
    - `rotations`: the keys that start each piece, `rotations[:-1]`, shape `(N - 1,)`.
    - `rotvecs`: $\log(r_i^{-1} r_{i+1})$ of each piece, shape `(N - 1, 3)`.
    """

    times: Float[Array, " n"]
    timedelta: Float[Array, " n_minus_1"]
    rotations: Rotation
    rotvecs: Float[Array, "n_minus_1 3"]

    def __init__(self, times: RealArrayLike, rotations: Rotation):
        fn = "Slerp"
        if not isinstance(rotations, Rotation):
            raise TypeError(f"{fn}: `rotations` must be a `Rotation` instance.")
        if rotations.single or len(rotations) <= 1:
            raise ValueError(f"{fn}: `rotations` must be a sequence of at least 2 rotations.")
        q = rotations.wxyz
        if q.ndim > 2:
            raise ValueError(
                f"{fn}: Rotations with more than 1 leading dimension are not supported "
                f"(`rotations` has shape {_fmt_shape(q.shape[:-1])})."
            )
        times = jnp.asarray(as_float(times, "times", fn=fn), q.dtype)
        if times.ndim != 1:
            raise ValueError(
                f"{fn}: Expected times to be specified in a 1 dimensional array, got "
                f"{times.ndim} dimensions (`times` has shape {_fmt_shape(times.shape)})."
            )
        if times.shape[0] != len(rotations):
            raise ValueError(
                f"{fn}: Expected number of rotations to be equal to number of timestamps "
                f"given, got {len(rotations)} rotations and {times.shape[0]} timestamps."
            )
        timedelta = times[1:] - times[:-1]
        increasing = jnp.all(timedelta > 0)
        if _concrete(increasing) and not bool(increasing):
            raise ValueError(f"{fn}: Times must be in strictly increasing order.")
        self.times = jnp.where(increasing, times, jnp.nan)
        self.timedelta = jnp.where(increasing, timedelta, jnp.nan)
        starts = q[:-1]
        self.rotations = Rotation._new(starts)
        self.rotvecs = quat_to_rotvec(quat_multiply(quat_conjugate(starts), q[1:]))

    def __call__(self, times: RealArrayLike) -> Rotation:
        """The interpolated rotations at `times`.

        **Arguments:**

        - `times`: query times, a scalar or shape `(M,)`, within `[times[0], times[-1]]`
          (both inclusive); outside it `ValueError` (concrete) or NaN rotations (traced).

        **Returns:**

        A `Rotation`: single for a scalar time, of shape `(M,)` otherwise.
        """
        fn = "Slerp.__call__"
        t = jnp.asarray(as_float(times, "times", fn=fn), self.times.dtype)
        if t.ndim > 1:
            raise ValueError(
                f"{fn}: `times` must be at most 1-dimensional (got shape {_fmt_shape(t.shape)})."
            )
        n_pieces = self.timedelta.shape[0]
        # The piece i with times[i] <= t < times[i + 1]; t == times[-1] ends the last one.
        i = jnp.searchsorted(self.times, t, side="left") - 1
        i = jnp.where(t == self.times[0], 0, i)
        valid = (i >= 0) & (i <= n_pieces - 1)
        if _concrete(valid) and not bool(jnp.all(valid)):
            lo, hi = np.asarray(self.times[0]), np.asarray(self.times[-1])
            raise ValueError(
                f"{fn}: Interpolation times must be within the range [{lo}, {hi}], both inclusive."
            )
        i = jnp.clip(i, 0, n_pieces - 1)
        alpha = (t - self.times[i]) / self.timedelta[i]
        alpha = jnp.where(valid, alpha, jnp.nan)
        step = rotvec_to_quat(self.rotvecs[i] * alpha[..., None])
        # The product of unit quaternions is unit: only the canonical sign is chosen.
        return Rotation._new(quat_canonicalize(quat_multiply(self.rotations.wxyz[i], step)))
