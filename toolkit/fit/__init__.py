"""Silhouette analysis-by-synthesis fitting of Sect. 6: skeleton adaptation, pose, spatio-temporal FFD.

- :mod:`.energy`: EF, the silhouette-XOR energy over an image pyramid (and a
  distance-weighted variant for gradient-based search);
- :mod:`.optimize`: the nlopt wrapper (L-BFGS with numerical gradients, derivative-free
  methods, restarts);
- :mod:`.placement`: visual hull, the actor's position, height and candidate facings;
- :mod:`.blocks`: the pose parameter blocks, the segments they move, their steps;
- :mod:`.priors`: the limb-twist prior added to EF;
- :mod:`.pose`: hierarchical pose fitting of one frame;
- :mod:`.tracking`: tracking over frames and the final re-posing (Sect. 6.2);
- :mod:`.shape_block`: the engine of shape values fitted over several frames;
- :mod:`.skeleton_scale`: bone-scale fitting and the skeleton adaptation of Sect. 6.1;
- :mod:`.spatio_temporal`: key-frame selection and the spatio-temporal FFD of Sect. 6.2.
- :mod:`.surface_offsets`: the static normal-displacement layer fitted over the key frames;
- :mod:`.chunks`: tracking in overlapping chunks (the plan and the stitching).

Beyond the paper, the keypoint branch (issue 14): :mod:`.landmarks` (a detector's
landmarks to the 13 joints), :mod:`.triangulate` (robust triangulation, sync from the
person's motion), :mod:`.keypoint_start` (bone scales and a pose from 3D keypoints),
:mod:`.keypoint_term` and :mod:`.keypoint_markers` (the keypoint reprojection term of the
pose energy), :mod:`.keypoint_checks` (the init pose detected, diverse frames, the facing
check) and :mod:`.keypoints3d_file` (``keypoints3d.json``).
"""

from .blocks import POSE_BLOCKS
from .energy import SilhouetteEnergy
from .optimize import OptimizeResult, minimize
from .placement import ActorPlacement, VisualHull, locate_actor, visual_hull
from .pose import PoseFit, fit_pose, fit_pose_block
from .priors import twist_penalty
from .skeleton_scale import SkeletonFit, adapt_skeleton, fit_bone_scales, initial_pose
from .spatio_temporal import SpatioTemporalFit, fit_ffd, select_key_frames, spatio_temporal_fit
from .tracking import PoseOptions, TrackResult, predict_pose, repose_frames, track_from, track_poses

__all__ = [
    "POSE_BLOCKS",
    "ActorPlacement",
    "OptimizeResult",
    "PoseFit",
    "PoseOptions",
    "SilhouetteEnergy",
    "SkeletonFit",
    "SpatioTemporalFit",
    "TrackResult",
    "VisualHull",
    "adapt_skeleton",
    "fit_bone_scales",
    "fit_ffd",
    "fit_pose",
    "fit_pose_block",
    "initial_pose",
    "locate_actor",
    "minimize",
    "predict_pose",
    "repose_frames",
    "select_key_frames",
    "spatio_temporal_fit",
    "track_from",
    "track_poses",
    "twist_penalty",
    "visual_hull",
]
