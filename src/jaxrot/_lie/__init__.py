"""Lie groups: SO(3) tangent Jacobians, SE(3) exp and log, and the cubic rotation spline,
on arrays (the pytree layer over `Rotation` and `RigidTransform`, `jaxrot.manifold`, is
the room `_manifold`)."""
