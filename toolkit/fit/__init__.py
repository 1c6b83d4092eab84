"""Silhouette analysis-by-synthesis fitting of Sect. 6: skeleton adaptation, pose, spatio-temporal FFD.

- :mod:`.energy`: EF, the silhouette-XOR energy over an image pyramid (and a
  distance-weighted variant for gradient-based search);
- :mod:`.optimize`: nlopt's L-BFGS (numerical gradients) and derivative-free methods,
  with restarts;
- :mod:`.init`: visual hull, the actor's position, height and candidate facings;
- :mod:`.pose`: hierarchical pose fitting of one frame, tracking over frames;
- :mod:`.skeleton_scale`: bone-scale fitting and the skeleton adaptation of Sect. 6.1;
- :mod:`.stc`: key-frame selection and the spatio-temporal FFD of Sect. 6.2.
"""

from .energy import SilhouetteEnergy
from .init import ActorPlacement, VisualHull, locate_actor, visual_hull
from .optimize import OptimizeResult, minimize, minimize_with_restarts
from .pose import (
    POSE_BLOCKS,
    PoseFit,
    TrackResult,
    fit_pose,
    fit_pose_block,
    predict_pose,
    track_poses,
)
from .skeleton_scale import SkeletonFit, adapt_skeleton, fit_bone_scales, initial_pose
from .stc import StcResult, fit_ffd, select_key_frames, spatio_temporal_fit

__all__ = [
    "POSE_BLOCKS",
    "ActorPlacement",
    "OptimizeResult",
    "PoseFit",
    "SilhouetteEnergy",
    "SkeletonFit",
    "StcResult",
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
    "minimize_with_restarts",
    "predict_pose",
    "select_key_frames",
    "spatio_temporal_fit",
    "track_poses",
    "visual_hull",
]
