"""Tests of ingest.keypoints.mediapipe_pose: offline MediaPipe Pose on a rendered actor.

They need the ``keypoints`` extra and skip with the reason otherwise.
"""

import numpy as np
import pytest

from ingest.keypoints import MEDIAPIPE_NAMES, KeypointDetector, MediaPipePose, mediapipe_available

pytestmark = pytest.mark.skipif("not mediapipe_available()", reason="mediapipe (the keypoints extra) is not installed")


@pytest.fixture(scope="module")
def rendered(keypoint_session):
    import json

    from ingest.take import Take

    d = keypoint_session  # tests/conftest.py: the template actor, 8 cameras at 384 px
    take = Take.open(d / "take")
    truth = json.loads((d / "truth" / "poses.json").read_text())
    return take, np.asarray(truth["frames"][0]["positions"]), truth["joints"]


def test_detects_the_simulated_actor_where_the_truth_projects(rendered):
    take, P, joints = rendered
    cam = take.rig[0]
    with MediaPipePose() as det:
        assert isinstance(det, KeypointDetector) and det.names == MEDIAPIPE_NAMES
        kp = det.detect(take.image(cam.name, 0))
    assert kp.uv.shape == (33, 2)
    for lm, j in (("left_shoulder", "shoulder_l"), ("right_knee", "knee_r"), ("left_ankle", "ankle_l")):
        i = MEDIAPIPE_NAMES.index(lm)
        assert kp.confidence[i] > 0.5
        truth_uv = cam.project(P[[joints.index(j)]])[0]
        assert np.linalg.norm(kp.uv[i] - truth_uv) < 0.05 * cam.width


def test_downscaling_keeps_full_resolution_pixels(rendered):
    take, _, _ = rendered
    img = take.image(take.cameras[0], 0)
    with MediaPipePose(max_side_px=384) as a, MediaPipePose(max_side_px=192) as b:
        ka, kb = a.detect(img), b.detect(img)
    good = (ka.confidence > 0.8) & (kb.confidence > 0.8)
    assert good.sum() > 10
    assert np.median(np.linalg.norm(ka.uv[good] - kb.uv[good], axis=1)) < 6.0


def test_empty_image_finds_nobody_and_bad_input():
    with MediaPipePose(tracking=True) as det:
        kp = det.detect(np.zeros((128, 128, 3), np.uint8))
        assert np.isnan(kp.uv).all() and (kp.confidence == 0).all()
        det.reset()
        with pytest.raises(ValueError, match=r"image must have shape \(h, w, 3\)"):
            det.detect(np.zeros((8, 8), np.uint8))
        with pytest.raises(TypeError, match="uint8"):
            det.detect(np.zeros((8, 8, 3)))
    with pytest.raises(ValueError, match="max_side_px"):
        MediaPipePose(max_side_px=4)


def test_person_segmentation_shares_the_image_preparation(rendered, tmp_path):
    # ingest.segmentation runs the same graph preparation (run_pose_graph) as the detector
    from ingest.segmentation import PersonSegmenter

    take, _, _ = rendered
    cam = take.rig[0].name
    img = take.image(cam, 0)
    truth = take.mask(cam, 0)  # None where the take has no masks
    with PersonSegmenter() as seg:
        m = seg.mask(img)
    assert m.shape == img.shape[:2] and m.dtype == bool and 0.005 < m.mean() < 0.5
    if truth is not None:
        assert (m & truth).sum() / (m | truth).sum() > 0.8
    with pytest.raises(ValueError, match="image must have shape"):
        with PersonSegmenter() as seg:
            seg.mask(img[..., 0])
