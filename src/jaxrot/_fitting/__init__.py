"""Fitting rotations (and translations, scales) to point correspondences.

One convention, written as an identity on corresponding points:
dst_i ≈ s R src_i + t, with points in the last axis (`(..., N, 3)`) and optional
non-negative weights `(..., N)`. One rule for bad values, shared by every function here:
a problem defines a fit only if all its values are finite, no weight is negative and some
weight is positive; otherwise the fitters return NaN (`fit_rotation` also
`FitStatus.nonfinite_input`). Half precision is computed in float32 and returned in the
input dtype; each problem is rescaled by exact powers of two before it is solved, so the
results do not depend on the magnitude of the coordinates or the weights.

Files: `_inputs` (checks, broadcasting, validity), `_scaling` (powers of two),
`_moments` (centroids, cross-covariance, Umeyama's scale, whether H constrains the
rotation), `_align` (`align_vectors`, the shortest arc), `_degeneracy`
(`fit_is_degenerate`), `_closed_form` (`kabsch`, `horn`, `umeyama`), `_losses` (robust
losses, IRLS weights, default loss scale), `_status` (`FitStatus`, `FitResult`),
`_linear_solve` (the dense QR lineax solver), `_solve` (`fit_rotation`), `_averaging`
(rotation means), `_synchronization` (rotations on a graph from relative ones).
"""
