"""Lie groups: SO(3) tangent Jacobians (more groups and the manifold layer follow)."""
