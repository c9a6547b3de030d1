"""The parameter grids of the suite (conventions, batch shapes, dtypes), free of JAX so
that the pytest controller process can read them without importing JAX."""

import numpy as np

TAIT_BRYAN_SEQS = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")
PROPER_EULER_SEQS = ("xyx", "xzx", "yxy", "yzy", "zxz", "zyz")
AXIS_SEQS = TAIT_BRYAN_SEQS + PROPER_EULER_SEQS
#: The 24 Euler conventions: lowercase extrinsic, uppercase intrinsic (as SciPy).
EULER_SEQS = tuple(AXIS_SEQS) + tuple(s.upper() for s in AXIS_SEQS)
INVALID_SEQS = ("xxy", "xYz", "abc", "xy", "xyzx", "")

BATCH_SHAPES = ((), (1,), (3, 1, 2, 1))
DTYPES = (np.float32, np.float64)
#: The batch size of every reference comparison: at least 1000 random inputs plus the
#: special ones. Keeping one size everywhere lets JAX reuse its compiled primitives.
N_REF = 1100
