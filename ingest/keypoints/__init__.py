"""2D body keypoints of a take's images (issue 14): detectors, sources and files.

- :mod:`~ingest.keypoints.protocol`: ``Keypoints2D``, the ``KeypointDetector`` and
  ``KeypointSource`` protocols, the landmark name tables (MediaPipe, BODY_25, COCO);
- :mod:`~ingest.keypoints.mediapipe_pose`: MediaPipe's legacy Pose solution (optional
  extra ``keypoints``; the models are inside the wheel, nothing is downloaded);
- :mod:`~ingest.keypoints.openpose`: OpenPose-style per-frame JSON, what Pose2Sim and
  EasyMocap read and write (``DIR/<cam>/<frame>.json``, ``DIR/names.json``);
- :mod:`~ingest.keypoints.take`: a take's keypoints detected and written, or gathered
  into arrays for the triangulation.

``mediapipe`` is imported only when a :class:`MediaPipePose` is created.
"""

from .mediapipe_pose import MediaPipePose, mediapipe_available
from .openpose import OpenPoseFolder, frame_path, read_names, read_openpose_frame, write_names, write_openpose_frame
from .take import DetectSummary, detect_take, keypoint_arrays
from .protocol import (
    BODY25_NAMES,
    COCO_NAMES,
    MAX_KEYPOINT_PX,
    MEDIAPIPE_NAMES,
    DetectingSource,
    KeypointDetector,
    Keypoints2D,
    KeypointSource,
    check_keypoints,
    names_for_count,
)

__all__ = [
    "BODY25_NAMES",
    "COCO_NAMES",
    "MAX_KEYPOINT_PX",
    "MEDIAPIPE_NAMES",
    "DetectSummary",
    "DetectingSource",
    "KeypointDetector",
    "KeypointSource",
    "Keypoints2D",
    "MediaPipePose",
    "OpenPoseFolder",
    "check_keypoints",
    "detect_take",
    "frame_path",
    "keypoint_arrays",
    "mediapipe_available",
    "names_for_count",
    "read_names",
    "read_openpose_frame",
    "write_names",
    "write_openpose_frame",
]
