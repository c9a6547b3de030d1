"""`RotationSpline`: SciPy's `scipy.spatial.transform.RotationSpline` interface as an
immutable, differentiable JAX pytree on jaxrot's functions (the math is in
`_lie/_spline.py`)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._lie._spline import (
    _spline_acceleration,
    _spline_coefficients,
    _spline_quat,
    _spline_rate,
)
from .._numerics._checks import RealArrayLike, _fmt_shape, as_float
from ._rotation import Rotation, _concrete


class RotationSpline(eqx.Module):
    r"""A cubic rotation spline with continuous angular rate and acceleration.

    Between consecutive keys $r_i$ at $t_i$ and $r_{i+1}$ at $t_{i+1}$ the rotation is

    $$r(t) = r_i \exp\!\big(\theta_i(t - t_i)\big),\qquad \theta_i(0) = 0,\quad
    \theta_i(t_{i+1} - t_i) = \log(r_i^{-1} r_{i+1}),$$

    with $\theta_i$ a cubic polynomial (a rotation vector) in time, so
    `RotationSpline(times, rotations)(times) == rotations`. The angular rate is the body
    rate $\omega = J_r(\theta)\,\dot\theta$ (SciPy's; $J_r$ is
    [`jaxrot.so3_right_jacobian`][]) and the acceleration
    $\dot\omega = J_r(\theta)\ddot\theta + \dot J_r(\theta)\,\dot\theta$. The rates at
    the interior keys make $\omega$ and $\dot\omega$ continuous there (C2); the first and
    last key rates are the mean rates $\log(r_i^{-1} r_{i+1}) / (t_{i+1} - t_i)$ of the
    first and last piece. With two keys the spline is `Slerp`'s constant-rate rotation.

    SciPy's interface and semantics (1.17): `RotationSpline(times, rotations)`, then
    `spline(times, order)`. The rates solve SciPy's block-tridiagonal system (block
    Thomas elimination) inside SciPy's fixed-point iteration, always its 10 sweeps (SciPy
    stops once the rates change by less than 1e-9 relative), so the spline is a smooth
    function of its inputs: a pytree, differentiable under `jit`, `vmap` and `grad` in the
    key rotations, the key times and the query times.

    **Bad values** follow `Rotation`'s rule: where SciPy raises `ValueError` (key times
    not strictly increasing), `RotationSpline` raises it for concrete input and gives NaN
    when traced. Query times outside `[times[0], times[-1]]` extrapolate the first and
    last cubic, as SciPy does; a NaN query time gives NaN (SciPy raises there, on the zero
    quaternion it makes of it). Wrong types and shapes raise at trace time.

    **Convergence:** SciPy's 10 sweeps converge for keys well under half a turn apart
    (the tests: pieces below 0.8 rad); with pieces near half a turn (the tests: up to
    2.9 rad) they may not, and then SciPy's acceleration, and so this one, jumps a little
    (about 1e-5 relative in the tests) at the keys next to those pieces.

    **Arguments:**

    - `times`: key times, shape `(N,)`, strictly increasing.
    - `rotations`: the `N` key rotations, a `Rotation` of shape `(N,)`, `N >= 2`.

    **Fields:**

    - `times`: the key times, shape `(N,)`, in the rotations' dtype (SciPy's attribute).
    - `rotations`: the key rotations, shape `(N,)` (SciPy's attribute).
    - `coeffs`: the cubic of each piece, shape `(4, N - 1, 3)`:
      $\theta_i(\tau) = \sum_k$ `coeffs[k, i]` $\tau^{3-k}$ (the coefficients `c` of
      SciPy's `interpolator`, a `PPoly`; `coeffs[3] == 0`).
    """

    times: Float[Array, " n"]
    rotations: Rotation
    coeffs: Float[Array, "4 n_minus_1 3"]

    def __init__(self, times: RealArrayLike, rotations: Rotation):
        fn = "RotationSpline"
        if not isinstance(rotations, Rotation):
            raise TypeError(f"{fn}: `rotations` must be a `Rotation` instance.")
        if rotations.single:
            raise ValueError(f"{fn}: `rotations` must be a sequence of rotations.")
        q = rotations.wxyz
        if q.ndim > 2:
            raise ValueError(
                f"{fn}: Rotations with more than 1 leading dimension are not supported "
                f"(`rotations` has shape {_fmt_shape(q.shape[:-1])})."
            )
        if len(rotations) == 1:
            raise ValueError(f"{fn}: `rotations` must contain at least 2 rotations.")
        times = jnp.asarray(as_float(times, "times", fn=fn), q.dtype)
        if times.ndim != 1:
            raise ValueError(
                f"{fn}: `times` must be 1-dimensional (got shape {_fmt_shape(times.shape)})."
            )
        if times.shape[0] != len(rotations):
            raise ValueError(
                f"{fn}: Expected number of rotations to be equal to number of timestamps "
                f"given, got {len(rotations)} rotations and {times.shape[0]} timestamps."
            )
        increasing = jnp.all(times[1:] > times[:-1])
        if _concrete(increasing) and not bool(increasing):
            raise ValueError(f"{fn}: Values in `times` must be in a strictly increasing order.")
        self.times = jnp.where(increasing, times, jnp.nan)
        self.rotations = rotations
        self.coeffs = _spline_coefficients(self.times, q)

    def __call__(self, times: RealArrayLike, order: int = 0) -> Rotation | Float[Array, "*m 3"]:
        """The spline's rotations (`order=0`), angular rates (`order=1`, rad per unit of
        time) or angular accelerations (`order=2`) at `times`.

        **Arguments:**

        - `times`: query times, a scalar or shape `(M,)`; outside `[times[0], times[-1]]`
          the first and last cubic are extrapolated (as SciPy).
        - `order`: 0, 1 or 2 (a Python int, positional as in SciPy).

        **Returns:**

        For `order=0` a `Rotation`, single for a scalar time and of shape `(M,)`
        otherwise; for `order` 1 and 2 the body-frame vectors, shape `(3,)` or `(M, 3)`.
        """
        fn = "RotationSpline.__call__"
        if isinstance(order, bool) or order not in (0, 1, 2):
            raise ValueError(f"{fn}: `order` must be 0, 1 or 2 (got {order!r}).")
        t = jnp.asarray(as_float(times, "times", fn=fn), self.times.dtype)
        if t.ndim > 1:
            raise ValueError(
                f"{fn}: `times` must be at most 1-dimensional (got shape {_fmt_shape(t.shape)})."
            )
        if order == 0:
            return Rotation._new(_spline_quat(self.times, self.coeffs, self.rotations.wxyz, t))
        if order == 1:
            return _spline_rate(self.times, self.coeffs, t)
        return _spline_acceleration(self.times, self.coeffs, t)
