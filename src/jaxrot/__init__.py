"""jaxrot: differentiable 3D rotations for JAX."""

from . import manifold as manifold  # the public submodule jaxrot.manifold
from ._analysis._jacobian import (
    euler_jacobian,
    euler_rate_matrix,
    gimbal_lock_margin,
    numerical_rank,
    quat_jacobian,
    quat_rate_matrix,
    rotvec_jacobian,
    rotvec_rate_matrix,
    singular_values,
)
from ._analysis._kinematics import (
    euler_near_gimbal_lock,
    euler_rates,
    integrate_angular_velocity,
    quat_derivative,
    quat_kinematics_matrix,
)
from ._fitting._align import align_vectors
from ._fitting._closed_form import horn, kabsch, umeyama
from ._fitting._degeneracy import fit_is_degenerate
from ._fitting._solve import fit_rotation
from ._fitting._status import FitResult, FitStatus
from ._lie._se3 import se3_exp, se3_log
from ._lie._so3 import (
    so3_left_jacobian,
    so3_left_jacobian_inv,
    so3_right_jacobian,
    so3_right_jacobian_inv,
)
from ._manifold._averaging import average_rotations
from ._manifold._synchronization import (
    synchronization_residuals,
    synchronize_poses,
    synchronize_rotations,
)
from ._objects._rigid_transform import RigidTransform
from ._objects._rotation import Rotation
from ._objects._slerp import Slerp
from ._objects._spline import RotationSpline
from ._representations._axis_angle import (
    axis_angle_to_matrix,
    axis_angle_to_quat,
    matrix_to_axis_angle,
    matrix_to_rotvec,
    quat_to_axis_angle,
    quat_to_rotvec,
    rotvec_to_matrix,
    rotvec_to_quat,
)
from ._representations._davenport import davenport_to_quat, quat_to_davenport
from ._representations._elementary import rx, ry, rz
from ._representations._euler import (
    euler_is_gimbal_locked,
    euler_to_matrix,
    euler_to_quat,
    euler_variants,
    matrix_to_euler,
    quat_to_euler,
    small_angle_matrix,
)
from ._representations._groups import quat_group, quat_reduce
from ._representations._linalg import (
    dyadic,
    is_orthogonal,
    is_rotation,
    project_to_rotation,
    skew,
    vee,
)
from ._representations._mrp import matrix_to_mrp, mrp_to_matrix, mrp_to_quat, quat_to_mrp
from ._representations._quaternion import (
    matrix_distance,
    matrix_to_quat,
    quat_canonicalize,
    quat_conjugate,
    quat_distance,
    quat_from_xyzw,
    quat_identity,
    quat_inverse,
    quat_left_matrix,
    quat_mean,
    quat_multiply,
    quat_norm,
    quat_normalize,
    quat_random,
    quat_right_matrix,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
    quat_to_xyzw,
)
from ._representations._so2 import (
    so2_angle,
    so2_from_complex,
    so2_matrix,
    so2_reflection,
    so2_to_complex,
)
from ._representations._vectors import quat_shortest_arc
from ._tools._detective import ConventionMatch, EulerIdentification, identify_euler_convention
from ._tools._interop import from_jaxlie, from_scipy, to_jaxlie, to_scipy

__version__ = "0.1.0"

__all__ = [
    "ConventionMatch",
    "EulerIdentification",
    "FitResult",
    "FitStatus",
    "align_vectors",
    "average_rotations",
    "RigidTransform",
    "Rotation",
    "RotationSpline",
    "Slerp",
    "axis_angle_to_matrix",
    "axis_angle_to_quat",
    "davenport_to_quat",
    "dyadic",
    "euler_is_gimbal_locked",
    "euler_jacobian",
    "euler_near_gimbal_lock",
    "euler_rate_matrix",
    "euler_rates",
    "euler_to_matrix",
    "euler_to_quat",
    "euler_variants",
    "fit_is_degenerate",
    "fit_rotation",
    "from_jaxlie",
    "from_scipy",
    "gimbal_lock_margin",
    "horn",
    "identify_euler_convention",
    "integrate_angular_velocity",
    "is_orthogonal",
    "is_rotation",
    "kabsch",
    "matrix_distance",
    "matrix_to_axis_angle",
    "matrix_to_euler",
    "matrix_to_mrp",
    "matrix_to_quat",
    "matrix_to_rotvec",
    "mrp_to_matrix",
    "mrp_to_quat",
    "numerical_rank",
    "project_to_rotation",
    "quat_canonicalize",
    "quat_conjugate",
    "quat_derivative",
    "quat_distance",
    "quat_from_xyzw",
    "quat_group",
    "quat_identity",
    "quat_inverse",
    "quat_jacobian",
    "quat_kinematics_matrix",
    "quat_left_matrix",
    "quat_mean",
    "quat_multiply",
    "quat_norm",
    "quat_normalize",
    "quat_random",
    "quat_rate_matrix",
    "quat_reduce",
    "quat_right_matrix",
    "quat_rotate",
    "quat_shortest_arc",
    "quat_slerp",
    "quat_to_axis_angle",
    "quat_to_davenport",
    "quat_to_euler",
    "quat_to_matrix",
    "quat_to_mrp",
    "quat_to_rotvec",
    "quat_to_xyzw",
    "rotvec_jacobian",
    "rotvec_rate_matrix",
    "rotvec_to_matrix",
    "rotvec_to_quat",
    "rx",
    "ry",
    "rz",
    "singular_values",
    "se3_exp",
    "se3_log",
    "skew",
    "small_angle_matrix",
    "so2_angle",
    "so2_from_complex",
    "so2_matrix",
    "so2_reflection",
    "synchronization_residuals",
    "synchronize_poses",
    "synchronize_rotations",
    "so2_to_complex",
    "so3_left_jacobian",
    "so3_left_jacobian_inv",
    "so3_right_jacobian",
    "so3_right_jacobian_inv",
    "to_jaxlie",
    "to_scipy",
    "umeyama",
    "vee",
]
