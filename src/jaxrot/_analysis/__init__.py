"""Jacobians, rate matrices and gimbal-lock measures of the parameterisations."""
