"""Unit dual quaternions $q_r + \\varepsilon q_d$ of rigid transforms (private helpers of
`RigidTransform`): the real part is the rotation, the dual part $q_d = \\tfrac12 (0, t) q_r$
carries the translation (Kenwright 2012, "A beginner's guide to dual-quaternions").
All quaternions scalar first; no checks (the caller has checked shapes)."""

from __future__ import annotations

import jax.numpy as jnp

from ._quaternion import _canonical, _conj, _hamilton, _normalize


def dual_quat_from_parts(q, t):
    """`(real, dual)` of the transform `x -> R(q) x + t`: `real = q`,
    `dual = (0, t) q / 2`."""
    pure = jnp.concatenate([jnp.zeros_like(t[..., :1]), t], axis=-1)
    return q, 0.5 * _hamilton(pure, q)


def dual_quat_to_parts(real, dual):
    """`(q, t)` of a dual quaternion, normalised first as SciPy does: both parts divided
    by `|real|`, then the dual part made orthogonal to the real one; `q` canonical and
    `t = 2 vec(dual real*)`. A zero (or non-finite) real part gives NaN."""
    unit = _normalize(real)
    # |real| as unit . real: NaN where the real part has no direction.
    n = jnp.sum(unit * real, axis=-1, keepdims=True)
    dual = dual / n
    dual = dual - jnp.sum(unit * dual, axis=-1, keepdims=True) * unit
    t = 2.0 * _hamilton(dual, _conj(unit))[..., 1:]
    return _canonical(unit), t
