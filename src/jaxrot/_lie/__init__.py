"""Lie groups on arrays: SO(2), SE(2), SO(3), SE(3) and Sim(3) (exp, log, hat, vee,
adjoints, tangent Jacobians), and the cubic rotation spline (the pytree layer over
`Rotation` and `RigidTransform`, `jaxrot.manifold`, is the room `_manifold`)."""
