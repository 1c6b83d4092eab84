"""Tests of ingest.keypoints.openpose and protocol: OpenPose JSON round trip, folders, names."""

import json

import numpy as np
import pytest

from ingest.keypoints import (
    BODY25_NAMES,
    COCO_NAMES,
    MEDIAPIPE_NAMES,
    DetectingSource,
    KeypointDetector,
    Keypoints2D,
    KeypointSource,
    OpenPoseFolder,
    check_keypoints,
    frame_path,
    keypoint_arrays,
    names_for_count,
    read_names,
    read_openpose_frame,
    write_names,
    write_openpose_frame,
)


def _kp(k=17, seed=0):
    rng = np.random.default_rng(seed)
    uv = rng.uniform(0, 500, (k, 2))
    c = rng.uniform(0.2, 1.0, k)
    uv[3], c[3] = np.nan, 0.0
    return Keypoints2D(uv, c)


def test_frame_round_trip(tmp_path):
    kp = _kp()
    path = frame_path(tmp_path, "c0", 7)
    assert path.name == "000007.json"
    write_openpose_frame(path, [kp])
    doc = json.loads(path.read_text())
    assert doc["people"][0]["pose_keypoints_2d"][9:12] == [0, 0, 0]  # a missing point, OpenPose style
    (back,) = read_openpose_frame(path, n_keypoints=17)
    np.testing.assert_allclose(back.uv, kp.uv, atol=1e-3)
    np.testing.assert_allclose(back.confidence, kp.confidence, atol=1e-3)
    write_openpose_frame(path, [])
    assert read_openpose_frame(path) == []


def test_folder_reads_other_tools_names_and_picks_the_most_confident_person(tmp_path):
    weak, strong = _kp(25, 1), _kp(25, 2)
    weak = Keypoints2D(weak.uv, weak.confidence * 0.1)
    # OpenPose's own file names: <video>_000000000012_keypoints.json, no names.json
    write_openpose_frame(tmp_path / "cam01" / "cam01_000000000012_keypoints.json", [weak, strong])
    src = OpenPoseFolder(tmp_path)
    assert isinstance(src, KeypointSource)
    assert src.cameras == ["cam01"] and src.frames("cam01") == [12]
    assert src.names == BODY25_NAMES
    np.testing.assert_allclose(src.keypoints("cam01", 12).confidence, strong.confidence, atol=1e-3)
    assert src.keypoints("cam01", 13) is None and src.keypoints("cam09", 12) is None


def test_names_file(tmp_path):
    assert read_names(tmp_path) is None
    write_names(tmp_path, MEDIAPIPE_NAMES)
    assert read_names(tmp_path) == MEDIAPIPE_NAMES
    (tmp_path / "names.json").write_text(json.dumps(["a", "b"]))
    assert read_names(tmp_path) == ("a", "b")
    (tmp_path / "names.json").write_text('{"format": "studiocap-keypoint-names/9", "names": ["a"]}')
    with pytest.raises(ValueError, match="unknown format"):
        read_names(tmp_path)
    assert names_for_count(17) == COCO_NAMES
    with pytest.raises(ValueError, match="no known keypoint model has 5"):
        names_for_count(5)


@pytest.mark.parametrize("text, match", [("[", "not valid JSON"), ('{"x": 1}', "no 'people' list"),
                                         ('{"people": [{"pose_keypoints_2d": [1, 2]}]}', "list of numbers"),
                                         ('{"people": [{"pose_keypoints_2d": [5, 6, 1, 1e308, 2, 0.9]}]}',
                                          r"000000.json: people\[0\] keypoint 1 lies at \[1e\+308, 2.0\] px, beyond "
                                          r"the 1e\+06 px"),
                                         ('{"people": [{"pose_keypoints_2d": [1e400, 2, 0.9]}]}',
                                          r"000000.json: not valid JSON: the number 1e400 is beyond the range")])
def test_bad_files_name_the_file(tmp_path, text, match):
    p = tmp_path / "000000.json"
    p.write_text(text)
    with pytest.raises(ValueError, match=match) as e:
        read_openpose_frame(p)
    assert str(p) in str(e.value)


def test_wrong_keypoint_count_and_duplicate_frames(tmp_path):
    write_openpose_frame(tmp_path / "c0" / "000001.json", [_kp(17)])
    with pytest.raises(ValueError, match="expected 33"):
        read_openpose_frame(tmp_path / "c0" / "000001.json", n_keypoints=33)
    write_openpose_frame(tmp_path / "c0" / "frame_1.json", [_kp(17)])
    with pytest.raises(ValueError, match="frame 1 already read"):
        OpenPoseFolder(tmp_path)
    with pytest.raises(ValueError, match="no such keypoint folder"):
        OpenPoseFolder(tmp_path / "absent")


def test_check_keypoints():
    kp = check_keypoints([[1.0, 2.0], [np.nan, 3.0]], [0.5, 0.9])
    assert kp.confidence.tolist() == [0.5, 0.0] and np.isnan(kp.uv[1]).all()
    with pytest.raises(ValueError, match=r"confidence must lie in \[0, 1\]"):
        check_keypoints([[1.0, 2.0]], [1.5])
    with pytest.raises(ValueError, match=r"uv must have shape \(k, 2\)"):
        check_keypoints([[1.0, 2.0, 3.0]], [0.5])
    assert check_keypoints([[-1e6, 1e6]], [1.0]).confidence[0] == 1.0  # the bound itself is a keypoint
    with pytest.raises(ValueError, match=r"keypoint 0 lies at \[-1000000.5, 2.0\] px"):
        check_keypoints([[-1e6 - 0.5, 2.0]], [1.0])


def test_a_missing_keypoint_may_hold_any_coordinates(tmp_path):
    p = tmp_path / "000000.json"
    p.write_text('{"people": [{"pose_keypoints_2d": [1e308, -1e308, 0, 5, 6, 0.9]}]}')
    (kp,) = read_openpose_frame(p)
    assert np.isnan(kp.uv[0]).all() and kp.confidence.tolist() == [0.0, 0.9]


class _FakeDetector:
    names = COCO_NAMES

    def __init__(self):
        self.seen = 0

    def detect(self, image):
        self.seen += 1
        return Keypoints2D(np.full((17, 2), float(image[0, 0, 0])), np.ones(17))


class _FakeTake:
    cameras = ["c0", "c1"]
    frames = 3

    def has_image(self, cam, frame):
        return not (cam == "c1" and frame == 2)

    def image(self, cam, frame):
        return np.full((4, 4, 3), 10 * frame + (cam == "c1"), np.uint8)


def test_detect_take_and_arrays(tmp_path):
    from ingest.keypoints import detect_take

    det = _FakeDetector()
    assert isinstance(det, KeypointDetector)
    lines = []
    s = detect_take(_FakeTake(), det, tmp_path / "kp", progress=lines.append)
    assert s.images == 5 and s.found == {"c0": 3, "c1": 2} and det.seen == 5 and len(lines) == 2
    assert not (tmp_path / "kp" / "c1" / "000002.json").exists()
    src = OpenPoseFolder(tmp_path / "kp")
    assert src.names == COCO_NAMES
    uv, conf = keypoint_arrays(src, ["c0", "c1"], [0, 1, 2])
    assert uv.shape == (3, 2, 17, 2) and conf.shape == (3, 2, 17)
    assert uv[2, 0, 0, 0] == 20 and uv[1, 1, 0, 0] == 11 and np.isnan(uv[2, 1]).all() and (conf[2, 1] == 0).all()
    live = DetectingSource(_FakeTake(), _FakeDetector())
    assert live.keypoints("c1", 2) is None and live.keypoints("c1", 1).uv[0, 0] == 11
    with pytest.raises(TypeError, match="detector must be a KeypointDetector"):
        DetectingSource(_FakeTake(), object())
    with pytest.raises(ValueError, match="not cameras of the take"):
        detect_take(_FakeTake(), det, tmp_path / "x", cameras=["c9"])
