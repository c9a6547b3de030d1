"""Fitting rotations (and translations, scales) to point correspondences."""
