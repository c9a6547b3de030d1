"""`jaxrot.manifold`: tangent-space calculus over pytrees that hold `Rotation` and
`RigidTransform` leaves (right perturbation `x (+) d = x exp(d)` by default, left on
request), and least squares on them; see docs/manifold.md. Re-exports only."""

from ._manifold._least_squares import LeastSquaresResult, least_squares
from ._manifold._tangent import (
    apply_updates,
    grad,
    lminus,
    lplus,
    retract,
    rminus,
    rplus,
    value_and_grad,
    zero_tangents,
)

__all__ = [
    "LeastSquaresResult",
    "apply_updates",
    "grad",
    "least_squares",
    "lminus",
    "lplus",
    "retract",
    "rminus",
    "rplus",
    "value_and_grad",
    "zero_tangents",
]
