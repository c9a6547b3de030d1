"""Gimbal lock, seen through autodiff Jacobians.

Sweeps the middle Euler angle through the lock, for the Tait–Bryan sequence "xyz" (lock
at θ₂ = π/2) and the proper Euler sequence "zxz" (lock at θ₂ = 0), and prints the
singular values and the numerical rank of the rate matrix E (ω = E θ̇). At the lock the
smallest singular value drops to 0 and the rank to 2: one direction of angular velocity
cannot be produced by any change of the angles.

The same rotations, written as quaternions or rotation vectors, keep all three singular
values away from 0: their tangent Jacobians have rank 3 throughout (for the rotation
vector, as long as |v| < 2π).

A plot of the singular values against the middle angle is saved as a PNG.

    python examples/gimbal_lock.py [--out DIR]
"""

from __future__ import annotations

import argparse
import os

import jax
import jax.numpy as jnp
import numpy as np

import jaxrot
from jaxrot import (
    euler_rate_matrix,
    numerical_rank,
    quat_rate_matrix,
    rotvec_rate_matrix,
    singular_values,
)

jax.config.update("jax_enable_x64", True)

FIRST, THIRD = 0.3, -0.4  # the outer angles, held fixed during the sweep
LOCK = {"xyz": np.pi / 2, "zxz": 0.0}
HALF_WIDTH = 0.6  # sweep the middle angle over lock ± this (radians)


def sweep(seq: str, n: int) -> np.ndarray:
    """Angles (n, 3) whose middle angle passes through the lock, hitting it exactly."""
    mid = LOCK[seq] + np.linspace(-HALF_WIDTH, HALF_WIDTH, n)
    mid[n // 2] = LOCK[seq]
    return np.stack([np.full(n, FIRST), mid, np.full(n, THIRD)], -1)


@jax.jit
def analyse(angles_xyz, angles_zxz):
    """Singular values and ranks of E (Euler), G (quaternion) and E (rotation vector)."""
    out = {}
    for seq, a in (("xyz", angles_xyz), ("zxz", angles_zxz)):
        q = jaxrot.euler_to_quat(a, seq)
        v = jaxrot.quat_to_rotvec(q)
        for name, J in (
            (f"euler {seq}", euler_rate_matrix(a, seq, frame="space")),
            (f"quaternion ({seq} sweep)", quat_rate_matrix(q, frame="space")),
            (f"rotation vector ({seq} sweep)", rotvec_rate_matrix(v, frame="space")),
        ):
            out[name] = (singular_values(J), numerical_rank(J))
    return out


def print_table(title: str, mid: np.ndarray, lock: float, sv: np.ndarray, rank: np.ndarray):
    print(f"\n{title}")
    print(f"  {'θ₂ − lock':>11}  {'σ₁':>10}  {'σ₂':>10}  {'σ₃':>10}  rank")
    for m, s, r in zip(mid, sv, rank, strict=True):
        print(f"  {m - lock:+11.2e}  {s[0]:10.3e}  {s[1]:10.3e}  {s[2]:10.3e}  {int(r):4d}")


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", help="folder for the PNG (default: out/)")
    parser.add_argument("--points", type=int, default=201, help="points in the plotted sweep")
    args = parser.parse_args(argv)

    n = args.points | 1  # odd, so that the exact lock is one of the points
    a = {seq: sweep(seq, n) for seq in LOCK}
    res = jax.device_get(analyse(jnp.asarray(a["xyz"]), jnp.asarray(a["zxz"])))

    # The printed table: a few points on each side of the lock, and the lock itself.
    offsets = np.array([-0.5, -0.1, -1e-2, -1e-4, -1e-8, 0.0, 1e-8, 1e-4, 1e-2, 0.1, 0.5])
    table = {}
    for seq in LOCK:
        t = np.stack(
            [np.full(offsets.size, FIRST), LOCK[seq] + offsets, np.full(offsets.size, THIRD)], -1
        )
        table[seq] = t
    tab = jax.device_get(analyse(jnp.asarray(table["xyz"]), jnp.asarray(table["zxz"])))

    print("Rate matrices ω = J ṗ (space frame) along a sweep of the middle Euler angle")
    print(f"(first angle {FIRST}, third angle {THIRD}; lock: xyz at π/2, zxz at 0).")
    for name, (sv, rank) in tab.items():
        seq = "xyz" if "xyz" in name else "zxz"
        print_table(name, table[seq][:, 1], LOCK[seq], sv, rank)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex="row", constrained_layout=True)
    for row, seq in enumerate(LOCK):
        x = a[seq][:, 1]
        names = [k for k in res if seq in k]
        for col, name in enumerate(names):
            sv, rank = res[name]
            ax = axes[row, col]
            for i, style in enumerate(("-", "--", ":")):
                ax.plot(x, sv[:, i], style, lw=2, label=f"σ{i + 1}")
            ax.axvline(LOCK[seq], color="k", lw=0.8, ls="--")
            ax.set_title(f"{name}: min rank {int(rank.min())}")
            ax.set_xlabel(f"middle angle θ₂ of '{seq}' (rad)")
            ax.set_ylim(0, 1.1 * max(1.5, float(sv.max())))
            ax.grid(alpha=0.3)
        axes[row, 0].set_ylabel("singular values")
    axes[0, 0].legend()
    fig.suptitle(
        "Gimbal lock: the Euler rate matrix loses rank, quaternions and rotation vectors do not"
    )
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "gimbal_lock.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"\nPlot saved to {path}")
    return path


if __name__ == "__main__":
    main()
