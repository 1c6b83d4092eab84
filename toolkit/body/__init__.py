"""The adaptable human body model of Sect. 5: skeleton, segment templates, B-spline FFD, posing.

``skeleton`` (joints, parameters, limits, forward kinematics), ``template`` (procedural
segment meshes), ``ffd`` (B-spline scaling curves), ``model`` (``BodyModel``,
``BodyShape``, ``PosedBody``, ``body.json``, posed PLY).
"""

from .ffd import CURVE_NAMES, FFDFactors, bspline_basis, ffd_deform, ffd_displacement, ffd_factors
from .model import (
    BODY_FORMAT,
    BONE_SCALE_NAMES,
    FFD_NAMES,
    BodyModel,
    BodyShape,
    PosedBody,
    read_body_json,
    shape_from_dict,
    shape_to_dict,
    write_body_json,
    write_posed_ply,
)
from .skeleton import (
    JOINT_NAMES,
    JOINT_PARENTS,
    N_PARAMS,
    PARAM_BOUNDS,
    PARAM_NAMES,
    SEGMENT_JOINT,
    SEGMENT_NAMES,
    Kinematics,
    Skeleton,
    check_pose,
    clip_to_limits,
    forward_kinematics,
    pose_from_dict,
    pose_to_dict,
    within_limits,
)
from .template import Template, build_template

__all__ = [
    "BODY_FORMAT", "BONE_SCALE_NAMES", "FFD_NAMES", "shape_from_dict", "shape_to_dict", "BodyModel", "BodyShape", "PosedBody", "read_body_json", "write_body_json", "write_posed_ply",
    "JOINT_NAMES", "JOINT_PARENTS", "N_PARAMS", "PARAM_BOUNDS", "PARAM_NAMES", "SEGMENT_JOINT", "SEGMENT_NAMES",
    "Kinematics", "Skeleton", "check_pose", "clip_to_limits", "forward_kinematics", "pose_from_dict", "pose_to_dict",
    "within_limits", "CURVE_NAMES", "bspline_basis", "ffd_deform", "ffd_displacement", "ffd_factors", "FFDFactors", "Template", "build_template",
]  # fmt: skip
