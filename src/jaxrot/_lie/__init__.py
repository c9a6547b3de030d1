"""Lie groups: SO(3) tangent Jacobians, SE(3) exp and log, and the cubic rotation spline
(the manifold layer follows)."""
