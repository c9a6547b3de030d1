"""Jacobians, rate matrices, gimbal-lock measures and the SO(3) tangent maps."""
