"""The manifold layer: tangent-space calculus over pytrees whose leaves are `Rotation`,
`RigidTransform` or plain arrays (public as `jaxrot.manifold`). The group formulas it
uses live in `_lie/` and `_representations/`; this room only maps them over pytrees.
"""
