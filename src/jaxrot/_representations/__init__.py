"""Rotation representations and the conversions between them: matrices, SO(2),
elementary rotations, Euler angles, axis-angle and rotation vectors, quaternions.
"""
