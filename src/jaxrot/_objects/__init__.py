"""Objects: immutable pytrees that hold arrays and call the function layer (no numerics
of their own).

Files: `_rotation` (`Rotation`, SciPy's `scipy.spatial.transform.Rotation` interface on
jaxrot's functions), `_slerp` (`Slerp`, SciPy's `Slerp`), `_rigid_transform`
(`RigidTransform`, SciPy's `RigidTransform`), `_spline` (`RotationSpline`, SciPy's
`RotationSpline`).
"""
