"""The cubic rotation spline of SciPy's `RotationSpline`, as functions on arrays.

Source of the algorithm: "Smooth Attitude Interpolation" (N. Mayorov 2019), the note that
SciPy's `RotationSpline` docstring cites for its math. Between keys r_i at t_i and r_{i+1}, the
spline is r(t) = r_i exp(θ_i(τ)), τ = t - t_i, with θ_i a cubic in τ, θ_i(0) = 0 and
θ_i(Δt_i) = log(r_i⁻¹ r_{i+1}). The angular rate (body frame, as SciPy's) is
ω = J_r(θ) θ̇ and the acceleration ω̇ = J_r(θ) θ̈ + (d/dt J_r(θ)) θ̇. The rates at the
interior keys are chosen so that ω̇ is continuous there (C2); the first and last key rate
are the mean rates of the first and last piece. Continuity is a block-tridiagonal system
in the rates whose right side depends on them through the quadratic term
(d/dt J_r) θ̇: as in SciPy, it is solved by a fixed-point iteration of linear solves.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

from .._representations._axis_angle import quat_to_rotvec, rotvec_to_quat
from .._representations._linalg import _inv3
from .._representations._quaternion import quat_canonicalize, quat_conjugate, quat_multiply
from ._so3 import so3_right_jacobian, so3_right_jacobian_inv

# SciPy's iteration count (RotationSpline.MAX_ITER); SciPy stops earlier, once every rate
# changes by less than 1e-9 (1 + |rate|) in a sweep.
_SWEEPS = 10


def _matvec(M, v):
    return jnp.einsum("...ij,...j->...i", M, v)


def _key_rotvecs(q):
    """log(r_i⁻¹ r_{i+1}) of consecutive unit quaternions `q` (N, 4): shape (N - 1, 3)."""
    return quat_to_rotvec(quat_multiply(quat_conjugate(q[:-1]), q[1:]))


def _jr_derivative_term(v, v_dot):
    """(d/dt J_r(v)) v̇ at v̇ = dv/dt: the quadratic term of the angular acceleration.

    The derivative of J_r along v̇ by forward mode through `so3_right_jacobian`, whose
    coefficients are smooth functions of |v|² (series near 0), so the term is smooth at
    v = 0 (where it vanishes) and so are its own derivatives.
    """
    _, d = jax.jvp(lambda x: _matvec(so3_right_jacobian(x), v_dot), (v,), (v_dot,))
    return d


def _block_tridiagonal_factor(L, D, U):
    """Block Thomas elimination (no pivoting) of the system with sub-diagonal blocks L,
    diagonal blocks D and super-diagonal blocks U, each (m, 3, 3) (L[0] and U[-1] unused).

    The spline's system is block diagonally dominant (‖J_r‖ ≤ 1, ‖J_r⁻¹‖ ≤ π/2 on
    |θ| ≤ π, against 4/Δt on the diagonal), so elimination without pivoting is stable.
    Returns (S⁻¹, C) with S_k = D_k - L_k C_{k-1}, C_k = S_k⁻¹ U_k.
    """

    def step(c_prev, blocks):
        lk, dk, uk = blocks
        s_inv = _inv3(dk - lk @ c_prev)
        return s_inv @ uk, (s_inv, s_inv @ uk)

    _, (s_inv, c) = lax.scan(step, jnp.zeros_like(D[0]), (L, D, U))
    return s_inv, c


def _block_tridiagonal_solve(L, s_inv, c, rhs):
    """Solve with the factors of `_block_tridiagonal_factor` for one right side (m, 3)."""

    def forward(z_prev, blocks):
        lk, si, r = blocks
        z = _matvec(si, r - _matvec(lk, z_prev))
        return z, z

    _, z = lax.scan(forward, jnp.zeros_like(rhs[0]), (L, s_inv, rhs))

    def backward(x_next, blocks):
        ck, zk = blocks
        x = zk - _matvec(ck, x_next)
        return x, x

    _, x = lax.scan(backward, jnp.zeros_like(rhs[0]), (c, z), reverse=True)
    return x


def _key_rates(dt, rotvecs):
    """The angular rates at the start of each piece and θ̇ at its end.

    **Arguments:** `dt` (N - 1,) the piece durations, `rotvecs` (N - 1, 3) the rotation
    vector of each piece.

    **Returns:** `(rates, rotvec_dots)`, both (N - 1, 3): ω_i at t_i and θ̇_i(Δt_i) =
    J_r⁻¹(θ_i) ω_{i+1}.
    """
    inv_dt = 1.0 / dt
    mean_rates = rotvecs * inv_dt[:, None]
    if rotvecs.shape[0] == 1:  # two keys: one piece at constant rate
        return mean_rates, mean_rates
    w_first, w_last = mean_rates[0], mean_rates[-1]
    jr = so3_right_jacobian(rotvecs)
    jr_inv = so3_right_jacobian_inv(rotvecs)
    # Continuity of ω̇ at the interior key k (unknowns ω_1 .. ω_{N-2}):
    #   2 J_r(θ_{k-1}) ω_{k-1}/Δt_{k-1} + 4 (1/Δt_{k-1} + 1/Δt_k) ω_k
    #   + 2 J_r⁻¹(θ_k) ω_{k+1}/Δt_k = 6 (θ_{k-1}/Δt_{k-1}² + θ_k/Δt_k²) - β_{k-1},
    # β_{k-1} = (d/dt J_r)(θ_{k-1}) θ̇ at the end of piece k - 1, θ̇ = J_r⁻¹(θ_{k-1}) ω_k.
    L = 2.0 * jr[:-1] * inv_dt[:-1, None, None]
    U = 2.0 * jr_inv[1:] * inv_dt[1:, None, None]
    eye = jnp.eye(3, dtype=rotvecs.dtype)[None]
    D = 4.0 * (inv_dt[:-1] + inv_dt[1:])[:, None, None] * eye
    base = 6.0 * (rotvecs[:-1] * inv_dt[:-1, None] ** 2 + rotvecs[1:] * inv_dt[1:, None] ** 2)
    base = base.at[0].add(-_matvec(L[0], w_first))
    base = base.at[-1].add(-_matvec(U[-1], w_last))
    s_inv, c = _block_tridiagonal_factor(L, D, U)

    def sweep(w, _):
        beta = _jr_derivative_term(rotvecs[:-1], _matvec(jr_inv[:-1], w))
        return _block_tridiagonal_solve(L, s_inv, c, base - beta), None

    # Always all sweeps: the rates are then a smooth function of the keys and times (no
    # jump where a stopping test would flip), and within SciPy's tolerance of its rates.
    w, _ = lax.scan(sweep, mean_rates[:-1], None, length=_SWEEPS)
    rates = jnp.concatenate([w_first[None], w])
    rotvec_dots = _matvec(jr_inv, jnp.concatenate([w, w_last[None]]))
    return rates, rotvec_dots


def _spline_coefficients(times, q):
    """The cubic of each piece, θ_i(τ) = c0 τ³ + c1 τ² + c2 τ + c3, as SciPy's `PPoly`
    coefficients: shape (4, N - 1, 3), with c3 = 0.

    **Arguments:** `times` (N,) strictly increasing, `q` (N, 4) the key unit quaternions.
    """
    dt = times[1:] - times[:-1]
    rotvecs = _key_rotvecs(q)
    rates, rotvec_dots = _key_rates(dt, rotvecs)
    h = dt[:, None]
    # Hermite cubic: θ(0) = 0, θ̇(0) = ω_i (J_r(0) = I), θ(h) = θ_i, θ̇(h) = θ̇_i.
    c0 = (-2.0 * rotvecs + h * (rates + rotvec_dots)) / h**3
    c1 = (3.0 * rotvecs - h * (2.0 * rates + rotvec_dots)) / h**2
    return jnp.stack([c0, c1, rates, jnp.zeros_like(rates)])


def _spline_piece(times, coeffs, t):
    """(piece index, θ, θ̇, θ̈) at query times `t` (any shape); outside the key times the
    first and last cubic are extrapolated, as SciPy's `PPoly` does."""
    n_pieces = coeffs.shape[1]
    i = jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, n_pieces - 1)
    tau = (t - times[i])[..., None]
    c0, c1, c2 = coeffs[0][i], coeffs[1][i], coeffs[2][i]
    theta = ((c0 * tau + c1) * tau + c2) * tau + coeffs[3][i]
    theta_dot = (3.0 * c0 * tau + 2.0 * c1) * tau + c2
    theta_ddot = 6.0 * c0 * tau + 2.0 * c1
    return i, theta, theta_dot, theta_ddot


def _spline_quat(times, coeffs, q, t):
    """The spline's unit quaternions r_i exp(θ_i(τ)) at `t`: shape (*t.shape, 4)."""
    i, theta, _, _ = _spline_piece(times, coeffs, t)
    return quat_canonicalize(quat_multiply(q[i], rotvec_to_quat(theta)))


def _spline_rate(times, coeffs, t):
    """The angular rate ω = J_r(θ) θ̇ at `t`: shape (*t.shape, 3)."""
    _, theta, theta_dot, _ = _spline_piece(times, coeffs, t)
    return _matvec(so3_right_jacobian(theta), theta_dot)


def _spline_acceleration(times, coeffs, t):
    """The angular acceleration ω̇ = J_r(θ) θ̈ + (d/dt J_r(θ)) θ̇ at `t`: (*t.shape, 3)."""
    _, theta, theta_dot, theta_ddot = _spline_piece(times, coeffs, t)
    return _matvec(so3_right_jacobian(theta), theta_ddot) + _jr_derivative_term(theta, theta_dot)
